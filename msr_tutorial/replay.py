"""Replay memory for N agents in lockstep: a preallocated numpy ring buffer with an agent axis.

MSR acts here, at store time (Algorithm 1: "Store transition (s_t, a_t, r*_t, s_{t+1}) in D"):
each transition keeps the environment's raw reward beside the reward the learner will see.
All agents add one transition per global step, so one write position serves them all.
"""

from __future__ import annotations

import numpy as np

from .msr import MSRTransform

__all__ = ["ReplayBuffer"]


class ReplayBuffer:
    """Ring buffer of transitions, shape [n_agents, capacity, ...].

    Args:
        n_agents: number of agents (one independent buffer each).
        capacity: transitions kept per agent (paper: 50 000 UAV, 250 000 LunarLander).
        obs_dim: length of an observation vector.
        msr: the MSR transform applied at store time (its `enabled`/`eta` are per agent).
        terminal_scale: the stored reward of a terminating transition is multiplied by this
            (after MSR). 1 (the default) stores it as is; the UAV study's ablation uses MSR's
            typical terminal factor here with MSR off. The raw reward is never changed.
    """

    def __init__(self, n_agents: int, capacity: int, obs_dim: int, msr: MSRTransform,
                 terminal_scale: float = 1.0):
        if capacity <= 0:
            raise ValueError(f"capacity must be > 0, got {capacity}")
        if not (np.isfinite(terminal_scale) and terminal_scale > 0):
            raise ValueError(f"terminal_scale must be finite and > 0, got {terminal_scale!r}")
        self.terminal_scale = float(terminal_scale)
        if msr.enabled.shape != (n_agents,):
            raise ValueError(f"msr has {msr.enabled.shape[0]} agents, the buffer {n_agents}")
        self.n_agents, self.capacity, self.msr = n_agents, capacity, msr
        shape = (n_agents, capacity)
        self.obs = np.zeros(shape + (obs_dim,), np.float32)
        self.next_obs = np.zeros(shape + (obs_dim,), np.float32)
        self.action = np.zeros(shape, np.int64)
        self.raw_reward = np.zeros(shape, np.float32)
        self.reward = np.zeros(shape, np.float32)  # what the learner sees: r* where MSR modified
        self.terminated = np.zeros(shape, np.float32)
        self.pos = 0
        self.size = 0
        self._offsets = np.arange(n_agents)[:, None] * capacity  # row of (agent, 0) in the flat view

    def add(self, obs, action, raw_reward, next_obs, terminated, done):
        """Store one transition per agent. All arrays have a leading [n_agents] axis.

        `terminated` stops bootstrapping; `done` (terminated or truncated) ends the episode
        for MSR's r_{t−1}. Returns (stored reward [n] float64, MSR-modified [n] bool).
        """
        stored, modified = self.msr(raw_reward, done)
        if self.terminal_scale != 1.0:
            stored = np.where(terminated, stored * self.terminal_scale, stored)
        p = self.pos
        self.obs[:, p] = obs
        self.next_obs[:, p] = next_obs
        self.action[:, p] = action
        self.raw_reward[:, p] = raw_reward
        self.reward[:, p] = stored
        self.terminated[:, p] = terminated
        self.pos = (p + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)
        return stored, modified

    def sample(self, idx: np.ndarray):
        """Gather minibatches at indices `idx` [n_agents, batch] (each in [0, size)).

        Returns (obs [n, b, obs_dim], action [n, b], reward [n, b] (stored), next_obs, terminated).
        """
        flat = (idx + self._offsets).ravel()
        n, b = idx.shape

        def take(arr):
            return np.take(arr.reshape(n * self.capacity, -1), flat, axis=0).reshape(n, b, *arr.shape[2:])

        return take(self.obs), take(self.action), take(self.reward), take(self.next_obs), take(self.terminated)
