"""Counter-based random numbers, one independent stream per agent, vectorized over agents.

Each draw is a hash (SplitMix64) of (agent key, global step, stream, slot), so an agent's
exploration and minibatch indices depend only on its own seed and the step — not on how
many agents share the batch, and with no generator state to checkpoint. Agents that share a
seed (say DQN with and without MSR) share their random numbers too: common random numbers,
which make paired comparisons less noisy.
"""

from __future__ import annotations

import numpy as np

__all__ = ["AgentRandom"]

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


def _splitmix64(z: np.ndarray) -> np.ndarray:
    z = z + _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


class AgentRandom:
    """Uniform draws in [0, 1) for N agents, keyed by their seeds.

    Streams: 0 = ε-greedy coin, 1 = random action, 2 = minibatch indices.
    """

    EXPLORE, ACTION, SAMPLE = 0, 1, 2

    def __init__(self, seeds):
        seeds = [int(s) for s in seeds]
        self.keys = np.array([np.random.SeedSequence(s).generate_state(1, np.uint64)[0] for s in seeds],
                             dtype=np.uint64)
        self._cache: dict[tuple[int, int], tuple[int, np.ndarray]] = {}

    BLOCK = 256
    """Steps drawn at once per stream: the hot loop reads a cached slice instead of hashing."""

    def _hash(self, steps: np.ndarray, stream: int, size: int) -> np.ndarray:
        """Uniform draws [n_agents, len(steps), size] for the given global steps of one stream."""
        base = ((steps.astype(np.uint64) * np.uint64(4) + np.uint64(stream)) << np.uint64(20))
        counter = base[:, None] + np.arange(size, dtype=np.uint64)[None, :]
        z = _splitmix64(self.keys[:, None, None] ^ _splitmix64(counter)[None])
        return (z >> np.uint64(11)).astype(np.float64) * (1.0 / 2**53)

    def uniform(self, step: int, stream: int, size: int = 1) -> np.ndarray:
        """Draws of shape [n_agents, size] for this global step and stream (a pure function of
        seed, step, stream and slot; blocks of `BLOCK` steps are computed at once and cached)."""
        start = step - step % self.BLOCK
        cached = self._cache.get((stream, size))
        if cached is None or cached[0] != start:
            cached = (start, self._hash(np.arange(start, start + self.BLOCK), stream, size))
            self._cache[(stream, size)] = cached
        return cached[1][:, step - start]

    def integers(self, step: int, stream: int, high, size: int = 1) -> np.ndarray:
        """Integers in [0, high) of shape [n_agents, size]; `high` is a scalar or [n_agents, 1]."""
        return (self.uniform(step, stream, size) * high).astype(np.int64)
