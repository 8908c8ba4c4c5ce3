"""ipywidgets explorers for the notebooks: each is a pure drawing function plus a thin widget.

The drawing functions (`draw_magnify`, `draw_sequence`, `draw_selection`, `draw_playground`) take
an axes and the parameters, so they are testable and give the static pictures that GitHub shows;
the widgets only wire controls to them. The η playground's work (train a batch, E_c, paired
differences) is `playground_run`, a plain function; `eta_playground` wires a Train button to it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from . import checks
from .config import ALGO_NAMES, Config
from .metrics import convergence_by_group, paired_comparison, summarize
from .msr import MAX_GAIN, magnify, msr_reward
from .plots import plot_curves
from .records import group_label, labels

__all__ = ["ETA_SLIDER", "eta_values", "eta_text", "ETA_READOUT", "draw_magnify", "draw_sequence", "setting_colors",
           "draw_selection",
           "eta_explorer", "sequence_explorer", "curve_selector", "parse_etas", "playground_config",
           "PlaygroundResult", "playground_stats", "playground_run", "draw_playground", "playground_tables",
           "eta_playground"]

ETA_READOUT = ".3"
"""The η sliders' readout format (d3-format, in the browser): 3 significant digits; without a type
d3 trims the trailing zeros (".3~g", which ipywidgets' check refuses), so it shows what `eta_text`
prints: 2, 2.38, 0.297."""

NOTHING_TICKED = "tick one or more settings (Ctrl/⌘-click for several)"
"""What `draw_selection` shows when no setting is ticked."""


ETA_SLIDER = {"base": 2, "min": -2, "max": 4, "step": 0.25}
"""The η sliders' scale (ipywidgets' FloatLogSlider): η = 2^k for k from −2 to 4 in steps of ¼, so
0.25 … 16 with 2 in the middle; `eta_values` lists the steps (the website's static slider)."""


def eta_values() -> list[float]:
    """Every η the sliders can show (`ETA_SLIDER`), smallest first."""
    s = ETA_SLIDER
    n = round((s["max"] - s["min"]) / s["step"])
    return [float(s["base"] ** (s["min"] + k * s["step"])) for k in range(n + 1)]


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
    slider = w.FloatLogSlider(value=eta, **ETA_SLIDER, description="η", readout_format=ETA_READOUT)
    return _interactive(lambda eta: draw_magnify(axes, eta), fig, eta=slider)


def sequence_explorer(sequences: dict[str, np.ndarray], eta: float = 2.0):
    """Pick a reward sequence and η; see what MSR stores and how many transitions it modifies."""
    import ipywidgets as w
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 4))
    plt.close(fig)
    slider = w.FloatLogSlider(value=eta, **ETA_SLIDER, description="η", readout_format=ETA_READOUT)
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
    from .split import cores, warm_up

    if cores() > 1:
        warm_up(1)  # the helper process imports while the student chooses: Train starts both at once
    names = list(setting.unique())
    pick = w.SelectMultiple(options=names, value=tuple(names[:2]), description="settings", rows=len(names))
    return _interactive(lambda settings: draw_selection(ax, table, settings, column, ylabel), fig, settings=pick)


# --- The η playground: maze agents ± MSR trained in one lockstep batch, live curves, paired E_c ---

PLAYGROUND_ETAS = (2.0, 8.0)
PLAYGROUND_SEEDS = 5
PLAYGROUND_EPISODES = 400
"""The playground's defaults: η = 2 and 8, seeds 0-4, DQN, 400 episodes (the Fig. 6 sweep has 600;
at 400, 10 of the 15 agents reach E_c). 15 agents, about 8-10 s of training here; see
`eta_playground`."""
PLAYGROUND_QUICK = {"etas": (2.0,), "n_seeds": 2, "episodes": 200}
"""The defaults in quick mode (`MSR_QUICK=1`, the tests): 4 agents, about 2 s (the curves start to rise)."""
MAX_ETAS = 6
"""At most this many η values in one playground run (each adds a group of agents to the batch)."""
MAX_PLAYGROUND_SEEDS = 20
"""At most this many seeds (the exact sign-flip test takes at most 20 pairs)."""


