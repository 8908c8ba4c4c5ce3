"""Matplotlib figures from the record table: curves over episodes, mean and 95 % CI over seeds."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from . import checks
from .metrics import bootstrap_ci
from .records import group_label, labels

__all__ = ["group_label", "seed_matrix", "plot_curves", "plot_eval_curves", "plot_rollout", "plot_reward_series",
           "plot_uav_rollout", "plot_lunar_rollout", "plot_forest"]


def seed_matrix(table: pd.DataFrame, column: str) -> dict[str, np.ndarray]:
    """{setting label: values [n_seeds, n_episodes]} for one column of a record table: one row per
    agent (table order), one column per episode, cut to the shortest agent's run; settings in table order."""
    if column not in table:
        raise ValueError(f"the table has no column {column!r}; it has {list(table.columns)}")
    out = {}
    for label, rows in table.groupby(labels(table), sort=False):
        k = rows.groupby("agent", sort=False).cumcount()  # 0-based position in the agent's run
        wide = rows.assign(k=k).pivot(index="agent", columns="k", values=column).reindex(rows["agent"].unique())
        n = int(rows.groupby("agent", sort=False).size().min())
        out[label] = wide.iloc[:, :n].to_numpy(dtype=float)
    return out


def plot_curves(table: pd.DataFrame, column: str = "hit_rate", ax=None, smooth: int = 1, n_boot: int = 2000,
                seed: int = 0, ylabel: str | None = None, colors: Mapping[str, Any] | None = None):
    """Mean over seeds (line) and a 95 % percentile-bootstrap CI of the mean (band), per setting.

    `smooth` > 1 first takes each seed's trailing mean over that many episodes (fewer at the start).
    `colors`: {setting label: matplotlib colour}, so that a setting keeps its colour whichever
    others are drawn with it; a setting not in it takes the axes' next colour (all do by default).
    """
    import matplotlib.pyplot as plt

    smooth = checks.count(smooth, "smooth")
    colors = colors or {}
    ax = ax or plt.subplots(figsize=(7, 4))[1]
    for label, vals in seed_matrix(table, column).items():
        if smooth > 1:
            vals = pd.DataFrame(vals.T).rolling(smooth, min_periods=1).mean().to_numpy().T
        episodes = np.arange(1, vals.shape[1] + 1)
        low, high = bootstrap_ci(vals, n_boot=n_boot, seed=seed)
        style = {"color": colors[label]} if label in colors else {}
        line, = ax.plot(episodes, vals.mean(axis=0), label=f"{label} ({len(vals)} seeds)", **style)
        ax.fill_between(episodes, low, high, color=line.get_color(), alpha=0.2, linewidth=0)
    ax.set_xlabel("episode")
    ax.set_ylabel((ylabel or column.replace("_", " ")) + (f" (mean of {smooth})" if smooth > 1 else ""))
    ax.legend()
    return ax


def plot_eval_curves(evals: pd.DataFrame, column: str = "success_rate", ax=None, n_boot: int = 2000, seed: int = 0,
                     ylabel: str | None = None):
    """The greedy evaluations during training (`evaluate.EVALS_COLUMNS`) over global steps: mean
    over seeds (line) and a 95 % percentile-bootstrap CI of the mean (band), per setting. Every
    agent of a batch is evaluated at the same global steps until it has run all its episodes; the
    curve of a setting ends where its first seed finished, so every point averages all seeds."""
    import matplotlib.pyplot as plt

    if column not in evals:
        raise ValueError(f"the table has no column {column!r}; it has {list(evals.columns)}")
    ax = ax or plt.subplots(figsize=(7, 4))[1]
    for label, rows in evals.groupby(labels(evals), sort=False):
        wide = rows.pivot(index="global_step", columns="agent", values=column).sort_index()
        steps, vals = wide.index.to_numpy(), wide.to_numpy(dtype=float)  # [steps, agents], NaN after an agent ended
        full = np.isfinite(vals).all(axis=1)  # the steps at which every seed was evaluated
        steps, vals = steps[full], vals[full]
        low, high = bootstrap_ci(vals.T, n_boot=n_boot, seed=seed)
        line, = ax.plot(steps, vals.mean(axis=1), label=f"{label} ({vals.shape[1]} seeds)")
        ax.fill_between(steps, low, high, color=line.get_color(), alpha=0.2, linewidth=0)
    from matplotlib.ticker import FuncFormatter

    ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x / 1000:g}k" if x else "0"))
    ax.set_xlabel("global step")
    ax.set_ylabel(ylabel or "greedy " + column.replace("_", " "))
    ax.legend()
    return ax


