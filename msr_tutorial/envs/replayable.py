"""Any Gymnasium env made resumable: episodes start from explicit reset seeds, and a checkpoint
keeps the actions taken since.

A live Box2D world (LunarLander) cannot be saved, but it can be rebuilt: `reset(seed=s)` followed
by the same actions gives the same episode, if the env is deterministic. `ReplayableVectorEnv`
wraps a `SyncVectorEnv` without autoreset and gives it the `get_state` / `set_state` of our
batched envs:

- every episode is reset with an explicit seed. A reset that names a seed uses it; a later reset
  without one (`options={"reset_mask": m}`, as the trainer restarts finished envs) uses
  `episode_seed(first seed, k)` for the env's k-th episode, a function of the env's first seed
  alone, so an agent's episodes still depend only on its seed;
- `get_state` holds, per env, the current episode's seed, the actions since its reset and the
  last observation; `set_state` resets each env with that seed, replays the actions, and checks
  that the replayed observation equals the saved one bit for bit. If it does not, the env is not
  deterministic under reset(seed) + actions and the run cannot be resumed: a clear error.
"""

from __future__ import annotations

import numpy as np
from gymnasium.vector import VectorEnv, VectorWrapper

from .batched import vector_seeds

__all__ = ["ReplayableVectorEnv", "episode_seed"]


def episode_seed(first_seed: int, k: int) -> int:
    """The reset seed of an env's k-th episode (k ≥ 1; episode 0 uses `first_seed` itself): 63
    bits from `numpy.random.SeedSequence([first_seed, k])`, so streams of different first seeds
    do not overlap the way first_seed + k would."""
    words = np.random.SeedSequence([int(first_seed), int(k), 0x5EED]).generate_state(2, np.uint32)
    return int((int(words[0]) << 31) ^ int(words[1])) & ((1 << 63) - 1)


class ReplayableVectorEnv(VectorWrapper):
    """A `SyncVectorEnv` (autoreset disabled) whose state a checkpoint can hold (module docstring).

    Exposes the wrapped env's `envs` (the sub-envs, e.g. for rendering) and `render_mode`.
    """

    def __init__(self, env: VectorEnv):
        super().__init__(env)
        n = self.num_envs
        self._first = np.full(n, -1, np.int64)  # the seed env i was last explicitly reset with; −1: none
        self._episode = np.zeros(n, np.int64)  # episodes started since that seed (0: the seeded one)
        self._seed = np.full(n, -1, np.int64)  # the running episode's reset seed
        self._actions: list[list[int]] = [[] for _ in range(n)]
        self._obs: np.ndarray | None = None

    envs = property(lambda self: self.env.envs, doc="The sub-envs (Gymnasium envs).")
    render_mode = property(lambda self: self.env.render_mode)

    def reset(self, *, seed=None, options=None):
        options = dict(options or {})
        mask = options.get("reset_mask")
        mask = np.ones(self.num_envs, bool) if mask is None else mask
        given = vector_seeds(seed, self.num_envs)
        seeds: list[int | None] = [None] * self.num_envs
        for i in np.flatnonzero(mask):
            if given[i] is not None:
                self._first[i], self._episode[i] = given[i], 0
                seeds[i] = given[i]
            elif self._first[i] >= 0:
                self._episode[i] += 1
                seeds[i] = episode_seed(self._first[i], self._episode[i])
            self._seed[i] = -1 if seeds[i] is None else seeds[i]  # None: unseeded, cannot be replayed
            self._actions[i] = []
        obs, info = self.env.reset(seed=seeds, options=options)
        self._obs = np.array(obs, copy=True)
        return obs, info

    def step(self, actions):
        obs, reward, terminated, truncated, info = self.env.step(actions)
        for i, a in enumerate(np.asarray(actions).reshape(-1).tolist()):
            self._actions[i].append(int(a))
        self._obs = np.array(obs, copy=True)
        return obs, reward, terminated, truncated, info

    def get_state(self) -> dict:
        """{"arrays": {...}, "rngs": []} in the form of `BatchedEnv.get_state`: per env the first
        seed, the episode index, the running episode's seed, the actions since its reset (padded
        with −1 to the longest), and the last observation."""
        if self._obs is None:
            raise ValueError("the env has not been reset yet: nothing to save")
        longest = max((len(a) for a in self._actions), default=0)
        actions = np.full((self.num_envs, longest), -1, np.int64)
        for i, a in enumerate(self._actions):
            actions[i, :len(a)] = a
        return {"arrays": {"first_seed": self._first.copy(), "episode": self._episode.copy(),
                           "seed": self._seed.copy(), "n_actions": np.array([len(a) for a in self._actions]),
                           "actions": actions, "obs": self._obs.copy()}, "rngs": []}

    def set_state(self, state: dict) -> None:
        """Rebuild each env's running episode from `get_state`'s arrays: reset it with its seed,
        replay its actions, and check the observation (bit for bit)."""
        arrays = state["arrays"]
        seeds, n_actions = np.asarray(arrays["seed"]), np.asarray(arrays["n_actions"])
        actions, saved = np.asarray(arrays["actions"]), np.asarray(arrays["obs"])
        if (seeds < 0).any():
            raise ValueError("an env's running episode was not reset with a seed: it cannot be replayed; "
                             "start the run afresh")
        obs = np.array(saved, copy=True)
        for i, env in enumerate(self.envs):
            o, _ = env.reset(seed=int(seeds[i]))
            for a in actions[i, :n_actions[i]].tolist():
                o, *_ = env.step(a)
            obs[i] = o
        if not np.array_equal(obs.view(np.uint8), np.asarray(saved).view(np.uint8)):
            bad = int(np.flatnonzero((obs != saved).any(axis=-1))[0]) if (obs != saved).any() else 0
            raise ValueError(f"the env is not deterministic: env {bad}, reset with seed {int(seeds[bad])} and given "
                             f"the same {int(n_actions[bad])} actions, did not return the saved observation; a run "
                             f"on it cannot be resumed from a checkpoint (use checkpoint_every 0)")
        self._first = np.asarray(arrays["first_seed"], np.int64).copy()
        self._episode = np.asarray(arrays["episode"], np.int64).copy()
        self._seed = seeds.astype(np.int64).copy()
        self._actions = [actions[i, :n_actions[i]].tolist() for i in range(self.num_envs)]
        self._obs = obs
        inner = self.env  # the SyncVectorEnv's own copy of the last observations, for a later masked reset
        if hasattr(inner, "_env_obs"):
            for i in range(self.num_envs):
                inner._env_obs[i] = obs[i]
