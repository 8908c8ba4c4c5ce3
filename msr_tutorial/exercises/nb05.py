"""The exercises of notebook 05_what_holds: for each, its solution (the code between the
"# solution" markers is the solution cell; the stub is generated from it: each function's
body after its docstring becomes `raise NotImplementedError`) and its check, registered with
its question by `@exercise`."""

import numpy as np
import pandas as pd

from ..msr import msr_reward  # noqa: F401  (the setup cell's names, which the solutions use)
from ._base import Wrong, close, exercise
from ._inputs import confirm_seed_table


# ------------------------------------------------------------------------------------------------
# solution 05.1
def my_holm(p):
    """Holm-adjusted p-values, in the order of `p`."""
    p = np.asarray(p, dtype=float)
    order = np.argsort(p)
    m = len(p)
    stepped = np.maximum.accumulate((m - np.arange(m)) * p[order])
    out = np.empty(m)
    out[order] = np.minimum(1.0, stepped)
    return out
# end solution 05.1


@exercise("05.1", "Holm by hand", minutes=10, level=2, question="""
The confirmation tests three hypotheses at once, so it adjusts their p-values with Holm's
method. Write `my_holm(p)`: sort the m p-values, multiply the k-th smallest (k = 0, 1, …) by
m − k, make the sequence non-decreasing (running maximum), cap at 1, and return the adjusted
values in the input's order. Why is the smallest p multiplied by 3 and not the largest?
""")
def check_05_1(my_holm):
    from ..metrics import holm

    rng = np.random.default_rng(7)
    confirm = [4.57763671875e-05, 4.1961669921875e-05, 9.5367431640625e-06]  # H1–H3's p
    cases = [confirm, [0.01, 0.04, 0.03], [0.5], [0.02, 0.02, 0.02, 0.5], [0.3, 0.001, 0.04, 0.04, 0.9]]
    cases += [rng.uniform(0, 0.2, n) for n in (2, 5, 9)]
    for p in cases:
        mine = np.asarray(my_holm(list(p)), dtype=float)
        ref = holm(p)
        if mine.shape != ref.shape:
            raise Wrong(f"for p = {np.round(p, 4).tolist()}: yours has {mine.size} values, expected {ref.size} "
                        "(one adjusted p per input, in the input's order)")
        if not np.allclose(mine, ref, rtol=1e-9, atol=1e-15):
            hint = ("multiply the k-th smallest p (k = 0, 1, …) by m − k" if np.any(mine < ref - 1e-12) else
                    "take the running maximum along the sorted order (an adjusted p never falls), cap at 1, "
                    "and put each value back at its input's position")
            raise Wrong(f"for p = {np.round(p, 4).tolist()}: yours {np.round(mine, 4).tolist()}, expected "
                        f"{np.round(ref, 4).tolist()}. Hint: {hint}")
    return (f"H1–H3's p {np.round(confirm, 7).tolist()} → Holm {np.round(holm(confirm), 7).tolist()}: the "
            "smallest is multiplied by 3, the next by 2, the largest by 1 (then made monotone)")


# ------------------------------------------------------------------------------------------------
# solution 05.2
def chance_faster(base, treated, margin):
    """Share of the seeds both have on which 1 − treated / base ≥ margin."""
    b, t = base.align(treated, join="inner")  # paired by seed
    faster = [(not np.isnan(y)) and (np.isnan(x) or 1 - y / x >= margin)
              for x, y in zip(b, t)]
    return float(np.mean(faster))
# end solution 05.2


