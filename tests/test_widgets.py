"""The notebook explorers' drawing functions (the widgets only wire sliders to them)."""

import matplotlib

matplotlib.use("Agg")

import re  # noqa: E402

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402

from msr_tutorial import Config, train, widgets  # noqa: E402
from msr_tutorial.msr import MAX_GAIN  # noqa: E402
from msr_tutorial.plots import plot_curves  # noqa: E402
from msr_tutorial.widgets import (  # noqa: E402
    ETA_READOUT,
    NOTHING_TICKED,
    PlaygroundResult,
    curve_selector,
    draw_magnify,
    draw_playground,
    draw_selection,
    draw_sequence,
    eta_explorer,
    eta_playground,
    eta_text,
    parse_etas,
    playground_config,
    playground_run,
    playground_stats,
    playground_tables,
    sequence_explorer,
)


def test_draw_magnify_moves_the_thresholds_with_eta():
    fig, axes = plt.subplots(1, 2)
    for eta in (0.5, 4.0):
        draw_magnify(axes, eta)
        x, change = axes[1].lines[0].get_data()
        assert np.all(change[np.abs(x) <= eta] == 0) and np.all(change[np.abs(x) > eta] != 0)
        assert np.abs(change).max() < MAX_GAIN
        assert sorted(line.get_xdata()[0] for line in axes[0].lines[1:] if line.get_linestyle() == "--") == [-eta, eta]
    plt.close(fig)


def test_draw_sequence_counts_modified_transitions():
    fig, ax = plt.subplots()
    rewards = np.array([-0.1, -0.09, 1.0])
    assert draw_sequence(ax, rewards, eta=2.0) == 1  # only the goal step
    assert draw_sequence(ax, rewards, eta=0.05) == 2
    assert "2 of 3" in ax.get_title()
    plt.close(fig)


def figures_made(monkeypatch) -> list:
    """The (figure, axes) of every `plt.subplots` call from now on (the widgets keep theirs hidden)."""
    made, subplots = [], plt.subplots
    monkeypatch.setattr(plt, "subplots", lambda *a, **k: made.append(subplots(*a, **k)) or made[-1])
    return made


def test_the_eta_slider_redraws_the_thresholds_where_it_stands(monkeypatch):
    made = figures_made(monkeypatch)
    box = eta_explorer(1.0)
    ((_, (curve, change)),) = made

    def thresholds():
        return sorted(line.get_xdata()[0] for line in curve.lines if line.get_linestyle() == "--")

    assert thresholds() == [-1.0, 1.0] and curve.get_legend().get_texts()[0].get_text() == "f(x), η = 1"
    box.children[0].children[0].value = 8.0
    assert thresholds() == [-8.0, 8.0] and curve.get_legend().get_texts()[0].get_text() == "f(x), η = 8"
    x, y = change.lines[0].get_data()
    assert np.all(y[np.abs(x) <= 8.0] == 0) and np.all(y[np.abs(x) > 8.0] != 0)  # MSR acts beyond ±η only


def test_the_curve_selector_draws_what_is_ticked(monkeypatch):
    made = figures_made(monkeypatch)
    table = pd.DataFrame({"agent": np.repeat(["dqn_s0", "dqn_msr2_s0"], 5), "seed": 0, "algo": "dqn",
                          "msr": np.repeat([False, True], 5), "eta": np.repeat([np.nan, 2.0], 5),
                          "episode": np.tile(np.arange(1, 6), 2), "hit_rate": np.linspace(0, 1, 10)})
    selector = curve_selector(table)
    ((_, ax),) = made
    pick = selector.children[0].children[0]
    assert pick.options == ("DQN", "DQN + MSR (η=2)") and pick.value == ("DQN", "DQN + MSR (η=2)")
    assert list(line_colors(ax)) == ["DQN", "DQN + MSR (η=2)"]
    pick.value = ("DQN + MSR (η=2)",)  # redraws with one setting
    (line,) = [m for m in ax.lines if m.get_label().startswith("DQN")]
    assert line.get_label().startswith("DQN + MSR (η=2)") and np.allclose(line.get_ydata(), np.linspace(0, 1, 10)[5:])
    pick.value = ()  # nothing ticked: a hint, no curve
    assert [t.get_text() for t in ax.texts] == [widgets.NOTHING_TICKED] and not ax.lines


