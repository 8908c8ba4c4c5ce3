"""The exercises of notebook 01_maze_msr_idea: for each, its solution (the code between the
"# solution" markers is the solution cell; the stub is generated from it: each function's
body after its docstring becomes `raise NotImplementedError`) and its check, registered with
its question by `@exercise`."""

import numpy as np

from ..msr import msr_reward  # noqa: F401  (the setup cell's names, which the solutions use)
from ..msr import saltation_x as core_x
from ._base import Wrong, close, exercise
from ._inputs import maze_sweep, random_pairs


# ------------------------------------------------------------------------------------------------
# solution 01.1
def rho_and_x(r_t, r_prev, sigma=1e-8):
    """(ρ, x) of eq. 8–10 for one step."""
    rp_t, rp_prev = r_t + sigma, r_prev + sigma
    rho = (rp_t - rp_prev) / min(abs(rp_t), abs(rp_prev))
    return rho, rho + np.sign(r_t - r_prev)
# end solution 01.1


@exercise("01.1", "just past the threshold", minutes=10, level=2, question="""
In the noisy episode, step 20 counts as a negative saltation although its reward only falls
from −0.0071 to −0.0143 (−0.1·1/14 to −0.1·2/14). Write `rho_and_x` (σ = 1e-8) and apply it to
that step: why is it just past the threshold? And why is bumping into the outer wall (the
agent stays where it is) never a saltation?
""")
def check_01_1(rho_and_x):
    d_max = 14  # the maze's largest Manhattan distance to the goal
    step20 = (-0.1 * 2 / d_max, -0.1 * 1 / d_max)  # from d = 1 back to d = 2
    wall = (-0.1 * 5 / d_max, -0.1 * 5 / d_max)  # a bump into the outer wall: the same cell again
    cases = [step20, wall] + [(float(a), float(b)) for a, b in random_pairs(200, 2)]
    for r_t, r_prev in cases:
        out = rho_and_x(r_t, r_prev)
        if not isinstance(out, tuple) or len(out) != 2:
            raise Wrong(f"return a pair (rho, x); got {out!r}")
        x_ref = core_x(r_t, r_prev)
        rho_ref = x_ref - float(np.sign(r_t - r_prev))
        if not close(out[0], rho_ref, 1e-7):
            raise Wrong(f"ρ at r_t={r_t!r}, r_prev={r_prev!r}: yours {out[0]!r}, expected {rho_ref!r}. Hint: "
                        "ρ = (r'_t − r'_prev) / min(|r'_t|, |r'_prev|) with r' = r + σ, σ = 1e-8")
        if not close(out[1], x_ref, 1e-7):
            raise Wrong(f"x at r_t={r_t!r}, r_prev={r_prev!r}: yours {out[1]!r}, expected {x_ref!r}. Hint: "
                        "x = ρ + λ, λ = sgn(r_t − r_prev)")
    rho, x = core_x(*step20) + 1.0, core_x(*step20)
    return (f"step 20: ρ = {rho:.9f}, x = {x:.9f}, past −η = −2 by {-2 - x:.1e}: σ makes the smaller "
            f"magnitude |r'_t−1| a hair less than 0.1/14, so |ρ| is a hair more than 1. A wall bump repeats "
            f"the previous reward: ρ = 0, λ = 0, x = 0, never a saltation")


# ------------------------------------------------------------------------------------------------
# solution 01.2
from msr_tutorial.metrics import convergence_by_group

def paired_ec_difference(records, threshold):
    """Mean E_c(DQN + MSR (η=2)) − E_c(DQN) over the seeds where both converged."""
    ec = convergence_by_group(records, threshold=threshold)
    return (ec["DQN + MSR (η=2)"] - ec["DQN"]).dropna().mean()  # Series pair by seed
# end solution 01.2


