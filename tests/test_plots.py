"""Static pictures of rollouts and curves: they draw exactly the data they are given."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402

from msr_tutorial.envs.uav import UAVSpec  # noqa: E402
from msr_tutorial.plots import plot_curves, plot_episode, seed_matrix  # noqa: E402
from msr_tutorial.rollouts import Episode  # noqa: E402


def episode(env, T=6, frames=None, **state):
    raw = np.r_[np.full(T - 1, -0.1), 10.0]
    e = Episode(0, 0, None, np.zeros(T, np.int64), raw, True, True, False, state=state, frames=frames or {})
    return e.labelled(env, "dqn_msr2_s0", 7, 2.0)


def test_uav_picture_draws_obstacles_target_path_and_both_series():
    spec = UAVSpec()
    positions = np.c_[np.linspace(1, 3, 7), np.full(7, 1.0)]
    e = episode("uav", positions=positions, headings=np.zeros(7), target=np.array([3.2, 1.0]))
    scene, series = plot_episode(e)
    circles = [p for p in scene.patches if isinstance(p, plt.Circle)]
    assert len(circles) == len(spec.obstacles) + 1 and tuple(circles[-1].center) == (3.2, 1.0)
    assert np.array_equal(scene.lines[0].get_xydata(), positions)
    raw_line, msr_line, marks = series.lines
    assert np.array_equal(raw_line.get_ydata(), e.raw_rewards) and np.array_equal(msr_line.get_ydata(), e.msr_rewards)
    assert marks.get_xdata().tolist() == [6]  # only the terminal +10 is a saltation here
    assert scene.get_title() == "greedy episode after 7 episodes: return 9.5 in 6 steps"
    plt.close("all")


def test_maze_picture_draws_the_path_from_start_to_its_end():
    cells = np.array([[0, 0], [0, 1], [1, 1], [2, 1]])
    picture, _ = plot_episode(episode("maze", T=3, positions=cells), label="DQN + MSR")
    assert np.array_equal(picture.lines[0].get_xydata(), cells[:, ::-1] + 0.5)  # (row, col) → (x, y) centres
    assert picture.get_title().startswith("DQN + MSR: greedy episode after 7")
    plt.close("all")


def test_lunar_picture_shows_evenly_spaced_frames_above_the_rewards():
    frames = {t: np.full((4, 6, 3), k, np.uint8) for k, t in enumerate([0, 4, 8, 12, 13])}
    states = np.zeros((14, 8))
    e = episode("lunar", T=13, frames=frames, positions=states[:, :2], states=states)
    from msr_tutorial.scenes import LunarScene

    scene = LunarScene()
    scene.n_frames = 3
    picture, rewards = plot_episode(e, scene=scene)
    assert [t.get_text() for t in picture.get_xticklabels()] == ["step 0", "step 8", "step 13"]
    strip = picture.images[0].get_array()
    assert strip.shape == (4, 3 * 6 + 2 * 8, 3) and [int(strip[0, x, 0]) for x in (0, 14, 28)] == [0, 2, 4]
    assert picture.get_position().y0 > rewards.get_position().y1  # the frames above the rewards
    with pytest.raises(ValueError, match="no frames.*frames=True"):
        plot_episode(episode("lunar", T=13, positions=states[:, :2], states=states))
    plt.close("all")


def curves_table() -> pd.DataFrame:
    """Two DQN seeds over 4 episodes and one MSR seed over 3, rows in agent-then-episode order."""
    return pd.DataFrame({"agent": ["dqn_s0"] * 4 + ["dqn_s1"] * 4 + ["dqn_msr2_s0"] * 3,
                         "seed": [0] * 4 + [1] * 4 + [0] * 3, "algo": "dqn", "msr": [False] * 8 + [True] * 3,
                         "eta": [np.nan] * 8 + [2.0] * 3, "episode": [1, 2, 3, 4, 1, 2, 3, 4, 1, 2, 3],
                         "hit_rate": [0.0, 0.2, 0.4, 0.6, 0.2, 0.4, 0.6, 0.8, 0.5, 0.5, 1.0],
                         "td_loss": [np.nan, np.nan, 1.0, 2.0, np.nan, 3.0, 3.0, 3.0, 1.0, 1.0, 1.0]})


def test_seed_matrix_has_one_row_per_agent_in_table_order():
    table = curves_table()
    m = seed_matrix(table.iloc[[4, 5, 6, 7, 0, 1, 2, 3, 8, 9, 10]], "hit_rate")  # dqn_s1 first
    assert list(m) == ["DQN", "DQN + MSR (η=2)"]
    np.testing.assert_array_equal(m["DQN"], [[0.2, 0.4, 0.6, 0.8], [0.0, 0.2, 0.4, 0.6]])
    np.testing.assert_array_equal(m["DQN + MSR (η=2)"], [[0.5, 0.5, 1.0]])
    short = seed_matrix(table.drop(index=7), "td_loss")["DQN"]  # dqn_s1 without its last episode: cut to 3
    np.testing.assert_array_equal(short, [[np.nan, np.nan, 1.0], [np.nan, 3.0, 3.0]])
    with pytest.raises(ValueError, match="no column 'hitrate'"):
        seed_matrix(table, "hitrate")


def test_curves_band_contains_the_mean():
    ax = plot_curves(curves_table(), "hit_rate")
    assert np.allclose(ax.lines[0].get_ydata(), [0.1, 0.3, 0.5, 0.7])
    band = ax.collections[0].get_paths()[0].vertices[:, 1]
    assert band.min() == pytest.approx(0.0) and band.max() == pytest.approx(0.8)  # two seeds: the band spans both
    one_seed = ax.collections[1].get_paths()[0].vertices[:, 1]
    assert set(np.round(one_seed, 12)) <= {0.5, 1.0}  # one seed: the band is the line
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["DQN (2 seeds)", "DQN + MSR (η=2) (1 seeds)"]
    plt.close("all")


def test_curves_smooth_each_seed_with_a_trailing_mean():
    ax = plot_curves(curves_table(), "hit_rate", smooth=2)
    assert np.allclose(ax.lines[0].get_ydata(), [0.1, 0.2, 0.4, 0.6])  # (0.1), (0.1+0.3)/2, ...
    assert ax.get_ylabel() == "hit rate (mean of 2)"
    ax = plot_curves(curves_table(), "td_loss", smooth=3)  # NaN before learning starts: left out of the mean
    np.testing.assert_allclose(ax.lines[1].get_ydata(), [1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="smooth must be an integer >= 1"):
        plot_curves(curves_table(), smooth=0)
    plt.close("all")


def test_eval_curves_average_the_seeds_over_global_steps_until_the_first_seed_ends():
    from msr_tutorial.evaluate import EVALS_COLUMNS
    from msr_tutorial.plots import plot_eval_curves
    from msr_tutorial.records import frame

    def ev(agent, seed, step, success):
        return dict(agent=agent, seed=seed, algo="dqn", msr=False, eta=float("nan"), global_step=step,
                    episode=step // 10, success_rate=success, mean_return=0.0, mean_steps=10.0, timeout_rate=0.0)

    table = frame([ev("dqn_s0", 0, 100, 0.2), ev("dqn_s1", 1, 100, 0.4), ev("dqn_s0", 0, 200, 0.6),
                   ev("dqn_s1", 1, 200, 0.8), ev("dqn_s1", 1, 300, 1.0)], EVALS_COLUMNS)  # seed 0 ended at 200
    ax = plot_eval_curves(table)
    np.testing.assert_allclose(ax.lines[0].get_xdata(), [100, 200])
    np.testing.assert_allclose(ax.lines[0].get_ydata(), [0.3, 0.7])
    assert ax.get_xlabel() == "global step" and ax.get_ylabel() == "greedy success rate"
    with pytest.raises(ValueError, match="no column 'hit_rate'"):
        plot_eval_curves(table, "hit_rate")
    plt.close("all")


def test_forest_draws_each_row_top_down_filled_where_significant_and_the_papers_value():
    import matplotlib.pyplot as plt

    from msr_tutorial.plots import plot_forest

    rows = pd.DataFrame({"diff": [10.0, -5.0], "low": [2.0, -12.0], "high": [18.0, 1.0],
                         "paper": [-20.0, np.nan], "significant": [True, False]}, index=["first", "second"])
    fig, ax = plt.subplots()
    plot_forest(rows, ax=ax)
    assert [t.get_text() for t in ax.get_yticklabels()] == ["first", "second"]
    assert list(ax.get_yticks()) == [1, 0]  # the first row on top
    filled, hollow, paper = ax.collections[1:4]
    assert filled.get_offsets().tolist() == [[10.0, 1.0]] and hollow.get_offsets().tolist() == [[-5.0, 0.0]]
    assert paper.get_offsets().tolist() == [[-20.0, 1.0]]  # only the row with a paper value
    segments = ax.collections[0].get_segments()
    assert [s.tolist() for s in segments] == [[[2.0, 1.0], [18.0, 1.0]], [[-12.0, 0.0], [1.0, 0.0]]]
    plt.close(fig)
    with pytest.raises(ValueError, match="no column 'paper'"):
        plot_forest(rows.drop(columns="paper"))
