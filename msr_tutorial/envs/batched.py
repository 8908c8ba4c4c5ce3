"""What every batched numpy env shares: a `gymnasium.vector.VectorEnv` of `num_envs` envs with one
generator each, seeded as Gymnasium seeds them, and the checks on seeds, masks and actions. The envs
add their state, `_start(i, rng)` (draw env i's start) and `step`."""

from __future__ import annotations

import json

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .. import checks

__all__ = ["BatchedEnv", "vector_seeds"]


def vector_seeds(seed, num_envs: int) -> list[int | None]:
    """Gymnasium's vector seed semantics: None → [None] * n, an int s → [s, s + 1, ...], a list as is
    (one seed or None per env); each seed checked."""
    if seed is None:
        return [None] * num_envs
    if checks.is_int(seed):
        return [checks.seed(seed) + i for i in range(num_envs)]
    seeds = list(seed)
    if len(seeds) != num_envs:
        raise ValueError(f"seed must be None, an integer or a list of one per env ({num_envs}), "
                         f"got {len(seeds)} seeds")
    return [None if s is None else checks.seed(s, "seed") for s in seeds]


class BatchedEnv(VectorEnv):
    """Base of `BatchedGridMaze` and `BatchedUAVSearch`: `num_envs` envs, one generator each.

    Env i's generator is what `Env.reset(seed=s_i)` would create (`gymnasium.utils.seeding.np_random`),
    so a batched env agrees step for step with N reference envs. No autoreset
    (`metadata["autoreset_mode"]` is `AutoresetMode.DISABLED`): the caller restarts finished envs
    with `reset(options={"reset_mask": mask})`. An env stepped after its episode ended does not
    raise: it stays put with reward 0 (the absorbing state of `maze_step` / `uav_step`).
    """

    metadata = {"autoreset_mode": AutoresetMode.DISABLED, "render_modes": []}

    def __init__(self, num_envs: int, single_observation_space: spaces.Box, n_actions: int):
        self.num_envs = checks.count(num_envs, "num_envs")
        self.single_observation_space = single_observation_space
        self.single_action_space = spaces.Discrete(n_actions)
        self.observation_space = batch_space(single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._elapsed = np.zeros(self.num_envs, dtype=np.int64)

    _STATE: tuple[str, ...] = ("_elapsed",)
    """The arrays that hold the envs' dynamic state (subclasses add theirs): with the generators,
    everything `get_state` saves."""

    def get_state(self) -> dict:
        """The envs' dynamic state as plain data: {"arrays": {name: ndarray copy}, "rngs": [each
        generator's state as JSON, or None]} (no pickled objects: a checkpoint stays weights-only)."""
        return {"arrays": {k: getattr(self, k).copy() for k in self._STATE},
                "rngs": [None if r is None else json.dumps(r.bit_generator.state) for r in self._rngs]}

    def set_state(self, state: dict) -> None:
        """Restore what `get_state` returned (for envs made with the same arguments)."""
        for k in self._STATE:
            getattr(self, k)[...] = state["arrays"][k]
        self._rngs = [None if r is None else _generator(json.loads(r)) for r in state["rngs"]]

    def _start(self, i: int, rng: np.random.Generator) -> None:
        """Draw env i's start state from `rng` (the same draws as the env's own `reset`)."""
        raise NotImplementedError

    def _after_reset(self, mask: np.ndarray) -> None:
        """Recompute derived state of the envs just reset (e.g. radar readings); default none."""

    def _obs(self) -> np.ndarray:
        raise NotImplementedError

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        """Start a new episode in every env, or with `options={"reset_mask": mask}` (numpy bool [n],
        at least one True) only in the masked ones.

        `seed`: None keeps each env's generator (an env never seeded gets a random one), an int s
        seeds env i with s + i, a list gives one seed (or None) per env; with a mask only the
        masked envs' seeds are used. Returns obs [n, obs_dim] float32 for all envs and info {}.
        """
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if options:
            raise ValueError(f"options may hold only 'reset_mask', got {sorted(options)}")
        if mask is None:
            mask = np.ones(self.num_envs, dtype=bool)
        elif not (isinstance(mask, np.ndarray) and mask.dtype == np.bool_ and mask.shape == (self.num_envs,)
                  and mask.any()):
            raise ValueError(f"options['reset_mask'] must be a numpy bool array of shape ({self.num_envs},) "
                             f"with at least one True, got {mask!r}")
        for i, s in enumerate(vector_seeds(seed, self.num_envs)):
            if mask[i] and (s is not None or self._rngs[i] is None):  # as gymnasium.Env.reset / np_random
                self._rngs[i], _ = seeding.np_random(s)
        for i in np.flatnonzero(mask):
            self._start(i, self._rngs[i])
        self._after_reset(mask)
        self._elapsed[mask] = 0
        return self._obs(), {}

    def _check_actions(self, actions) -> np.ndarray:
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs,) or not np.issubdtype(actions.dtype, np.integer) \
                or ((actions < 0) | (actions >= self.single_action_space.n)).any():
            raise ValueError(f"actions must be an integer array of shape ({self.num_envs},) with "
                             f"values in 0..{self.single_action_space.n - 1}, got {actions!r}")
        return actions

    def _info(self, success: np.ndarray) -> dict:
        """Step info in Gymnasium's vector form: `success` [n] bool and its mask `_success` (all True)."""
        return {"success": success, "_success": np.ones(self.num_envs, dtype=bool)}


def _generator(state: dict) -> np.random.Generator:
    """A generator in the saved `bit_generator.state` (Gymnasium's seeding makes PCG64 ones)."""
    bit_generator = getattr(np.random, state["bit_generator"])()
    bit_generator.state = state
    return np.random.Generator(bit_generator)