def parse_etas(text) -> tuple[float, ...]:
    """η values from a text of comma-separated numbers ('2, 8' → (2.0, 8.0)), or from a sequence of
    numbers; a ValueError with one line a student can act on when they are not distinct finite
    numbers > 0 (at most `MAX_ETAS`)."""
    if isinstance(text, str):
        parts = [p.strip() for p in text.replace(";", ",").split(",")]
        if parts == [""]:
            raise ValueError("enter one or more η values separated by commas, e.g. 2, 8")
        if "" in parts:
            raise ValueError(f"an empty entry in {text.strip()!r}: separate the η values by single commas, e.g. 2, 8")
        values = []
        for p in parts:
            try:
                values.append(float(p))
            except ValueError:
                raise ValueError(f"{p!r} is not a number: enter η values separated by commas, e.g. 2, 8") from None
    else:
        values = list(text)
        if not values:
            raise ValueError("enter one or more η values, e.g. 2, 8")
        for v in values:
            if not checks.is_real(v):
                raise ValueError(f"η values must be numbers, got {v!r}")
        values = [float(v) for v in values]
    for v in values:
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"η must be a finite number > 0, got {v:g}")
    shown = [eta_text(v) for v in values]
    twice = sorted({s for s in shown if shown.count(s) > 1})
    if twice:
        raise ValueError(f"η {twice[0]} is given twice (as 3 significant digits): give each η once")
    if len(values) > MAX_ETAS:
        raise ValueError(f"at most {MAX_ETAS} η values in one run (each adds a group of agents), got {len(values)}")
    return tuple(values)


def playground_config(etas, n_seeds: int = PLAYGROUND_SEEDS, algo: str = "dqn",
                      episodes: int = PLAYGROUND_EPISODES) -> Config:
    """The playground's one batch: on the maze (its preset), `algo` without MSR and with MSR for
    each η, seeds 0..n_seeds − 1, `episodes` each. A ValueError (one line) for a bad choice."""
    etas = parse_etas(etas)
    n_seeds = checks.count(n_seeds, "the number of seeds", 1, MAX_PLAYGROUND_SEEDS)
    checks.choice(algo, "algo", ALGO_NAMES)
    return Config.for_env("maze", algo=algo, seeds=range(n_seeds), msr=True, eta=etas, baseline=True,
                          episodes=checks.count(episodes, "episodes"))


@dataclass
class PlaygroundResult:
    """What `playground_run` returns."""

    config: Config
    table: pd.DataFrame
    """the record table (one row per agent per episode)"""
    ec: pd.DataFrame
    """E_c per setting (`metrics.summarize` of `convergence_by_group`): n (converged seeds),
    n_censored, mean, iqm, ci_low, ci_high; the baseline first, then each η"""
    paired: pd.DataFrame
    """MSR − baseline E_c per η, paired by seed (`metrics.paired_comparison`), indexed by the
    setting: n (pairs where both converged), n_censored (pairs left out), mean_diff, ci_low,
    ci_high, p (exact sign-flip). Negative: MSR reached 80 % earlier."""
    seconds: float
    """wall-clock seconds of the training"""


