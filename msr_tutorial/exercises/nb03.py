"""The exercises of notebook 03_lunar_lander: for each, its solution (the code between the
"# solution" markers is the solution cell; the stub is generated from it: each function's
body after its docstring becomes `raise NotImplementedError`) and its check, registered with
its question by `@exercise`."""

import numpy as np

from ..msr import msr_reward  # noqa: F401  (the setup cell's names, which the solutions use)
from ..msr import msr_episode
from ..msr import saltation_x as core_x
from ._base import Wrong, as_series, exercise
from ._inputs import lunar_records, random_episode


# ------------------------------------------------------------------------------------------------
# solution 03.1
def rewritten_steps(rewards, eta):
    """Step numbers (1-based) that MSR rewrites in one episode."""
    rewards = np.asarray(rewards, dtype=float)
    prev = np.r_[np.nan, rewards[:-1]]
    _, changed = msr_reward(rewards, prev, eta, return_mask=True)
    return np.flatnonzero(changed) + 1
# end solution 03.1


@exercise("03.1", "which steps does η = 5 rewrite?", minutes=5, level=1, question="""
Write `rewritten_steps(rewards, eta)`: the step numbers (from 1) of an episode's rewards that
MSR rewrites. On the made-up tail `[0.05, 0.6, -0.3, 10.2, 0.1, 100.0]` with η = 5: why is the
0.05 → 0.6 step among them, although its change is tiny next to the +100?
""")
def check_03_1(rewritten_steps):

    tail = np.array([0.05, 0.6, -0.3, 10.2, 0.1, 100.0])
    rng = np.random.default_rng(3)
    cases = [(tail, 5.0)] + [(rng.normal(0, 2, 40) * rng.choice([0.1, 1, 10], 40), eta) for eta in (1, 2, 5, 10)]
    for rewards, eta in cases:
        _, changed = msr_episode(rewards, eta, return_mask=True)
        ref = np.flatnonzero(changed) + 1
        mine = np.asarray(rewritten_steps(rewards, eta)).astype(int).ravel()
        if not np.array_equal(np.sort(mine), ref):
            hint = ("step numbers start at 1" if np.array_equal(np.sort(mine) + 1, ref) else
                    "msr_reward(rewards, np.r_[np.nan, rewards[:-1]], eta, return_mask=True) returns the mask")
            raise Wrong(f"at η = {eta} for {np.round(rewards[:6], 2)}…: yours {mine.tolist()}, expected "
                        f"{ref.tolist()}. Hint: {hint}")
    xs = [core_x(a, b) for a, b in zip(tail[1:], tail[:-1])]
    return ("the tail's x per step 2…6: " + ", ".join(f"{x:+.1f}" for x in xs) + ". The 0.05 → 0.6 step "
            "has ρ = 11: MSR's threshold is relative (to the smaller magnitude), not absolute")


# ------------------------------------------------------------------------------------------------
# solution 03.2
def absolute_mask(rewards, c):
    """Boolean mask: |r_t − r_{t−1}| > c; False at the first step."""
    return np.r_[False, np.abs(np.diff(rewards)) > c]
# end solution 03.2


@exercise("03.2", "an absolute threshold", minutes=15, level=2, question="""
Count, in the greedy landing above, how many rewritten steps are *not* leg contacts or ends.
Then write `absolute_mask(rewards, c)`: the steps a version of MSR with an absolute threshold,
|r_t − r_{t−1}| > c, would rewrite (the first step never). The check compares both rules on a
random LunarLander episode.
""")
def check_03_2(absolute_mask):
    import gymnasium as gym


    rng = np.random.default_rng(4)
    for c in (0.5, 5.0, 50.0):
        rewards = rng.normal(0, 10, 50)
        ref = np.r_[False, np.abs(np.diff(rewards)) > c]
        mine = np.asarray(absolute_mask(rewards, c), dtype=bool)
        if mine.shape != ref.shape or not np.array_equal(mine, ref):
            hint = ("the first step has no previous reward: False" if mine.shape == ref.shape and
                    np.array_equal(mine[1:], ref[1:]) else "True where |r_t − r_{t−1}| > c, one entry per step")
            raise Wrong(f"at c = {c}: {int(np.sum(mine != ref)) if mine.shape == ref.shape else 'a shape'} "
                        f"difference(s) from the expected mask. Hint: {hint}")
    rewards, _ = random_episode(gym.make("LunarLander-v3"), 0)
    relative = msr_episode(rewards, 5.0, return_mask=True)[1]
    absolute = np.asarray(absolute_mask(rewards, 5.0), dtype=bool)
    return (f"a random LunarLander-v3 episode (seed 0, {len(rewards)} steps): MSR (η = 5) rewrites "
            f"{relative.sum()} steps, the absolute rule |Δr| > 5 rewrites {absolute.sum()} "
            f"(steps {(np.flatnonzero(absolute) + 1).tolist()}): only the big events")


