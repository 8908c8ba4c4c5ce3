"""The notebooks' exercises, in one place: each has a question, a stub (the cell a student fills
in: it raises `NotImplementedError`), a solution, a time and a difficulty, and a check.

In a notebook, `check("00.1", saltation_x)` runs the student's function on inputs the check
builds itself (from the environment, the core or the committed files under data/), compares it
with the expected answer and prints either what went wrong with a hint, or what the right answer
shows. It returns True only when the answer is right, so the solutions notebooks can `assert` it.

The exercise cells of each notebook and the solutions notebooks are written from `EXERCISES` by
`python -m msr_tutorial.exercises` (`make exercises`); a test checks that the committed notebooks
match it. Exercise ids are "<notebook>.<number>", e.g. "04b.2".
"""

from __future__ import annotations

import functools
import json
import math
import sys
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["EXERCISES", "Exercise", "Verdict", "check", "notebook_cells", "solutions_notebook"]

SIGMA = 1e-8
LEVELS = {1: "★☆☆ easy", 2: "★★☆ medium", 3: "★★★ harder"}


@dataclass(frozen=True)
class Exercise:
    id: str
    title: str
    minutes: int
    level: int
    question: str
    stub: str
    solution: str
    run: Callable  # run(answer) -> (ok, message)
    call: str  # the name of what the stub defines, passed to check()

    @property
    def heading(self) -> str:
        return f"### Exercise {self.id} · {self.title} · ⏱ {self.minutes} min · {LEVELS[self.level]}"


class _Wrong(Exception):
    """A wrong answer: the message says where and gives a hint."""


class Verdict:
    """What `check` returns: true if the answer is right (`assert check(...)`), and shown as
    nothing in a notebook (the printed message says it all; no `True` under it)."""

    def __init__(self, ok: bool):
        self.ok = ok

    def __bool__(self) -> bool:
        return self.ok

    def __repr__(self) -> str:
        return f"Verdict({self.ok})"

    def _ipython_display_(self) -> None:
        pass


def check(exercise_id: str, answer) -> Verdict:
    """Check an exercise's answer (usually the function the stub cell defines); print the verdict.

    Returns a `Verdict`, true if the answer is right. Never raises for a wrong or unfinished
    answer: the message says what to do.
    """
    if exercise_id not in EXERCISES:
        raise ValueError(f"no exercise {exercise_id!r}; the exercises are {', '.join(EXERCISES)}")
    ex = EXERCISES[exercise_id]
    try:
        message = ex.run(answer)
        ok = True
    except NotImplementedError:
        message, ok = f"not written yet: fill in `{ex.call}` above, run its cell, then rerun this one", False
    except _Wrong as wrong:
        message, ok = f"not yet: {wrong}", False
    except Exception as error:  # the student's code failed: one line, no traceback
        where = _student_frame(error)
        message = f"your code raised {type(error).__name__}: {error}{where}. Fix it and rerun both cells"
        ok = False
    print(("✓ " if ok else "✗ ") + message)
    return Verdict(ok)


def _student_frame(error: BaseException) -> str:
    """' (line N of your cell)' for the innermost frame that is not this module's, if any."""
    tb, line = error.__traceback__, None
    while tb is not None:
        if tb.tb_frame.f_code.co_filename != __file__:
            line = tb.tb_lineno
        tb = tb.tb_next
    return f" (line {line} of your cell)" if line else ""


# ----------------------------------------------------------------------------------------------
# Inputs the checks build: the environment, saved agents and the committed studies.

def _reference_x(r_t: float, r_prev: float, sigma: float = SIGMA) -> float:
    rp_t, rp_prev = r_t + sigma, r_prev + sigma
    return (rp_t - rp_prev) / min(abs(rp_t), abs(rp_prev)) + float(np.sign(r_t - r_prev))


