"""LunarLander, N = 10: the cost of one vector step as the trainer makes it (`make_env`: gymnasium's
SyncVectorEnv of `gym.make` envs, wrapped in `ReplayableVectorEnv`), against what Gymnasium allows
around the same Box2D step: the sync vector env alone, without the passive env checker, and the bare
envs' own step in a plain loop (no TimeLimit or OrderEnforcing, no vector env: not usable as it is)
as the floor. 4000 random steps, finished envs reset; 3 rounds, the ways in turn, best of each.

    python bench/lunar_env_step.py
"""

import time

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

from msr_tutorial.envs import make_env

N, STEPS, ROUNDS = 10, 4000, 3
ACTIONS = np.random.default_rng(0).integers(0, 4, (STEPS, N))


def per_step_us(vec) -> float:
    vec.reset(seed=list(range(N)))
    start = time.perf_counter()
    for k in range(STEPS):
        _, _, terminated, truncated, _ = vec.step(ACTIONS[k].tolist())
        done = terminated | truncated
        if done.any():
            vec.reset(options={"reset_mask": done})
    return (time.perf_counter() - start) / STEPS * 1e6


class Bare:
    """The N bare LunarLander envs (`.unwrapped`), stepped in a Python loop."""

    def __init__(self):
        self.envs = [gym.make("LunarLander-v3").unwrapped for _ in range(N)]

    def reset(self, seed=None, options=None):
        for i, env in enumerate(self.envs):
            if seed is not None:
                env.reset(seed=seed[i])
            elif options["reset_mask"][i]:
                env.reset()

    def step(self, actions):
        out = [env.step(a) for env, a in zip(self.envs, actions)]
        return (np.stack([o[0] for o in out]), np.array([o[1] for o in out]), np.array([o[2] for o in out]),
                np.zeros(N, bool), {})


def sync(**kwargs):
    return gym.make_vec("LunarLander-v3", num_envs=N, vectorization_mode="sync",
                        vector_kwargs={"autoreset_mode": AutoresetMode.DISABLED}, **kwargs)


WAYS = {"make_env (the trainer's)": lambda: make_env("lunar", N),
        "gym.make_vec sync": sync,
        "gym.make_vec sync, disable_env_checker=True": lambda: sync(disable_env_checker=True),
        "bare envs in a loop (floor)": Bare}


def main() -> None:
    best: dict[str, float] = {}
    for _ in range(ROUNDS):
        for way, make in WAYS.items():
            best[way] = min(best.get(way, float("inf")), per_step_us(make()))
    base = best["make_env (the trainer's)"]
    print("| env | µs per step of 10 envs | vs the trainer's |\n|---|---:|---:|")
    for way, us in best.items():
        print(f"| {way} | {us:.0f} | {us / base:.2f} |")


if __name__ == "__main__":
    main()