def sweep_table(etas=(0.5, 2.0, 4.0), seeds=2, episodes=5) -> pd.DataFrame:
    """A small record table: DQN and DQN + MSR for each of `etas`, `seeds` seeds each."""
    rows = []
    for k, eta in enumerate((None, *etas)):
        for s in range(seeds):
            for e in range(1, episodes + 1):
                rows.append({"agent": f"dqn{'' if eta is None else f'_msr{eta:g}'}_s{s}", "seed": s, "algo": "dqn",
                             "msr": eta is not None, "eta": np.nan if eta is None else eta, "episode": e,
                             "hit_rate": min(1.0, 0.1 * e * (1 + k) / (1 + s))})
    return pd.DataFrame(rows)


def line_colors(ax) -> dict[str, tuple]:
    """{setting label: RGBA} of the mean curves on `ax` (legend 'label (n seeds)')."""
    from matplotlib.colors import to_rgba

    return {line.get_label().rsplit(" (", 1)[0]: to_rgba(line.get_color()) for line in ax.lines
            if not line.get_label().startswith("_")}  # not the 80 % line


def test_a_setting_keeps_its_colour_whatever_else_is_ticked():
    table = sweep_table()
    fig, ax = plt.subplots()
    everything = ["DQN", "DQN + MSR (η=0.5)", "DQN + MSR (η=2)", "DQN + MSR (η=4)"]
    draw_selection(ax, table, everything)
    full = line_colors(ax)
    assert list(full) == everything and len(set(full.values())) == 4
    static = plot_curves(table, "hit_rate", ax=plt.subplots()[1])  # the notebook's static plot of all of them
    assert line_colors(static) == full
    for ticked in (["DQN + MSR (η=4)"], ["DQN", "DQN + MSR (η=4)"], ["DQN + MSR (η=2)", "DQN + MSR (η=0.5)"]):
        draw_selection(ax, table, ticked)
        assert line_colors(ax) == {name: full[name] for name in everything if name in ticked}, ticked
    plt.close("all")


def test_plot_curves_takes_colours_per_setting_and_cycles_the_rest():
    table = sweep_table(etas=(2.0,))
    ax = plot_curves(table, "hit_rate", ax=plt.subplots()[1], colors={"DQN + MSR (η=2)": "tab:red"})
    from matplotlib.colors import to_rgba

    assert line_colors(ax) == {"DQN": to_rgba("C0"), "DQN + MSR (η=2)": to_rgba("tab:red")}
    assert to_rgba(ax.collections[1].get_facecolor()[0], 1) == to_rgba("tab:red")  # its CI band too
    plt.close("all")


def test_nothing_ticked_shows_a_hint_in_the_middle():
    fig, ax = plt.subplots()
    table = sweep_table()
    draw_selection(ax, table, ["DQN"])
    draw_selection(ax, table, ())
    assert len(ax.lines) == 0 and len(ax.texts) == 1
    hint = ax.texts[0]
    assert hint.get_text() == NOTHING_TICKED and "tick one or more settings" in NOTHING_TICKED
    assert hint.get_position() == (0.5, 0.5) and hint.get_transform() == ax.transAxes
    assert (hint.get_ha(), hint.get_va()) == ("center", "center")
    draw_selection(ax, table, ["DQN"])  # ticking again removes the hint
    assert len(ax.texts) == 0 and len(ax.lines) == 1
    plt.close(fig)


