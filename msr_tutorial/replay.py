"""Replay memory for N agents in lockstep: a preallocated numpy ring buffer with an agent axis.

It stores what it is given: each transition keeps the environment's raw reward beside the
reward the learner will see (`stored`: MSR's r*_t, or the raw reward for an agent without MSR).
The buffer knows nothing about MSR; `Trainer.step` applies it before `add` (Algorithm 1:
"Store transition (s_t, a_t, r*_t, s_{t+1}) in D"). All agents add one transition per global
step, so one write position serves them all.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .checks import count

__all__ = ["Batch", "ReplayBuffer"]


class Batch(NamedTuple):
    """A minibatch per agent: numpy arrays with leading axes [n_agents, batch]."""

    obs: np.ndarray
    """s_j [n, b, obs_dim] float32"""
    action: np.ndarray
    """a_j [n, b] int64"""
    reward: np.ndarray
    """the stored reward r*_j [n, b] float32 (what the TD target uses)"""
    next_obs: np.ndarray
    """s_{j+1} [n, b, obs_dim] float32"""
    terminated: np.ndarray
    """1.0 where the episode terminated at s_{j+1} (no bootstrap), else 0.0 [n, b] float32"""


class ReplayBuffer:
    """Ring buffer of transitions, shape [n_agents, capacity, ...].

    Args:
        n_agents: number of agents (one independent buffer each).
        capacity: transitions kept per agent (paper: 50 000 UAV, 250 000 LunarLander).
        obs_dim: length of an observation vector.
    """

    def __init__(self, n_agents: int, capacity: int, obs_dim: int):
        n_agents, capacity = count(n_agents, "n_agents"), count(capacity, "capacity")
        self.n_agents, self.capacity = n_agents, capacity
        shape = (n_agents, capacity)
        self.obs = np.zeros(shape + (obs_dim,), np.float32)
        self.next_obs = np.zeros(shape + (obs_dim,), np.float32)
        self.action = np.zeros(shape, np.int64)
        self.raw_reward = np.zeros(shape, np.float32)
        self.reward = np.zeros(shape, np.float32)  # what the learner sees
        self.terminated = np.zeros(shape, np.float32)
        self.pos = 0
        self.size = 0
        self._offsets = np.arange(n_agents)[:, None] * capacity  # row of (agent, 0) in the flat view

    def add(self, obs, action, raw_reward, stored_reward, next_obs, terminated) -> None:
        """Store one transition per agent; every array has a leading [n_agents] axis."""
        p = self.pos
        self.obs[:, p] = obs
        self.next_obs[:, p] = next_obs
        self.action[:, p] = action
        self.raw_reward[:, p] = raw_reward
        self.reward[:, p] = stored_reward
        self.terminated[:, p] = terminated
        self.pos = (p + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, idx: np.ndarray) -> Batch:
        """The minibatches at indices `idx` [n_agents, batch] (each in [0, size))."""
        flat = (idx + self._offsets).ravel()
        n, b = idx.shape

        def take(arr):
            return np.take(arr.reshape(n * self.capacity, -1), flat, axis=0).reshape(n, b, *arr.shape[2:])

        return Batch(take(self.obs), take(self.action), take(self.reward), take(self.next_obs),
                     take(self.terminated))
