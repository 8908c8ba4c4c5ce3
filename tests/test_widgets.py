"""The notebook explorers' drawing functions (the widgets only wire sliders to them)."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from msr_tutorial.msr import MAX_GAIN  # noqa: E402
from msr_tutorial.plots import plot_curves  # noqa: E402
from msr_tutorial.widgets import (  # noqa: E402
    ETA_READOUT,
    NOTHING_TICKED,
    curve_selector,
    draw_magnify,
    draw_selection,
    draw_sequence,
    eta_explorer,
    eta_text,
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


def test_widgets_build_and_redraw():
    box = eta_explorer(1.0)
    slider = box.children[0].children[0]
    slider.value = 8.0  # triggers a redraw without error
    table = pd.DataFrame({"agent": np.repeat(["dqn_s0", "dqn_msr2_s0"], 5), "seed": 0, "algo": "dqn",
                          "msr": np.repeat([False, True], 5), "eta": np.repeat([np.nan, 2.0], 5),
                          "hit_rate": np.linspace(0, 1, 10)})
    selector = curve_selector(table)
    pick = selector.children[0].children[0]
    assert pick.options == ("DQN", "DQN + MSR (η=2)") and pick.value == ("DQN", "DQN + MSR (η=2)")
    pick.value = ("DQN + MSR (η=2)",)  # redraws with one setting
    pick.value = ()  # nothing ticked: a hint, no error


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

    return {line.get_label().rsplit(" (", 1)[0]: to_rgba(line.get_color()) for line in ax.lines}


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
