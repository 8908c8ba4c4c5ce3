"""Environments: the paper's maze (and UAV task) as Gymnasium envs plus batched numpy forms.

Registration happens here, once, on `import msr_tutorial`:
`gymnasium.make("msr_tutorial/GridMaze-v0")`, `gymnasium.make("msr_tutorial/UAVSearch-v0")`.

Training talks to a *batched env*: N independent envs behind one object with
`reset(seeds) -> obs [n, obs_dim]`, `step(actions [n]) -> (obs, reward, terminated, truncated,
info)` with `info["success"]` [n] bool and no autoreset, and `reset_done(mask) -> obs`.
Our own envs have a vectorized numpy form; any other Gymnasium env (LunarLander) runs as a
list of envs behind the same interface (`GymBatch`).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

__all__ = ["ENV_IDS", "CHECKPOINTABLE_ENVS", "GymBatch", "make_batched"]

gym.register(id="msr_tutorial/GridMaze-v0", entry_point="msr_tutorial.envs.maze:GridMaze")
gym.register(id="msr_tutorial/UAVSearch-v0", entry_point="msr_tutorial.envs.uav:UAVSearch")

ENV_IDS = {"maze": "msr_tutorial/GridMaze-v0", "uav": "msr_tutorial/UAVSearch-v0", "lunar": "LunarLander-v3"}
"""Short names the CLI accepts, and the Gymnasium ids they stand for."""

CHECKPOINTABLE_ENVS = {"maze", ENV_IDS["maze"], "uav", ENV_IDS["uav"]}
"""Envs whose batched form is plain numpy state, so a training checkpoint can hold it."""


class GymBatch:
    """N Gymnasium envs stepped in a Python loop, with the batched-env interface.

    `info["success"]` is the env's own `info["success"]` where it reports one, else False.
    With `stop_when_done`, an env that has ended is not stepped again until the next `reset`
    (its slot then returns reward 0, not terminated): for evaluations and recordings that run
    each env for exactly one episode. `done` [n] says which have ended. `kwargs` go to
    `gym.make` (e.g. `render_mode`).
    """

    def __init__(self, env_id: str, n_envs: int, stop_when_done: bool = False, **kwargs):
        self.envs = [gym.make(env_id, **kwargs) for _ in range(n_envs)]
        self.n_envs, self.stop_when_done = n_envs, stop_when_done
        self.single_observation_space = self.envs[0].observation_space
        self.single_action_space = self.envs[0].action_space
        if not isinstance(self.single_action_space, gym.spaces.Discrete):
            raise ValueError(f"env {env_id!r} must have a Discrete action space for DQN, "
                             f"it has {self.single_action_space}")
        if not (isinstance(self.single_observation_space, gym.spaces.Box)
                and len(self.single_observation_space.shape) == 1):
            raise ValueError(f"env {env_id!r} must have a flat Box observation space, "
                             f"it has {self.single_observation_space}")
        self._obs = np.zeros((n_envs,) + self.single_observation_space.shape, np.float32)
        self.done = np.zeros(n_envs, bool)

    def reset(self, seeds=None) -> np.ndarray:
        seeds = [None] * self.n_envs if seeds is None else list(seeds)
        self._obs = np.stack([env.reset(seed=s)[0] for env, s in zip(self.envs, seeds)]).astype(np.float32)
        self.done[:] = False
        return self._obs.copy()

    def step(self, actions):
        n = self.n_envs
        obs = self._obs.copy()
        reward, terminated, truncated, success = np.zeros(n), np.zeros(n, bool), np.zeros(n, bool), np.zeros(n, bool)
        stepped = np.flatnonzero(~self.done) if self.stop_when_done else range(n)
        actions = np.asarray(actions).tolist()
        for i in stepped:
            obs[i], reward[i], terminated[i], truncated[i], info = self.envs[i].step(actions[i])
            success[i] = info.get("success", False)
        self.done |= terminated | truncated
        self._obs = obs
        return obs.copy(), reward, terminated, truncated, {"success": success}

    def reset_done(self, mask) -> np.ndarray:
        for i in np.flatnonzero(mask):
            self._obs[i] = self.envs[i].reset()[0]
        self.done[mask] = False
        return self._obs.copy()

    def close(self) -> None:
        for env in self.envs:
            env.close()


def make_batched(env: str, n_envs: int, env_kwargs: dict | None = None):
    """The batched form of `env` (a short name from `ENV_IDS` or any Gymnasium id) with N copies."""
    kwargs = dict(env_kwargs or {})
    env_id = ENV_IDS.get(env, env)
    if env_id not in gym.registry:
        raise ValueError(f"env must be one of {sorted(ENV_IDS)} or a registered Gymnasium id, got {env!r}")
    try:
        if env_id == ENV_IDS["maze"]:
            from .maze import BatchedGridMaze
            return BatchedGridMaze(n_envs, **kwargs)
        if env_id == ENV_IDS["uav"]:
            from .uav import BatchedUAVSearch
            return BatchedUAVSearch(n_envs, **kwargs)
        return GymBatch(env_id, n_envs, **kwargs)
    except TypeError as e:  # an unknown keyword argument
        raise ValueError(f"env_kwargs {kwargs} do not fit env {env!r}: {e}") from None
    except gym.error.Error as e:  # e.g. a missing optional dependency (box2d)
        raise ValueError(f"env {env!r} cannot be made: {e}") from None