def _random_pairs(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    pairs = rng.normal(0, 1, (n, 2)) * rng.choice([0.01, 1, 100], (n, 2))
    return pairs[np.abs(pairs + SIGMA).min(axis=1) > 1e-6]  # no shifted reward at 0 (x = ±inf)


@functools.cache
def _maze_walk(actions: tuple[int, ...], seed: int = 0) -> np.ndarray:
    import gymnasium as gym

    from . import envs  # noqa: F401  (registers the maze)

    env = gym.make("msr_tutorial/GridMaze-v0")
    env.reset(seed=seed)
    rewards = []
    for a in actions:
        _, r, terminated, truncated, _ = env.step(a)
        rewards.append(r)
        if terminated or truncated:
            break
    return np.array(rewards)


def _random_episode(env, seed: int) -> tuple[np.ndarray, bool]:
    """One episode of uniformly random actions (`env.reset(seed=seed)`, `env.action_space.seed(seed)`,
    `sample()`): its raw rewards and whether it terminated (not truncated)."""
    env.reset(seed=seed)
    env.action_space.seed(seed)
    rewards = []
    while True:
        _, r, terminated, truncated, _ = env.step(env.action_space.sample())
        rewards.append(r)
        if terminated or truncated:
            return np.array(rewards), bool(terminated)


CRASH_WALK = (3, 3, 3, 3, 3, 1)  # notebook 00: right ×5, then down into an obstacle


@functools.cache
def _maze_episodes() -> tuple[np.ndarray, ...]:
    """The saved maze agent's greedy episode and its first crash with 30 % random actions (notebook 01)."""
    from . import data_path
    from .checkpoints import load_model
    from .evaluate import epsilon_greedy
    from .rollouts import rollout

    dqn, _, _ = load_model(data_path("models", "maze_dqn_msr", "dqn_msr2_s0.pt"))
    (greedy,) = rollout("maze", epsilon_greedy(dqn, 0.0, [0]), seeds=[0])
    noisy = rollout("maze", epsilon_greedy(dqn, 0.3, range(200)), seeds=range(200))
    crash = next(e for e in noisy if not e.success and 8 <= e.steps < 100)
    return greedy.raw_rewards, crash.raw_rewards


@functools.cache
def _maze_sweep() -> pd.DataFrame:
    from . import data_path, read_records

    return read_records(data_path("maze_eta_sweep", "records.csv"))


@functools.cache
def _lunar_records() -> pd.DataFrame:
    from . import data_path, read_records

    study = data_path("lunar_study")
    parts = [read_records(p / "records.csv.gz") for p in sorted(study.iterdir()) if (p / "records.csv.gz").exists()]
    return pd.concat(parts, ignore_index=True)


@functools.cache
def _uav_seed_table(schedule: str = "short", algo: str = "dqn") -> pd.DataFrame:
    from . import data_path
    from .analysis import per_seed, read_part

    return per_seed(**read_part(data_path("uav_study", schedule, algo)))


def _close(mine, ref, rel: float = 1e-9, abs_: float = 1e-12) -> bool:
    return math.isclose(float(mine), float(ref), rel_tol=rel, abs_tol=abs_)


def _series(answer, name: str) -> pd.Series:
    if isinstance(answer, pd.DataFrame) and answer.shape[1] == 1:
        answer = answer.iloc[:, 0]
    if not isinstance(answer, pd.Series):
        raise _Wrong(f"{name} should return a pandas Series, it returned {type(answer).__name__}")
    return answer


# ----------------------------------------------------------------------------------------------
# The checks, one per exercise: run(answer) returns the success message or raises _Wrong.

def _run_00_1(saltation_x):
    crash = _maze_walk(CRASH_WALK)
    cases = [(crash[-1], crash[-2]), (10.0, 1.0), (1.0, 10.0), (0.3, 0.5), (1.0, 1.0)]
    cases = [(float(a), float(b)) for a, b in cases + [tuple(p) for p in _random_pairs(300, 1)]]
    for r_t, r_prev in cases:
        mine, ref = saltation_x(r_t, r_prev), _reference_x(r_t, r_prev)
        if not _close(mine, ref, 1e-7):
            lam = float(np.sign(r_t - r_prev))
            if _close(mine, ref - lam, 1e-6):
                hint = "you left out λ: x = ρ + λ, with λ = sgn(r_t − r_prev)"
            elif _close(mine, -ref, 1e-6):
                hint = "the sign is flipped: ρ's numerator is r'_t − r'_prev"
            else:
                hint = ("ρ divides by the smaller magnitude, min(|r'_t|, |r'_prev|), with r' = r + σ "
                        "in the numerator and the denominator")
            raise _Wrong(f"at r_t={r_t!r}, r_prev={r_prev!r}: yours {mine!r}, expected {ref!r}. Hint: {hint}")
    x = _reference_x(crash[-1], crash[-2])
    keep = [eta for eta in (10, 20, 50) if abs(x) <= eta]
    return (f"all {len(cases)} cases match. The crash has x = {x:.2f}; MSR acts where x > η or x < −η, "
            f"so every η ≥ {abs(x):.2f} leaves it unmodified (of 10, 20, 50: {', '.join(map(str, keep))})")


def _run_00_2(stored_rewards):
    from .msr import msr_reward

    episodes = [_maze_walk(CRASH_WALK), _maze_walk((1, 1, 3, 3, 1, 3, 3, 1)), _maze_walk((3, 1, 3, 1, 1, 1))]
    eta = 2.0
    mine = stored_rewards(episodes, eta)
    if len(mine) != len(episodes):
        raise _Wrong(f"expected one array per episode ({len(episodes)}), got {len(mine)}")
    ref = [msr_reward(e, np.r_[np.nan, e[:-1]], eta) for e in episodes]
    flat = np.concatenate(episodes)
    carried = msr_reward(flat, np.r_[np.nan, flat[:-1]], eta)
    for k, (m, r) in enumerate(zip(mine, ref)):
        m = np.asarray(m, dtype=float)
        if m.shape != r.shape:
            raise _Wrong(f"episode {k + 1}: expected {r.size} stored rewards, got shape {m.shape}")
        if not np.allclose(m, r, rtol=1e-9, atol=1e-12):
            start = sum(len(e) for e in episodes[:k])
            if np.allclose(m, carried[start:start + len(r)], rtol=1e-9, atol=1e-12):
                hint = ("r_prev carried over from the previous episode; give the first step of each episode "
                        "r_prev = NaN (no previous reward), as `np.r_[np.nan, rewards[:-1]]` does")
            else:
                hint = "use msr_reward(rewards, r_prev, eta) per episode, with r_prev = np.r_[np.nan, rewards[:-1]]"
            raise _Wrong(f"episode {k + 1} differs: yours {np.round(m, 4)}, expected {np.round(r, 4)}. Hint: {hint}")
    start = len(episodes[0])
    return (f"all {len(episodes)} episodes match. Carried over, the first step of episode 2 "
            f"({flat[start]:+.4f}, after the crash's {flat[start - 1]:+.0f}) would be stored as "
            f"{carried[start]:+.4f}: a 'positive saltation' that no action caused, only the reset")


def _run_00_3(modified_per_eta):
    sweep = _maze_sweep()
    mine = _series(modified_per_eta(sweep), "modified_per_eta")
    msr = sweep[sweep["msr"]]
    ref = msr.groupby("eta")["msr_modified"].sum()
    if mine.index.hasnans or len(mine) != len(ref):
        raise _Wrong(f"expected one value per η ({list(ref.index)}), got index {list(mine.index)}. Hint: keep "
                     "only the MSR agents (`table[table['msr']]`): the baseline's rows have no η")
    mine = mine.sort_index()
    if not np.allclose(mine.index.to_numpy(float), ref.index.to_numpy(float)) or \
            not np.allclose(mine.to_numpy(float), ref.to_numpy(float)):
        raise _Wrong(f"yours {mine.to_dict()}, expected {ref.to_dict()}. Hint: group the MSR agents' rows by "
                     "'eta' and sum 'msr_modified'")
    share = ref / msr.groupby("eta")["steps"].sum()
    lines = ", ".join(f"η = {e:g}: {share[e]:.1%}" for e in ref.index)
    return f"on the committed η sweep (10 seeds × 600 episodes) MSR rewrote these shares of all stored steps: {lines}"


def _run_01_1(rho_and_x):
    d_max = 14  # the maze's largest Manhattan distance to the goal
    step20 = (-0.1 * 2 / d_max, -0.1 * 1 / d_max)  # from d = 1 back to d = 2
    wall = (-0.1 * 5 / d_max, -0.1 * 5 / d_max)  # a bump into the outer wall: the same cell again
    cases = [step20, wall] + [(float(a), float(b)) for a, b in _random_pairs(200, 2)]
    for r_t, r_prev in cases:
        out = rho_and_x(r_t, r_prev)
        if not isinstance(out, tuple) or len(out) != 2:
            raise _Wrong(f"return a pair (rho, x); got {out!r}")
        x_ref = _reference_x(r_t, r_prev)
        rho_ref = x_ref - float(np.sign(r_t - r_prev))
        if not _close(out[0], rho_ref, 1e-7):
            raise _Wrong(f"ρ at r_t={r_t!r}, r_prev={r_prev!r}: yours {out[0]!r}, expected {rho_ref!r}. Hint: "
                         "ρ = (r'_t − r'_prev) / min(|r'_t|, |r'_prev|) with r' = r + σ, σ = 1e-8")
        if not _close(out[1], x_ref, 1e-7):
            raise _Wrong(f"x at r_t={r_t!r}, r_prev={r_prev!r}: yours {out[1]!r}, expected {x_ref!r}. Hint: "
                         "x = ρ + λ, λ = sgn(r_t − r_prev)")
    rho, x = _reference_x(*step20) + 1.0, _reference_x(*step20)
    return (f"step 20: ρ = {rho:.9f}, x = {x:.9f}, past −η = −2 by {-2 - x:.1e}: σ makes the smaller "
            f"magnitude |r'_t−1| a hair less than 0.1/14, so |ρ| is a hair more than 1. A wall bump repeats "
            f"the previous reward: ρ = 0, λ = 0, x = 0, never a saltation")


def _run_01_2(paired_ec_difference):
    from .metrics import convergence_by_group

    sweep = _maze_sweep()
    fig3 = sweep[~sweep["msr"] | (sweep["eta"] == 2.0)]
    found = []
    for threshold in (0.8, 0.9):
        mine = paired_ec_difference(fig3, threshold)
        ec = convergence_by_group(fig3, threshold=threshold)
        d = (ec["DQN + MSR (η=2)"] - ec["DQN"]).dropna()
        if not _close(mine, d.mean(), 1e-9):
            raise _Wrong(f"at threshold {threshold}: yours {mine!r}, expected {d.mean()!r}. Hint: "
                         "ec = convergence_by_group(records, threshold=threshold); "
                         "(ec['DQN + MSR (η=2)'] - ec['DQN']).dropna().mean() — the Series pair up by seed")
        found.append(f"{threshold:.0%}: {d.mean():+.0f} episodes over {len(d)} seeds "
                     f"(MSR faster on {(d < 0).sum()})")
    return "E_c(MSR) − E_c(DQN): " + "; ".join(found) + ". Compare the signs and the counts"


def _run_01_3(shuffled_ci):
    from .metrics import convergence_by_group, paired_ci

    sweep = _maze_sweep()
    ec = convergence_by_group(sweep[~sweep["msr"] | (sweep["eta"] == 2.0)])
    base, msr = ec["DQN"], ec["DQN + MSR (η=2)"]
    widths, ref_widths = [], []
    paired = paired_ci(msr, base)
    for k in range(20):
        out = shuffled_ci(base, msr, np.random.default_rng(k))
        if not isinstance(out, tuple) or len(out) != 2 or not out[0] <= out[1]:
            raise _Wrong(f"return the interval as a pair (low, high) with low ≤ high; got {out!r}")
        widths.append(out[1] - out[0])
        perm = np.random.default_rng(k).permutation(len(msr))
        shuffled = pd.Series(msr.to_numpy()[perm], index=msr.index)
        low, high = paired_ci(shuffled, base)
        ref_widths.append(high - low)
    if np.allclose(widths, paired[1] - paired[0]):
        raise _Wrong("every interval is the unshuffled one. Hint: shuffle msr's values over the seeds "
                     "(rng.permutation), keeping the index, before paired_ci")
    if not 0.75 < np.median(widths) / np.median(ref_widths) < 1.33:
        raise _Wrong(f"your intervals' median width {np.median(widths):.0f} is far from the expected "
                     f"{np.median(ref_widths):.0f}. Hint: paired_ci(shuffled_msr, base) gives the CI of "
                     "mean(base − msr) over the seeds where both are finite")
    return (f"paired CI width {paired[1] - paired[0]:.0f} episodes; with the pairs broken, median width "
            f"{np.median(ref_widths):.0f} over 20 shuffles. Same seed = same random numbers: pairing removes "
            f"the part of the spread both agents share")


def _run_02_1(my_msr_reward):
    from .msr import msr_reward

    edge = [(1.0, 1.0, 0.5), (0.0, 1.0, 2.0), (1.0, 0.0, 2.0), (-1e-8, 1.0, 2.0), (5.0, float("nan"), 2.0),
            (10.0, 1.0, 2.0), (1.0, 10.0, 2.0), (-100.0, 0.5, 2.0), (0.3, 0.5, 2.0)]
    rng = np.random.default_rng(0)
    random = rng.normal(0, 5, (2000, 2)) * rng.choice([0.01, 1, 100], (2000, 2))
    random = np.c_[random, rng.choice([0.5, 1, 2, 5], 2000)]
    hints = {"unchanged": "no saltation here (|x| <= eta, equal rewards, or a first step): return r_t unchanged",
             "missed": "this is a saltation (x > eta OR x < -eta): you returned r_t unchanged",
             "formula": "inside: r* = r' + (arctan(x*pi/2/eta) - lambda) * |r'|, with r' = r + sigma and "
                        "lambda = sgn(r_t - r_prev)"}
    for r_t, r_prev, eta in edge + [tuple(c) for c in random]:
        mine, ref = my_msr_reward(r_t, r_prev, eta), msr_reward(r_t, r_prev, eta)
        if not math.isclose(mine, ref, rel_tol=1e-9, abs_tol=1e-12):
            hint = hints["unchanged" if ref == r_t else "missed" if mine == r_t else "formula"]
            raise _Wrong(f"mismatch at r_t={r_t!r}, r_prev={r_prev!r}, eta={eta}: yours {mine!r}, core {ref!r} "
                         f"(off by {mine - ref:.3g}). Hint: {hint}")
    return f"all {len(edge) + len(random)} cases match the core"


def _run_02_2(eta_leaving_unmodified):
    from .msr import msr_reward

    greedy, crash = _maze_episodes()
    found = []
    for name, rewards in (("greedy", greedy), ("noisy", crash), ("walk", _maze_walk(CRASH_WALK))):
        prev = np.r_[np.nan, rewards[:-1]]
        xs = [abs(_reference_x(a, b)) for a, b in zip(rewards[1:], rewards[:-1])]
        ref = max(xs)
        mine = float(eta_leaving_unmodified(rewards))
        if msr_reward(rewards, prev, mine, return_mask=True)[1].any():
            raise _Wrong(f"{name} episode: at η = {mine!r} MSR still modifies a step (the largest |x| is "
                         f"{ref:.4f}). Hint: MSR acts where x > η or x < −η; take the largest |x| over steps 2…T")
        if not _close(mine, ref, 1e-7):
            raise _Wrong(f"{name} episode: η = {mine!r} leaves every step alone, but so does a smaller one. "
                         "Hint: the smallest such η is the largest |x| over steps 2…T")
        found.append(f"{name} {ref:.1f} (step {int(np.argmax(xs)) + 2} of {len(rewards)})")
    return ("the smallest η that modifies nothing: " + ", ".join(found) + ". In the greedy episode the goal's "
            "+1 sets it: every η of the sweep (0.5 … 8) magnifies the goal reward")


def _run_02_3(sweep_16):
    seeds, episodes = (0, 1), 60
    table = sweep_16(seeds, episodes)
    if not isinstance(table, pd.DataFrame) or "agent" not in table:
        raise _Wrong("return the record table that train() gives (a DataFrame with an 'agent' column)")
    etas = sorted(table.loc[table["msr"], "eta"].unique())
    if not (~table["msr"]).any() or etas != [8.0, 16.0]:
        raise _Wrong(f"expected agents without MSR and with η = 8 and 16; got MSR η = {etas} and "
                     f"{(~table['msr']).any() and 'a' or 'no'} baseline. Hint: msr=True, eta=(8.0, 16.0), "
                     "baseline=True")
    if sorted(table["seed"].unique()) != list(seeds) or table.groupby("agent")["episode"].max().min() != episodes:
        raise _Wrong(f"train the seeds and the number of episodes you are given (here {seeds}, {episodes})")
    mod = table[table["msr"]].groupby("eta")["msr_modified"].sum()
    return (f"a {episodes}-episode run on seeds {seeds}: modified transitions η = 8: {mod[8.0]}, η = 16: "
            f"{mod[16.0]}. Now run it for 10 seeds and 600 episodes: at η = 16 MSR still magnifies the goal "
            "(x ≈ 142) but leaves most crashes alone (|x| ≈ 15.6 after a step next to an obstacle)")


def _run_03_1(rewritten_steps):
    from .msr import msr_reward

    tail = np.array([0.05, 0.6, -0.3, 10.2, 0.1, 100.0])
    rng = np.random.default_rng(3)
    cases = [(tail, 5.0)] + [(rng.normal(0, 2, 40) * rng.choice([0.1, 1, 10], 40), eta) for eta in (1, 2, 5, 10)]
    for rewards, eta in cases:
        _, changed = msr_reward(rewards, np.r_[np.nan, rewards[:-1]], eta, return_mask=True)
        ref = np.flatnonzero(changed) + 1
        mine = np.asarray(rewritten_steps(rewards, eta)).astype(int).ravel()
        if not np.array_equal(np.sort(mine), ref):
            hint = ("step numbers start at 1" if np.array_equal(np.sort(mine) + 1, ref) else
                    "msr_reward(rewards, np.r_[np.nan, rewards[:-1]], eta, return_mask=True) returns the mask")
            raise _Wrong(f"at η = {eta} for {np.round(rewards[:6], 2)}…: yours {mine.tolist()}, expected "
                         f"{ref.tolist()}. Hint: {hint}")
    xs = [_reference_x(a, b) for a, b in zip(tail[1:], tail[:-1])]
    return ("the tail's x per step 2…6: " + ", ".join(f"{x:+.1f}" for x in xs) + ". The 0.05 → 0.6 step "
            "has ρ = 11: MSR's threshold is relative (to the smaller magnitude), not absolute")


def _run_03_2(absolute_mask):
    import gymnasium as gym

    from .msr import msr_reward

    rng = np.random.default_rng(4)
    for c in (0.5, 5.0, 50.0):
        rewards = rng.normal(0, 10, 50)
        ref = np.r_[False, np.abs(np.diff(rewards)) > c]
        mine = np.asarray(absolute_mask(rewards, c), dtype=bool)
        if mine.shape != ref.shape or not np.array_equal(mine, ref):
            hint = ("the first step has no previous reward: False" if mine.shape == ref.shape and
                    np.array_equal(mine[1:], ref[1:]) else "True where |r_t − r_{t−1}| > c, one entry per step")
            raise _Wrong(f"at c = {c}: {int(np.sum(mine != ref)) if mine.shape == ref.shape else 'a shape'} "
                         f"difference(s) from the expected mask. Hint: {hint}")
    rewards, _ = _random_episode(gym.make("LunarLander-v3"), 0)
    relative = msr_reward(rewards, np.r_[np.nan, rewards[:-1]], 5.0, return_mask=True)[1]
    absolute = np.asarray(absolute_mask(rewards, 5.0), dtype=bool)
    return (f"a random LunarLander-v3 episode (seed 0, {len(rewards)} steps): MSR (η = 5) rewrites "
            f"{relative.sum()} steps, the absolute rule |Δr| > 5 rewrites {absolute.sum()} "
            f"(steps {(np.flatnonzero(absolute) + 1).tolist()}): only the big events")


def _run_03_3(modified_share):
    records = _lunar_records()
    mine = _series(modified_share(records), "modified_share").sort_index()
    msr = records[records["msr"]]
    ref = msr.groupby("eta")["msr_modified"].sum() / msr.groupby("eta")["steps"].sum()
    if len(mine) != len(ref) or not np.allclose(mine.index.to_numpy(float), ref.index.to_numpy(float)):
        raise _Wrong(f"expected one share per η {list(ref.index)}; got index {list(mine.index)}. Hint: the "
                     "MSR agents only, grouped by 'eta'")
    if not np.allclose(mine.to_numpy(float), ref.to_numpy(float)):
        raise _Wrong(f"yours {mine.round(4).to_dict()}, expected {ref.round(4).to_dict()}. Hint: a share of all "
                     "stored transitions: sum of 'msr_modified' over sum of 'steps', per η (not a mean of "
                     "per-episode shares)")
    return ("on the committed LunarLander study: " + ", ".join(f"η = {e:g}: {s:.1%}" for e, s in ref.items())
            + ". At η = 1 almost any change of a small shaped reward is a relative jump past ±1")


def _run_03_4(paired_differences):
    from .analysis import lunar_per_seed
    from .metrics import sign_flip_p

    records = _lunar_records()
    end = int(records.groupby("agent")["episode"].max().min())
    table = lunar_per_seed(records, start=end - 1000, end=end)
    settings = list(table.index.unique("setting"))
    base = next(s for s in settings if "MSR" not in s)
    treated = next(s for s in settings if "η=5" in s)
    mine = _series(paired_differences(table, "last100", treated, base), "paired_differences")
    ref = table["last100"][treated] - table["last100"][base]
    if not np.allclose(mine.reindex(ref.index).to_numpy(float), ref.to_numpy(float), equal_nan=True):
        raise _Wrong(f"yours {mine.round(2).to_dict()}, expected {ref.round(2).to_dict()}. Hint: "
                     "table[metric][treated] - table[metric][base]: both are indexed by seed, so they pair up")
    return (f"{treated} − {base}, last-100 mean return per seed: {ref.round(1).to_dict()}; mean "
            f"{ref.mean():+.1f}, sign-flip p = {sign_flip_p(ref):.3f} over {ref.notna().sum()} seeds")


def _run_04a_1(terminal_factor):
    from .msr import msr_reward

    cases = [(10.0, 0.2, 2.0), (10.0, -0.3, 2.0), (-10.0, 0.2, 2.0), (10.0, 0.2, 8.0), (10.0, 0.01, 2.0)]
    for r, r_prev, eta in cases:
        ref = msr_reward(r, r_prev, eta) / r
        mine = terminal_factor(r, r_prev, eta)
        if not _close(mine, ref, 1e-6):
            raise _Wrong(f"at r = {r}, r_prev = {r_prev}, η = {eta}: yours {mine!r}, expected {ref!r}. Hint: "
                         "the factor is what replay stores over the raw reward, msr_reward(r, r_prev, eta) / r")
    x = _reference_x(10.0, 0.2)
    return (f"+10 after 0.2: x = {x:.1f}, f(x) = arctan({x:.1f}·π/4) = {np.arctan(x * np.pi / 4):.4f}; the factor "
            f"is ≈ f(x) (the σ and λ terms are tiny next to 10): close to π/2 = {np.pi / 2:.4f} because x ≫ η")


def _run_04a_2(count_rewrites):
    import gymnasium as gym

    from . import envs  # noqa: F401
    from .msr import msr_reward

    def reference(env_kwargs, episodes, eta):
        env = gym.make("msr_tutorial/UAVSearch-v0", **env_kwargs)
        modified = total = terminal = 0
        for k in range(episodes):
            rewards, term = _random_episode(env, k)
            mask = msr_reward(rewards, np.r_[np.nan, rewards[:-1]], eta, return_mask=True)[1]
            modified, total, terminal = modified + int(mask.sum()), total + len(rewards), terminal + int(
                mask[-1] and term)
        return modified, total, terminal

    found = []
    for kwargs in ({}, {"mu1": 10.0}):
        ref = reference(kwargs, 10, 2.0)
        mine = count_rewrites(kwargs, 10, 2.0)
        if tuple(int(v) for v in mine[:2]) != ref[:2]:
            raise _Wrong(f"env_kwargs={kwargs}: yours (modified, steps) = {tuple(mine[:2])}, expected {ref[:2]}. "
                         "Hint: reset each episode k with env.reset(seed=k) and env.action_space.seed(k), sample "
                         "actions with env.action_space.sample(), and count msr_reward's mask per episode")
        found.append(f"mu1 = {kwargs.get('mu1', 1.0):g}: {ref[0]} of {ref[1]} steps ({ref[0] / ref[1]:.1%}), "
                     f"{ref[2]} terminal steps among them")
    return "random flights, 10 episodes: " + "; ".join(found)


def _run_04a_3(train_five_beams):
    from .config import Config
    from .runs import train

    seeds, episodes = (0,), 5
    table = train_five_beams(seeds, episodes)
    if not isinstance(table, pd.DataFrame) or "raw_return" not in table:
        raise _Wrong("return the record table that train() gives")
    ref = train(Config.for_env("uav", algo="dqn", seeds=seeds, episodes=episodes, env_kwargs={"n_beams": 5}),
                progress=False)
    nine = train(Config.for_env("uav", algo="dqn", seeds=seeds, episodes=episodes), progress=False)
    if len(table) != len(ref):
        raise _Wrong(f"expected {len(ref)} rows (plain DQN, seeds {seeds}, {episodes} episodes); got {len(table)}")
    if np.allclose(table["raw_return"], nine["raw_return"]) and not np.allclose(ref["raw_return"],
                                                                                nine["raw_return"]):
        raise _Wrong("that is the 9-beam radar. Hint: Config.for_env('uav', ..., env_kwargs={'n_beams': 5})")
    if not np.allclose(table["raw_return"], ref["raw_return"]):
        raise _Wrong("the returns differ from plain DQN with 5 beams. Hint: Config.for_env('uav', algo='dqn', "
                     "seeds=seeds, episodes=episodes, env_kwargs={'n_beams': 5}) and train(config)")
    return ("it trains the 5-beam task. Now train 3 seeds for 1500 episodes (a few minutes) and rerun the "
            "ε-bound cells on its agents (save them with train(config, model_dir=...))")


def _run_04b_1(most_different_seed):
    table = _uav_seed_table()
    settings = list(table.index.unique("setting"))
    base, treated = settings
    for metric in ("greedy_E_c", "E_c", "R_a"):
        d = (table[metric][treated] - table[metric][base]).abs()
        ref = int(d.idxmax())
        mine = most_different_seed(table, metric, treated, base)
        if int(mine) != ref:
            raise _Wrong(f"{metric}: yours seed {mine}, expected seed {ref} (|difference| {d.max():.4g}). Hint: "
                         "(table[metric][treated] - table[metric][base]).abs().idxmax()")
    d = table["greedy_E_c"][treated] - table["greedy_E_c"][base]
    seed = int(d.abs().idxmax())
    return (f"short schedule, DQN: seed {seed}, greedy E_c {table['greedy_E_c'][base][seed]:.0f} → "
            f"{table['greedy_E_c'][treated][seed]:.0f}. Plot its two agents' rows of the evals table")


def _run_04b_2(my_sign_flip_p):
    from .metrics import sign_flip_p

    table = _uav_seed_table()
    base, treated = list(table.index.unique("setting"))
    rng = np.random.default_rng(5)
    cases = [(table[m][treated] - table[m][base]).dropna().to_numpy() for m in ("E_c", "greedy_E_c", "R_a")]
    cases += [rng.normal(0.3, 1, n) for n in (1, 3, 6, 10)] + [np.array([1.0, -1.0, 2.0, -2.0])]
    for d in cases:
        mine, ref = my_sign_flip_p(d), sign_flip_p(d)
        if not _close(mine, ref, 1e-9):
            hint = ("count the assignments with |mean| ≥ the observed |mean| (ties count), over all 2^n"
                    if mine < ref else "each of the 2^n sign patterns once: itertools.product([1, -1], repeat=n)")
            raise _Wrong(f"for differences {np.round(d, 3).tolist()}: yours {mine!r}, expected {ref!r}. Hint: {hint}")
    d = cases[0]
    return (f"E_c (short schedule, DQN): {len(d)} seeds → {2 ** len(d)} sign patterns, p = {sign_flip_p(d):.3f}. "
            f"With n seeds the smallest possible p is 2/2^n = {2 / 2 ** len(d):.4f}")


def _run_04b_3(seeds_needed):
    table = _uav_seed_table()
    base, treated = list(table.index.unique("setting"))
    d = (table["E_c"][treated] - table["E_c"][base]).dropna()
    for effect in (0.05 * table["E_c"][base].mean(), 100.0, 1000.0):
        ref = math.ceil((2.8 * d.std(ddof=1) / effect) ** 2)
        mine = seeds_needed(d, effect)
        if int(mine) != ref:
            raise _Wrong(f"effect {effect:.1f}: yours {mine!r}, expected {ref}. Hint: n = ceil((2.8·sd/effect)²) "
                         "with sd the sample standard deviation (ddof=1) of the paired differences")
    effect = 0.05 * table["E_c"][base].mean()
    n = math.ceil((2.8 * d.std(ddof=1) / effect) ** 2)
    return (f"a 5 % speed-up is {effect:.0f} episodes; the paired differences' sd is {d.std(ddof=1):.0f}, "
            f"so about {n} seeds (2.8 = 1.96 + 0.84: a two-sided 5 % test with 80 % power)")


def _confirm_seed_table(algo: str = "dqn") -> pd.DataFrame:
    from . import data_path
    from .analysis import per_seed, read_part

    return per_seed(**read_part(data_path("confirm", algo)))


def _run_05_1(my_holm):
    from .metrics import holm

    rng = np.random.default_rng(7)
    confirm = [4.57763671875e-05, 4.1961669921875e-05, 9.5367431640625e-06]  # H1–H3's p
    cases = [confirm, [0.01, 0.04, 0.03], [0.5], [0.02, 0.02, 0.02, 0.5], [0.3, 0.001, 0.04, 0.04, 0.9]]
    cases += [rng.uniform(0, 0.2, n) for n in (2, 5, 9)]
    for p in cases:
        mine = np.asarray(my_holm(list(p)), dtype=float)
        ref = holm(p)
        if mine.shape != ref.shape:
            raise _Wrong(f"for p = {np.round(p, 4).tolist()}: yours has {mine.size} values, expected {ref.size} "
                         "(one adjusted p per input, in the input's order)")
        if not np.allclose(mine, ref, rtol=1e-9, atol=1e-15):
            hint = ("multiply the k-th smallest p (k = 0, 1, …) by m − k" if np.any(mine < ref - 1e-12) else
                    "take the running maximum along the sorted order (an adjusted p never falls), cap at 1, "
                    "and put each value back at its input's position")
            raise _Wrong(f"for p = {np.round(p, 4).tolist()}: yours {np.round(mine, 4).tolist()}, expected "
                         f"{np.round(ref, 4).tolist()}. Hint: {hint}")
    return (f"H1–H3's p {np.round(confirm, 7).tolist()} → Holm {np.round(holm(confirm), 7).tolist()}: the "
            "smallest is multiplied by 3, the next by 2, the largest by 1 (then made monotone)")


def _run_05_2(chance_faster):
    from .analysis import single_run_chance

    table = _confirm_seed_table()
    base, treated = list(table.index.unique("setting"))
    cases = [(table[m].loc[base], table[m].loc[treated], margin)
             for m in ("E_c", "greedy_E_c_steps") for margin in (0.0, 0.05, 0.1951)]
    b = pd.Series([100.0, 100.0, np.nan, 100.0, np.nan], index=range(5))
    t = pd.Series([70.0, np.nan, 90.0, 95.0, np.nan], index=range(5))
    cases += [(b, t, 0.2), (b, t, 0.0), (b.iloc[::-1], t, 0.1)]  # NaN rules; seeds paired by index, not position
    for b, t, margin in cases:
        mine, ref = chance_faster(b, t, margin), single_run_chance(b, t, margin)[0]
        if not _close(mine, ref, 1e-9):
            hint = ("a censored (NaN) MSR agent was not faster; a censored baseline beside a converged MSR agent "
                    "was; a pair of two censored agents was not" if (b.isna() | t.isna()).any() else
                    "faster by at least the margin: 1 − treated / base ≥ margin, per seed, paired by seed "
                    "(base.align(treated, join='inner'))")
            raise _Wrong(f"margin {margin}: yours {mine!r}, expected {ref!r}. Hint: {hint}")
    chance = single_run_chance(table["E_c"].loc[base], table["E_c"].loc[treated], 0.1951)[0]
    at_all = single_run_chance(table["E_c"].loc[base], table["E_c"].loc[treated], 0.0)[0]
    return (f"confirmation, DQN, training E_c: faster at all on {at_all:.0%} of the 20 seeds, faster by the "
            f"paper's 19.5 % on {chance:.0%}")


def _run_05_3(power_at):
    from .metrics import sign_flip_p

    def reference(d, n, draws, seed=12345):
        rng = np.random.default_rng(seed)
        return float(np.mean([sign_flip_p(rng.choice(d, n, replace=False)) < 0.05 for _ in range(draws)]))

    same = np.full(12, 3.0)  # every seed later by the same amount: only the test's floor decides
    for n, expected in ((5, 0.0), (6, 1.0)):
        mine = power_at(same, n, 50, np.random.default_rng(0))
        if not _close(mine, expected, 1e-9):
            raise _Wrong(f"12 equal positive differences, n = {n}: yours {mine!r}, expected {expected} "
                         f"(the smallest two-sided p with {n} seeds is 2/2^{n} = {2 / 2 ** n:.4f}). Hint: the "
                         "share of draws whose exact sign-flip p is below 0.05 (msr_tutorial.metrics.sign_flip_p)")
    table = _confirm_seed_table()
    base, treated = list(table.index.unique("setting"))
    d = (table["greedy_E_c_steps"].loc[treated] - table["greedy_E_c_steps"].loc[base]).dropna().to_numpy()
    noise = np.random.default_rng(3).normal(0.2, 1.0, 20)
    for diffs, n in ((d, 6), (d, 10), (noise, 8)):
        mine = power_at(diffs, n, 400, np.random.default_rng(1))
        ref = reference(diffs, n, 2000)
        if not (np.isfinite(mine) and abs(mine - ref) <= 0.1):
            raise _Wrong(f"n = {n}: yours {mine!r}, expected about {ref:.2f} (±0.1: it is random). Hint: draw n of "
                         "the differences without replacement (rng.choice(d, n, replace=False)) `draws` times")
    return (f"the confirmation's DQN greedy-E_c delays (20 seeds): a paired test on 6 of them finds the delay in "
            f"about {reference(d, 6, 2000):.0%} of draws, on 10 in about {reference(d, 10, 2000):.0%}")


# ----------------------------------------------------------------------------------------------
# The catalogue. Stubs and solutions are notebook cell sources (≤ 88 characters a line).

def _ex(id, title, minutes, level, call, question, stub, solution, run):
    return Exercise(id, title, minutes, level, question.strip("\n"), stub.strip("\n"), solution.strip("\n"),
                    run, call)


_ALL = [
    _ex("00.1", "the crash's x", 5, 1, "saltation_x", """
In the maze walk above, the crash's reward falls from −0.064 to −1. Write `saltation_x`, the
x = ρ + λ of eq. 8–10 (σ = 1e-8), without calling `msr_reward`. Which η would leave the crash
unmodified? Try `msr_reward` on the walk with η = 10, 20 and 50.
""", '''
def saltation_x(r_t, r_prev, sigma=1e-8):
    """x = ρ + λ (eq. 8–10): ρ = (r'_t − r'_prev) / min(|r'_t|, |r'_prev|), r' = r + σ;
    λ = sgn(r_t − r_prev)."""
    raise NotImplementedError("write saltation_x")
''', '''
def saltation_x(r_t, r_prev, sigma=1e-8):
    """x = ρ + λ (eq. 8–10): ρ = (r'_t − r'_prev) / min(|r'_t|, |r'_prev|), r' = r + σ;
    λ = sgn(r_t − r_prev)."""
    rp_t, rp_prev = r_t + sigma, r_prev + sigma
    rho = (rp_t - rp_prev) / min(abs(rp_t), abs(rp_prev))
    return rho + np.sign(r_t - r_prev)
''', _run_00_1),
    _ex("00.2", "a fresh r_prev each episode", 10, 2, "stored_rewards", """
Why does the first step of each episode pass unchanged? Write `stored_rewards`: what MSR
stores for several episodes played one after another (each an array of raw rewards), with
r_prev reset at each episode's start as `MSRTransform` does. The check also shows what would
be stored if r_prev carried over from the previous episode.
""", '''
def stored_rewards(episodes, eta):
    """A list of arrays: MSR's stored reward for every step of every episode."""
    raise NotImplementedError("write stored_rewards")
''', '''
def stored_rewards(episodes, eta):
    """A list of arrays: MSR's stored reward for every step of every episode."""
    return [msr_reward(r, np.r_[np.nan, r[:-1]], eta) for r in episodes]
''', _run_00_2),
    _ex("00.3", "modified transitions per η", 10, 2, "modified_per_eta", """
Train with `eta=(0.5, 2.0, 8.0)` in one config (copy the live cell above) and count how many
transitions each η modifies. Write `modified_per_eta(table)`: a Series indexed by η with the
total `msr_modified` of that η's agents. The check runs it on the committed η sweep.
""", '''
def modified_per_eta(table):
    """Total msr_modified per η over the MSR agents of a record table (a Series)."""
    raise NotImplementedError("write modified_per_eta")
''', '''
def modified_per_eta(table):
    """Total msr_modified per η over the MSR agents of a record table (a Series)."""
    return table[table["msr"]].groupby("eta")["msr_modified"].sum()
''', _run_00_3),
    _ex("01.1", "just past the threshold", 10, 2, "rho_and_x", """
In the noisy episode, step 20 counts as a negative saltation although its reward only falls
from −0.0071 to −0.0143 (−0.1·1/14 to −0.1·2/14). Write `rho_and_x` (σ = 1e-8) and apply it to
that step: why is it just past the threshold? And why is bumping into the outer wall (the
agent stays where it is) never a saltation?
""", '''
def rho_and_x(r_t, r_prev, sigma=1e-8):
    """(ρ, x) of eq. 8–10 for one step."""
    raise NotImplementedError("write rho_and_x")
''', '''
def rho_and_x(r_t, r_prev, sigma=1e-8):
    """(ρ, x) of eq. 8–10 for one step."""
    rp_t, rp_prev = r_t + sigma, r_prev + sigma
    rho = (rp_t - rp_prev) / min(abs(rp_t), abs(rp_prev))
    return rho, rho + np.sign(r_t - r_prev)

print(rho_and_x(-0.2 / 14, -0.1 / 14))
''', _run_01_1),
    _ex("01.2", "a stricter threshold", 5, 1, "paired_ec_difference", """
Recompute E_c with a 90 % threshold. Write `paired_ec_difference(records, threshold)`: the
mean over seeds of E_c(DQN + MSR (η=2)) − E_c(DQN), over the seeds where both converged
(`convergence_by_group(records, threshold=...)`). Does the conclusion change from 80 % to 90 %?
""", '''
from msr_tutorial.metrics import convergence_by_group

def paired_ec_difference(records, threshold):
    """Mean E_c(DQN + MSR (η=2)) − E_c(DQN) over the seeds where both converged."""
    raise NotImplementedError("write paired_ec_difference")
''', '''
from msr_tutorial.metrics import convergence_by_group

def paired_ec_difference(records, threshold):
    """Mean E_c(DQN + MSR (η=2)) − E_c(DQN) over the seeds where both converged."""
    ec = convergence_by_group(records, threshold=threshold)
    return (ec["DQN + MSR (η=2)"] - ec["DQN"]).dropna().mean()  # Series pair by seed
''', _run_01_2),
    _ex("01.3", "break the pairs", 15, 3, "shuffled_ci", """
The paired difference uses common random numbers: the two agents of a seed share their random
numbers. Write `shuffled_ci(base, msr, rng)`: shuffle `msr`'s values over the seeds
(`rng.permutation`), then return the 95 % CI of mean(base − msr) from `paired_ci(msr, base)`.
What happens to the width of the interval, and why?
""", '''
import pandas as pd
from msr_tutorial.metrics import paired_ci

def shuffled_ci(base, msr, rng):
    """paired_ci after shuffling msr's per-seed values (a Series by seed)."""
    raise NotImplementedError("write shuffled_ci")
''', '''
import pandas as pd
from msr_tutorial.metrics import paired_ci

def shuffled_ci(base, msr, rng):
    """paired_ci after shuffling msr's per-seed values (a Series by seed)."""
    shuffled = pd.Series(msr.to_numpy()[rng.permutation(len(msr))], index=msr.index)
    return paired_ci(shuffled, base)
''', _run_01_3),
    _ex("02.1", "write msr_reward yourself", 20, 3, "my_msr_reward", """
Fill in the stub from Algorithm 1 (scalars are enough). The check compares it with the core
on many random cases and prints a hint at the first mismatch.
""", '''
import math

def my_msr_reward(r_t: float, r_prev: float, eta: float, sigma: float = 1e-8):
    """Algorithm 1: r' = r + σ; ρ = (r'_t − r'_prev)/min(|r'_t|, |r'_prev|);
    λ = sgn(r_t − r_prev); x = ρ + λ; if x > η or x < −η:
    r' + (arctan(x·π/2/η) − λ)·|r'|, else r_t. A NaN r_prev means the first step
    of an episode (nothing to compare with)."""
    raise NotImplementedError("your turn: write Algorithm 1 here")
''', '''
import math

def my_msr_reward(r_t: float, r_prev: float, eta: float, sigma: float = 1e-8):
    """Algorithm 1: r' = r + σ; ρ = (r'_t − r'_prev)/min(|r'_t|, |r'_prev|);
    λ = sgn(r_t − r_prev); x = ρ + λ; if x > η or x < −η:
    r' + (arctan(x·π/2/η) − λ)·|r'|, else r_t. A NaN r_prev means the first step
    of an episode (nothing to compare with)."""
    if math.isnan(r_prev):
        return r_t
    rp_t, rp_prev = r_t + sigma, r_prev + sigma
    lam = float(np.sign(r_t - r_prev))
    den = min(abs(rp_t), abs(rp_prev))
    rho = (rp_t - rp_prev) / den if den > 0 else math.copysign(math.inf, rp_t - rp_prev)
    x = rho + lam
    if x > eta or x < -eta:
        return rp_t + (math.atan(x * math.pi / 2 / eta) - lam) * abs(rp_t)
    return r_t
''', _run_02_1),
    _ex("02.2", "which η leaves the goal alone?", 5, 1, "eta_leaving_unmodified", """
Which η would leave the maze's goal reward unmodified? Write `eta_leaving_unmodified(rewards)`:
the smallest η at which MSR modifies no step of an episode (σ = 1e-8). Apply it to the greedy
episode of the sequence explorer (`sequences["maze, greedy"]`).
""", '''
def eta_leaving_unmodified(rewards):
    """The smallest η at which MSR modifies no step of this episode."""
    raise NotImplementedError("write eta_leaving_unmodified")
''', '''
def eta_leaving_unmodified(rewards):
    """The smallest η at which MSR modifies no step of this episode."""
    r = np.asarray(rewards) + 1e-8  # r' = r + σ
    rho = (r[1:] - r[:-1]) / np.minimum(np.abs(r[1:]), np.abs(r[:-1]))
    x = rho + np.sign(np.diff(rewards))
    return np.abs(x).max()  # MSR acts where |x| > η
''', _run_02_2),
    _ex("02.3", "η = 16", 20, 3, "sweep_16", """
Add η = 16 to the sweep. Write `sweep_16(seeds, episodes)`: DQN without MSR and with η = 8 and
η = 16, trained in one batch, returning the record table. Then run it for 10 seeds and 600
episodes (about a minute) and compare the curves with `plot_curves`. Where should η = 16's
curve lie if MSR acted only through the goal and crash rewards?
""", '''
from msr_tutorial import Config, train

def sweep_16(seeds, episodes):
    """Record table of DQN without MSR and with η = 8 and 16 on the maze."""
    raise NotImplementedError("write sweep_16")
''', '''
from msr_tutorial import Config, train

def sweep_16(seeds, episodes):
    """Record table of DQN without MSR and with η = 8 and 16 on the maze."""
    config = Config(env="maze", algo="dqn", seeds=tuple(seeds), episodes=episodes,
                    msr=True, eta=(8.0, 16.0), baseline=True)
    return train(config, progress=False)
''', _run_02_3),
    _ex("03.1", "which steps does η = 5 rewrite?", 5, 1, "rewritten_steps", """
Write `rewritten_steps(rewards, eta)`: the step numbers (from 1) of an episode's rewards that
MSR rewrites. On the made-up tail `[0.05, 0.6, -0.3, 10.2, 0.1, 100.0]` with η = 5: why is the
0.05 → 0.6 step among them, although its change is tiny next to the +100?
""", '''
def rewritten_steps(rewards, eta):
    """Step numbers (1-based) that MSR rewrites in one episode."""
    raise NotImplementedError("write rewritten_steps")
''', '''
def rewritten_steps(rewards, eta):
    """Step numbers (1-based) that MSR rewrites in one episode."""
    rewards = np.asarray(rewards, dtype=float)
    prev = np.r_[np.nan, rewards[:-1]]
    _, changed = msr_reward(rewards, prev, eta, return_mask=True)
    return np.flatnonzero(changed) + 1
''', _run_03_1),
    _ex("03.2", "an absolute threshold", 15, 2, "absolute_mask", """
Count, in the greedy landing above, how many rewritten steps are *not* leg contacts or ends.
Then write `absolute_mask(rewards, c)`: the steps a version of MSR with an absolute threshold,
|r_t − r_{t−1}| > c, would rewrite (the first step never). The check compares both rules on a
random LunarLander episode.
""", '''
def absolute_mask(rewards, c):
    """Boolean mask: |r_t − r_{t−1}| > c; False at the first step."""
    raise NotImplementedError("write absolute_mask")
''', '''
def absolute_mask(rewards, c):
    """Boolean mask: |r_t − r_{t−1}| > c; False at the first step."""
    return np.r_[False, np.abs(np.diff(rewards)) > c]
''', _run_03_2),
    _ex("03.3", "η = 1 rewrites almost everything", 10, 2, "modified_share", """
Write `modified_share(table)`: per η, the share of all stored transitions MSR rewrote (sum of
`msr_modified` over sum of `steps`, MSR agents only). Use it on the live cell's table with
η = 1 and η = 20 added; the check runs it on the committed study. Why does η = 1 rewrite
almost every step?
""", '''
def modified_share(table):
    """Share of stored transitions MSR rewrote, per η (a Series)."""
    raise NotImplementedError("write modified_share")
''', '''
def modified_share(table):
    """Share of stored transitions MSR rewrote, per η (a Series)."""
    msr = table[table["msr"]].groupby("eta")
    return msr["msr_modified"].sum() / msr["steps"].sum()
''', _run_03_3),
    _ex("03.4", "paired by seed", 10, 2, "paired_differences", """
Write `paired_differences(per_seed, metric, treated, base)`: the per-seed differences
treated − base of one metric of a per-seed table (indexed by setting and seed, as
`lunar_per_seed` gives). The check applies it to the committed study's last-100 mean return
and adds the sign-flip p-value: is it significant?
""", '''
def paired_differences(per_seed, metric, treated, base):
    """treated − base per seed for one metric (a Series indexed by seed)."""
    raise NotImplementedError("write paired_differences")
''', '''
def paired_differences(per_seed, metric, treated, base):
    """treated − base per seed for one metric (a Series indexed by seed)."""
    return per_seed[metric][treated] - per_seed[metric][base]
''', _run_03_4),
    _ex("04a.1", "why π/2?", 5, 1, "terminal_factor", """
Why is the MSR factor on the terminal rewards so close to π/2? Write
`terminal_factor(r, r_prev, eta)`: the stored reward over the raw one, r*/r. Compute
x = ρ + λ for a +10 after a step reward of 0.2 and evaluate f(x) (notebook 02 has the formula).
""", '''
def terminal_factor(r, r_prev, eta):
    """r* / r: how much MSR scales a reward r that follows r_prev."""
    raise NotImplementedError("write terminal_factor")
''', '''
def terminal_factor(r, r_prev, eta):
    """r* / r: how much MSR scales a reward r that follows r_prev."""
    return msr_reward(r, r_prev, eta) / r
''', _run_04a_1),
    _ex("04a.2", "bigger step rewards", 15, 2, "count_rewrites", """
Change `mu1` so the step rewards are 10× larger (`env_kwargs={"mu1": 10}`) and count which steps
MSR now rewrites. Write `count_rewrites(env_kwargs, episodes, eta)`: fly `episodes` UAV episodes
with random actions (episode k: `env.reset(seed=k)`, `env.action_space.seed(k)`, actions from
`env.action_space.sample()`) and return (modified steps, all steps). Is r_a still a saltation?
""", '''
import gymnasium as gym

def count_rewrites(env_kwargs, episodes, eta):
    """(steps MSR rewrites, all steps) over random-action UAV episodes."""
    raise NotImplementedError("write count_rewrites")
''', '''
import gymnasium as gym

def count_rewrites(env_kwargs, episodes, eta):
    """(steps MSR rewrites, all steps) over random-action UAV episodes."""
    env = gym.make("msr_tutorial/UAVSearch-v0", **env_kwargs)
    modified = total = 0
    for k in range(episodes):
        env.reset(seed=k)
        env.action_space.seed(k)
        rewards, done = [], False
        while not done:
            _, r, terminated, truncated, _ = env.step(env.action_space.sample())
            rewards.append(r)
            done = terminated or truncated
        r = np.array(rewards)
        mask = msr_reward(r, np.r_[np.nan, r[:-1]], eta, return_mask=True)[1]
        modified, total = modified + int(mask.sum()), total + len(r)
    return modified, total
''', _run_04a_2),
    _ex("04a.3", "five beams", 25, 3, "train_five_beams", """
Under which ε would the final agents *still* reach 80 % if the radar had only 5 beams? Write
`train_five_beams(seeds, episodes)`: plain DQN on the UAV task with `n_beams=5`, returning the
record table (the check compares a 5-episode run with the reference). Then train 3 seeds for
1500 episodes, save the models, and rerun the ε-bound cells on them.
""", '''
from msr_tutorial import Config, train

def train_five_beams(seeds, episodes):
    """Record table of plain DQN on the UAV task with a 5-beam radar."""
    raise NotImplementedError("write train_five_beams")
''', '''
from msr_tutorial import Config, train

def train_five_beams(seeds, episodes):
    """Record table of plain DQN on the UAV task with a 5-beam radar."""
    config = Config.for_env("uav", algo="dqn", seeds=tuple(seeds), episodes=episodes,
                            env_kwargs={"n_beams": 5})
    return train(config, progress=False)
''', _run_04a_3),
    _ex("04b.1", "the most different seed", 10, 2, "most_different_seed", """
Write `most_different_seed(per_seed, metric, treated, base)`: the seed on which `treated`
differs most from `base` in `metric`. Apply it to `seed_tables[("short", "dqn")]` and
greedy E_c, and plot both agents' greedy evaluations (`plot_eval_curves` on the two agents'
rows). Is the difference a late start or a slower climb?
""", '''
def most_different_seed(per_seed, metric, treated, base):
    """The seed with the largest |treated − base| in one metric."""
    raise NotImplementedError("write most_different_seed")
''', '''
def most_different_seed(per_seed, metric, treated, base):
    """The seed with the largest |treated − base| in one metric."""
    return (per_seed[metric][treated] - per_seed[metric][base]).abs().idxmax()
''', _run_04b_1),
    _ex("04b.2", "the sign-flip test by hand", 15, 3, "my_sign_flip_p", """
The paired test treats the ten seeds as ten independent pairs. Write `my_sign_flip_p(d)`: the
exact two-sided sign-flip p-value of mean(d) = 0, the share of all 2^n sign patterns of the
differences whose |mean| is at least the observed one. Check it against the core on the
per-seed E_c differences of `seed_tables[("short", "dqn")]`.
""", '''
import itertools

def my_sign_flip_p(d):
    """Exact two-sided sign-flip p-value of mean(d) = 0 (d: paired differences)."""
    raise NotImplementedError("write my_sign_flip_p")
''', '''
import itertools

def my_sign_flip_p(d):
    """Exact two-sided sign-flip p-value of mean(d) = 0 (d: paired differences)."""
    d = np.asarray(d, dtype=float)
    observed = abs(d.mean())
    signs = itertools.product([1, -1], repeat=len(d))  # all 2^n sign patterns
    means = np.array([abs(np.dot(s, d)) / len(d) for s in signs])
    return np.mean(means >= observed - 1e-12 * max(1.0, observed))  # ties count
''', _run_04b_2),
    _ex("04b.3", "how many seeds?", 10, 2, "seeds_needed", """
How many seeds would you need to detect a 5 % E_c speed-up with the short schedule's spread?
Write `seeds_needed(differences, effect)` with the rule n ≈ (2.8·sd / effect)², sd the standard
deviation of the paired differences, rounded up.
""", '''
import math

def seeds_needed(differences, effect):
    """Seeds for a paired test to detect `effect` (n ≈ (2.8·sd/effect)², rounded up)."""
    raise NotImplementedError("write seeds_needed")
''', '''
import math

def seeds_needed(differences, effect):
    """Seeds for a paired test to detect `effect` (n ≈ (2.8·sd/effect)², rounded up)."""
    return math.ceil((2.8 * np.std(differences, ddof=1) / effect) ** 2)
''', _run_04b_3),
    _ex("05.1", "Holm by hand", 10, 2, "my_holm", """
The confirmation tests three hypotheses at once, so it adjusts their p-values with Holm's
method. Write `my_holm(p)`: sort the m p-values, multiply the k-th smallest (k = 0, 1, …) by
m − k, make the sequence non-decreasing (running maximum), cap at 1, and return the adjusted
values in the input's order. Why is the smallest p multiplied by 3 and not the largest?
""", '''
def my_holm(p):
    """Holm-adjusted p-values, in the order of `p`."""
    raise NotImplementedError("write my_holm")
''', '''
def my_holm(p):
    """Holm-adjusted p-values, in the order of `p`."""
    p = np.asarray(p, dtype=float)
    order = np.argsort(p)
    m = len(p)
    stepped = np.maximum.accumulate((m - np.arange(m)) * p[order])
    out = np.empty(m)
    out[order] = np.minimum(1.0, stepped)
    return out
''', _run_05_1),
    _ex("05.2", "one run's lottery ticket", 10, 1, "chance_faster", """
Write `chance_faster(base, treated, margin)`: the share of seeds on which the MSR agent
converged faster than its baseline by at least `margin` (1 − treated / base ≥ margin), with
`base` and `treated` a convergence metric per seed (Series indexed by seed; NaN: never
converged). A censored MSR agent was not faster; a censored baseline beside a converged MSR
agent was. The check runs it on the confirmation's DQN agents. Compare margin 0 with 0.195.
""", '''
def chance_faster(base, treated, margin):
    """Share of the seeds both have on which 1 − treated / base ≥ margin."""
    raise NotImplementedError("write chance_faster")
''', '''
def chance_faster(base, treated, margin):
    """Share of the seeds both have on which 1 − treated / base ≥ margin."""
    b, t = base.align(treated, join="inner")  # paired by seed
    faster = [(not np.isnan(y)) and (np.isnan(x) or 1 - y / x >= margin)
              for x, y in zip(b, t)]
    return float(np.mean(faster))
''', _run_05_2),
    _ex("05.3", "power by simulation", 20, 3, "power_at", """
How often would a lab with only `n` seeds have found the delay the confirmation found? Write
`power_at(differences, n, draws, rng)`: draw `n` of the per-seed differences without
replacement, `draws` times, and return the share of draws whose exact sign-flip p
(`msr_tutorial.metrics.sign_flip_p`) is below 0.05. Try n = 4, 5, 6, 8, 10 on the DQN greedy-E_c
differences of the confirmation. What happens at n ≤ 5, whatever the effect?
""", '''
from msr_tutorial.metrics import sign_flip_p

def power_at(differences, n, draws, rng):
    """Share of `draws` random n-seed subsets with a sign-flip p < 0.05."""
    raise NotImplementedError("write power_at")
''', '''
from msr_tutorial.metrics import sign_flip_p

def power_at(differences, n, draws, rng):
    """Share of `draws` random n-seed subsets with a sign-flip p < 0.05."""
    d = np.asarray(differences, dtype=float)
    found = [sign_flip_p(rng.choice(d, n, replace=False)) < 0.05 for _ in range(draws)]
    return float(np.mean(found))
''', _run_05_3),
]
EXERCISES: dict[str, Exercise] = {ex.id: ex for ex in _ALL}

# ----------------------------------------------------------------------------------------------
# Notebook cells: the exercises section of a notebook and the solutions notebooks.

INTRO = """## Exercises

Each exercise has a stub cell (it raises `NotImplementedError` until you fill it in) and a
check cell that runs your answer on its own inputs and says what is wrong, with a hint, or what
the right answer shows. Time and difficulty are in each heading; the solved versions are in
`notebooks/solutions/{name}`."""
SETUP = """import numpy as np
from msr_tutorial import msr_reward
from msr_tutorial.exercises import check"""
TAG = "exercise"


def _cell(kind: str, source: str, meta: dict) -> dict:
    lines = source.split("\n")
    cell = {"cell_type": kind, "id": uuid.uuid5(uuid.NAMESPACE_URL, json.dumps(meta) + source).hex[:8],
            "metadata": {TAG: meta, "tags": [TAG]},  # sorted, as Jupyter saves it
            "source": [line + "\n" for line in lines[:-1]] + [lines[-1]]}
    if kind == "code":
        cell.update(execution_count=None, outputs=[])
    return cell


def _prefix(notebook: str | Path) -> str:
    return Path(notebook).name.split("_")[0]


def notebook_exercises(notebook: str | Path) -> list[Exercise]:
    prefix = _prefix(notebook)
    return [ex for ex in _ALL if ex.id.split(".")[0] == prefix]


def notebook_cells(notebook: str | Path, solved: bool = False) -> list[dict]:
    """The exercises section of a notebook: intro, setup, and per exercise its question, the stub
    (or, `solved`, the solution) and the check."""
    name = Path(notebook).stem + "_solutions.ipynb"
    cells = [_cell("markdown", INTRO.format(name=name), {"part": "intro"}),
             _cell("code", SETUP, {"part": "setup"})]
    for ex in notebook_exercises(notebook):
        meta = {"id": ex.id, "minutes": ex.minutes, "level": ex.level}
        cells.append(_cell("markdown", f"{ex.heading}\n\n{ex.question}", {**meta, "part": "question"}))
        cells.append(_cell("code", ex.solution if solved else ex.stub, {**meta, "part": "answer"}))
        checked = f'check("{ex.id}", {ex.call})'
        cells.append(_cell("code", f"assert {checked}" if solved else checked, {**meta, "part": "check"}))
    return cells


def _reuse(old_cells: list[dict], new_cells: list[dict]) -> list[dict]:
    """`new_cells`, each replaced by the old cell of the same id and source (which keeps its
    outputs, and its metadata as Jupyter saved it)."""
    old = {c["id"]: c for c in old_cells}
    return [old[c["id"]] if c["id"] in old and "".join(old[c["id"]]["source"]) == "".join(c["source"]) else c
            for c in new_cells]


def with_exercises(nb: dict, notebook: str | Path) -> dict:
    """`nb` with its exercise cells (those tagged "exercise") replaced by today's, at the end; a
    cell whose source did not change keeps its outputs."""
    tagged = [c for c in nb["cells"] if TAG in c.get("metadata", {}).get("tags", [])]
    keep = [c for c in nb["cells"] if TAG not in c.get("metadata", {}).get("tags", [])]
    return {**nb, "cells": keep + _reuse(tagged, notebook_cells(notebook))}


def solutions_notebook(nb: dict, notebook: str | Path) -> dict:
    """The solutions notebook of `notebook`: its title, then the solved exercises (self-contained:
    every check builds its own inputs)."""
    title = "".join(nb["cells"][0]["source"]).split("\n")[0].lstrip("# ")
    head = _cell("markdown", f"# Solutions · {title}\n\nThe exercises of [`{Path(notebook).name}`](../"
                             f"{Path(notebook).name}), solved; each check cell asserts its answer.",
                 {"part": "title"})
    return {**nb, "cells": [head] + notebook_cells(notebook, solved=True)}


def _dump(nb: dict, path: Path) -> None:
    path.write_text(json.dumps(nb, indent=1, ensure_ascii=False) + "\n")


def write(notebooks: list[Path]) -> None:
    """Write the exercise cells into `notebooks` and their solutions notebooks into notebooks/solutions/."""
    for path in notebooks:
        nb = json.loads(path.read_text())
        if not notebook_exercises(path):
            continue
        _dump(with_exercises(nb, path), path)
        out = path.parent / "solutions" / (path.stem + "_solutions.ipynb")
        out.parent.mkdir(exist_ok=True)
        new = solutions_notebook(nb, path)
        if out.exists():  # keep the executed outputs of unchanged cells
            new["cells"] = _reuse(json.loads(out.read_text())["cells"], new["cells"])
        _dump(new, out)


if __name__ == "__main__":
    paths = [Path(p) for p in sys.argv[1:]] or sorted(Path("notebooks").glob("[0-9]*.ipynb"))
    write(paths)