def test_eta_is_printed_with_three_significant_digits_as_the_sliders_show_it():
    eta = 2 ** -1.75  # a FloatLogSlider step: 0.29730177875068026
    assert [eta_text(v) for v in (eta, 2.0, 2 ** 1.25, 0.5, 16.0, 2 ** 3.75)] == ["0.297", "2", "2.38", "0.5", "16",
                                                                                    "13.5"]
    fig, axes = plt.subplots(1, 2)
    draw_magnify(axes, eta)
    assert axes[0].get_legend().get_texts()[0].get_text() == "f(x), η = 0.297"
    draw_sequence(axes[1], np.array([-0.1, -0.09, 1.0]), eta, title="maze")
    assert axes[1].get_title().startswith("maze η = 0.297: ")
    plt.close(fig)
    # the sliders' readout: 3 significant digits without trailing zeros (d3-format without a type), like eta_text
    sliders = [eta_explorer(eta).children[0].children[0],
               sequence_explorer({"a": np.array([0.0, 1.0])}, eta).children[0].children[0]]
    assert [s.readout_format for s in sliders] == [ETA_READOUT, ETA_READOUT] == [".3", ".3"]


# --- the η playground ---

def test_parse_etas_reads_comma_separated_values_and_says_what_is_wrong_in_one_line():
    assert parse_etas("2, 8") == (2.0, 8.0)
    assert parse_etas(" 0.5,1;16 ") == (0.5, 1.0, 16.0)
    assert parse_etas([2, 8.0]) == (2.0, 8.0)
    bad = {"": "enter one or more η values", "  ": "enter one or more η values", "2, x": "'x' is not a number",
           "2,,8": "an empty entry", "2, -1": "> 0, got -1", "0": "> 0, got 0", "nan": "> 0, got nan",
           "inf": "> 0, got inf", "2, 2.0": "η 2 is given twice", "2, 2.0001": "η 2 is given twice",
           "1, 2, 3, 4, 5, 6, 7": "at most 6 η values"}
    for text, says in bad.items():
        with pytest.raises(ValueError, match=re.escape(says)) as e:
            parse_etas(text)
        assert "\n" not in str(e.value), text
    for bad_list in ([], ["2"], [True]):
        with pytest.raises(ValueError):
            parse_etas(bad_list)


def test_playground_config_is_one_maze_batch_of_the_baseline_and_each_eta():
    c = playground_config("2, 8", 3, "double", 120)
    assert (c.env, c.algo, c.seeds, c.msr, c.eta, c.baseline, c.episodes) == ("maze", "double", (0, 1, 2), True,
                                                                              (2.0, 8.0), True, 120)
    assert c == Config.for_env("maze", algo="double", seeds=range(3), msr=True, eta=(2, 8), baseline=True,
                               episodes=120)
    assert [a["agent"] for a in c.agents()] == ["double_s0", "double_s1", "double_s2", "double_msr2_s0",
                                                "double_msr2_s1", "double_msr2_s2", "double_msr8_s0",
                                                "double_msr8_s1", "double_msr8_s2"]
    for args, says in ((("2", 0), "seeds"), (("2", 21), "seeds"), (("2", 2, "ppo"), "algo"),
                       (("2", 2, "dqn", 0), "episodes"), (("x",), "not a number")):
        with pytest.raises(ValueError, match=says):
            playground_config(*args)


def ec_table(ec: dict, episodes: int = 10) -> pd.DataFrame:
    """A record table whose agents reach hit rate 0.8 at the given episodes ({(eta, seed): E_c or None})."""
    rows = []
    for (eta, seed), e_c in ec.items():
        for k in range(1, episodes + 1):
            rows.append({"agent": f"dqn{'' if eta is None else f'_msr{eta:g}'}_s{seed}", "seed": seed, "algo": "dqn",
                         "msr": eta is not None, "eta": np.nan if eta is None else eta, "episode": k,
                         "hit_rate": 0.8 if e_c is not None and k >= e_c else 0.5})
    return pd.DataFrame(rows)


