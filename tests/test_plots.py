"""Static pictures of rollouts and curves: they draw exactly the data they are given."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from msr_tutorial import msr_reward  # noqa: E402
from msr_tutorial.envs.uav import UAVSpec  # noqa: E402
from msr_tutorial.plots import plot_curves, plot_lunar_rollout, plot_uav_rollout  # noqa: E402


def rollout(T=6, **extra):
    raw = np.r_[np.full(T - 1, -0.1), 10.0]
    msr, salt = msr_reward(raw, np.r_[np.nan, raw[:-1]], 2.0, return_mask=True)
    return {"episode": 7, "raw": raw, "msr": msr, "saltation": salt, **extra}


def test_uav_picture_draws_obstacles_target_path_and_both_series():
    spec = UAVSpec()
    positions = np.c_[np.linspace(1, 3, 7), np.full(7, 1.0)]
    r = rollout(positions=positions, headings=np.zeros(7), target=np.array([3.2, 1.0]))
    scene, series = plot_uav_rollout(r, spec)
    circles = [p for p in scene.patches if isinstance(p, plt.Circle)]
    assert len(circles) == len(spec.obstacles) + 1 and tuple(circles[-1].center) == (3.2, 1.0)
    assert np.array_equal(scene.lines[0].get_xydata(), positions)
    raw_line, msr_line, marks = series.lines
    assert np.array_equal(raw_line.get_ydata(), r["raw"]) and np.array_equal(msr_line.get_ydata(), r["msr"])
    assert marks.get_xdata().tolist() == [6]  # only the terminal +10 is a saltation here
    plt.close("all")


def test_lunar_picture_shows_evenly_spaced_frames():
    frames = np.arange(5)[:, None, None, None] * np.ones((5, 4, 6, 3), np.uint8)
    r = rollout(frames=frames, frame_steps=np.array([0, 4, 8, 12, 13]))
    axes = plot_lunar_rollout(r, n_frames=3)
    assert [ax.get_title() for ax in axes[:3]] == ["step 0", "step 8", "step 13"]
    assert [int(ax.images[0].get_array()[0, 0, 0]) for ax in axes[:3]] == [0, 2, 4]  # frames 0, 2 and 4 shown
    assert "return" in axes[3].get_title()
    plt.close("all")


def test_curves_band_contains_the_mean():
    table = {"agent": np.repeat(["dqn_s0", "dqn_s1"], 4), "seed": np.repeat([0, 1], 4),
             "algo": np.array(["dqn"] * 8), "msr": np.zeros(8, bool), "eta": np.full(8, np.nan),
             "episode": np.tile(np.arange(1, 5), 2), "hit_rate": np.r_[0.0, 0.2, 0.4, 0.6, 0.2, 0.4, 0.6, 0.8]}
    ax = plot_curves(table, "hit_rate")
    assert np.allclose(ax.lines[0].get_ydata(), [0.1, 0.3, 0.5, 0.7])
    assert ax.get_legend().get_texts()[0].get_text() == "DQN (2 seeds)"
    plt.close("all")
