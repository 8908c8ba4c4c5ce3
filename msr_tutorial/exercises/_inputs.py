"""What the exercises' checks build their inputs from: maze walks and episodes, the saved agents
and the committed studies under data/ (each read once per session)."""

from __future__ import annotations

import functools

import numpy as np
import pandas as pd

SIGMA = 1e-8
"""MSR's σ in the exercises (the core's default)."""

CRASH_WALK = (3, 3, 3, 3, 3, 1)  # notebook 00: right ×5, then down into an obstacle


def random_pairs(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    pairs = rng.normal(0, 1, (n, 2)) * rng.choice([0.01, 1, 100], (n, 2))
    return pairs[np.abs(pairs + SIGMA).min(axis=1) > 1e-6]  # no shifted reward at 0 (x = ±inf)


@functools.cache
def maze_walk(actions: tuple[int, ...], seed: int = 0) -> np.ndarray:
    import gymnasium as gym

    from .. import envs  # noqa: F401  (registers the maze)

    env = gym.make("msr_tutorial/GridMaze-v0")
    env.reset(seed=seed)
    rewards = []
    for a in actions:
        _, r, terminated, truncated, _ = env.step(a)
        rewards.append(r)
        if terminated or truncated:
            break
    return np.array(rewards)


def random_episode(env, seed: int) -> tuple[np.ndarray, bool]:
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


@functools.cache
def maze_episodes() -> tuple[np.ndarray, ...]:
    """The saved maze agent's greedy episode and its first crash with 30 % random actions (notebook 01)."""
    from .. import data_path
    from ..checkpoints import load_model
    from ..evaluate import epsilon_greedy
    from ..rollouts import rollout

    dqn, _, _ = load_model(data_path("models", "maze_dqn_msr", "dqn_msr2_s0.pt"))
    (greedy,) = rollout("maze", epsilon_greedy(dqn, 0.0, [0]), seeds=[0])
    noisy = rollout("maze", epsilon_greedy(dqn, 0.3, range(200)), seeds=range(200))
    crash = next(e for e in noisy if not e.success and 8 <= e.steps < 100)
    return greedy.raw_rewards, crash.raw_rewards


@functools.cache
def maze_sweep() -> pd.DataFrame:
    from .. import data_path, read_records

    return read_records(data_path("maze_eta_sweep", "records.csv"))


@functools.cache
def lunar_records() -> pd.DataFrame:
    from .. import data_path, read_records

    study = data_path("lunar_study")
    parts = [read_records(p / "records.csv.gz") for p in sorted(study.iterdir()) if (p / "records.csv.gz").exists()]
    return pd.concat(parts, ignore_index=True)


@functools.cache
def uav_seed_table(schedule: str = "short", algo: str = "dqn") -> pd.DataFrame:
    from .. import data_path
    from ..analysis import per_seed, read_part

    return per_seed(**read_part(data_path("uav_study", schedule, algo)))


@functools.cache
def confirm_seed_table(algo: str = "dqn") -> pd.DataFrame:
    from .. import data_path
    from ..analysis import per_seed, read_part

    return per_seed(**read_part(data_path("confirm", algo)))