@exercise("05.2", "one run's lottery ticket", minutes=10, level=1, question="""
Write `chance_faster(base, treated, margin)`: the share of seeds on which the MSR agent
converged faster than its baseline by at least `margin` (1 − treated / base ≥ margin), with
`base` and `treated` a convergence metric per seed (Series indexed by seed; NaN: never
converged). A censored MSR agent was not faster; a censored baseline beside a converged MSR
agent was. The check runs it on the confirmation's DQN agents. Compare margin 0 with 0.195.
""")
def check_05_2(chance_faster):
    from ..analysis import single_run_chance

    table = confirm_seed_table()
    base, treated = list(table.index.unique("setting"))
    cases = [(table[m].loc[base], table[m].loc[treated], margin)
             for m in ("E_c", "greedy_E_c_steps") for margin in (0.0, 0.05, 0.1951)]
    b = pd.Series([100.0, 100.0, np.nan, 100.0, np.nan], index=range(5))
    t = pd.Series([70.0, np.nan, 90.0, 95.0, np.nan], index=range(5))
    cases += [(b, t, 0.2), (b, t, 0.0), (b.iloc[::-1], t, 0.1)]  # NaN rules; seeds paired by index, not position
    for b, t, margin in cases:
        mine, ref = chance_faster(b, t, margin), single_run_chance(b, t, margin)[0]
        if not close(mine, ref, 1e-9):
            hint = ("a censored (NaN) MSR agent was not faster; a censored baseline beside a converged MSR agent "
                    "was; a pair of two censored agents was not" if (b.isna() | t.isna()).any() else
                    "faster by at least the margin: 1 − treated / base ≥ margin, per seed, paired by seed "
                    "(base.align(treated, join='inner'))")
            raise Wrong(f"margin {margin}: yours {mine!r}, expected {ref!r}. Hint: {hint}")
    chance = single_run_chance(table["E_c"].loc[base], table["E_c"].loc[treated], 0.1951)[0]
    at_all = single_run_chance(table["E_c"].loc[base], table["E_c"].loc[treated], 0.0)[0]
    return (f"confirmation, DQN, training E_c: faster at all on {at_all:.0%} of the 20 seeds, faster by the "
            f"paper's 19.5 % on {chance:.0%}")


# ------------------------------------------------------------------------------------------------
# solution 05.3
from msr_tutorial.metrics import sign_flip_p

def power_at(differences, n, draws, rng):
    """Share of `draws` random n-seed subsets with a sign-flip p < 0.05."""
    d = np.asarray(differences, dtype=float)
    found = [sign_flip_p(rng.choice(d, n, replace=False)) < 0.05 for _ in range(draws)]
    return float(np.mean(found))
# end solution 05.3


@exercise("05.3", "power by simulation", minutes=20, level=3, question="""
How often would a lab with only `n` seeds have found the delay the confirmation found? Write
`power_at(differences, n, draws, rng)`: draw `n` of the per-seed differences without
replacement, `draws` times, and return the share of draws whose exact sign-flip p
(`msr_tutorial.metrics.sign_flip_p`) is below 0.05. Try n = 4, 5, 6, 8, 10 on the DQN greedy-E_c
differences of the confirmation. What happens at n ≤ 5, whatever the effect?
""")
def check_05_3(power_at):
    from ..metrics import sign_flip_p

    def reference(d, n, draws, seed=12345):
        rng = np.random.default_rng(seed)
        return float(np.mean([sign_flip_p(rng.choice(d, n, replace=False)) < 0.05 for _ in range(draws)]))

    same = np.full(12, 3.0)  # every seed later by the same amount: only the test's floor decides
    for n, expected in ((5, 0.0), (6, 1.0)):
        mine = power_at(same, n, 50, np.random.default_rng(0))
        if not close(mine, expected, 1e-9):
            raise Wrong(f"12 equal positive differences, n = {n}: yours {mine!r}, expected {expected} "
                        f"(the smallest two-sided p with {n} seeds is 2/2^{n} = {2 / 2 ** n:.4f}). Hint: the "
                        "share of draws whose exact sign-flip p is below 0.05 (msr_tutorial.metrics.sign_flip_p)")
    table = confirm_seed_table()
    base, treated = list(table.index.unique("setting"))
    d = (table["greedy_E_c_steps"].loc[treated] - table["greedy_E_c_steps"].loc[base]).dropna().to_numpy()
    noise = np.random.default_rng(3).normal(0.2, 1.0, 20)
    for diffs, n in ((d, 6), (d, 10), (noise, 8)):
        mine = power_at(diffs, n, 400, np.random.default_rng(1))
        ref = reference(diffs, n, 2000)
        if not (np.isfinite(mine) and abs(mine - ref) <= 0.1):
            raise Wrong(f"n = {n}: yours {mine!r}, expected about {ref:.2f} (±0.1: it is random). Hint: draw n of "
                        "the differences without replacement (rng.choice(d, n, replace=False)) `draws` times")
    return (f"the confirmation's DQN greedy-E_c delays (20 seeds): a paired test on 6 of them finds the delay in "
            f"about {reference(d, 6, 2000):.0%} of draws, on 10 in about {reference(d, 10, 2000):.0%}")
