"""The exercises of notebook 04b_uav_table1: for each, its solution (the code between the
"# solution" markers is the solution cell; the stub is generated from it: each function's
body after its docstring becomes `raise NotImplementedError`) and its check, registered with
its question by `@exercise`."""


import numpy as np

from ..msr import msr_reward  # noqa: F401  (the setup cell's names, which the solutions use)
from ._base import Wrong, close, exercise
from ._inputs import uav_seed_table


# ------------------------------------------------------------------------------------------------
# solution 04b.1
def most_different_seed(per_seed, metric, treated, base):
    """The seed with the largest |treated − base| in one metric."""
    return (per_seed[metric][treated] - per_seed[metric][base]).abs().idxmax()
# end solution 04b.1


@exercise("04b.1", "the most different seed", minutes=10, level=2, question="""
Write `most_different_seed(per_seed, metric, treated, base)`: the seed on which `treated`
differs most from `base` in `metric`. Apply it to `seed_tables[("short", "dqn")]` and
greedy E_c, and plot both agents' greedy evaluations (`plot_eval_curves` on the two agents'
rows). Is the difference a late start or a slower climb?
""")
def check_04b_1(most_different_seed):
    table = uav_seed_table()
    settings = list(table.index.unique("setting"))
    base, treated = settings
    for metric in ("greedy_E_c", "E_c", "R_a"):
        d = (table[metric][treated] - table[metric][base]).abs()
        ref = int(d.idxmax())
        mine = most_different_seed(table, metric, treated, base)
        if int(mine) != ref:
            raise Wrong(f"{metric}: yours seed {mine}, expected seed {ref} (|difference| {d.max():.4g}). Hint: "
                        "(table[metric][treated] - table[metric][base]).abs().idxmax()")
    d = table["greedy_E_c"][treated] - table["greedy_E_c"][base]
    seed = int(d.abs().idxmax())
    return (f"short schedule, DQN: seed {seed}, greedy E_c {table['greedy_E_c'][base][seed]:.0f} → "
            f"{table['greedy_E_c'][treated][seed]:.0f}. Plot its two agents' rows of the evals table")


# ------------------------------------------------------------------------------------------------
# solution 04b.2
import itertools

def my_sign_flip_p(d):
    """Exact two-sided sign-flip p-value of mean(d) = 0 (d: paired differences)."""
    d = np.asarray(d, dtype=float)
    observed = abs(d.mean())
    signs = itertools.product([1, -1], repeat=len(d))  # all 2^n sign patterns
    means = np.array([abs(np.dot(s, d)) / len(d) for s in signs])
    return np.mean(means >= observed - 1e-12 * max(1.0, observed))  # ties count
# end solution 04b.2


@exercise("04b.2", "the sign-flip test by hand", minutes=15, level=3, question="""
The paired test treats the ten seeds as ten independent pairs. Write `my_sign_flip_p(d)`: the
exact two-sided sign-flip p-value of mean(d) = 0, the share of all 2^n sign patterns of the
differences whose |mean| is at least the observed one. Check it against the core on the
per-seed E_c differences of `seed_tables[("short", "dqn")]`.
""")
def check_04b_2(my_sign_flip_p):
    from ..metrics import sign_flip_p

    table = uav_seed_table()
    base, treated = list(table.index.unique("setting"))
    rng = np.random.default_rng(5)
    cases = [(table[m][treated] - table[m][base]).dropna().to_numpy() for m in ("E_c", "greedy_E_c", "R_a")]
    cases += [rng.normal(0.3, 1, n) for n in (1, 3, 6, 10)] + [np.array([1.0, -1.0, 2.0, -2.0])]
    for d in cases:
        mine, ref = my_sign_flip_p(d), sign_flip_p(d)
        if not close(mine, ref, 1e-9):
            hint = ("count the assignments with |mean| ≥ the observed |mean| (ties count), over all 2^n"
                    if mine < ref else "each of the 2^n sign patterns once: itertools.product([1, -1], repeat=n)")
            raise Wrong(f"for differences {np.round(d, 3).tolist()}: yours {mine!r}, expected {ref!r}. Hint: {hint}")
    d = cases[0]
    return (f"E_c (short schedule, DQN): {len(d)} seeds → {2 ** len(d)} sign patterns, p = {sign_flip_p(d):.3f}. "
            f"With n seeds the smallest possible p is 2/2^n = {2 / 2 ** len(d):.4f}")


# ------------------------------------------------------------------------------------------------
# solution 04b.3
import math

def seeds_needed(differences, effect):
    """Seeds for a paired test to detect `effect` (n ≈ (2.8·sd/effect)², rounded up)."""
    return math.ceil((2.8 * np.std(differences, ddof=1) / effect) ** 2)
# end solution 04b.3


@exercise("04b.3", "how many seeds?", minutes=10, level=2, question="""
How many seeds would you need to detect a 5 % E_c speed-up with the short schedule's spread?
Write `seeds_needed(differences, effect)` with the rule n ≈ (2.8·sd / effect)², sd the standard
deviation of the paired differences, rounded up.
""")
def check_04b_3(seeds_needed):
    table = uav_seed_table()
    base, treated = list(table.index.unique("setting"))
    d = (table["E_c"][treated] - table["E_c"][base]).dropna()
    for effect in (0.05 * table["E_c"][base].mean(), 100.0, 1000.0):
        ref = math.ceil((2.8 * d.std(ddof=1) / effect) ** 2)
        mine = seeds_needed(d, effect)
        if int(mine) != ref:
            raise Wrong(f"effect {effect:.1f}: yours {mine!r}, expected {ref}. Hint: n = ceil((2.8·sd/effect)²) "
                        "with sd the sample standard deviation (ddof=1) of the paired differences")
    effect = 0.05 * table["E_c"][base].mean()
    n = math.ceil((2.8 * d.std(ddof=1) / effect) ** 2)
    return (f"a 5 % speed-up is {effect:.0f} episodes; the paired differences' sd is {d.std(ddof=1):.0f}, "
            f"so about {n} seeds (2.8 = 1.96 + 0.84: a two-sided 5 % test with 80 % power)")
