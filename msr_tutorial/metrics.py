"""The paper's metrics (§3.1, §4.2) and across-seed summaries, all on the raw reward.

- hit rate of episode k: successes among episodes k−99..k, divided by 100 (a window that is
  not yet full counts the missing episodes as failures, so early luck cannot "converge");
- E_c: the first episode whose hit rate reaches 80 % (None when it never does: censored);
- R_a: the mean episode-average raw reward (return / steps) over episodes (start, end]
  (paper: 4000–5000, i.e. the last 1000 of 5000).

`hit_rate`, `convergence_episode` and `average_reward` work on one agent's arrays. The
`*_by_group` functions apply them to every agent of a record table (`groupby("agent")`) and
return one value per seed: a Series indexed by (setting, seed), so `ec["DQN"]` is a Series
indexed by seed and two settings pair up by seed on their own. CIs are percentile bootstraps
from `scipy.stats.bootstrap`; the plots' bands over thousands of episodes (`bootstrap_band`) take
the same resamples and compute their means as one matrix product.
"""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd

from . import checks
from .records import labels

__all__ = ["hit_rate", "convergence_episode", "average_reward", "summarize", "iqm", "bootstrap_ci", "bootstrap_band",
           "paired_ci",
           "convergence_by_group", "convergence_steps_by_group", "prob_improves", "average_reward_by_group",
           "sign_flip_p", "holm", "paired_values", "paired_comparison", "censored_comparison", "greedy_convergence"]


def _stats():
    """scipy.stats, imported when a statistic is first asked for: it takes about a second to import,
    which every `python -m msr_tutorial` command (and each Ray worker) would pay for nothing."""
    from scipy import stats

    return stats


def hit_rate(success, window: int = 100) -> np.ndarray:
    """Trailing success share: successes in the last `window` episodes / `window`. [E] → [E]."""
    window = checks.count(window, "window")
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
    if not (checks.is_int(start) and checks.is_int(end) and 0 <= start < end <= a.size):
        raise ValueError(f"window (start, end] = ({start}, {end}] must lie within the {a.size} episodes recorded")
    return float(a[start:end].mean())


def iqm(values) -> float:
    """Interquartile mean: the mean of the middle 50 % (Agarwal et al. 2021), cutting
    ⌊n/4⌋ values at each end (`scipy.stats.trim_mean(v, 0.25)`); NaN when empty."""
    v = np.asarray(values, dtype=np.float64)
    return float(_stats().trim_mean(v, 0.25)) if v.size else float("nan")


def _floats(values) -> np.ndarray:
    """`values` (list, dict values, array or Series) as floats [n], None → NaN."""
    v = values if isinstance(values, pd.Series) else pd.Series(list(values), dtype=object)
    return pd.to_numeric(v.astype(object)).to_numpy(np.float64, na_value=np.nan)


