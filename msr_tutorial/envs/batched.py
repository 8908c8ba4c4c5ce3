"""What every batched numpy env shares: per-env generators seeded as Gymnasium seeds them, and
the checks on seeds, masks and actions. The envs add their state, `_start(i, rng)` (draw env
i's start) and `step`."""

from __future__ import annotations

from collections.abc import Sequence
from numbers import Integral

import numpy as np
from gymnasium.utils import seeding

__all__ = ["BatchedEnv"]


class BatchedEnv:
    """Base of `BatchedGridMaze` and `BatchedUAVSearch`: `n_envs` envs, one generator each.

    Env i's generator is what `Env.reset(seed=seeds[i])` would create
    (`gymnasium.utils.seeding.np_random`), so a batched env agrees step for step with N
    reference envs. No autoreset: the caller resets finished envs with `reset_done`.
    """

    def __init__(self, n_envs: int, n_actions: int):
        if not isinstance(n_envs, Integral) or isinstance(n_envs, bool) or n_envs < 1:
            raise ValueError(f"n_envs must be an integer >= 1, got {n_envs!r}")
        self.n_envs, self._n_actions = int(n_envs), n_actions
        self._rngs: list[np.random.Generator | None] = [None] * self.n_envs
        self._elapsed = np.zeros(self.n_envs, dtype=np.int64)

    def _start(self, i: int, rng: np.random.Generator) -> None:
        """Draw env i's start state from `rng` (the same draws as the env's own `reset`)."""
        raise NotImplementedError

    def _after_reset(self, mask: np.ndarray) -> None:
        """Recompute derived state of the envs just reset (e.g. radar readings); default none."""

    def _obs(self) -> np.ndarray:
        raise NotImplementedError

    def reset(self, seeds: Sequence[int | None] | None = None) -> np.ndarray:
        """Reset every env; `seeds[i]` reseeds env i (None keeps its generator). Returns obs [n, obs_dim]."""
        seeds = [None] * self.n_envs if seeds is None else list(seeds)
        if len(seeds) != self.n_envs:
            raise ValueError(f"seeds must have one entry per env ({self.n_envs}), got {len(seeds)}")
        for i, seed in enumerate(seeds):
            if seed is not None or self._rngs[i] is None:  # as gymnasium.Env.reset / np_random
                self._rngs[i], _ = seeding.np_random(seed)
        return self.reset_done(np.ones(self.n_envs, dtype=bool))

    def reset_done(self, mask: np.ndarray) -> np.ndarray:
        """Start a new episode in the envs where `mask` [n] bool is True, continuing their
        generators (like `Env.reset(seed=None)`). Returns obs [n, obs_dim] float32 for all envs."""
        mask = np.asarray(mask)
        if mask.shape != (self.n_envs,) or mask.dtype != bool:
            raise ValueError(f"mask must be a bool array of shape ({self.n_envs},), got {mask.dtype} {mask.shape}")
        for i in np.flatnonzero(mask):
            if self._rngs[i] is None:
                self._rngs[i], _ = seeding.np_random(None)
            self._start(i, self._rngs[i])
        if mask.any():
            self._after_reset(mask)
        self._elapsed[mask] = 0
        return self._obs()

    def _check_actions(self, actions) -> np.ndarray:
        actions = np.asarray(actions)
        if actions.shape != (self.n_envs,) or not np.issubdtype(actions.dtype, np.integer) \
                or ((actions < 0) | (actions >= self._n_actions)).any():
            raise ValueError(f"actions must be an integer array of shape ({self.n_envs},) with "
                             f"values in 0..{self._n_actions - 1}, got {actions!r}")
        return actions
