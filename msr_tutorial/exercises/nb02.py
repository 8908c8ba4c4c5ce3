"""The exercises of notebook 02_arctan_eta_explorer: for each, its solution (the code between the
"# solution" markers is the solution cell; the stub is generated from it: each function's
body after its docstring becomes `raise NotImplementedError`) and its check, registered with
its question by `@exercise`."""


import numpy as np
import pandas as pd

from ..msr import msr_reward  # noqa: F401  (the setup cell's names, which the solutions use)
from ..msr import saltation_x as core_x
from ._base import Wrong, close, exercise
from ._inputs import CRASH_WALK, maze_episodes, maze_walk


# ------------------------------------------------------------------------------------------------
# solution 02.1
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
# end solution 02.1


@exercise("02.1", "write msr_reward yourself", minutes=20, level=3, question="""
Fill in the stub from Algorithm 1 (scalars are enough). The check compares it with the core
on many random cases and prints a hint at the first mismatch.
""")
def check_02_1(my_msr_reward):

    # the plain cases first (each side of a jump, no jump, a first step), then the corner ones, so
    # that a logic error shows on a case whose numbers make it plain
    edge = [(1.0, 1.0, 0.5), (10.0, 1.0, 2.0), (1.0, 10.0, 2.0), (-100.0, 0.5, 2.0), (0.3, 0.5, 2.0),
            (5.0, float("nan"), 2.0), (0.0, 1.0, 2.0), (1.0, 0.0, 2.0), (-1e-8, 1.0, 2.0)]
    rng = np.random.default_rng(0)
    random = rng.normal(0, 5, (2000, 2)) * rng.choice([0.01, 1, 100], (2000, 2))
    random = np.c_[random, rng.choice([0.5, 1, 2, 5], 2000)]
    hints = {"unchanged": "you changed a reward that MSR leaves alone (no saltation: |x| <= eta, equal rewards, "
                          "or a first step with r_prev = NaN: return r_t unchanged)",
             "missed": "you left a saltation unchanged (x > eta OR x < -eta: both sides of a jump count)",
             "formula": "a saltation's new value is off: r* = r' + (arctan(x*pi/2/eta) - lambda) * |r'|, with "
                        "r' = r + sigma and lambda = sgn(r_t - r_prev)"}
    for r_t, r_prev, eta in edge + [tuple(c) for c in random]:
        mine, ref = my_msr_reward(r_t, r_prev, eta), msr_reward(r_t, r_prev, eta)
        if not math.isclose(mine, ref, rel_tol=1e-9, abs_tol=1e-12):
            hint = hints["unchanged" if ref == r_t else "missed" if mine == r_t else "formula"]
            raise Wrong(f"Hint: {hint}. The first case that shows it: r_t={r_t!r}, r_prev={r_prev!r}, eta={eta}: "
                        f"yours {mine!r}, the core's {ref!r}")
    return f"all {len(edge) + len(random)} cases match the core"


# ------------------------------------------------------------------------------------------------
# solution 02.2
def eta_leaving_unmodified(rewards):
    """The smallest η at which MSR modifies no step of this episode."""
    r = np.asarray(rewards) + 1e-8  # r' = r + σ
    rho = (r[1:] - r[:-1]) / np.minimum(np.abs(r[1:]), np.abs(r[:-1]))
    x = rho + np.sign(np.diff(rewards))
    return np.abs(x).max()  # MSR acts where |x| > η
# end solution 02.2


@exercise("02.2", "which η leaves the goal alone?", minutes=5, level=1, question="""
Which η would leave the maze's goal reward unmodified? Write `eta_leaving_unmodified(rewards)`:
the smallest η at which MSR modifies no step of an episode (σ = 1e-8). Apply it to the greedy
episode of the sequence explorer (`sequences["maze, greedy"]`).
""")
def check_02_2(eta_leaving_unmodified):

    greedy, crash = maze_episodes()
    found = []
    for name, rewards in (("greedy", greedy), ("noisy", crash), ("walk", maze_walk(CRASH_WALK))):
        prev = np.r_[np.nan, rewards[:-1]]
        xs = [abs(core_x(a, b)) for a, b in zip(rewards[1:], rewards[:-1])]
        ref = max(xs)
        mine = float(eta_leaving_unmodified(rewards))
        if msr_reward(rewards, prev, mine, return_mask=True)[1].any():
            raise Wrong(f"{name} episode: at η = {mine!r} MSR still modifies a step (the largest |x| is "
                        f"{ref:.4f}). Hint: MSR acts where x > η or x < −η; take the largest |x| over steps 2…T")
        if not close(mine, ref, 1e-7):
            raise Wrong(f"{name} episode: η = {mine!r} leaves every step alone, but so does a smaller one. "
                        "Hint: the smallest such η is the largest |x| over steps 2…T")
        found.append(f"{name} {ref:.1f} (step {int(np.argmax(xs)) + 2} of {len(rewards)})")
    return ("the smallest η that modifies nothing: " + ", ".join(found) + ". In the greedy episode the goal's "
            "+1 sets it: every η of the sweep (0.5 … 8) magnifies the goal reward")


# ------------------------------------------------------------------------------------------------
# solution 02.3
from msr_tutorial import Config, train

def sweep_16(seeds, episodes):
    """Record table of DQN without MSR and with η = 8 and 16 on the maze."""
    config = Config(env="maze", algo="dqn", seeds=tuple(seeds), episodes=episodes,
                    msr=True, eta=(8.0, 16.0), baseline=True)
    return train(config, progress=False)
# end solution 02.3


@exercise("02.3", "η = 16", minutes=20, level=3, question="""
Add η = 16 to the sweep. Write `sweep_16(seeds, episodes)`: DQN without MSR and with η = 8 and
η = 16, trained in one batch, returning the record table. Then run it for 10 seeds and 600
episodes (about 30 s) and compare the curves with `plot_curves`. Where should η = 16's
curve lie if MSR acted only through the goal and crash rewards?
""")
def check_02_3(sweep_16):
    seeds, episodes = (0, 1), 60
    table = sweep_16(seeds, episodes)
    if not isinstance(table, pd.DataFrame) or "agent" not in table:
        raise Wrong("return the record table that train() gives (a DataFrame with an 'agent' column)")
    etas = sorted(table.loc[table["msr"], "eta"].unique())
    if not (~table["msr"]).any() or etas != [8.0, 16.0]:
        raise Wrong(f"expected agents without MSR and with η = 8 and 16; got MSR η = {etas} and "
                    f"{(~table['msr']).any() and 'a' or 'no'} baseline. Hint: msr=True, eta=(8.0, 16.0), "
                    "baseline=True")
    if sorted(table["seed"].unique()) != list(seeds) or table.groupby("agent")["episode"].max().min() != episodes:
        raise Wrong(f"train the seeds and the number of episodes you are given (here {seeds}, {episodes})")
    mod = table[table["msr"]].groupby("eta")["msr_modified"].sum()
    return (f"a {episodes}-episode run on seeds {seeds}: modified transitions η = 8: {mod[8.0]}, η = 16: "
            f"{mod[16.0]}. Now run it for 10 seeds and 600 episodes: at η = 16 MSR still magnifies the goal "
            "(x ≈ 142) but leaves most crashes alone (|x| ≈ 15.6 after a step next to an obstacle)")
