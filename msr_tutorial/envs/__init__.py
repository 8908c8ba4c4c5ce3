"""Environments: the paper's maze and UAV task as Gymnasium envs, each with a batched numpy form.

Registration happens here, once, on `import msr_tutorial`: `gymnasium.make("msr_tutorial/GridMaze-v0")`
and `gymnasium.make("msr_tutorial/UAVSearch-v0")` give the single (reference) envs;
`gymnasium.make_vec(id, num_envs=n, vectorization_mode="vector_entry_point", **env_kwargs)` gives
their batched forms (`BatchedGridMaze`, `BatchedUAVSearch`: N envs in one numpy program).

Training, evaluation and rollouts talk to a `gymnasium.vector.VectorEnv` without autoreset, made by
`make_env`: `reset(seed=...)` → (obs [n, obs_dim] float32, info), `step(actions [n])` → (obs, reward
[n] float64, terminated [n], truncated [n], info), and `reset(options={"reset_mask": mask})` to
restart the finished envs. Our envs come from their `vector_entry_point`; any other env (LunarLander)
is a `SyncVectorEnv` of Gymnasium envs in `AutoresetMode.DISABLED`, wrapped in a
`ReplayableVectorEnv` (every episode reset with an explicit seed, the actions since kept), so
that a checkpoint can hold every env's state: plain arrays (`get_state`, `set_state`).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv

from .. import checks
from .replayable import ReplayableVectorEnv

__all__ = ["ENV_IDS", "make_env", "success_of", "ReplayableVectorEnv"]

gym.register(id="msr_tutorial/GridMaze-v0", entry_point="msr_tutorial.envs.maze:GridMaze",
             vector_entry_point="msr_tutorial.envs.maze:BatchedGridMaze")
gym.register(id="msr_tutorial/UAVSearch-v0", entry_point="msr_tutorial.envs.uav:UAVSearch",
             vector_entry_point="msr_tutorial.envs.uav:BatchedUAVSearch")

ENV_IDS = {"maze": "msr_tutorial/GridMaze-v0", "uav": "msr_tutorial/UAVSearch-v0", "lunar": "LunarLander-v3"}
"""Short names the CLI accepts, and the Gymnasium ids they stand for."""

OWN_VECTOR_ENVS = (ENV_IDS["maze"], ENV_IDS["uav"])
"""Our envs, whose batched numpy form Gymnasium makes through their `vector_entry_point`."""


def make_env(env: str, num_envs: int, env_kwargs: dict | None = None, **make_kwargs) -> VectorEnv:
    """`num_envs` copies of `env` (a short name from `ENV_IDS` or any registered Gymnasium id) as one
    `VectorEnv` without autoreset.

    Our envs (`OWN_VECTOR_ENVS`) are made through their `vector_entry_point`: `env_kwargs` go to the batched
    class. Any other env becomes `gym.make_vec(..., vectorization_mode="sync")` with
    `AutoresetMode.DISABLED`, wrapped in a `ReplayableVectorEnv`: `env_kwargs` and `make_kwargs`
    (e.g. `render_mode="rgb_array"`) go to each `gym.make`; such a vector env refuses to step a
    finished sub-env until it is reset, and restarts an env without a given seed from
    `replayable.episode_seed` of its first seed.
    DQN needs a Discrete action space and a flat Box observation space. Every misfit (unknown env,
    kwargs the env does not take, an env that cannot be made) raises a one-line `ValueError`.
    """
    kwargs = dict(env_kwargs or {})
    num_envs = checks.count(num_envs, "num_envs")
    env_id = ENV_IDS.get(env, env)
    if not isinstance(env_id, str) or env_id not in gym.registry:
        raise ValueError(f"env must be one of {sorted(ENV_IDS)} or a registered Gymnasium id, got {env!r}")
    try:
        if env_id in OWN_VECTOR_ENVS:
            vec = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point",
                               **kwargs, **make_kwargs)
        else:
            vec = ReplayableVectorEnv(gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="sync",
                                                   vector_kwargs={"autoreset_mode": AutoresetMode.DISABLED},
                                                   **kwargs, **make_kwargs))
    except TypeError as e:  # an unknown keyword argument
        raise ValueError(f"env_kwargs {kwargs} do not fit env {env!r}: {e}") from None
    except gym.error.Error as e:  # e.g. a missing optional dependency (box2d)
        raise ValueError(f"env {env!r} cannot be made: {e}") from None
    act, obs = vec.single_action_space, vec.single_observation_space
    problem = None
    if not isinstance(act, gym.spaces.Discrete):
        problem = f"env {env!r} must have a Discrete action space for DQN, it has {act}"
    elif not (isinstance(obs, gym.spaces.Box) and len(obs.shape) == 1):
        problem = f"env {env!r} must have a flat Box observation space, it has {obs}"
    if problem:
        vec.close()
        raise ValueError(problem)
    return vec


def success_of(info: dict, n: int) -> np.ndarray:
    """[n] bool: the env's `info["success"]` where it reports one (Gymnasium's `info["_success"]`
    mask), False elsewhere and for envs that report none (LunarLander)."""
    if "success" not in info:
        return np.zeros(n, dtype=bool)
    return np.asarray(info["success"], dtype=bool) & np.asarray(info.get("_success", True), dtype=bool)

