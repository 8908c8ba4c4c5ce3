"""The notebook explorers' drawing functions (the widgets only wire sliders to them)."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from msr_tutorial.msr import MAX_GAIN  # noqa: E402
from msr_tutorial.widgets import curve_selector, draw_magnify, draw_sequence, eta_explorer  # noqa: E402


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
    pick.value = ()  # nothing ticked: an empty plot, no error
