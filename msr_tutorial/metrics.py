"""The paper's metrics (§3.1, §4.2) and across-seed summaries, all on the raw reward.

- hit rate of episode k: successes among episodes k−99..k, divided by 100 (a window that is
  not yet full counts the missing episodes as failures, so early luck cannot "converge");
- E_c: the first episode whose hit rate reaches 80 % (None when it never does: censored);
- R_a: the mean episode-average raw reward (return / steps) over episodes (start, end]
  (paper: 4000–5000, i.e. the last 1000 of 5000).
"""

from __future__ import annotations

import numpy as np

__all__ = ["hit_rate", "convergence_episode", "average_reward", "summarize", "iqm", "bootstrap_ci",
           "convergence_by_group", "prob_improves", "average_reward_by_group"]


def hit_rate(success, window: int = 100) -> np.ndarray:
    """Trailing success share: successes in the last `window` episodes / `window`. [E] → [E]."""
    s = np.asarray(success, dtype=np.float64)
    c = np.concatenate([[0.0], np.cumsum(s)])
    k = np.arange(1, s.size + 1)
    return (c[k] - c[np.maximum(k - window, 0)]) / window


def convergence_episode(hit_rates, threshold: float = 0.8):
    """E_c: the 1-based episode where the hit rate first reaches `threshold`, or None (censored)."""
    hits = np.flatnonzero(np.asarray(hit_rates) >= threshold - 1e-12)
    return int(hits[0]) + 1 if hits.size else None


def average_reward(avg_rewards, start: int = 4000, end: int = 5000) -> float:
    """R_a: mean of the per-episode average raw reward over 1-based episodes (start, end]."""
    a = np.asarray(avg_rewards, dtype=np.float64)
    if not 0 <= start < end <= a.size:
        raise ValueError(f"window (start, end] = ({start}, {end}] must lie within the {a.size} episodes recorded")
    return float(a[start:end].mean())


def iqm(values) -> float:
    """Interquartile mean: the mean of the middle 50 % (Agarwal et al. 2021)."""
    v = np.sort(np.asarray(values, dtype=np.float64))
    lo, hi = int(np.floor(0.25 * v.size)), int(np.ceil(0.75 * v.size))
    return float(v[lo:hi].mean()) if v.size else float("nan")


def bootstrap_ci(values, n_boot: int = 10_000, level: float = 0.95, seed: int = 0):
    """Percentile bootstrap CI of the mean over seeds: returns (low, high); NaNs when empty."""
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0:
        return float("nan"), float("nan")
    means = v[np.random.default_rng(seed).integers(0, v.size, (n_boot, v.size))].mean(axis=1)
    alpha = (1 - level) / 2
    return float(np.quantile(means, alpha)), float(np.quantile(means, 1 - alpha))


def summarize(values) -> dict:
    """Across-seed summary of a metric; None entries (censored E_c) are counted, not averaged.

    Returns {n, n_censored, mean, iqm, ci_low, ci_high} over the uncensored values, the CI
    a 95 % percentile bootstrap of the mean.
    """
    vals = [v for v in values if v is not None and np.isfinite(v)]
    low, high = bootstrap_ci(vals)
    return {"n": len(vals), "n_censored": len(values) - len(vals),
            "mean": float(np.mean(vals)) if vals else float("nan"), "iqm": iqm(vals),
            "ci_low": low, "ci_high": high}


def convergence_by_group(table: dict, threshold: float = 0.8) -> dict[str, dict[int, int | None]]:
    """{setting label: {seed: E_c or None}} from a record table's recorded hit rates."""
    from .records import groups, select

    out = {}
    for label, agents in groups(table).items():
        out[label] = {}
        for agent in agents:
            rows = select(table, agent=agent)
            out[label][int(rows["seed"][0])] = convergence_episode(rows["hit_rate"], threshold)
    return out


def prob_improves(base: dict, treated: dict) -> tuple[float, int]:
    """P(treated converges earlier than base) over the seeds both were run on, paired by seed.

    `base`, `treated`: {seed: E_c or None}, as `convergence_by_group` gives. A censored E_c
    (None) counts as later than any finite one; a tie (both equal, or both censored) counts
    one half. Returns (probability, number of paired seeds); NaN when no seed is shared.
    """
    def rank(e):
        return float("inf") if e is None else e

    seeds = sorted(set(base) & set(treated))
    pairs = [(rank(base[s]), rank(treated[s])) for s in seeds]
    wins = [0.5 if a == b else float(b < a) for a, b in pairs]
    return (float(np.mean(wins)) if wins else float("nan")), len(seeds)


def average_reward_by_group(table: dict, start: int = 4000, end: int = 5000) -> dict[str, dict[int, float]]:
    """{setting label: {seed: R_a}} from a record table's per-episode average raw reward."""
    from .records import groups, select

    out = {}
    for label, agents in groups(table).items():
        out[label] = {}
        for agent in agents:
            rows = select(table, agent=agent)
            out[label][int(rows["seed"][0])] = average_reward(rows["avg_raw_reward"], start, end)
    return out