@exercise("01.2", "a stricter threshold", minutes=5, level=1, question="""
Recompute E_c with a 90 % threshold. Write `paired_ec_difference(records, threshold)`: the
mean over seeds of E_c(DQN + MSR (η=2)) − E_c(DQN), over the seeds where both converged
(`convergence_by_group(records, threshold=...)`). Does the conclusion change from 80 % to 90 %?
""")
def check_01_2(paired_ec_difference):
    from ..metrics import convergence_by_group

    sweep = maze_sweep()
    fig3 = sweep[~sweep["msr"] | (sweep["eta"] == 2.0)]
    found = []
    for threshold in (0.8, 0.9):
        mine = paired_ec_difference(fig3, threshold)
        ec = convergence_by_group(fig3, threshold=threshold)
        d = (ec["DQN + MSR (η=2)"] - ec["DQN"]).dropna()
        if not close(mine, d.mean(), 1e-9):
            raise Wrong(f"at threshold {threshold}: yours {mine!r}, expected {d.mean()!r}. Hint: "
                        "ec = convergence_by_group(records, threshold=threshold); "
                        "(ec['DQN + MSR (η=2)'] - ec['DQN']).dropna().mean() — the Series pair up by seed")
        found.append(f"{threshold:.0%}: {d.mean():+.0f} episodes over {len(d)} seeds "
                     f"(MSR faster on {(d < 0).sum()})")
    return "E_c(MSR) − E_c(DQN): " + "; ".join(found) + ". Compare the signs and the counts"


# ------------------------------------------------------------------------------------------------
# solution 01.3
import pandas as pd
from msr_tutorial.metrics import paired_ci

def shuffled_ci(base, msr, rng):
    """paired_ci after shuffling msr's per-seed values (a Series by seed)."""
    shuffled = pd.Series(msr.to_numpy()[rng.permutation(len(msr))], index=msr.index)
    return paired_ci(shuffled, base)
# end solution 01.3


@exercise("01.3", "break the pairs", minutes=15, level=3, question="""
The paired difference uses common random numbers: the two agents of a seed share their random
numbers. Write `shuffled_ci(base, msr, rng)`: shuffle `msr`'s values over the seeds
(`rng.permutation`), then return the 95 % CI of mean(base − msr) from `paired_ci(msr, base)`.
What happens to the width of the interval, and why?
""")
def check_01_3(shuffled_ci):
    from ..metrics import convergence_by_group, paired_ci

    sweep = maze_sweep()
    ec = convergence_by_group(sweep[~sweep["msr"] | (sweep["eta"] == 2.0)])
    base, msr = ec["DQN"], ec["DQN + MSR (η=2)"]
    widths, ref_widths = [], []
    paired = paired_ci(msr, base)
    for k in range(20):
        out = shuffled_ci(base, msr, np.random.default_rng(k))
        if not isinstance(out, tuple) or len(out) != 2 or not out[0] <= out[1]:
            raise Wrong(f"return the interval as a pair (low, high) with low ≤ high; got {out!r}")
        widths.append(out[1] - out[0])
        perm = np.random.default_rng(k).permutation(len(msr))
        shuffled = pd.Series(msr.to_numpy()[perm], index=msr.index)
        low, high = paired_ci(shuffled, base)
        ref_widths.append(high - low)
    if np.allclose(widths, paired[1] - paired[0]):
        raise Wrong("every interval is the unshuffled one. Hint: shuffle msr's values over the seeds "
                    "(rng.permutation), keeping the index, before paired_ci")
    if not 0.75 < np.median(widths) / np.median(ref_widths) < 1.33:
        raise Wrong(f"your intervals' median width {np.median(widths):.0f} is far from the expected "
                    f"{np.median(ref_widths):.0f}. Hint: paired_ci(shuffled_msr, base) gives the CI of "
                    "mean(base − msr) over the seeds where both are finite")
    return (f"paired CI width {paired[1] - paired[0]:.0f} episodes; with the pairs broken, median width "
            f"{np.median(ref_widths):.0f} over 20 shuffles. Same seed = same random numbers: pairing removes "
            f"the part of the spread both agents share")