# ------------------------------------------------------------------------------------------------
# solution 03.3
def modified_share(table):
    """Share of stored transitions MSR rewrote, per η (a Series)."""
    msr = table[table["msr"]].groupby("eta")
    return msr["msr_modified"].sum() / msr["steps"].sum()
# end solution 03.3


@exercise("03.3", "η = 1 rewrites almost everything", minutes=10, level=2, question="""
Write `modified_share(table)`: per η, the share of all stored transitions MSR rewrote (sum of
`msr_modified` over sum of `steps`, MSR agents only). Use it on the live cell's table with
η = 1 and η = 20 added; the check runs it on the committed study. Why does η = 1 rewrite
almost every step?
""")
def check_03_3(modified_share):
    records = lunar_records()
    mine = as_series(modified_share(records), "modified_share").sort_index()
    msr = records[records["msr"]]
    ref = msr.groupby("eta")["msr_modified"].sum() / msr.groupby("eta")["steps"].sum()
    if len(mine) != len(ref) or not np.allclose(mine.index.to_numpy(float), ref.index.to_numpy(float)):
        raise Wrong(f"expected one share per η {list(ref.index)}; got index {list(mine.index)}. Hint: the "
                    "MSR agents only, grouped by 'eta'")
    if not np.allclose(mine.to_numpy(float), ref.to_numpy(float)):
        raise Wrong(f"yours {mine.round(4).to_dict()}, expected {ref.round(4).to_dict()}. Hint: a share of all "
                    "stored transitions: sum of 'msr_modified' over sum of 'steps', per η (not a mean of "
                    "per-episode shares)")
    return ("on the committed LunarLander study: " + ", ".join(f"η = {e:g}: {s:.1%}" for e, s in ref.items())
            + ". At η = 1 almost any change of a small shaped reward is a relative jump past ±1")


# ------------------------------------------------------------------------------------------------
# solution 03.4
def paired_differences(per_seed, metric, treated, base):
    """treated − base per seed for one metric (a Series indexed by seed)."""
    return per_seed[metric][treated] - per_seed[metric][base]
# end solution 03.4


@exercise("03.4", "paired by seed", minutes=10, level=2, question="""
Write `paired_differences(per_seed, metric, treated, base)`: the per-seed differences
treated − base of one metric of a per-seed table (indexed by setting and seed, as
`lunar_per_seed` gives). The check applies it to the committed study's last-100 mean return
and adds the sign-flip p-value: is it significant?
""")
def check_03_4(paired_differences):
    from ..analysis import lunar_per_seed
    from ..metrics import sign_flip_p

    records = lunar_records()
    end = int(records.groupby("agent")["episode"].max().min())
    table = lunar_per_seed(records, start=end - 1000, end=end)
    settings = list(table.index.unique("setting"))
    base = next(s for s in settings if "MSR" not in s)
    treated = next(s for s in settings if "η=5" in s)
    mine = as_series(paired_differences(table, "last100", treated, base), "paired_differences")
    ref = table["last100"][treated] - table["last100"][base]
    if not np.allclose(mine.reindex(ref.index).to_numpy(float), ref.to_numpy(float), equal_nan=True):
        raise Wrong(f"yours {mine.round(2).to_dict()}, expected {ref.round(2).to_dict()}. Hint: "
                    "table[metric][treated] - table[metric][base]: both are indexed by seed, so they pair up")
    return (f"{treated} − {base}, last-100 mean return per seed: {ref.round(1).to_dict()}; mean "
            f"{ref.mean():+.1f}, sign-flip p = {sign_flip_p(ref):.3f} over {ref.notna().sum()} seeds")