def playground_stats(table: pd.DataFrame, threshold: float = 0.8) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(E_c per setting, MSR − baseline E_c paired by seed per MSR setting) of a record table
    holding one baseline setting (no MSR) and MSR settings on the same seeds; see `PlaygroundResult`."""
    ec = convergence_by_group(table, threshold)
    settings = list(ec.index.unique("setting"))
    base = [s for s in settings if " + MSR " not in s]
    if len(base) != 1:
        raise ValueError(f"the table must hold exactly one setting without MSR, got {base}")
    rows = {}
    for s in settings:
        if s == base[0]:
            continue
        result = paired_comparison(ec[base[0]], ec[s])
        shared = ec[base[0]].index.intersection(ec[s].index)
        rows[s] = {"n": result["n"], "n_censored": int(len(shared) - result["n"]),
                   **{k: result[k] for k in ("mean_diff", "ci_low", "ci_high", "p")}}
    paired = pd.DataFrame.from_dict(rows, orient="index",
                                    columns=["n", "n_censored", "mean_diff", "ci_low", "ci_high", "p"])
    return summarize(ec), paired.rename_axis("setting")


def playground_run(etas, n_seeds: int = PLAYGROUND_SEEDS, algo: str = "dqn", episodes: int = PLAYGROUND_EPISODES,
                   on_progress=None, every: float = 0.25, jobs: int | None = None) -> PlaygroundResult:
    """Train the playground's batch (`playground_config`) and compute its E_c table and paired
    differences (`playground_stats`): the work of `eta_playground`, without widgets.

    `on_progress(done, total, trainer)`: called while training, when the first episodes end,
    then at most every `every` seconds (after the previous call returned) and at the end, with
    the episodes recorded so far (all agents together), their total and the trainer
    (`trainer.table()` is the record table so far).

    `jobs` (None: every core): the seeds are split over that many processes (`split.SplitTrainer`,
    the same table as one batch), so a student waits about half as long on two cores.
    """
    import time

    from .split import SplitTrainer

    config = playground_config(etas, n_seeds, algo, episodes)
    every = checks.real(every, "every", 0.0)
    start = time.perf_counter()
    trainer = SplitTrainer(config, jobs)
    total = trainer.n_agents * config.episodes
    last = [-np.inf]

    def report(t, _rows):
        done = len(t.rows)
        if on_progress is not None and (done == total or time.perf_counter() - last[0] >= every):
            on_progress(done, total, t)
            last[0] = time.perf_counter()

    table = trainer.run(callbacks=[report], progress=False)
    seconds = time.perf_counter() - start
    ec, paired = playground_stats(table)
    return PlaygroundResult(config, table, ec, paired, seconds)


def draw_playground(ax, table: pd.DataFrame, config: Config, n_boot: int = 2000, title: str = "") -> None:
    """The playground's picture: the mean hit-rate curve and 95 % CI of each setting of `config`
    so far (`table`: the record table so far, possibly empty), each setting in its fixed colour,
    the 80 % line that defines E_c, the x axis over all of `config.episodes`."""
    settings = [group_label(config.algo, False, float("nan"))] + [group_label(config.algo, True, e)
                                                                  for e in config.eta]
    ax.clear()
    if len(table):
        plot_curves(table, "hit_rate", ax=ax, n_boot=n_boot, colors=setting_colors(settings),
                    ylabel="success rate (previous 100 episodes)")
        ax.legend(loc="upper left")
    else:
        ax.set(xlabel="episode", ylabel="success rate (previous 100 episodes)")
    ax.axhline(0.8, color="0.6", linestyle=":")
    ax.set(xlim=(0, config.episodes), ylim=(-0.02, 1.02))
    ax.set_title(title or f"maze, {ALGO_NAMES[config.algo]} ± MSR, {len(config.seeds)} seeds per setting")


def _ci_text(low: float, high: float) -> str:
    return "–" if not (np.isfinite(low) and np.isfinite(high)) else f"{low:.0f} to {high:.0f}"


def playground_tables(result: PlaygroundResult) -> tuple[pd.DataFrame, pd.DataFrame]:
    """`result`'s two tables as text for display: E_c per setting, and MSR − baseline paired by seed."""
    n_seeds, episodes = len(result.config.seeds), result.config.episodes
    ec = pd.DataFrame({
        "converged": [f"{int(r.n)} of {n_seeds}" for r in result.ec.itertuples()],
        "E_c mean": ["–" if not np.isfinite(r.mean) else f"{r.mean:.0f}" for r in result.ec.itertuples()],
        "95 % CI": [_ci_text(r.ci_low, r.ci_high) for r in result.ec.itertuples()],
    }, index=result.ec.index)
    paired = pd.DataFrame({
        "pairs": [f"{int(r.n)} of {int(r.n) + int(r.n_censored)}" for r in result.paired.itertuples()],
        "mean difference": ["–" if not np.isfinite(r.mean_diff) else f"{r.mean_diff:+.0f}"
                            for r in result.paired.itertuples()],
        "95 % CI": [_ci_text(r.ci_low, r.ci_high) for r in result.paired.itertuples()],
        "p": ["–" if not np.isfinite(r.p) else f"{r.p:.2f}" for r in result.paired.itertuples()],
    }, index=result.paired.index)
    ec.attrs["caption"] = (f"E_c: the first episode whose hit rate reaches 80 %; a seed that never did in "
                           f"{episodes} episodes is censored (left out of the mean)")
    paired.attrs["caption"] = ("E_c of MSR − E_c of the baseline, paired by seed (negative: MSR converged earlier); "
                               "a pair with a censored seed is left out (train longer for more pairs); bootstrap "
                               "CI, exact sign-flip p (with n pairs never below 2/2ⁿ: 0.5 for 2, 0.0625 for 5)")
    return ec, paired


