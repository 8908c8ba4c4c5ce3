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

    def uniform(self, step: int, stream: int, size: int = 1) -> np.ndarray:
        """Draws of shape [n_agents, size] for this global step and stream."""
        counter = np.uint64(((int(step) * 4 + stream) << 20) % 2**64) + np.arange(size, dtype=np.uint64)
        z = _splitmix64(self.keys[:, None] ^ _splitmix64(counter)[None, :])
        return (z >> np.uint64(11)).astype(np.float64) * (1.0 / 2**53)

    def integers(self, step: int, stream: int, high, size: int = 1) -> np.ndarray:
        """Integers in [0, high) of shape [n_agents, size]; `high` is a scalar or [n_agents, 1]."""
        return (self.uniform(step, stream, size) * high).astype(np.int64)