def test_playground_stats_pairs_each_eta_with_the_baseline_by_seed():
    table = ec_table({(None, 0): 5, (None, 1): 6, (None, 2): 9, (None, 3): 4,
                      (2.0, 0): 3, (2.0, 1): 5, (2.0, 2): None, (2.0, 3): 2,
                      (8.0, 0): 7, (8.0, 1): 8, (8.0, 2): 9, (8.0, 3): 4})
    ec, paired = playground_stats(table)
    assert list(ec.index) == ["DQN", "DQN + MSR (η=2)", "DQN + MSR (η=8)"]
    assert ec.loc["DQN", "mean"] == 6 and ec.loc["DQN + MSR (η=2)", "n_censored"] == 1
    assert list(paired.index) == ["DQN + MSR (η=2)", "DQN + MSR (η=8)"]
    two, eight = paired.loc["DQN + MSR (η=2)"], paired.loc["DQN + MSR (η=8)"]
    assert (two["n"], two["n_censored"], two["mean_diff"]) == (3, 1, -5 / 3)  # (3-5, 5-6, 2-4) / 3; seed 2 left out
    assert (eight["n"], eight["n_censored"], eight["mean_diff"]) == (4, 0, 1.0)  # (2, 2, 0, 0) / 4
    assert eight["p"] == pytest.approx(0.5)  # sign flips of (2, 2, 0, 0): |mean| ≥ 1 in 8 of 16
    assert eight["ci_low"] <= 1.0 <= eight["ci_high"]
    shown_ec, shown_paired = playground_tables(PlaygroundResult(playground_config("2, 8", 4, "dqn", 10), table, ec,
                                                                paired, 1.0))
    assert shown_ec.loc["DQN + MSR (η=2)", "converged"] == "3 of 4"
    assert shown_paired.loc["DQN + MSR (η=8)", "mean difference"] == "+1"
    assert shown_paired.loc["DQN + MSR (η=2)", "pairs"] == "3 of 4"
    assert shown_paired.loc["DQN + MSR (η=8)", "p"] == "0.50"
    with pytest.raises(ValueError, match="one setting without MSR"):
        playground_stats(table[table["msr"]])


def test_playground_run_trains_one_batch_and_reports_progress():
    calls = []
    result = playground_run("2", 2, "dqn", 12, every=0,
                            on_progress=lambda done, total, t: calls.append((done, total, len(t.rows))))
    config = playground_config("2", 2, "dqn", 12)
    assert result.config == config and result.seconds > 0
    pd.testing.assert_frame_equal(result.table, train(config, progress=False))  # the same batch, the same table
    assert calls[-1] == (48, 48, 48) and all(total == 48 for _, total, _ in calls)
    done = [d for d, _, _ in calls]
    assert done == sorted(done) and len(set(done)) == len(done) > 3  # every step that finished episodes
    assert list(result.ec.index) == ["DQN", "DQN + MSR (η=2)"] and list(result.paired.index) == ["DQN + MSR (η=2)"]
    assert result.ec["n_censored"].tolist() == [2, 2]  # 12 episodes cannot reach a hit rate of 80 % over 100
    sparse = []
    playground_run("2", 1, "dqn", 12, on_progress=lambda done, total, t: sparse.append(done), every=60)
    assert sparse == [2, 24]  # the first episodes, then nothing within a minute but the end


def test_draw_playground_draws_each_setting_in_its_colour_over_all_episodes():
    from matplotlib.colors import to_rgba

    config = playground_config("2, 8", 2, "dqn", 40)
    table = sweep_table(etas=(8.0,), seeds=2, episodes=5)  # so far: DQN and η = 8 only
    fig, ax = plt.subplots()
    draw_playground(ax, table, config)
    assert line_colors(ax) == {"DQN": to_rgba("C0"), "DQN + MSR (η=8)": to_rgba("C2")}  # η = 8 is the third
    assert ax.get_xlim() == (0, 40) and any(np.all(np.asarray(line.get_ydata()) == 0.8) for line in ax.lines)
    draw_playground(ax, table.iloc[:0], config)  # nothing recorded yet: the empty axes
    assert len(ax.lines) == 1 and ax.get_xlim() == (0, 40)
    plt.close(fig)