def _batch(size: int) -> int:
    """Resamples drawn at a time for data of `size` values (bounds memory: batch × size values)."""
    return max(1, int(4e6 // max(1, size)))


def _percentile_ci(data: tuple, statistic, n_boot: int, level: float, seed: int, paired: bool = False):
    """(low, high) of a percentile bootstrap of `statistic` over the last axis of `data`'s arrays."""
    n_boot = checks.count(n_boot, "n_boot")
    level = checks.real(level, "level", 0.0, 1.0, low_open=True, high_open=True)
    rng = np.random.default_rng(checks.seed(seed))
    n = data[0].shape[-1]
    if n == 0:
        nan = np.full(data[0].shape[:-1], np.nan)
        return (float("nan"),) * 2 if nan.ndim == 0 else (nan, nan)
    if n == 1:  # every resample is the sample itself
        value = statistic(*data, axis=-1)
        return (float(value),) * 2 if np.ndim(value) == 0 else (value, value)
    batch = _batch(data[0].size)
    stats = _stats()
    with warnings.catch_warnings():  # NaN data gives a NaN CI; scipy warns of that as "degenerate"
        warnings.simplefilter("ignore", stats.DegenerateDataWarning)
        res = stats.bootstrap(data, statistic, n_resamples=n_boot, batch=batch, vectorized=True, paired=paired,
                              axis=-1, confidence_level=level, method="percentile", rng=rng)
    low, high = res.confidence_interval
    return (float(low), float(high)) if np.ndim(low) == 0 else (np.asarray(low), np.asarray(high))


def bootstrap_ci(values, n_boot: int = 10_000, level: float = 0.95, seed: int = 0):
    """Percentile bootstrap CI of the mean over seeds (`scipy.stats.bootstrap`): (low, high).

    `values` [n_seeds] gives floats; [n_seeds, n_episodes] (one row per seed) gives the CI of each
    column, arrays [n_episodes]. NaNs when there is no value (or a NaN among them); one value
    gives (value, value).
    """
    v = np.asarray(values, dtype=np.float64)
    return _percentile_ci((np.moveaxis(v, 0, -1),), np.mean, n_boot, level, seed)


def bootstrap_band(values, n_boot: int = 10_000, level: float = 0.95, seed: int = 0):
    """`bootstrap_ci` of each column of `values` [n_seeds, n_points] (a curve's band), computed
    faster: the same resamples of the seeds (drawn from the same generator in the same batches as
    `scipy.stats.bootstrap` draws them), each resample's means over all points as one matrix product
    (how often the resample drew each seed, times the values) instead of a gathered copy per point.
    Equal to `bootstrap_ci` up to rounding (the sums run in another order); 5,000 points of 10 seeds
    with 2,000 resamples took 0.4 CPU-s instead of 1.7 here. A column with a NaN gives NaN; values with
    an infinity, and fewer than two seeds, go to `bootstrap_ci` itself."""
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 2 or v.shape[0] < 2 or np.isinf(v).any():
        return bootstrap_ci(v, n_boot, level, seed)
    n_boot = checks.count(n_boot, "n_boot")
    level = checks.real(level, "level", 0.0, 1.0, low_open=True, high_open=True)
    rng = np.random.default_rng(checks.seed(seed))
    n, batch = v.shape[0], _batch(v.size)
    draws = np.concatenate([rng.integers(0, n, (min(batch, n_boot - k), n)) for k in range(0, n_boot, batch)])
    counts = np.zeros((n_boot, n))
    np.add.at(counts, (np.arange(n_boot)[:, None], draws), 1.0)
    nan = np.isnan(v)
    missing, v = nan.any(axis=0), np.where(nan, 0.0, v)
    q = [100 * (1 - level) / 2, 100 * (1 + level) / 2]
    low, high = np.empty(v.shape[1]), np.empty(v.shape[1])
    step = _batch(n_boot)  # points at a time: bounds memory to step × n_boot means
    for j in range(0, v.shape[1], step):
        means = counts @ v[:, j:j + step] / n  # [n_boot, points]
        low[j:j + step], high[j:j + step] = np.percentile(means, q, axis=0)
    low[missing], high[missing] = np.nan, np.nan
    return low, high


def paired_ci(base, treated, n_boot: int = 10_000, level: float = 0.95, seed: int = 0):
    """Paired percentile bootstrap CI of mean(treated − base) over the seeds both have a finite value for.

    `base`, `treated`: per-seed values (Series indexed by seed, as the `*_by_group` functions give
    for one setting, or {seed: value}); seeds are resampled in pairs (`bootstrap(paired=True)`).
    """
    a, b = paired_values(base, treated)
    ok = np.isfinite(a) & np.isfinite(b)
    return _percentile_ci((b[ok], a[ok]), lambda t, s, axis: np.mean(t - s, axis=axis), n_boot, level, seed,
                          paired=True)


def summarize(values):
    """Across-seed summary of a metric; censored values (None, NaN) are counted, not averaged.

    For values of one setting (a list, array or Series): {n, n_censored, mean, iqm, ci_low, ci_high}
    over the finite values, the CI a 95 % percentile bootstrap of the mean. For a Series indexed
    by (setting, seed), as the `*_by_group` functions give: a DataFrame, one such row per setting.
    """
    if isinstance(values, pd.Series) and values.index.nlevels > 1:
        rows = {label: _summary(_floats(v)) for label, v in values.groupby(level=0, sort=False)}
        return pd.DataFrame.from_dict(rows, orient="index").rename_axis(values.index.names[0])
    return _summary(_floats(values))


def _summary(v: np.ndarray) -> dict:
    """`summarize` of one setting's values [n] (NaN: censored)."""
    vals = v[np.isfinite(v)]
    low, high = bootstrap_ci(vals)
    return {"n": int(vals.size), "n_censored": int(v.size - vals.size),
            "mean": float(vals.mean()) if vals.size else float("nan"), "iqm": iqm(vals),
            "ci_low": low, "ci_high": high}


def _per_agent(table: pd.DataFrame, column: str, metric, name: str) -> pd.Series:
    """`metric(values of column)` for every agent: a Series indexed by (setting, seed), table order."""
    if column not in table:
        raise ValueError(f"the table has no column {column!r}")
    agents = table.groupby("agent", sort=False)
    first = agents[["algo", "msr", "eta", "seed"]].head(1)
    index = pd.MultiIndex.from_arrays([labels(first).to_numpy(), first["seed"].to_numpy()], names=["setting", "seed"])
    if index.has_duplicates:
        raise ValueError(f"two agents share a setting and seed: {index[index.duplicated()][0]}")
    values = agents[column].agg(lambda v: metric(v.to_numpy()))
    return pd.Series(_floats(values), index=index, name=name)


def convergence_by_group(table: pd.DataFrame, threshold: float = 0.8) -> pd.Series:
    """E_c of every agent from its recorded hit rates: a Series indexed by (setting, seed), NaN
    where the agent never converged (censored)."""
    threshold = checks.real(threshold, "threshold", 0.0, 1.0)
    return _per_agent(table, "hit_rate", lambda h: convergence_episode(h, threshold), "E_c")


def convergence_steps_by_group(table: pd.DataFrame, threshold: float = 0.8) -> pd.Series:
    """Training E_c in global steps (the batch's step count at the end of the E_c episode), indexed
    like `convergence_by_group`; NaN where censored. Steps, unlike episodes, do not depend on how
    long the episodes before convergence were."""
    threshold = checks.real(threshold, "threshold", 0.0, 1.0)

    def step_at_ec(rows: pd.DataFrame) -> float:
        ec = convergence_episode(rows["hit_rate"].to_numpy(), threshold)
        return float("nan") if ec is None else float(rows["global_step"].to_numpy()[ec - 1])

    episodes = convergence_by_group(table, threshold)
    steps = table.groupby("agent", sort=False)[["hit_rate", "global_step"]].apply(step_at_ec)
    return pd.Series(steps.to_numpy(dtype=float), index=episodes.index, name="E_c_steps")


def average_reward_by_group(table: pd.DataFrame, start: int = 4000, end: int = 5000) -> pd.Series:
    """R_a of every agent over episodes (start, end]: a Series indexed by (setting, seed)."""
    return _per_agent(table, "avg_raw_reward", lambda a: average_reward(a, start, end), "R_a")


def paired_values(base, treated) -> tuple[np.ndarray, np.ndarray]:
    """The values [n] of the seeds both have, aligned by seed (None → NaN)."""
    def series(v):
        v = v if isinstance(v, pd.Series) else pd.Series(dict(v), dtype=object)
        return pd.Series(_floats(v), index=v.index)

    a, b = series(base).align(series(treated), join="inner")
    return a.to_numpy(), b.to_numpy()


def prob_improves(base, treated) -> tuple[float, int]:
    """P(treated converges earlier than base) over the seeds both were run on, paired by seed.

    `base`, `treated`: E_c per seed (a Series indexed by seed, e.g. `ec["DQN"]` of
    `convergence_by_group`, or {seed: E_c or None}). A censored E_c (NaN, None) counts as later
    than any finite one; a tie (both equal, or both censored) counts one half. Returns
    (probability, number of paired seeds); NaN when no seed is shared.
    """
    a, b = (np.where(np.isnan(x), np.inf, x) for x in paired_values(base, treated))
    wins = np.where(a == b, 0.5, (b < a).astype(float))
    return (float(wins.mean()) if wins.size else float("nan")), int(wins.size)


def sign_flip_p(differences) -> float:
    """Exact two-sided sign-flip (paired permutation) p-value of mean(differences) = 0.

    Under the null hypothesis each per-seed difference is as likely to have either sign; the
    p-value is the share of all 2^n sign assignments whose |mean| is at least the observed one
    (n ≤ 20: 2^20 assignments at most). NaN differences (censored pairs) are left out.
    """
    d = _floats(differences)
    d = d[np.isfinite(d)]
    if d.size == 0:
        return float("nan")
    if d.size > 20:
        raise ValueError(f"differences must hold at most 20 values for an exact test, got {d.size}")
    # every assignment's sum: each sign assignment of the first half's values with each of the second's
    # ([2^h] + [2^(n-h)] sums, added [2^h, 2^(n-h)]: 2^n sums without a [2^n, n] matrix of signs)
    half = d.size // 2
    sums = _signed_sums(d[:half])[:, None] + _signed_sums(d[half:])[None, :]
    means = np.abs(sums.ravel()) / d.size
    observed = abs(d.mean())
    return float(np.mean(means >= observed - 1e-12 * max(1.0, observed)))


def _signed_sums(values: np.ndarray) -> np.ndarray:
    """[2^k] the sum of `values` [k] under each of the 2^k assignments of signs ±1."""
    signs = 1.0 - 2.0 * ((np.arange(2 ** values.size)[:, None] >> np.arange(values.size)) & 1)
    return signs @ values


def holm(p_values) -> np.ndarray:
    """Holm's step-down adjusted p-values (family-wise error across one table's comparisons)."""
    p = _floats(p_values)
    order = np.argsort(p)
    m = p.size
    adjusted = np.minimum(1.0, np.maximum.accumulate((m - np.arange(m)) * p[order]))
    out = np.empty(m)
    out[order] = adjusted
    return out


def paired_comparison(base, treated, n_boot: int = 10_000, level: float = 0.95, seed: int = 0) -> dict:
    """MSR − baseline paired by seed: {n, mean_diff, ci_low, ci_high, p} over the seeds both have a
    finite value for (a censored E_c leaves its pair out; n says how many remain). The CI is the
    paired percentile bootstrap (`paired_ci`), p the exact sign-flip p-value (`sign_flip_p`)."""
    a, b = paired_values(base, treated)
    ok = np.isfinite(a) & np.isfinite(b)
    diff = b[ok] - a[ok]
    low, high = paired_ci(base, treated, n_boot, level, seed) if ok.sum() > 1 else (float("nan"), float("nan"))
    return {"n": int(ok.sum()), "mean_diff": float(diff.mean()) if diff.size else float("nan"),
            "ci_low": low, "ci_high": high, "p": sign_flip_p(diff)}


def censored_comparison(base, treated, censor_at: float, n_boot: int = 10_000, level: float = 0.95,
                        seed: int = 0) -> dict:
    """MSR − baseline paired by seed over *every* seed both were run on, a censored value (NaN,
    None: never converged) counted as `censor_at`, later than every observed one: a censored agent
    loses its pair to a converged one, and two censored agents tie (difference 0). {n (pairs),
    n_censored (censored agents, both settings), mean_diff, ci_low, ci_high, p}: the paired
    bootstrap CI and the exact sign-flip p of those differences. With nothing censored it is
    `paired_comparison`. (`analysis.censor_value` says where a study's metric puts `censor_at`.)"""
    a, b = paired_values(base, treated)
    censor_at = checks.real(censor_at, "censor_at")
    finite = np.concatenate([a[np.isfinite(a)], b[np.isfinite(b)]])
    if finite.size and censor_at <= finite.max():
        raise ValueError(f"censor_at must be later than every observed value ({finite.max():g}), got {censor_at:g}")
    n_censored = int(np.isnan(a).sum() + np.isnan(b).sum())
    a, b = np.where(np.isnan(a), censor_at, a), np.where(np.isnan(b), censor_at, b)
    nan = float("nan")
    low, high = paired_ci(pd.Series(a), pd.Series(b), n_boot, level, seed) if a.size > 1 else (nan, nan)
    return {"n": int(a.size), "n_censored": n_censored, "mean_diff": float((b - a).mean()) if a.size else float("nan"),
            "ci_low": low, "ci_high": high, "p": sign_flip_p(b - a)}


def greedy_convergence(evals: pd.DataFrame, threshold: float = 0.8, consecutive: int = 2) -> pd.DataFrame:
    """Greedy E_c per agent from a table of evaluations during training (`evaluate.EVALS_COLUMNS`):
    the first evaluation that starts a run of `consecutive` evaluations with greedy success ≥
    `threshold`, as its global step and its episode count; NaN where none does (censored).
    Unlike the training E_c it is not capped by ε. Indexed by (setting, seed), like the
    `*_by_group` functions."""
    checks.count(consecutive, "consecutive")

    def first(rows: pd.DataFrame) -> pd.Series:
        ok = (rows["success_rate"].to_numpy() >= threshold - 1e-12).astype(int)
        run = np.convolve(ok, np.ones(consecutive, int), "valid") == consecutive  # run starting at k
        k = int(np.argmax(run)) if run.any() else None
        return pd.Series({"greedy_ec_step": np.nan if k is None else float(rows["global_step"].iloc[k]),
                          "greedy_ec_episode": np.nan if k is None else float(rows["episode"].iloc[k])})

    ordered = evals.sort_values(["agent", "global_step"], kind="stable")
    columns = ["success_rate", "global_step", "episode"]
    return ordered.groupby([labels(ordered), ordered["seed"]], sort=False)[columns].apply(first)