TABLES_CSS = ("<style>.msr-playground-tables table {border-collapse: collapse; margin: 2px 0}"
              " .msr-playground-tables th, .msr-playground-tables td {padding: 2px 12px; text-align: right;"
              " border-bottom: 1px solid #ddd} .msr-playground-tables th {font-weight: 600}</style>")


def _html_tables(result: PlaygroundResult) -> str:
    """`playground_tables` as HTML, each with its title and caption."""
    import html

    parts = []
    for title, table in zip(("E_c per setting", "MSR − baseline, paired by seed"), playground_tables(result)):
        parts.append(f"<h4 style='margin: 10px 0 2px'>{html.escape(title)}</h4>"
                     f"{table.to_html(escape=True, border=0, index_names=False)}"
                     f"<div style='color: #555; font-size: 90%'>{html.escape(table.attrs['caption'])}</div>")
    return TABLES_CSS + "<div class='msr-playground-tables'>" + "".join(parts) + "</div>"


def eta_playground(etas=None, n_seeds: int | None = None, algo: str = "dqn", episodes: int | None = None,
                   redraw_every: float = 1.0):
    """Choose η values, the number of seeds, an algorithm and episodes; press Train: the maze agents
    without MSR and with MSR at each η train in one lockstep batch (`playground_run`), with a
    progress bar and their mean hit-rate curves (95 % CI) redrawn while they learn, at most every
    `redraw_every` seconds; then E_c per setting and MSR − baseline paired by seed.

    The defaults (η = 2 and 8, 5 seeds, DQN, `PLAYGROUND_EPISODES` = 400 episodes: 15 agents): a
    press took 7.9-9.1 s on the course machine (2 cores, quiet), the seeds split over the kernel and
    one helper process (`split.SplitTrainer`; the helper starts when the playground is built, so its
    imports are done when Train is pressed), and 9.5-10.5 s in the kernel alone (two rounds each).
    The split gains little at 15 agents (a batch's step costs about the same for 8 agents as for
    15) and more for larger choices: 40 agents trained in 12.9 s instead of 19.1 s
    (`bench/live_cells.py` has the figures for every live cell). A redraw takes about 0.13 s, so
    redraws come at most every `redraw_every` seconds and take at most ~10 % of the time.

    Seeds 0..n − 1 are the Fig. 6 sweep's agents: with DQN, 600 episodes (about 20 s) and the
    sweep's η values the playground gives exactly its records, so its E_c values for those seeds.
    In quick mode (`MSR_QUICK=1`) the defaults are `PLAYGROUND_QUICK`. Nothing trains until the
    button is pressed; a press while training is ignored (the button is disabled).
    """
    import html
    import time

    import ipywidgets as w
    import matplotlib.pyplot as plt
    from IPython.display import display

    from . import quick

    quick = quick()
    defaults = PLAYGROUND_QUICK if quick else {"etas": PLAYGROUND_ETAS, "n_seeds": PLAYGROUND_SEEDS,
                                                "episodes": PLAYGROUND_EPISODES}
    etas = defaults["etas"] if etas is None else etas
    etas = etas if isinstance(etas, str) else ", ".join(eta_text(e) for e in parse_etas(etas))
    n_seeds = defaults["n_seeds"] if n_seeds is None else checks.count(n_seeds, "n_seeds", 1, MAX_PLAYGROUND_SEEDS)
    episodes = defaults["episodes"] if episodes is None else checks.count(episodes, "episodes", 1, 2000)
    checks.choice(algo, "algo", ALGO_NAMES)

    style = {"description_width": "initial"}
    eta_box = w.Text(value=etas, description="η values", placeholder="e.g. 1, 2, 8", style=style,
                     layout=w.Layout(width="260px"))
    seeds = w.IntSlider(value=n_seeds, min=1, max=max(10, n_seeds), description="seeds", style=style,
                        tooltip="train seeds 0, 1, …, n − 1 of each setting")
    algo_pick = w.Dropdown(options=[(name, key) for key, name in ALGO_NAMES.items()], value=algo,
                           description="algorithm", style=style, layout=w.Layout(width="230px"))
    episode_slider = w.IntSlider(value=episodes, min=min(50, episodes), max=max(1000, episodes), step=50,
                                 description="episodes", style=style)
    button = w.Button(description="Train", button_style="primary", icon="play")
    bar = w.IntProgress(value=0, min=0, max=1, description="", layout=w.Layout(width="260px"))
    status = w.HTML(value="")
    message = w.HTML(value="")
    plot = w.Output()
    tables = w.HTML(value="")
    controls = (eta_box, seeds, algo_pick, episode_slider)
    state = {"trained": False}
    nothing = pd.DataFrame({c: [] for c in ("agent", "seed", "algo", "msr", "eta", "hit_rate")})  # no rows yet

    fig, ax = plt.subplots(figsize=(9, 4.5))
    plt.close(fig)
    from .split import cores, warm_up

    if cores() > 1:
        warm_up(1)  # the helper process imports while the student chooses: Train starts both at once

    def show():
        with plot:
            plot.clear_output(wait=True)
            display(fig)

    def say(text: str, error: bool = False):
        color = "#b00020" if error else "#333"
        message.value = f"<span style='color: {color}'>{html.escape(text, quote=False)}</span>" if text else ""

    def check(_change=None) -> bool:
        """Say what is wrong with the choice, in one line; True when it can train."""
        try:
            playground_config(eta_box.value, seeds.value, algo_pick.value, episode_slider.value)
        except ValueError as e:
            say(str(e), error=True)
            return False
        say("")
        return True

    def train(_button=None):
        if button.disabled or not check():
            return
        config = playground_config(eta_box.value, seeds.value, algo_pick.value, episode_slider.value)
        n_agents = len(config.agents())
        for c in (button, *controls):
            c.disabled = True
        button.description = "Training…"
        state["trained"] = True
        tables.value = ""
        bar.max, bar.value, bar.bar_style = n_agents * config.episodes, 0, "info"
        status.value = f"{n_agents} agents × {config.episodes} episodes"
        draw_playground(ax, nothing, config)
        show()
        last = {"end": time.perf_counter(), "cost": 0.0}

        def progress(done, total, trainer):
            bar.value = done
            status.value = f"{done} of {total} episodes"
            # a redraw (about 0.1 s) at most every redraw_every seconds, and at most ~10 % of the time
            if done < total and time.perf_counter() - last["end"] >= max(redraw_every, 9 * last["cost"]):
                start = time.perf_counter()
                draw_playground(ax, trainer.table(), config, n_boot=200)  # a coarser CI while it runs
                show()
                last["end"] = time.perf_counter()
                last["cost"] = last["end"] - start

        try:
            result = playground_run(config.eta, len(config.seeds), config.algo, config.episodes, on_progress=progress)
            draw_playground(ax, result.table, config)
            show()
            bar.value, bar.bar_style = bar.max, "success"
            status.value = f"{n_agents} agents × {config.episodes} episodes in {result.seconds:.1f} s"
            tables.value = _html_tables(result)
        except ValueError as e:  # e.g. not enough memory for the batch: one line
            say(f"training failed: {e}", error=True)
            bar.bar_style = "danger"
        except Exception as e:  # a bug: one line here, the traceback in the log
            say(f"training failed: {type(e).__name__}: {e}", error=True)
            bar.bar_style = "danger"
            raise
        finally:
            for c in (button, *controls):
                c.disabled = False
            button.description = "Train"

    def placeholder(_change=None):
        """Before the first training: the empty axes over the chosen episodes."""
        if not state["trained"] and check():
            config = playground_config(eta_box.value, seeds.value, algo_pick.value, episode_slider.value)
            draw_playground(ax, nothing, config, title="press Train: the curves appear here as the agents learn")
            show()

    for c in controls:
        c.observe(check, names="value")
    episode_slider.observe(placeholder, names="value")
    button.on_click(train)
    placeholder()
    box = w.VBox([w.HBox([eta_box, seeds, algo_pick]), w.HBox([episode_slider, button, bar, status]), message,
                  plot, tables])
    box.add_class("msr-eta-playground")
    return box
