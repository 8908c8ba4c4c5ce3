"""The DQN family for N agents in lockstep: DQN (eq. 4), Double DQN (eq. 5), Dueling DQN (eq. 6).

One `DQN` object holds all agents' online and target networks (weights [n_agents, ...]) and a
single Adam optimizer. Adam works elementwise, so one optimizer over the stacked weights is N
independent optimizers; the summed loss gives each agent the gradient of its own loss.
"""

from __future__ import annotations

import copy

import numpy as np
import torch
import torch.nn.functional as F

from .networks import QNetwork

__all__ = ["ALGOS", "DQN", "linear_epsilon", "td_target"]

ALGOS = ("dqn", "double", "dueling")
"""Algorithm names: DQN (eq. 4), Double DQN (eq. 5), Dueling DQN (eq. 6, DQN target)."""


def linear_epsilon(step: int, start: float, end: float, decay_steps: int) -> float:
    """ε of ε-greedy at `step`: linear from `start` to `end` over `decay_steps`, then `end`."""
    if step >= decay_steps:
        return end
    return start + (step / decay_steps) * (end - start)


def td_target(reward, terminated, next_q_target, gamma: float, next_q_online=None):
    """TD targets y [n_agents, batch].

    DQN (eq. 4): y = r + γ·(1 − terminated)·max_a' Q(s', a'; θ⁻).
    Double DQN (eq. 5), when `next_q_online` is given: the online network picks
    a* = argmax_a' Q(s', a'; θ), the target network values it: y = r + γ·(1 − term)·Q(s', a*; θ⁻).
    Only `terminated` stops bootstrapping: a time-limit truncation still bootstraps.

    Shapes: reward, terminated [n, b]; next_q_* [n, b, n_actions].
    """
    if next_q_online is None:
        next_v = next_q_target.max(dim=-1).values
    else:
        a_star = next_q_online.argmax(dim=-1, keepdim=True)
        next_v = next_q_target.gather(-1, a_star).squeeze(-1)
    return reward + gamma * (1.0 - terminated) * next_v


class DQN:
    """Online and target Q-networks of N agents, their optimizer and the update step.

    Args:
        algo: one of `ALGOS`.
        seeds: one int per agent; agent i's initial weights come from its seed alone.
        obs_dim, n_actions: sizes of the env's observation and action spaces.
        hidden: hidden layer widths.
        lr: Adam learning rate (paper: 1e-4).
        gamma: discount γ.
        loss: "mse" (the paper's squared TD error) or "huber" (smooth L1).
        max_grad_norm: clip each agent's gradient to this global norm; None = no clipping.
    """

    def __init__(self, algo: str, seeds, obs_dim: int, n_actions: int, hidden=(64, 64), lr: float = 1e-4,
                 gamma: float = 0.9, loss: str = "mse", max_grad_norm: float | None = None):
        if algo not in ALGOS:
            raise ValueError(f"algo must be one of {ALGOS}, got {algo!r}")
        if loss not in ("mse", "huber"):
            raise ValueError(f"loss must be 'mse' or 'huber', got {loss!r}")
        rngs = [np.random.default_rng(np.random.SeedSequence([int(s), 0x5EED])) for s in seeds]
        self.algo, self.gamma, self.max_grad_norm = algo, gamma, max_grad_norm
        self.loss_fn = F.mse_loss if loss == "mse" else F.smooth_l1_loss
        self.q_network = QNetwork(rngs, obs_dim, n_actions, hidden, dueling=algo == "dueling")
        self.target_network = copy.deepcopy(self.q_network).requires_grad_(False)
        self.optimizer = torch.optim.Adam(self.q_network.parameters(), lr=lr, foreach=True)
        self.params = list(self.q_network.parameters())

    @torch.inference_mode()
    def greedy_actions(self, obs: np.ndarray) -> np.ndarray:
        """argmax_a Q(s, a; θ) per agent: obs [n_agents, obs_dim] → actions [n_agents] int64."""
        q = self.q_network(torch.from_numpy(obs).unsqueeze(1))
        return q.squeeze(1).argmax(dim=-1).numpy()

    def update(self, obs, action, reward, next_obs, terminated) -> torch.Tensor:
        """One gradient step for every agent on its minibatch (numpy arrays [n, b, ...]).

        Returns each agent's TD loss [n_agents] (a detached tensor: no host sync here).
        """
        obs, next_obs = torch.from_numpy(obs), torch.from_numpy(next_obs)
        action = torch.from_numpy(action)
        reward, terminated = torch.from_numpy(reward), torch.from_numpy(terminated)
        with torch.no_grad():
            next_q_online = self.q_network(next_obs) if self.algo == "double" else None
            y = td_target(reward, terminated, self.target_network(next_obs), self.gamma, next_q_online)
        q = self.q_network(obs).gather(-1, action.unsqueeze(-1)).squeeze(-1)
        per_agent = self.loss_fn(q, y, reduction="none").mean(dim=1)
        self.optimizer.zero_grad(set_to_none=False)
        per_agent.sum().backward()
        if self.max_grad_norm is not None:
            self._clip_per_agent(self.max_grad_norm)
        self.optimizer.step()
        return per_agent.detach()

    def _clip_per_agent(self, max_norm: float) -> None:
        grads = [p.grad for p in self.params]
        sq = torch.stack([g.pow(2).flatten(1).sum(1) for g in grads]).sum(0)
        scale = (max_norm / (sq.sqrt() + 1e-6)).clamp(max=1.0)
        for g in grads:
            g.mul_(scale.view(-1, *([1] * (g.dim() - 1))))

    def sync_target(self) -> None:
        """Hard target update θ⁻ ← θ (every C steps)."""
        self.target_network.load_state_dict(self.q_network.state_dict())