def plot_rollout(env, rollout: dict, axes=None, title: str = ""):
    """A static picture of one maze rollout: the path on the maze, and its raw vs MSR rewards.

    `env`: a `GridMaze` (for the layout); `rollout`: a dict as from
    `record.rollouts_from_recording` (positions [T + 1, 2], raw, msr, saltation [T]).
    """
    import matplotlib.pyplot as plt

    if axes is None:
        axes = plt.subplots(1, 2, figsize=(11, 4), gridspec_kw={"width_ratios": [1, 1.6]})[1]
    maze = env.unwrapped.maze
    h, w = maze.shape
    ax = axes[0]
    ax.imshow(np.where(maze.obstacle, 0.0, 1.0), cmap="gray", vmin=0, vmax=1, extent=(0, w, h, 0))
    ax.set_xticks(range(w + 1), minor=True)
    ax.set_yticks(range(h + 1), minor=True)
    ax.grid(which="minor", color="0.8", linewidth=0.5)
    ax.tick_params(which="both", length=0, labelbottom=False, labelleft=False)
    p = rollout["positions"] + 0.5
    ax.plot(p[:, 1], p[:, 0], "-", color="tab:red", linewidth=2)
    ax.plot(p[0, 1], p[0, 0], "s", color="tab:red", markersize=10, label="start")
    ax.plot(maze.goal[1] + 0.5, maze.goal[0] + 0.5, "o", color="green", markersize=14, label="goal")
    ax.set_title(title or f"greedy rollout after {rollout['episode']} episodes")
    plot_reward_series(axes[1], rollout)
    return axes


def plot_reward_series(ax, rollout: dict):
    """A rollout's raw reward per step beside what MSR stores (or would store), saltations circled."""
    steps = np.arange(1, len(rollout["raw"]) + 1)
    ax.plot(steps, rollout["raw"], ".-", label="raw reward (env)")
    ax.plot(steps, rollout["msr"], ".--", label="MSR reward (what replay stores)")
    s = rollout["saltation"]
    ax.plot(steps[s], rollout["msr"][s], "o", mfc="none", color="tab:red", markersize=10, label="saltation")
    ax.set_xlabel("step")
    ax.set_ylabel("reward")
    ax.legend()
    return ax


def plot_uav_rollout(rollout: dict, spec=None, axes=None, title: str = ""):
    """A static picture of one UAV rollout: arena, obstacles, target, path; raw vs MSR rewards.

    `rollout`: a dict from `record.rollouts_from_recording` of a UAV recording (world
    `positions` [T + 1, 2], `headings`, `target`); `spec`: the env's `UAVSpec` (default layout).
    """
    import matplotlib.pyplot as plt

    from .envs.uav import UAVSpec

    spec = spec or UAVSpec()
    if axes is None:
        axes = plt.subplots(1, 2, figsize=(11, 4), gridspec_kw={"width_ratios": [1, 1.6]})[1]
    ax = axes[0]
    ax.add_patch(plt.Rectangle((0, 0), spec.size, spec.size, fill=False, color="k"))
    for x, y, r in spec.obstacles:
        ax.add_patch(plt.Circle((x, y), r, color="0.45"))
    ax.add_patch(plt.Circle(rollout["target"], spec.capture_radius, color="tab:green", alpha=0.6, label="target"))
    p, h = rollout["positions"], rollout["headings"]
    ax.plot(p[:, 0], p[:, 1], "-", color="tab:red", linewidth=2)
    ax.plot(*p[0], "o", color="tab:red", markersize=7, label="start")
    ax.arrow(*p[-1], 0.6 * np.cos(h[-1]), 0.6 * np.sin(h[-1]), head_width=0.25, color="tab:red")
    ax.set_xlim(-0.2, spec.size + 0.2)
    ax.set_ylim(-0.2, spec.size + 0.2)
    ax.set_aspect("equal")
    ax.tick_params(labelbottom=False, labelleft=False, length=0)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(title or f"greedy rollout after {rollout['episode']} episodes")
    plot_reward_series(axes[1], rollout)
    return axes


