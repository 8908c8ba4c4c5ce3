"""The DQN family for N agents in lockstep: DQN (eq. 4), Double DQN (eq. 5), Dueling DQN (eq. 6).

One `DQN` object holds all agents' online and target networks (weights [n_agents, ...], all in
one flat tensor) and a single Adam optimizer (or plain SGD, `optimizer="sgd"`). Both work
elementwise, so one optimizer over the stacked weights is N independent optimizers; each agent's
gradient is the gradient of its own loss.

This module is the learner as you would write it: `DQN.loss(batch)` is the per-agent TD loss
(eq. 4-6), written as for one network, and `update` is `loss.sum().backward()` and a
`torch.optim.Adam` step. That is `update="autograd"`. The default, `update="fast"` (`fast.py`),
takes the same step with the loss's gradient written out by hand and one fused Adam kernel over
the flat weights, 2-3× faster for these small networks (bench/PROFILE.md); both give the same
numbers bit for bit (tests/test_reference.py).

The networks' own weight tensors never require grad (the autograd update's Parameter is a second
tensor over the same memory), so acting and the fast update build no graph without any
`torch.no_grad()`; at N = 1 that context manager would cost more than the greedy forward.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from . import checks, fast
from .config import ALGOS, OPTIMIZERS, UPDATES
from .networks import QNetwork, clip_per_agent
from .replay import Batch

__all__ = ["ALGOS", "UPDATES", "OPTIMIZERS", "DQN", "linear_epsilon", "td_target"]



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
        lr: the optimizer's learning rate (paper, Adam: 1e-4).
        gamma: discount γ.
        loss: "mse" (the paper's squared TD error) or "huber" (smooth L1).
        max_grad_norm: clip each agent's gradient to this global norm; None = no clipping.
        fused_adam: torch's fused Adam kernel (one pass over the weights); False: its foreach
            kernel. Either way both updates give the same numbers.
        update: "fast" or "autograd" (see the module docstring).
        optimizer: "adam" or "sgd" (`OPTIMIZERS`); with "sgd", `fused_adam` does not apply.
    """

    def __init__(self, algo: str, seeds, obs_dim: int, n_actions: int, hidden=(64, 64), lr: float = 1e-4,
                 gamma: float = 0.9, loss: str = "mse", max_grad_norm: float | None = None,
                 fused_adam: bool = True, update: str = "fast", optimizer: str = "adam"):
        checks.choice(algo, "algo", ALGOS)
        checks.choice(optimizer, "optimizer", OPTIMIZERS)
        checks.choice(loss, "loss", ("mse", "huber"))
        checks.choice(update, "update", UPDATES)
        rngs = [np.random.default_rng(np.random.SeedSequence([int(s), 0x5EED])) for s in seeds]
        self.algo, self.gamma, self.loss_kind, self.max_grad_norm = algo, gamma, loss, max_grad_norm
        self.update_kind = update
        self.q_network = QNetwork(rngs, obs_dim, n_actions, hidden, dueling=algo == "dueling")
        self.target_network = QNetwork(rngs, obs_dim, n_actions, hidden, dueling=algo == "dueling")
        self.target_network.copy_from(self.q_network)
        # A Parameter over the same memory as the online network's weights, for `loss`: what
        # autograd differentiates and Adam steps is what the network computes with.
        self.parameters = torch.nn.Parameter(self.q_network.flat)
        if update == "autograd" and optimizer == "sgd":
            self.optimizer = torch.optim.SGD([self.parameters], lr=lr, foreach=False)
        elif update == "autograd":
            self.optimizer = torch.optim.Adam([self.parameters], lr=lr, fused=fused_adam, foreach=not fused_adam)
        else:  # the fast update's optimizers step the flat weights with their flat gradient
            self.optimizer = fast.flat_optimizer(optimizer, self.q_network, lr, fused_adam)

    @classmethod
    def from_config(cls, config, seeds, obs_dim: int, n_actions: int) -> DQN:
        """The learners of a `Config` (algo, network, optimizer, loss) for agents with these seeds."""
        return cls(config.algo, seeds, obs_dim, n_actions, hidden=config.hidden, lr=config.lr,
                   gamma=config.gamma, loss=config.loss, max_grad_norm=config.max_grad_norm,
                   fused_adam=config.fused_adam, update=config.update, optimizer=config.optimizer)

    def greedy_actions(self, obs: np.ndarray) -> np.ndarray:
        """argmax_a Q(s, a; θ) per agent: obs [n_agents, obs_dim] → actions [n_agents] int64."""
        return self.q_values(obs).argmax(axis=-1)

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """Q(s, ·; θ) per agent: obs [n_agents, obs_dim] → [n_agents, n_actions] float32."""
        return self.q_network(torch.from_numpy(obs).unsqueeze(1)).squeeze(1).numpy()

    def loss(self, batch: Batch) -> torch.Tensor:
        """Each agent's TD loss on its minibatch, [n_agents], differentiable in the online weights.

        y = r* + γ (1 − terminated) max_a' Q(s', a'; θ⁻)            (eq. 4, DQN and Dueling)
        y = r* + γ (1 − terminated) Q(s', argmax_a' Q(s', a'; θ); θ⁻)  (eq. 5, Double DQN)
        loss = mean over the batch of (Q(s, a; θ) − y)²  (or Huber), with r* the stored reward.
        """
        obs, action, y = self.td_inputs(batch)
        q = self.q_network.forward_with(self.parameters, obs).gather(-1, action).squeeze(-1)  # [n, b]
        if self.loss_kind == "mse":
            return (q - y).square().mean(dim=1)
        return F.smooth_l1_loss(q, y, reduction="none").mean(dim=1)

    def td_inputs(self, batch: Batch):
        """The minibatch as tensors and its TD targets (no gradient flows into y):
        obs [n, b, obs_dim], action [n, b, 1], y [n, b]."""
        obs, next_obs = torch.from_numpy(batch.obs), torch.from_numpy(batch.next_obs)
        action = torch.from_numpy(batch.action).unsqueeze(-1)
        next_q_online = self.q_network(next_obs) if self.algo == "double" else None
        y = td_target(torch.from_numpy(batch.reward), torch.from_numpy(batch.terminated),
                      self.target_network(next_obs), self.gamma, next_q_online)
        return obs, action, y

    def update(self, batch: Batch) -> np.ndarray:
        """One gradient step for every agent on its minibatch; returns each agent's TD loss [n]."""
        if self.update_kind == "fast":
            return fast.update(self, batch)
        self.optimizer.zero_grad()
        loss = self.loss(batch)
        loss.sum().backward()  # agents share no weights: each gets the gradient of its own loss
        if self.max_grad_norm is not None:
            clip_per_agent(self.q_network.views(self.parameters.grad), self.max_grad_norm)
        self.optimizer.step()
        return loss.detach().numpy()

    @torch.no_grad()
    def sync_target(self) -> None:
        """Hard target update θ⁻ ← θ (every C steps)."""
        self.target_network.copy_from(self.q_network)

    def state_dict(self) -> dict:
        return {"q_network": self.q_network.flat.clone(), "target_network": self.target_network.flat.clone(),
                "optimizer": self.optimizer.state_dict()}

    @torch.no_grad()
    def load_state_dict(self, state: dict) -> None:
        self.q_network.flat.copy_(state["q_network"])
        self.target_network.flat.copy_(state["target_network"])
        self.optimizer.load_state_dict(state["optimizer"])
