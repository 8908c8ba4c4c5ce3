"""ipywidgets explorers for the notebooks: each is a pure drawing function plus a thin widget.

The drawing functions (`draw_magnify`, `draw_sequence`) take an axes and the parameters, so
they are testable and give the static pictures that GitHub shows; the widgets only wire
sliders to them.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from . import checks
from .msr import MAX_GAIN, magnify, msr_reward
from .plots import plot_curves
from .records import labels

__all__ = ["eta_text", "ETA_READOUT", "draw_magnify", "draw_sequence", "setting_colors", "draw_selection",
           "eta_explorer", "sequence_explorer", "curve_selector"]

ETA_READOUT = ".3"
"""The η sliders' readout format (d3-format, in the browser): 3 significant digits; without a type
d3 trims the trailing zeros (".3~g", which ipywidgets' check refuses), so it shows what `eta_text`
prints: 2, 2.38, 0.297."""

NOTHING_TICKED = "tick one or more settings (Ctrl/⌘-click for several)"
"""What `draw_selection` shows when no setting is ticked."""


def eta_text(eta: float) -> str:
    """η as the plots print it: 3 significant digits, no trailing zeros (0.297302 → '0.297', 2.0 →
    '2'), the same as the sliders' readout (`ETA_READOUT`)."""
    return f"{eta:.3g}"


def draw_magnify(axes, eta: float, x_max: float = 20.0) -> None:
    """Left: f(x) = arctan(x·π/2/η) (eq. 11) with the thresholds ±η, where MSR starts to act.
    Right: the relative change MSR makes, (f(x) − λ), zero inside (−η, η), bounded by ±(π/2 − 1)."""
    eta = checks.real(eta, "eta", 0.0, low_open=True)
    x_max = checks.real(x_max, "x_max", 0.0, low_open=True)
    x = np.linspace(-x_max, x_max, 801)
    f = magnify(x, eta)
    lam = np.sign(x)
    change = np.where(np.abs(x) > eta, f - lam, 0.0)
    ax, ax2 = axes
    ax.clear()
    ax2.clear()
    ax.plot(x, f, color="tab:blue", label=f"f(x), η = {eta_text(eta)}")
    for s in (-1, 1):
        ax.axvline(s * eta, color="tab:red", linestyle="--", linewidth=1)
        ax.axhline(s * np.pi / 2, color="0.6", linestyle=":", linewidth=1)
        ax.axhline(s * 1.0, color="0.8", linewidth=1)
    ax.set(xlabel="x = ρ + λ", ylabel="f(x)", ylim=(-1.8, 1.8), title="eq. 11 with the thresholds ±η (red)")
    ax.legend(loc="upper left")
    ax2.plot(x, change, color="tab:orange")
    ax2.fill_between(x, -MAX_GAIN, MAX_GAIN, color="0.9", label="bound ±(π/2 − 1)")
    ax2.set(xlabel="x = ρ + λ", ylabel="(r* − r') / |r'|", ylim=(-0.65, 0.65),
            title="relative change of the stored reward")
    ax2.legend(loc="upper left")


def draw_sequence(ax, rewards: np.ndarray, eta: float, title: str = "") -> int:
    """A raw reward sequence (one episode) and what MSR stores for it, saltations marked.

    Returns the number of modified transitions.
    """
    eta = checks.real(eta, "eta", 0.0, low_open=True)
    rewards = np.asarray(rewards, dtype=float)
    prev = np.r_[np.nan, rewards[:-1]]
    stored, changed = msr_reward(rewards, prev, eta, return_mask=True)
    steps = np.arange(1, len(rewards) + 1)
    ax.clear()
    ax.plot(steps, rewards, ".-", label="raw reward (env)")
    ax.plot(steps, stored, ".--", label="MSR reward (stored in replay)")
    up, down = changed & (rewards > prev), changed & (rewards < prev)
    ax.plot(steps[up], stored[up], "^", color="tab:green", markersize=10, label="positive saltation")
    ax.plot(steps[down], stored[down], "v", color="tab:red", markersize=10, label="negative saltation")
    ax.set(xlabel="step", ylabel="reward", title=f"{title} η = {eta_text(eta)}: {int(changed.sum())} of {len(rewards)} "
                                                 f"transitions modified")
    ax.legend(loc="best")
    return int(changed.sum())


def setting_colors(settings) -> dict[str, str]:
    """{setting: colour}, fixed by the setting's position in `settings` (the full list, in table
    order): the colours the static plot of all of them has, whichever are drawn together."""
    return {name: f"C{k % 10}" for k, name in enumerate(settings)}


def draw_selection(ax, table: pd.DataFrame, settings, column: str = "hit_rate", ylabel: str | None = None) -> None:
    """The mean curve and 95 % CI of the chosen `settings` of a record table, each in its colour
    among all the table's settings (`setting_colors`); a hint in the middle when none is chosen."""
    setting = labels(table)
    ax.clear()
    keep = setting.isin(list(settings))
    if keep.any():
        plot_curves(table[keep], column, ax=ax, ylabel=ylabel, colors=setting_colors(setting.unique()))
    else:
        ax.text(0.5, 0.5, NOTHING_TICKED, transform=ax.transAxes, ha="center", va="center", fontsize=13,
                color="0.35")
        ax.set(xticks=[], yticks=[])


def _interactive(draw, fig, **controls):
    """Redraw `fig` with `draw(**values)` whenever a control changes; controls above the figure."""
    import ipywidgets as w
    from IPython.display import display

    out = w.Output()

    def update(_change=None):
        draw(**{name: c.value for name, c in controls.items()})
        with out:
            out.clear_output(wait=True)
            display(fig)

    for c in controls.values():
        c.observe(update, names="value")
    update()
    return w.VBox([w.HBox(list(controls.values())), out])


def eta_explorer(eta: float = 2.0):
    """A slider over η that redraws `draw_magnify`."""
    import ipywidgets as w
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4))
    plt.close(fig)
    slider = w.FloatLogSlider(value=eta, base=2, min=-2, max=4, step=0.25, description="η",
                              readout_format=ETA_READOUT)
    return _interactive(lambda eta: draw_magnify(axes, eta), fig, eta=slider)


def sequence_explorer(sequences: dict[str, np.ndarray], eta: float = 2.0):
    """Pick a reward sequence and η; see what MSR stores and how many transitions it modifies."""
    import ipywidgets as w
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 4))
    plt.close(fig)
    slider = w.FloatLogSlider(value=eta, base=2, min=-2, max=4, step=0.25, description="η",
                              readout_format=ETA_READOUT)
    pick = w.Dropdown(options=list(sequences), description="episode")
    return _interactive(lambda eta, name: draw_sequence(ax, sequences[name], eta, name), fig, eta=slider, name=pick)


def curve_selector(table: pd.DataFrame, column: str = "hit_rate", ylabel: str | None = None):
    """Tick the settings (e.g. η values) of a record table whose mean curve and 95 % CI to draw
    (`draw_selection`: each setting keeps its colour whatever else is ticked)."""
    import ipywidgets as w
    import matplotlib.pyplot as plt

    if column not in table:
        raise ValueError(f"the table has no column {column!r}; it has {list(table.columns)}")
    setting = labels(table)
    fig, ax = plt.subplots(figsize=(9, 4.5))
    plt.close(fig)
    names = list(setting.unique())
    pick = w.SelectMultiple(options=names, value=tuple(names[:2]), description="settings", rows=len(names))
    return _interactive(lambda settings: draw_selection(ax, table, settings, column, ylabel), fig, settings=pick)