def playground_parts(box):
    (eta_box, seeds, algo), (episodes, button, bar, status) = box.children[0].children, box.children[1].children
    message, plot, tables = box.children[2:]
    return dict(eta=eta_box, seeds=seeds, algo=algo, episodes=episodes, button=button, bar=bar, status=status,
                message=message, plot=plot, tables=tables)


def test_playground_defaults_are_smaller_in_quick_mode_and_nothing_trains_before_train(monkeypatch):
    runs = []
    monkeypatch.setattr(widgets, "playground_run", lambda *a, **k: runs.append(a))
    monkeypatch.delenv("MSR_QUICK", raising=False)
    full = playground_parts(eta_playground())
    assert (full["eta"].value, full["seeds"].value, full["algo"].value, full["episodes"].value) == ("2, 8", 5, "dqn",
                                                                                                   400)
    monkeypatch.setenv("MSR_QUICK", "1")
    quick = playground_parts(eta_playground())
    assert (quick["eta"].value, quick["seeds"].value, quick["episodes"].value) == ("2", 2, 200)
    assert runs == [] and quick["tables"].value == "" and quick["bar"].value == 0


def test_playground_shows_a_bad_eta_in_one_line_and_does_not_train(monkeypatch):
    runs = []
    monkeypatch.setattr(widgets, "playground_run", lambda *a, **k: runs.append(a))
    parts = playground_parts(eta_playground("2", 1, episodes=50))
    parts["eta"].value = "2, banana"
    assert "'banana' is not a number" in parts["message"].value and "Traceback" not in parts["message"].value
    parts["button"].click()
    assert runs == [] and parts["tables"].value == ""
    parts["eta"].value = "2, 4"
    assert parts["message"].value == ""


def test_pressing_train_trains_once_shows_progress_curves_and_tables(monkeypatch):
    runs = []
    real_run = widgets.playground_run

    def run(*args, **kwargs):
        runs.append(args)
        return real_run(*args, **kwargs)

    monkeypatch.setattr(widgets, "playground_run", run)
    parts = playground_parts(eta_playground("2", 2, "dueling", episodes=50, redraw_every=0))
    states = []

    def during(change):  # while training: the button is disabled, and a second press is ignored
        states.append((parts["button"].disabled, parts["eta"].disabled))
        if len(states) == 1:
            parts["button"].click()

    parts["bar"].observe(during, names="value")
    parts["button"].click()
    assert runs == [((2.0,), 2, "dueling", 50)]
    assert states and all(s == (True, True) for s in states)
    assert parts["bar"].value == parts["bar"].max == 200 and parts["bar"].bar_style == "success"
    assert not parts["button"].disabled and parts["button"].description == "Train"
    assert "E_c per setting" in parts["tables"].value and "paired by seed" in parts["tables"].value
    assert "Dueling DQN + MSR (η=2)" in parts["tables"].value
    assert "4 agents × 50 episodes in" in parts["status"].value


def test_the_playground_trains_the_fig6_sweeps_own_agents():
    """Seeds 0, 1, … of the playground are the sweep's agents: the same records, episode by episode
    (so the notebook may say that DQN at 600 episodes gives the sweep's E_c)."""
    from msr_tutorial import data_path, read_records

    result = playground_run((8.0, 0.5), 2, "dqn", 100)
    sweep = read_records(data_path("maze_eta_sweep", "records.csv"))
    mine = result.table.set_index(["agent", "episode"]).sort_index()
    theirs = sweep.set_index(["agent", "episode"]).loc[mine.index]
    assert len(mine) == 6 * 100 and mine["global_step"].max() > 500  # past learning_starts: the networks learn
    pd.testing.assert_frame_equal(mine, theirs)
