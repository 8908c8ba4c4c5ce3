"""The exercises of notebook 04a_uav_task_and_learners: for each, its solution (the code between the
"# solution" markers is the solution cell; the stub is generated from it: each function's
body after its docstring becomes `raise NotImplementedError`) and its check, registered with
its question by `@exercise`."""

import numpy as np
import pandas as pd

from ..msr import msr_reward  # noqa: F401  (the setup cell's names, which the solutions use)
from ..msr import msr_episode
from ..msr import saltation_x as core_x
from ._base import Wrong, close, exercise
from ._inputs import random_episode


# ------------------------------------------------------------------------------------------------
# solution 04a.1
def terminal_factor(r, r_prev, eta):
    """r* / r: how much MSR scales a reward r that follows r_prev."""
    return msr_reward(r, r_prev, eta) / r
# end solution 04a.1


@exercise("04a.1", "why π/2?", minutes=5, level=1, question="""
Why is the MSR factor on the terminal rewards so close to π/2? Write
`terminal_factor(r, r_prev, eta)`: the stored reward over the raw one, r*/r. Compute
x = ρ + λ for a +10 after a step reward of 0.2 and evaluate f(x) (notebook 02 has the formula).
""")
def check_04a_1(terminal_factor):
    from ..msr import msr_reward

    cases = [(10.0, 0.2, 2.0), (10.0, -0.3, 2.0), (-10.0, 0.2, 2.0), (10.0, 0.2, 8.0), (10.0, 0.01, 2.0)]
    for r, r_prev, eta in cases:
        ref = msr_reward(r, r_prev, eta) / r
        mine = terminal_factor(r, r_prev, eta)
        if not close(mine, ref, 1e-6):
            raise Wrong(f"at r = {r}, r_prev = {r_prev}, η = {eta}: yours {mine!r}, expected {ref!r}. Hint: "
                        "the factor is what replay stores over the raw reward, msr_reward(r, r_prev, eta) / r")
    x = core_x(10.0, 0.2)
    return (f"+10 after 0.2: x = {x:.1f}, f(x) = arctan({x:.1f}·π/4) = {np.arctan(x * np.pi / 4):.4f}; the factor "
            f"is ≈ f(x) (the σ and λ terms are tiny next to 10): close to π/2 = {np.pi / 2:.4f} because x ≫ η")


# ------------------------------------------------------------------------------------------------
# solution 04a.2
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
# end solution 04a.2


@exercise("04a.2", "bigger step rewards", minutes=15, level=2, question="""
Change `mu1` so the step rewards are 10× larger (`env_kwargs={"mu1": 10}`) and count which steps
MSR now rewrites. Write `count_rewrites(env_kwargs, episodes, eta)`: fly `episodes` UAV episodes
with random actions (episode k: `env.reset(seed=k)`, `env.action_space.seed(k)`, actions from
`env.action_space.sample()`) and return (modified steps, all steps). Is r_a still a saltation?
""")
def check_04a_2(count_rewrites):
    import gymnasium as gym

    from .. import envs  # noqa: F401

    def reference(env_kwargs, episodes, eta):
        env = gym.make("msr_tutorial/UAVSearch-v0", **env_kwargs)
        modified = total = terminal = 0
        for k in range(episodes):
            rewards, term = random_episode(env, k)
            mask = msr_episode(rewards, eta, return_mask=True)[1]
            modified, total, terminal = modified + int(mask.sum()), total + len(rewards), terminal + int(
                mask[-1] and term)
        return modified, total, terminal

    found = []
    for kwargs in ({}, {"mu1": 10.0}):
        ref = reference(kwargs, 10, 2.0)
        mine = count_rewrites(kwargs, 10, 2.0)
        if tuple(int(v) for v in mine[:2]) != ref[:2]:
            raise Wrong(f"env_kwargs={kwargs}: yours (modified, steps) = {tuple(mine[:2])}, expected {ref[:2]}. "
                        "Hint: reset each episode k with env.reset(seed=k) and env.action_space.seed(k), sample "
                        "actions with env.action_space.sample(), and count msr_reward's mask per episode")
        found.append(f"mu1 = {kwargs.get('mu1', 1.0):g}: {ref[0]} of {ref[1]} steps ({ref[0] / ref[1]:.1%}), "
                     f"{ref[2]} terminal steps among them")
    return "random flights, 10 episodes: " + "; ".join(found)


# ------------------------------------------------------------------------------------------------
# solution 04a.3
from msr_tutorial import Config, train

def train_five_beams(seeds, episodes):
    """Record table of plain DQN on the UAV task with a 5-beam radar."""
    config = Config.for_env("uav", algo="dqn", seeds=tuple(seeds), episodes=episodes,
                            env_kwargs={"n_beams": 5})
    return train(config, progress=False)
# end solution 04a.3


@exercise("04a.3", "five beams", minutes=25, level=3, question="""
Under which ε would the final agents *still* reach 80 % if the radar had only 5 beams? Write
`train_five_beams(seeds, episodes)`: plain DQN on the UAV task with `n_beams=5`, returning the
record table (the check compares a 5-episode run with the reference). Then train 3 seeds for
1500 episodes, save the models, and rerun the ε-bound cells on them.
""")
def check_04a_3(train_five_beams):
    from ..config import Config
    from ..runs import train

    seeds, episodes = (0,), 5
    table = train_five_beams(seeds, episodes)
    if not isinstance(table, pd.DataFrame) or "raw_return" not in table:
        raise Wrong("return the record table that train() gives")
    ref = train(Config.for_env("uav", algo="dqn", seeds=seeds, episodes=episodes, env_kwargs={"n_beams": 5}),
                progress=False)
    nine = train(Config.for_env("uav", algo="dqn", seeds=seeds, episodes=episodes), progress=False)
    if len(table) != len(ref):
        raise Wrong(f"expected {len(ref)} rows (plain DQN, seeds {seeds}, {episodes} episodes); got {len(table)}")
    if np.allclose(table["raw_return"], nine["raw_return"]) and not np.allclose(ref["raw_return"],
                                                                                nine["raw_return"]):
        raise Wrong("that is the 9-beam radar. Hint: Config.for_env('uav', ..., env_kwargs={'n_beams': 5})")
    if not np.allclose(table["raw_return"], ref["raw_return"]):
        raise Wrong("the returns differ from plain DQN with 5 beams. Hint: Config.for_env('uav', algo='dqn', "
                    "seeds=seeds, episodes=episodes, env_kwargs={'n_beams': 5}) and train(config)")
    return ("it trains the 5-beam task. Now train 3 seeds for 1500 episodes (about a minute) and rerun the "
            "ε-bound cells on its agents (save them with train(config, model_dir=...))")
