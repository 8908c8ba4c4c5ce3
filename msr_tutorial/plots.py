"""Matplotlib figures from the record table: curves over episodes, mean and 95 % CI over seeds."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from . import checks
from .metrics import bootstrap_band
from .records import group_label, labels

__all__ = ["group_label", "seed_matrix", "plot_curves", "plot_eval_curves", "plot_episode", "plot_reward_series",
           "replay", "plot_forest"]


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
        low, high = bootstrap_band(vals, n_boot=n_boot, seed=seed)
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
        low, high = bootstrap_band(vals.T, n_boot=n_boot, seed=seed)
        line, = ax.plot(steps, vals.mean(axis=1), label=f"{label} ({vals.shape[1]} seeds)")
        ax.fill_between(steps, low, high, color=line.get_color(), alpha=0.2, linewidth=0)
    from matplotlib.ticker import FuncFormatter

    ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x / 1000:g}k" if x else "0"))
    ax.set_xlabel("global step")
    ax.set_ylabel(ylabel or "greedy " + column.replace("_", " "))
    ax.legend()
    return ax


def plot_episode(episode, axes=None, title: str = "", label: str = "", env_kwargs: dict | None = None, scene=None):
    """A static picture of one episode (its scene's `draw`: the maze path, the UAV arena, a strip of
    LunarLander frames) and its raw reward per step beside what MSR stores.

    `episode`: a labelled `rollouts.Episode` (`Scene.label`, or read back with
    `record.rollouts_from_recording(..., frames=True)` for LunarLander's frames). `axes`: (picture,
    rewards), else a new figure: the picture left of the rewards, LunarLander's above them.
    `title` (default: the stage, return and length) goes on the picture, after `label` if given.
    `scene` (default `scenes.scene_for(episode.env, env_kwargs)`) draws the picture.
    """
    from .scenes import scene_for

    if not episode.env:
        raise ValueError("episode has no env: label it (Scene.label) or read it with record.rollouts_from_recording")
    scene = scene or scene_for(episode.env, env_kwargs)
    axes = axes if axes is not None else _episode_rows(scene, 1)[1][0]
    picture, rewards = axes
    scene.draw(picture, episode)
    title = title or (f"greedy episode after {episode.stage} episodes: return {episode.raw_return:.1f} "
                      f"in {episode.steps} steps")
    picture.set_title(f"{label}: {title}" if label else title, fontsize=10)
    plot_reward_series(rewards, episode)
    return axes


def _episode_rows(scene, n: int):
    """A figure for `n` episodes of `scene`'s env, one under the other: (figure, [(picture axis,
    rewards axis)] × n), the picture left of the rewards, or above them (`Scene.side_by_side`)."""
    import matplotlib.pyplot as plt

    if scene.side_by_side:
        fig, grid = plt.subplots(n, 2, figsize=(12, 4 * n), gridspec_kw={"width_ratios": [1, 1.6]}, squeeze=False)
        return fig, [tuple(row) for row in grid]
    fig, grid = plt.subplots(2 * n, 1, figsize=(13, 4.6 * n), gridspec_kw={"height_ratios": [1, 1.4] * n},
                             squeeze=False)
    return fig, [(grid[2 * k, 0], grid[2 * k + 1, 0]) for k in range(n)]


def plot_reward_series(ax, episode):
    """An episode's raw reward per step beside what MSR stores (or would store), saltations circled."""
    steps = np.arange(1, episode.steps + 1)
    ax.plot(steps, episode.raw_rewards, ".-", label="raw reward (env)")
    ax.plot(steps, episode.msr_rewards, ".--", label="MSR reward (what replay stores)")
    s = episode.saltation
    ax.plot(steps[s], episode.msr_rewards[s], "o", mfc="none", color="tab:red", markersize=10, label="saltation")
    ax.set_xlabel("step")
    ax.set_ylabel("reward")
    ax.legend()
    return ax


def replay(recording, picks, run=None, env_kwargs: dict | None = None) -> list:
    """The notebooks' replay block: the provenance of the run folder `run` (if given), then
    episodes of the recording `recording` (`record.rollouts_from_recording`) drawn one under the
    other with `plot_episode`. `picks`: an agent's name (its first and last recorded stage), or
    [(label, agent, stage index), ...] (index 0 the first stage, -1 the last). Returns the episodes.
    """

    from .record import read_recording, rollouts_from_recording
    from .records import provenance
    from .scenes import scene_for

    if run is not None:
        print(provenance(run))
    if isinstance(picks, str):
        picks = [("", picks, 0), ("", picks, -1)]
    entities = read_recording(recording)  # the file once, for every agent picked
    read: dict[str, list] = {}
    chosen = []
    for label, agent, k in picks:
        if agent not in read:
            read[agent] = rollouts_from_recording(recording, agent, frames=True, entities=entities)
        chosen.append((label, read[agent][k]))
    scene = scene_for(chosen[0][1].env, env_kwargs)
    fig, rows = _episode_rows(scene, len(chosen))
    for (label, episode), row in zip(chosen, rows):
        plot_episode(episode, axes=row, label=label, scene=scene)
    fig.tight_layout()
    return [episode for _, episode in chosen]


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