def plot_lunar_rollout(rollout: dict, n_frames: int = 4, axes=None, title: str = "", label: str = ""):
    """`n_frames` frames of one LunarLander rollout and its raw vs MSR rewards.

    `rollout`: a dict from `record.rollouts_from_recording(..., frames=True)`. The title (by
    default the stage, return and length, after `label` if given) goes above the frames when
    this function makes the figure, so that a column of such figures reads one title, its frames,
    its rewards; with `axes` given, on the reward plot.
    """
    import matplotlib.pyplot as plt

    if "frames" not in rollout:
        raise ValueError("rollout has no frames: read it with rollouts_from_recording(..., frames=True)")
    n_frames = checks.count(n_frames, "n_frames")
    fig = None
    if axes is None:
        fig = plt.figure(figsize=(13, 5.5))
        grid = fig.add_gridspec(2, n_frames, height_ratios=[1, 1.3])
        axes = [fig.add_subplot(grid[0, k]) for k in range(n_frames)] + [fig.add_subplot(grid[1, :])]
    picks = np.linspace(0, len(rollout["frames"]) - 1, n_frames).round().astype(int)
    for ax, k in zip(axes[:n_frames], picks):
        ax.imshow(rollout["frames"][k])
        ax.set_title(f"step {int(rollout['frame_steps'][k])}", fontsize=9)
        ax.axis("off")
    plot_reward_series(axes[n_frames], rollout)
    title = title or (f"greedy episode after {rollout['episode']} episodes: "
                      f"return {np.sum(rollout['raw']):.1f} in {len(rollout['raw'])} steps")
    title = f"{label}: {title}" if label else title
    if fig is not None:
        fig.suptitle(title)
    else:
        axes[n_frames].set_title(title)
    return axes


def plot_forest(rows: pd.DataFrame, ax=None, xlabel: str = "MSR − baseline, % of the baseline mean",
                paper_label: str = "the paper's claim", legend: str | None = "best"):
    """A forest plot of paired comparisons, one row each, top to bottom in table order: the mean
    difference (`diff`) with its CI (`low`, `high`) as a dot and a bar, filled where `significant`
    (e.g. a Holm-adjusted p < 0.05) and hollow where not, and the paper's value (`paper`, NaN for
    none) as a red cross. `rows` is indexed by the row labels; `legend`: its location, None for
    none. Returns the axes."""
    import matplotlib.pyplot as plt

    missing = [c for c in ("diff", "low", "high", "paper", "significant") if c not in rows]
    if missing:
        raise ValueError(f"rows has no column {missing[0]!r}; it needs diff, low, high, paper and significant")
    ax = ax or plt.gca()
    y = np.arange(len(rows))[::-1]
    sig = rows["significant"].to_numpy(dtype=bool)
    ax.hlines(y, rows["low"], rows["high"], color="C0", lw=2)
    ax.scatter(rows["diff"][sig], y[sig], color="C0", zorder=3, label="significant (Holm p < 0.05)")
    ax.scatter(rows["diff"][~sig], y[~sig], facecolor="white", edgecolor="C0", zorder=3, label="not significant")
    paper = rows["paper"].to_numpy(dtype=float)
    has = np.isfinite(paper)
    if has.any():
        ax.scatter(paper[has], y[has], marker="x", color="C3", s=50, zorder=4, label=paper_label)
    ax.axvline(0, color="0.5", lw=1)
    ax.set_yticks(y, [str(label) for label in rows.index])
    ax.set_xlabel(xlabel)
    if legend is not None:
        ax.legend(loc=legend, fontsize="small")
    return ax
