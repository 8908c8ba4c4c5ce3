"""The exercises of notebook 00_start_here: for each, its solution (the code between the
"# solution" markers is the solution cell; the stub is generated from it: each function's
body after its docstring becomes `raise NotImplementedError`) and its check, registered with
its question by `@exercise`."""

import numpy as np

from ..msr import msr_reward  # noqa: F401  (the setup cell's names, which the solutions use)
from ..msr import msr_episode
from ..msr import saltation_x as core_x
from ._base import Wrong, as_series, close, exercise
from ._inputs import CRASH_WALK, maze_sweep, maze_walk, random_pairs


# ------------------------------------------------------------------------------------------------
# solution 00.1
def saltation_x(r_t, r_prev, sigma=1e-8):
    """x = ρ + λ (eq. 8–10): ρ = (r'_t − r'_prev) / min(|r'_t|, |r'_prev|), r' = r + σ;
    λ = sgn(r_t − r_prev)."""
    rp_t, rp_prev = r_t + sigma, r_prev + sigma
    rho = (rp_t - rp_prev) / min(abs(rp_t), abs(rp_prev))
    return rho + np.sign(r_t - r_prev)
# end solution 00.1


@exercise("00.1", "the crash's x", minutes=5, level=1, question="""
In the maze walk above, the crash's reward falls from −0.064 to −1. Write `saltation_x`, the
x = ρ + λ of eq. 8–10 (σ = 1e-8), without calling `msr_reward`. Which η would leave the crash
unmodified? Try `msr_reward` on the walk with η = 10, 20 and 50.
""")
def check_00_1(saltation_x):
    crash = maze_walk(CRASH_WALK)
    cases = [(crash[-1], crash[-2]), (10.0, 1.0), (1.0, 10.0), (0.3, 0.5), (1.0, 1.0)]
    cases = [(float(a), float(b)) for a, b in cases + [tuple(p) for p in random_pairs(300, 1)]]
    for r_t, r_prev in cases:
        mine, ref = saltation_x(r_t, r_prev), core_x(r_t, r_prev)
        if not close(mine, ref, 1e-7):
            lam = float(np.sign(r_t - r_prev))
            if close(mine, ref - lam, 1e-6):
                hint = "you left out λ: x = ρ + λ, with λ = sgn(r_t − r_prev)"
            elif close(mine, -ref, 1e-6):
                hint = "the sign is flipped: ρ's numerator is r'_t − r'_prev"
            else:
                hint = ("ρ divides by the smaller magnitude, min(|r'_t|, |r'_prev|), with r' = r + σ "
                        "in the numerator and the denominator")
            raise Wrong(f"at r_t={r_t!r}, r_prev={r_prev!r}: yours {mine!r}, expected {ref!r}. Hint: {hint}")
    x = core_x(crash[-1], crash[-2])
    keep = [eta for eta in (10, 20, 50) if abs(x) <= eta]
    return (f"all {len(cases)} cases match. The crash has x = {x:.2f}; MSR acts where x > η or x < −η, "
            f"so every η ≥ {abs(x):.2f} leaves it unmodified (of 10, 20, 50: {', '.join(map(str, keep))})")


# ------------------------------------------------------------------------------------------------
# solution 00.2
def stored_rewards(episodes, eta):
    """A list of arrays: MSR's stored reward for every step of every episode."""
    return [msr_reward(r, np.r_[np.nan, r[:-1]], eta) for r in episodes]
# end solution 00.2


@exercise("00.2", "a fresh r_prev each episode", minutes=10, level=2, question="""
Why does the first step of each episode pass unchanged? Write `stored_rewards`: what MSR
stores for several episodes played one after another (each an array of raw rewards), with
r_prev reset at each episode's start as `MSRTransform` does. The check also shows what would
be stored if r_prev carried over from the previous episode.
""")
def check_00_2(stored_rewards):

    episodes = [maze_walk(CRASH_WALK), maze_walk((1, 1, 3, 3, 1, 3, 3, 1)), maze_walk((3, 1, 3, 1, 1, 1))]
    eta = 2.0
    mine = stored_rewards(episodes, eta)
    if len(mine) != len(episodes):
        raise Wrong(f"expected one array per episode ({len(episodes)}), got {len(mine)}")
    ref = [msr_episode(e, eta) for e in episodes]
    flat = np.concatenate(episodes)
    carried = msr_episode(flat, eta)  # r_prev carried over the episodes' boundaries
    for k, (m, r) in enumerate(zip(mine, ref)):
        m = np.asarray(m, dtype=float)
        if m.shape != r.shape:
            raise Wrong(f"episode {k + 1}: expected {r.size} stored rewards, got shape {m.shape}")
        if not np.allclose(m, r, rtol=1e-9, atol=1e-12):
            start = sum(len(e) for e in episodes[:k])
            if np.allclose(m, carried[start:start + len(r)], rtol=1e-9, atol=1e-12):
                hint = ("r_prev carried over from the previous episode; give the first step of each episode "
                        "r_prev = NaN (no previous reward), as `np.r_[np.nan, rewards[:-1]]` does")
            else:
                hint = "use msr_reward(rewards, r_prev, eta) per episode, with r_prev = np.r_[np.nan, rewards[:-1]]"
            raise Wrong(f"episode {k + 1} differs: yours {np.round(m, 4)}, expected {np.round(r, 4)}. Hint: {hint}")
    start = len(episodes[0])
    return (f"all {len(episodes)} episodes match. Carried over, the first step of episode 2 "
            f"({flat[start]:+.4f}, after the crash's {flat[start - 1]:+.0f}) would be stored as "
            f"{carried[start]:+.4f}: a 'positive saltation' that no action caused, only the reset")


# ------------------------------------------------------------------------------------------------
# solution 00.3
def modified_per_eta(table):
    """Total msr_modified per η over the MSR agents of a record table (a Series)."""
    return table[table["msr"]].groupby("eta")["msr_modified"].sum()
# end solution 00.3


@exercise("00.3", "modified transitions per η", minutes=10, level=2, question="""
Train with `eta=(0.5, 2.0, 8.0)` in one config (copy the live cell above) and count how many
transitions each η modifies. Write `modified_per_eta(table)`: a Series indexed by η with the
total `msr_modified` of that η's agents. The check runs it on the committed η sweep.
""")
def check_00_3(modified_per_eta):
    sweep = maze_sweep()
    mine = as_series(modified_per_eta(sweep), "modified_per_eta")
    msr = sweep[sweep["msr"]]
    ref = msr.groupby("eta")["msr_modified"].sum()
    if mine.index.hasnans or len(mine) != len(ref):
        raise Wrong(f"expected one value per η ({list(ref.index)}), got index {list(mine.index)}. Hint: keep "
                    "only the MSR agents (`table[table['msr']]`): the baseline's rows have no η")
    mine = mine.sort_index()
    if not np.allclose(mine.index.to_numpy(float), ref.index.to_numpy(float)) or \
            not np.allclose(mine.to_numpy(float), ref.to_numpy(float)):
        raise Wrong(f"yours {mine.to_dict()}, expected {ref.to_dict()}. Hint: group the MSR agents' rows by "
                    "'eta' and sum 'msr_modified'")
    share = ref / msr.groupby("eta")["steps"].sum()
    lines = ", ".join(f"η = {e:g}: {share[e]:.1%}" for e in ref.index)
    return f"on the committed η sweep (10 seeds × 600 episodes) MSR rewrote these shares of all stored steps: {lines}"
