"""Table 1 from a study's files: every metric per seed, summaries per setting, paired tests.

A study part (e.g. `data/uav_study/short/dqn/`) holds the training records (`records.csv.gz`),
the greedy evaluations during training (`evals.csv.gz`) and the final greedy evaluation
(`greedy_eval.csv.gz`). `per_seed` turns them into one row per agent, indexed by (setting, seed):

- `E_c`, `E_c_steps`: the paper's convergence episode (training hit rate ≥ 0.8, ε-greedy) and the
  global step at which it came;
- `greedy_E_c_steps`, `greedy_E_c`: the first of two consecutive greedy evaluations (ε = 0) with
  success ≥ 0.8, in global steps and in the agent's episodes (not capped by ε);
- `R_a`: mean episode-average raw reward over episodes 4001–5000 (the paper's);
- `timeout_rate`: the share of episodes 4001–5000 that ran to the step limit without success;
- `greedy_success`: the final agent's success over the 100 final greedy episodes.

NaN marks a censored value (never converged). `settings` summarises each setting (mean and 95 %
bootstrap CI over seeds, censored count); `paired` compares MSR with its baseline seed by seed
(mean difference, paired bootstrap CI, exact sign-flip p) and adjusts the p-values with Holm's
method across the algorithms, one family per metric. All on the environment's raw reward.

**Censoring, one rule for every notebook.** `paired` reports each comparison twice: complete-case
(a pair with a censored value left out: `n`, `n_censored`, `mean_diff`, …, `p_holm`) and with every
seed kept (`*_kept` columns, `metrics.censored_comparison`), a censored value counted as later than
every observed one (`censor_value`: one episode past the budget, or one evaluation past the latest
greedy E_c). Complete-case answers "among the seeds that converged, how much later?", and drops
exactly the seeds that argue most for one side; the kept test answers "later or not, seed by seed?".

`confirmatory` is the analysis of `data/confirm/PREREGISTRATION.md`, written before its runs.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd

from . import checks
from .config import ALGO_NAMES
from .metrics import (
    average_reward_by_group,
    censored_comparison,
    convergence_by_group,
    convergence_steps_by_group,
    greedy_convergence,
    holm,
    paired_comparison,
    paired_values,
    summarize,
)
from .records import labels

__all__ = ["METRICS", "LUNAR_METRICS", "EPISODE_METRICS", "STEP_METRICS", "censor_value", "confirmatory",
           "timeout_rate_by_group", "read_part", "per_seed", "lunar_per_seed", "moving_mean", "settings", "paired",
           "PAPER_TABLE1", "SHORT_NAMES", "FORMATS", "table1", "paired_table", "against_base",
           "success_at_epsilon", "EPSILONS", "EPSILON_BOUND_COLUMNS", "epsilon_bound", "write_epsilon_bound",
           "read_epsilon_bound", "episode_at_epsilon", "sgd_lr_choice", "mechanism", "eta_sweep", "PAPER_SPEEDUPS",
           "PAPER_REWARD_GAINS", "single_run_chance", "seeds_needed"]

METRICS = {"E_c": "training E_c (episodes)", "E_c_steps": "training E_c (global steps)",
           "greedy_E_c_steps": "greedy E_c (global steps)", "greedy_E_c": "greedy E_c (episodes)",
           "R_a": "R_a (episodes 4001–5000)", "timeout_rate": "timeouts (episodes 4001–5000)",
           "greedy_success": "final greedy success"}
"""The per-seed metrics `per_seed` computes, with their names in tables."""


LUNAR_METRICS = {"R_post": "mean return, episodes 4001–5000", "last100": "mean return, episodes 4901–5000",
                 "at_3000": "100-episode mean at episode 3000", "at_4000": "100-episode mean at episode 4000",
                 "E_solved": "first episode with 100-episode mean ≥ 200",
                 "greedy_E_c_steps": "greedy E_c (global steps)", "greedy_E_c": "greedy E_c (episodes)",
                 "timeout_rate": "timeouts (episodes 4001–5000)", "greedy_solved": "final greedy solved share"}
"""The per-seed LunarLander metrics `lunar_per_seed` computes, with their names in tables."""


EPISODE_METRICS = ("E_c", "greedy_E_c", "E_solved")
"""Convergence metrics counted in episodes: a censored one did not converge within the budget."""
STEP_METRICS = ("E_c_steps", "greedy_E_c_steps")
"""Convergence metrics counted in global steps (an agent's step budget is its own: episodes vary)."""


def censor_value(metric: str, values, budget: int | None = None, eval_every: int | None = None) -> float:
    """Where a censored value of `metric` counts in `paired`'s kept test: one unit past the latest
    value it could have had, so later than every observed one (`values`: all of the comparison's,
    both settings; NaN for censored):

    - a metric in episodes (`EPISODE_METRICS`): max(`budget`, the largest observed) + 1 episode;
    - the greedy E_c in steps: the largest observed + `eval_every` (one evaluation later; 1 without it);
    - the training E_c in steps: the largest observed + 1.

    NaN for any other metric (it has no censored values) or when nothing was observed."""
    v = np.asarray(pd.to_numeric(pd.Series(list(values)), errors="coerce"), dtype=np.float64)
    observed = v[np.isfinite(v)]
    if metric in EPISODE_METRICS:
        candidates = [*observed, *([float(budget)] if budget else [])]
        return max(candidates) + 1.0 if candidates else float("nan")
    if metric not in STEP_METRICS or not observed.size:
        return float("nan")
    return float(observed.max()) + (float(eval_every) if metric == "greedy_E_c_steps" and eval_every else 1.0)


def moving_mean(records: pd.DataFrame, column: str = "raw_return", window: int = 100) -> pd.Series:
    """Each agent's trailing `window`-episode mean of `column` (NaN for its first window − 1
    episodes), aligned with the table's rows."""
    window = checks.count(window, "window")
    return records.groupby("agent", sort=False)[column].transform(lambda x: x.rolling(window).mean())


def lunar_per_seed(records: pd.DataFrame, evals: pd.DataFrame | None = None,
                   greedy_eval: pd.DataFrame | None = None, max_steps: int = 1000, solved: float = 200.0,
                   start: int = 4000, end: int = 5000) -> pd.DataFrame:
    """Every `LUNAR_METRICS` column for every agent of a LunarLander table, indexed by (setting,
    seed), all on the raw return:

    - `R_post`: mean return over episodes (start, end] (the paper's "accumulated reward per
      episode after convergence", ≈ 170 for DQN and ≈ 220 with MSR); `last100`: episodes end−99…end;
    - `at_3000`, `at_4000`: the trailing 100-episode mean at episodes 3000 and 4000 (where the
      paper puts MSR's and DQN's convergence);
    - `E_solved`: the first episode whose trailing 100-episode mean reaches `solved` (Gymnasium's
      "solved"; NaN: never, censored);
    - `greedy_E_c_steps`, `greedy_E_c`: the first of two consecutive greedy evaluations during
      training with at least 80 % of episodes solved (in global steps and episodes; needs `evals`);
    - `timeout_rate`: the share of episodes (start, end] that ran to `max_steps` ("hovering");
    - `greedy_solved`: the final agent's solved share over its greedy episodes (needs `greedy_eval`).
    """
    solved = checks.real(solved, "solved")
    if records["episode"].max() < end:
        raise ValueError(f"the table ends at episode {records['episode'].max()}, the metrics need episodes up to "
                         f"{end}: pass a shorter start and end for a shorter run")
    key = [labels(records).rename("setting"), records["seed"]]
    ep, ret = records["episode"], records["raw_return"]
    mean100 = moving_mean(records)

    def window(lo, hi):
        inside = (ep > lo) & (ep <= hi)
        return ret[inside].groupby([k[inside] for k in key], sort=False).mean()

    def at(episode):
        rows = ep == episode
        return mean100[rows].groupby([k[rows] for k in key], sort=False).first()

    def first_solved(rows: pd.DataFrame) -> float:
        hits = np.flatnonzero(rows["mean100"].to_numpy() >= solved)
        return float(rows["episode"].to_numpy()[hits[0]]) if hits.size else float("nan")

    out = pd.DataFrame({"R_post": window(start, end), "last100": window(end - 100, end),
                        "at_3000": at(3000), "at_4000": at(4000)})
    out["E_solved"] = records.assign(mean100=mean100).groupby(key, sort=False)[["mean100", "episode"]].apply(
        first_solved)
    if evals is not None:
        greedy = greedy_convergence(evals)
        out["greedy_E_c_steps"] = greedy["greedy_ec_step"]
        out["greedy_E_c"] = greedy["greedy_ec_episode"]
    out["timeout_rate"] = timeout_rate_by_group(records, max_steps, start, end)
    if greedy_eval is not None:
        ok = (greedy_eval["raw_return"] >= solved).astype(float)
        out["greedy_solved"] = ok.groupby([labels(greedy_eval), greedy_eval["seed"]], sort=False).mean()
    return out


def timeout_rate_by_group(table: pd.DataFrame, max_steps: int, start: int = 4000, end: int = 5000) -> pd.Series:
    """Share of each agent's episodes (start, end] that reached `max_steps` without success: a
    Series indexed by (setting, seed). (A crash on the very last allowed step also counts: the
    record table does not tell it apart; it is rare.)"""
    max_steps = checks.count(max_steps, "max_steps")
    window = table[(table["episode"] > start) & (table["episode"] <= end)]
    if window.empty:
        raise ValueError(f"the table has no episodes in ({start}, {end}]")
    timeout = (window["steps"] >= max_steps) & ~window["success"]
    key = [labels(window).rename("setting"), window["seed"]]
    return timeout.groupby(key, sort=False).mean().rename("timeout_rate")


def read_part(folder: str | os.PathLike) -> dict:
    """A study part's tables: {"records", "evals" (None if absent), "greedy_eval" (None if absent)}.

    A part in data/ is first checked against data/MANIFEST.sha256 (`manifest.check`: every file
    listed under it there and unchanged), since a table with one number edited reads back whole; a
    missing or changed file is one line naming it and the command that restores or remakes it. A
    part elsewhere (a study of one's own), or one the manifest does not list, is read as it is."""
    from .evaluate import read_eval, read_evals
    from .manifest import check
    from .records import read_records

    folder = check(Path(folder))  # every file listed under it: there, and unchanged
    if not (folder / "records.csv.gz").is_file():
        check(folder / "records.csv.gz")  # in data/ (listed or not): one line naming it and its make target
    out = {"records": read_records(folder / "records.csv.gz")}
    for name, reader in (("evals", read_evals), ("greedy_eval", read_eval)):
        path = folder / f"{name}.csv.gz"
        out[name] = reader(path) if path.exists() else None
    return out


def per_seed(records: pd.DataFrame, evals: pd.DataFrame | None = None, greedy_eval: pd.DataFrame | None = None,
             max_steps: int = 200, start: int = 4000, end: int = 5000) -> pd.DataFrame:
    """Every `METRICS` column for every agent: a DataFrame indexed by (setting, seed), in table
    order. Without `evals` (or `greedy_eval`) their columns are left out. R_a and the timeout
    rate need episodes (start, end]: a shorter table gives a clear error."""
    out = pd.DataFrame({"E_c": convergence_by_group(records), "E_c_steps": convergence_steps_by_group(records)})
    if evals is not None:
        greedy = greedy_convergence(evals)
        out["greedy_E_c_steps"] = greedy["greedy_ec_step"]
        out["greedy_E_c"] = greedy["greedy_ec_episode"]
    out["R_a"] = average_reward_by_group(records, start, end)
    out["timeout_rate"] = timeout_rate_by_group(records, max_steps, start, end)
    if greedy_eval is not None:
        success = greedy_eval["success"].astype(float)
        out["greedy_success"] = success.groupby([labels(greedy_eval), greedy_eval["seed"]], sort=False).mean()
    return out


def settings(per_seed_table: pd.DataFrame) -> pd.DataFrame:
    """Per setting and metric: mean over seeds, 95 % bootstrap CI and the numbers of seeds with a
    value and censored. Rows (setting, metric) in table order; columns n, n_censored, mean,
    ci_low, ci_high."""
    rows = {}
    for setting, block in per_seed_table.groupby(level="setting", sort=False):
        for metric in per_seed_table.columns:
            s = summarize(block[metric].to_numpy())
            rows[(setting, metric)] = {k: s[k] for k in ("n", "n_censored", "mean", "ci_low", "ci_high")}
    table = pd.DataFrame.from_dict(rows, orient="index")
    table.index = pd.MultiIndex.from_tuples(table.index, names=["setting", "metric"])
    return table


def paired(per_seed_tables: dict, base: str | None = None, treated: str | None = None, budget: int | None = None,
           eval_every: int | None = None) -> pd.DataFrame:
    """MSR − baseline, paired by seed, for each algorithm and metric, with Holm-adjusted p-values.

    `per_seed_tables`: {algorithm name: `per_seed` table holding two settings or more}; `base`
    and `treated` name the two to compare: a setting label, or {algorithm name: label} (default:
    each table's first and second setting). Returns rows
    (algorithm, metric) with columns n (pairs with both values), n_censored (pairs left out
    because one is censored), mean_diff, ci_low, ci_high, p (exact sign-flip) and p_holm (Holm
    across the algorithms, per metric): the complete-case analysis; and the same with every pair
    kept, a censored value counted at `censor_value` (`budget`: the episodes each agent trained;
    `eval_every`: the greedy evaluations' interval): n_kept (all pairs), mean_diff_kept,
    ci_low_kept, ci_high_kept, p_kept, p_holm_kept. Where nothing is censored the two agree.
    """
    rows = {}
    for algo, table in per_seed_tables.items():
        names = list(table.index.unique("setting"))
        b = base.get(algo) if isinstance(base, dict) else base
        t = treated.get(algo) if isinstance(treated, dict) else treated
        b, t = b or (names[0] if names else None), t or (names[1] if len(names) > 1 else None)
        if b not in names or t not in names:
            raise ValueError(f"the table for {algo!r} holds the settings {names}: cannot pair {b!r} with {t!r}")
        for metric in table.columns:
            x, y = table.loc[b, metric], table.loc[t, metric]
            result = paired_comparison(x, y)
            both = x.index.intersection(y.index)
            result["n_censored"] = int(len(both) - result["n"])
            at = censor_value(metric, [*x.loc[both], *y.loc[both]], budget, eval_every)
            kept = censored_comparison(x, y, at) if np.isfinite(at) else paired_comparison(x, y)
            result.update({f"{k}_kept": kept[k] for k in ("n", "mean_diff", "ci_low", "ci_high", "p")})
            rows[(algo, metric)] = result
    out = pd.DataFrame.from_dict(rows, orient="index")
    out.index = pd.MultiIndex.from_tuples(out.index, names=["algorithm", "metric"])
    for column in ("p", "p_kept"):
        out[column.replace("p", "p_holm", 1)] = np.nan
        for metric in out.index.unique("metric"):
            mask = out.index.get_level_values("metric") == metric
            p = out.loc[mask, column].to_numpy()
            ok = np.isfinite(p)
            adjusted = np.full(p.shape, np.nan)
            adjusted[ok] = holm(p[ok])
            out.loc[mask, column.replace("p", "p_holm", 1)] = adjusted
    return out[["n", "n_censored", "mean_diff", "ci_low", "ci_high", "p", "p_holm",
                "n_kept", "mean_diff_kept", "ci_low_kept", "ci_high_kept", "p_kept", "p_holm_kept"]]


PAPER_TABLE1 = {"dqn": {"E_c": (4085, 3288), "R_a": (0.4700, 0.4977)},
                "double": {"E_c": (3500, 3257), "R_a": (0.4718, 0.4863)},
                "dueling": {"E_c": (4065, 2954), "R_a": (0.4468, 0.4921)}}
"""The paper's Table 1: E_c (episodes) and R_a of each algorithm, without and with MSR (one run each)."""

SHORT_NAMES = {"E_c": "E_c", "E_c_steps": "E_c (steps)", "greedy_E_c_steps": "greedy E_c (steps)",
               "greedy_E_c": "greedy E_c", "R_a": "R_a", "timeout_rate": "timeouts", "greedy_success": "greedy success",
               "R_post": "return 4001–5000", "last100": "return 4901–5000", "at_3000": "mean at 3000",
               "at_4000": "mean at 4000", "E_solved": "E_solved", "greedy_solved": "greedy solved"}
"""Column names of `table1` (the full names are `METRICS` and `LUNAR_METRICS`)."""

FORMATS = {"R_a": ".4f", "timeout_rate": ".3f", "greedy_success": ".3f", "greedy_solved": ".3f", "R_post": ".1f",
           "last100": ".1f", "at_3000": ".1f", "at_4000": ".1f"}
"""How `table1` and `paired_table` write a metric's values (any other: whole numbers)."""


def _with_ci(mean, low, high, fmt: str) -> str:
    return "–" if not np.isfinite(mean) else f"{mean:{fmt}} [{low:{fmt}}, {high:{fmt}}]"


def table1(per_seed_table: pd.DataFrame, paper: str | None = None, metrics=None, seeds: bool = False) -> pd.DataFrame:
    """Table 1 as the notebooks show it: one row per setting of a per-seed table (`per_seed` or
    `lunar_per_seed`), a column per metric (`metrics`, default all of the table's, named by
    `SHORT_NAMES`) holding "mean [95 % CI]" over the seeds (`settings`), and "censored": the seeds
    without a value of each convergence metric, "a/b/…" in column order. With `paper` (a key of
    `PAPER_TABLE1`) the paper's E_c and R_a stand before ours ("paper E_c", "paper R_a"), the
    baseline's in the first row and MSR's in the second. `seeds`: a first column with each
    setting's number of seeds."""
    metrics = list(per_seed_table.columns if metrics is None else metrics)
    summary = settings(per_seed_table[metrics])
    names = list(summary.index.unique("setting"))
    out = pd.DataFrame(index=pd.Index(names, name="setting"))
    if seeds:
        out["seeds"] = per_seed_table.groupby(level="setting", sort=False).size().loc[names].to_numpy()
    for metric in metrics:
        if paper is not None and metric in PAPER_TABLE1[paper]:
            values = PAPER_TABLE1[paper][metric]
            out[f"paper {metric}"] = [f"{values[k]:{FORMATS.get(metric, '.0f')}}" if k < 2 else "–"
                                      for k in range(len(names))]
        rows = summary.xs(metric, level="metric").loc[names]
        out[SHORT_NAMES.get(metric, metric)] = [_with_ci(r["mean"], r["ci_low"], r["ci_high"],
                                                         FORMATS.get(metric, ".0f")) for _, r in rows.iterrows()]
    censorable = [m for m in metrics if m in EPISODE_METRICS + STEP_METRICS]
    if censorable:
        counts = summary["n_censored"].unstack("metric").loc[names, censorable].astype(int)
        out["censored"] = ["/".join(map(str, row)) for row in counts.to_numpy().tolist()]
    return out


def paired_table(stats: pd.DataFrame, metrics=None, kept: bool = False, names: dict | None = None) -> pd.DataFrame:
    """`paired`'s result as the notebooks show it: rows (algorithm, metric named by `names`, default
    `METRICS` then `LUNAR_METRICS`), columns n, censored, "MSR − base [95 % CI]", p and Holm (p
    Holm-adjusted across the algorithms). `metrics`: the ones to show (default all); `kept`: the
    analysis with every seed kept (a censored value at `censor_value`) instead of the complete case."""
    names = names or {**LUNAR_METRICS, **METRICS}
    rows = stats if metrics is None else stats[stats.index.isin(list(metrics), level="metric")]
    k = "_kept" if kept else ""
    out = pd.DataFrame({
        "n": rows[f"n{k}"].astype(int),
        "censored": rows["n_censored"].astype(int),
        "MSR − base [95 % CI]": [_with_ci(r[f"mean_diff{k}"], r[f"ci_low{k}"], r[f"ci_high{k}"],
                                           "+" + FORMATS.get(metric, ".0f")) for (_, metric), r in rows.iterrows()],
        "p": rows[f"p{k}"].round(3), "Holm": rows[f"p_holm{k}"].round(3)}, index=rows.index)
    return out.rename(index=names, level="metric").rename_axis([None, None])


def against_base(per_seed_table: pd.DataFrame, base: str, treated: dict) -> tuple[dict, dict]:
    """`paired`'s input for several settings against one baseline: ({label: the baseline's rows on
    that setting's seeds and the setting's rows}, {label: the setting}); `treated` {label: setting}."""
    base_rows = per_seed_table.loc[[base]]
    tables = {}
    for label, name in treated.items():
        seeds = per_seed_table.loc[name].index
        same_seeds = base_rows.index.get_level_values("seed").isin(seeds)
        tables[label] = pd.concat([base_rows[same_seeds], per_seed_table.loc[[name]]])
    return tables, dict(treated)


def success_at_epsilon(paths, epsilons, episodes: int = 100) -> pd.DataFrame:
    """The ε bound on the training hit rate: each saved model run ε-greedy at each ε in `epsilons`
    on the same `episodes` final-evaluation episodes (`evaluate_models`). Returns one row per
    model and ε: agent, seed, msr, epsilon, success_rate.

    While training explores at rate ε, the hit rate it records is at most about what the agent
    achieves at that ε; the final agent is the best the run produced, so its success at ε bounds
    the hit rate any earlier episode at that ε could show.
    """
    from .evaluate import evaluate_models

    out = []
    for eps in epsilons:
        eps = checks.real(eps, "epsilons", 0, 1)
        table = evaluate_models(paths, episodes, epsilon=eps)
        rate = table.groupby(["agent", "seed", "msr"], sort=False)["success"].mean().rename("success_rate")
        out.append(rate.reset_index().assign(epsilon=eps))
    return pd.concat(out, ignore_index=True)[["agent", "seed", "msr", "epsilon", "success_rate"]]


EPSILONS = (0.0, 0.05, 0.1, 0.15, 0.2, 0.3)
"""The fixed ε at which notebook 04a runs the study's final agents (`epsilon_bound`)."""
EPSILON_BOUND_COLUMNS = {"schedule": str, "algo": str, "agent": str, "seed": int, "msr": bool,
                         "epsilon": float, "episodes": int, "success_rate": float}
"""`epsilon_bound`'s table: one row per final agent and ε."""


def epsilon_bound(study: str | os.PathLike, schedules=("short", "long"), algos=("dqn", "dueling"),
                  seeds=range(10), epsilons=EPSILONS, episodes: int = 100) -> pd.DataFrame:
    """`success_at_epsilon` for the baseline (no MSR) final agents of a UAV study: for each
    schedule and algorithm, the models `STUDY/<schedule>/<algo>/models/<algo>_s<seed>.pt` at every
    ε in `epsilons` on the same `episodes` final-evaluation episodes (`EPSILON_BOUND_COLUMNS`).
    The full version (10 seeds, 6 ε, 100 episodes) is `data/uav_study/epsilon_bound.csv`, made by
    `python -m msr_tutorial epsilon-bound` (notebook 04a reads it; it can rerun a part live)."""
    study = Path(study)
    episodes = checks.count(episodes, "episodes")
    seeds = [checks.seed(s, "seeds") for s in seeds]
    if not seeds:
        raise ValueError("seeds must name at least one seed, e.g. range(10)")
    out = []
    for schedule in schedules:
        for algo in algos:
            if algo not in ALGO_NAMES:
                raise ValueError(f"algos: {algo!r} is not one of {sorted(ALGO_NAMES)}")
            models = [study / schedule / algo / "models" / f"{algo}_s{s}.pt" for s in seeds]
            for path in models:
                if not path.is_file():
                    raise FileNotFoundError(f"no model {path}: the study's final agents (study uav --schedule "
                                            f"{schedule} --out {study}) are saved there")
            table = success_at_epsilon(models, epsilons, episodes)
            out.append(table.assign(schedule=schedule, algo=algo, episodes=episodes))
    return pd.concat(out, ignore_index=True)[list(EPSILON_BOUND_COLUMNS)]


def write_epsilon_bound(path: str | os.PathLike, table: pd.DataFrame) -> None:
    """Write `epsilon_bound`'s table (atomically, as every table: `records.write_table`)."""
    from .records import write_table

    write_table(path, table, EPSILON_BOUND_COLUMNS)


def read_epsilon_bound(path: str | os.PathLike) -> pd.DataFrame:
    """Read a table `write_epsilon_bound` wrote (in data/: checked against the manifest first)."""
    from .manifest import check
    from .records import read_table

    return read_table(check(Path(path)), EPSILON_BOUND_COLUMNS, "ε-bound table")


def episode_at_epsilon(records: pd.DataFrame, epsilon: float) -> pd.Series:
    """The first episode each agent trained at ε ≤ `epsilon` (the schedule falls with the global
    steps, so this depends on the episodes' lengths): a Series indexed by (setting, seed); NaN if
    ε never got that low."""
    epsilon = checks.real(epsilon, "epsilon", 0, 1)

    def first(rows: pd.DataFrame) -> float:
        hits = np.flatnonzero(rows["epsilon"].to_numpy() <= epsilon + 1e-12)
        return float(rows["episode"].to_numpy()[hits[0]]) if hits.size else float("nan")

    key = [labels(records).rename("setting"), records["seed"]]
    return records.groupby(key, sort=False)[["epsilon", "episode"]].apply(first).rename("episode_at_epsilon")


def _verdict(p: float, diff: float) -> str:
    """The preregistration's rule: replicated (p < 0.05, MSR later / more), contradicted (p < 0.05,
    the other way), or not replicated."""
    if not (np.isfinite(p) and p < 0.05):
        return "not replicated"
    return "replicated" if diff > 0 else "contradicted"


def confirmatory(folder: str | os.PathLike = "data/confirm") -> pd.DataFrame:
    """The preregistered analysis of the confirmatory study (`data/confirm/PREREGISTRATION.md`,
    `python -m msr_tutorial study confirm`), one row per hypothesis:

    - H1–H3 (parts `dqn`, `double`, `dueling`): greedy E_c in global steps, MSR − baseline paired
      by seed over all seeds, a censored agent counted one evaluation after the latest observed
      greedy E_c of its part (`censor_value`); exact sign-flip p, Holm across the three; beside it
      the complete-case analysis (`*_complete`: pairs with a censored value left out);
    - H4 (part `lunar`): the share of episodes 1001–2000 that ran to the 1000-step limit, η = 5 −
      no MSR, paired by seed; exact sign-flip p, a family of its own (`p_holm` = `p`).

    Columns: hypothesis, part, metric, n (pairs), censored_base, censored_msr (agents), mean_diff,
    ci_low, ci_high (paired bootstrap 95 %), p, p_holm, verdict (replicated / contradicted / not
    replicated, by the preregistered rule on p_holm and the sign), and for H1–H3 n_complete,
    mean_diff_complete, p_complete, p_holm_complete. H4 is "pending" while `folder` has no part
    `lunar` (it runs for hours; H1–H3 are final once their parts are there).
    """
    from .config import ALGOS
    from .study import UAV_EVAL_EVERY

    folder = Path(folder)
    tables, labels_of = {}, {}
    for algo in ALGOS:
        part = read_part(folder / algo)
        table = per_seed(part["records"], part["evals"])[["greedy_E_c_steps"]]
        try:
            labels_of[algo] = _base_and_msr(table)
        except ValueError as e:
            raise ValueError(f"{folder / algo}: {e}") from None
        tables[algo] = table
    stats = paired(tables, base={a: b for a, (b, _) in labels_of.items()},
                   treated={a: t for a, (_, t) in labels_of.items()}, eval_every=UAV_EVAL_EVERY)
    rows = []
    for hypothesis, algo in zip(("H1", "H2", "H3"), ALGOS):
        s = stats.loc[(algo, "greedy_E_c_steps")]
        values = tables[algo]["greedy_E_c_steps"]
        base, treated = labels_of[algo]
        rows.append({"hypothesis": hypothesis, "part": algo, "metric": "greedy E_c (global steps)",
                     "n": int(s["n_kept"]), "censored_base": int(values.loc[base].isna().sum()),
                     "censored_msr": int(values.loc[treated].isna().sum()), "mean_diff": s["mean_diff_kept"],
                     "ci_low": s["ci_low_kept"], "ci_high": s["ci_high_kept"], "p": s["p_kept"],
                     "p_holm": s["p_holm_kept"], "verdict": _verdict(s["p_holm_kept"], s["mean_diff_kept"]),
                     "n_complete": int(s["n"]), "mean_diff_complete": s["mean_diff"], "p_complete": s["p"],
                     "p_holm_complete": s["p_holm"]})
    if not (folder / "lunar" / "records.csv.gz").is_file():  # the LunarLander part runs for hours: not yet
        rows.append({"hypothesis": "H4", "part": "lunar", "metric": "hovering share, episodes 1001–2000",
                     "verdict": "pending (part lunar not run yet)"})
        return pd.DataFrame(rows).set_index("hypothesis")
    records = read_part(folder / "lunar")["records"]
    rates = timeout_rate_by_group(records, max_steps=1000, start=1000, end=2000)
    base, treated = "DQN", "DQN + MSR (η=5)"
    names = list(rates.index.unique("setting"))
    if base not in names or treated not in names:
        raise ValueError(f"{folder / 'lunar'} must hold the settings {base!r} and {treated!r}, got {names}")
    h4 = paired_comparison(rates.loc[base], rates.loc[treated])
    rows.append({"hypothesis": "H4", "part": "lunar", "metric": "hovering share, episodes 1001–2000",
                 "n": h4["n"], "censored_base": 0, "censored_msr": 0, "mean_diff": h4["mean_diff"],
                 "ci_low": h4["ci_low"], "ci_high": h4["ci_high"], "p": h4["p"], "p_holm": h4["p"],
                 "verdict": _verdict(h4["p"], h4["mean_diff"])})
    return pd.DataFrame(rows).set_index("hypothesis")


def sgd_lr_choice(folder: str | os.PathLike = "data/mechanism") -> tuple[pd.DataFrame, float | None]:
    """The mechanism study's SGD learning rate, by the rule of `data/mechanism/PLAN.md`: among the
    baseline-only parts `sgd_lr_<lr>` (`study.MECHANISM_SGD_LRS`), the one with the smallest median
    greedy E_c in global steps (a censored agent counts as never: +inf), leaving out a part that
    diverged or has no finished run; a tie goes to the smaller rate; None when no median is finite.
    Returns (a table per candidate: lr, median, n censored, diverged; the chosen rate)."""
    import json

    from .study import MECHANISM_SGD_LRS

    rows = []
    for lr in MECHANISM_SGD_LRS:
        part = Path(folder) / f"sgd_lr_{lr:g}"
        config = json.loads((part / "config.json").read_text()) if (part / "config.json").is_file() else {}
        if not config.get("complete"):
            rows.append({"lr": lr, "median_greedy_E_c_steps": np.nan, "n_censored": np.nan,
                         "status": "diverged" if config.get("diverged") else "not run"})
            continue
        tables = read_part(part)
        steps = greedy_convergence(tables["evals"])["greedy_ec_step"].to_numpy()
        rows.append({"lr": lr, "median_greedy_E_c_steps": float(np.median(np.where(np.isnan(steps), np.inf, steps))),
                     "n_censored": int(np.isnan(steps).sum()), "status": "complete"})
    table = pd.DataFrame(rows).set_index("lr")
    finite = table[np.isfinite(table["median_greedy_E_c_steps"])]
    if finite.empty:
        return table, None
    best = finite["median_greedy_E_c_steps"].min()
    return table, float(min(finite.index[finite["median_greedy_E_c_steps"] == best]))


def _base_and_msr(table: pd.DataFrame) -> tuple[str, str]:
    """The labels of a part's two settings: the one without MSR, then the one with."""
    names = list(table.index.unique("setting"))
    base = [s for s in names if " + MSR " not in s]
    if len(base) != 1 or len(names) != 2:
        raise ValueError(f"the part must hold one setting without MSR and one with, got {names}")
    return base[0], next(s for s in names if s != base[0])


def _greedy_steps(part: Path, rename: str | None = None) -> pd.DataFrame:
    """A part's greedy E_c in global steps per (setting, seed), its (first) setting renamed to
    `rename` if given: an arm whose agents have a baseline's labels (msr=False) gets its own."""
    out = greedy_convergence(read_part(part)["evals"])[["greedy_ec_step"]]
    out = out.rename(columns={"greedy_ec_step": "greedy_E_c_steps"})
    return out.rename(index={out.index.get_level_values(0)[0]: rename}, level=0) if rename else out


def mechanism(folder: str | os.PathLike = "data/mechanism", eval_every: int = 2500) -> pd.DataFrame:
    """The analysis of `data/mechanism/PLAN.md`: for each optimizer setting (`adam`, `adam_lr155`,
    `sgd`) whose parts are in `folder`, greedy E_c in global steps of MSR (η = 2), terminal ×1.55 and
    all rewards ×1.55 against that setting's baseline (the no-MSR agents of `<setting>_msr`), paired
    by seed, Holm within the setting (`paired`, complete-case and with censored seeds kept); and the
    plan's cross-check, all rewards ×1.55 at lr 1.55e-4 against the baseline at lr 1e-4 (`setting`
    "cross"). Rows (setting, arm). Exploratory: no confirmatory claim."""
    folder = Path(folder)

    def greedy(part: str, rename: str | None = None) -> pd.DataFrame:
        return _greedy_steps(folder / part, rename)

    frames = {}
    for setting in ("adam", "adam_lr155", "sgd"):
        if not all((folder / f"{setting}_{arm}" / "config.json").is_file() for arm in ("msr", "terminal", "scaled")):
            continue
        main = greedy(f"{setting}_msr")
        base, msr = _base_and_msr(main)
        tables = {"MSR η = 2": main,
                  "terminal ×1.55": pd.concat([main.loc[[base]], greedy(f"{setting}_terminal", "arm")]),
                  "all rewards ×1.55": pd.concat([main.loc[[base]], greedy(f"{setting}_scaled", "arm")])}
        stats = paired(tables, base=base, treated={"MSR η = 2": msr, "terminal ×1.55": "arm",
                                                   "all rewards ×1.55": "arm"}, eval_every=eval_every)
        frames[setting] = stats.xs("greedy_E_c_steps", level="metric")
    if "adam" in frames and "adam_lr155" in frames:
        base = greedy("adam_msr")
        label = _base_and_msr(base)[0]
        cross = pd.concat([base.loc[[label]], greedy("adam_lr155_scaled", "arm")])
        frames["cross"] = paired({"all rewards ×1.55 at lr 1.55e-4 vs baseline at 1e-4": cross}, base=label,
                                 treated="arm", eval_every=eval_every).xs("greedy_E_c_steps", level="metric")
    if not frames:
        raise ValueError(f"{folder} holds no complete optimizer setting (parts <setting>_msr, _terminal, _scaled)")
    return pd.concat(frames, names=["setting", "arm"])


def eta_sweep(folder: str | os.PathLike = "data/uav_eta", mechanism_folder: str | os.PathLike = "data/mechanism",
              eval_every: int = 2500) -> pd.DataFrame:
    """The η sweep and step/terminal decomposition of `data/mechanism/PLAN.md` (`study uav_eta`):
    per algorithm (DQN, Dueling DQN) whose parts are all in `folder`, greedy E_c in global steps of
    every arm — MSR with η = 0.5 … 10, MSR η = 2 on non-terminating transitions only ("steps only")
    and on terminating ones only ("terminal only") — against the same-seed baseline (`paired`,
    complete-case and with censored seeds kept; Holm across the arms of the algorithm). DQN's
    baseline and η = 2 are the agents of `mechanism_folder`'s part `adam_msr` (the same configs
    and seeds, as the plan says). Rows (algorithm, arm), arms in the order η ascending, steps
    only, terminal only. Exploratory: no confirmatory claim."""
    folder, mechanism_folder = Path(folder), Path(mechanism_folder)

    def eta_of(label: str) -> float:
        return float(label.split("η=")[1].rstrip(")"))

    frames = {}
    for algo, name in ((a, ALGO_NAMES[a]) for a in ("dqn", "dueling")):
        parts = [f"{algo}_eta", f"{algo}_steps_only", f"{algo}_terminal_only"]
        if not all((folder / part / "records.csv.gz").is_file() for part in parts):
            continue
        sweep = _greedy_steps(folder / f"{algo}_eta")
        if algo == "dqn":  # its baseline and η = 2: the mechanism study's agents
            sweep = pd.concat([_greedy_steps(mechanism_folder / "adam_msr"), sweep])
        names = list(sweep.index.unique("setting"))
        base = [s for s in names if " + MSR " not in s]
        if len(base) != 1:
            raise ValueError(f"{folder / parts[0]}: expected one setting without MSR, got {names}")
        base = base[0]
        arms = {f"η = {eta_of(s):g}": s for s in sorted((s for s in names if s != base), key=eta_of)}
        tables = {arm: sweep.loc[[base, label]] for arm, label in arms.items()}
        treated = dict(arms)
        for where in ("steps", "terminal"):
            arm = _greedy_steps(folder / f"{algo}_{where}_only", "arm")
            tables[f"η = 2, {where} only"] = pd.concat([sweep.loc[[base]], arm])
            treated[f"η = 2, {where} only"] = "arm"
        stats = paired(tables, base=base, treated=treated, eval_every=eval_every)
        frames[name] = stats.xs("greedy_E_c_steps", level="metric")
    if not frames:
        raise ValueError(f"{folder} holds no complete algorithm (parts <algo>_eta, _steps_only, _terminal_only); "
                         "run python -m msr_tutorial study uav_eta")
    return pd.concat(frames, names=["algorithm", "arm"])


PAPER_SPEEDUPS = {"dqn": 0.1951, "double": 0.0694, "dueling": 0.2733}
"""Table 1's E_c "promotion" with MSR, 1 − E_c(MSR) / E_c(original): DQN 4085 → 3288, Double DQN
3500 → 3257, Dueling DQN 4065 → 2954. The paper's design: one run of each."""
PAPER_REWARD_GAINS = {"dqn": 0.0589, "double": 0.0307, "dueling": 0.1014}
"""Table 1's R_a "promotion" with MSR, R_a(MSR) / R_a(original) − 1: DQN 0.4700 → 0.4977, Double DQN
0.4718 → 0.4863, Dueling DQN 0.4468 → 0.4921."""


def single_run_chance(base, treated, margin: float, better: str = "lower") -> tuple[float, int]:
    """The chance that a *single* paired run (one seed, the paper's design) shows MSR better by at
    least `margin`, relative to the baseline: for a convergence metric (`better="lower"`) faster,
    1 − treated / base ≥ margin; for a reward (`better="higher"`) treated / base − 1 ≥ margin. It
    returns the share of the seeds that did, and their number. `base`, `treated`: the metric per
    seed (Series indexed by seed, as `per_seed(...)[metric].loc[setting]`); a censored (NaN) MSR
    agent was not better, a censored baseline beside a converged MSR agent was."""
    if better not in ("lower", "higher"):
        raise ValueError(f"better must be 'lower' (a convergence metric) or 'higher' (a reward), got {better!r}")
    b, t = paired_values(base, treated)
    margin = checks.real(margin, "margin", -1.0, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        gain = 1.0 - t / b if better == "lower" else t / b - 1.0
    faster = np.where(np.isnan(t), False, np.where(np.isnan(b), True, np.nan_to_num(gain, nan=-np.inf) >= margin))
    return (float(np.mean(faster)) if faster.size else float("nan")), int(faster.size)


def seeds_needed(differences, effect: float, alpha: float = 0.05, power: float = 0.8) -> int:
    """Seeds a paired test needs to detect a mean difference of `effect` with the spread of
    `differences` (their SD): n = ⌈((z_{1−α/2} + z_power) · sd / effect)²⌉, the normal
    approximation (2.8 · sd / effect squared at α = 0.05 and 80 % power; exercise 04b.3)."""
    from scipy.stats import norm

    d = np.asarray(pd.to_numeric(pd.Series(list(differences)), errors="coerce"), dtype=np.float64)
    d = d[np.isfinite(d)]
    if d.size < 2:
        raise ValueError(f"differences must hold at least 2 finite values, got {d.size}")
    effect = checks.real(effect, "effect")
    if effect == 0:
        raise ValueError("effect must be nonzero (a difference of 0 needs infinitely many seeds)")
    z = norm.ppf(1 - checks.real(alpha, "alpha", 0, 1, low_open=True, high_open=True) / 2) + \
        norm.ppf(checks.real(power, "power", 0, 1, low_open=True, high_open=True))
    return int(np.ceil((z * d.std(ddof=1) / abs(effect)) ** 2))
