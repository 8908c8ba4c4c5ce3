"""The DQN family for N agents in lockstep: DQN (eq. 4), Double DQN (eq. 5), Dueling DQN (eq. 6).

One `DQN` object holds all agents' online and target networks (weights [n_agents, ...], all in
one flat tensor) and a single Adam optimizer (or plain SGD, `optimizer="sgd"`). Both work
elementwise, so one optimizer over the stacked weights is N independent optimizers; each agent's
gradient is the gradient of its own loss.

Two ways to take a gradient step, with the same result:
- `update="autograd"`: `DQN.loss(batch)` is the per-agent TD loss, written as you would write it
  for one network; `loss.sum().backward()` and `torch.optim.Adam` do the rest. Read this one.
- `update="fast"` (the default): the same loss with its gradient written out by hand
  (`QNetwork.backward`) and one fused Adam kernel over the flat weights, 2-3× faster for these
  small networks (see bench/PROFILE.md). Both give the same numbers bit for bit, with the fused
  Adam kernel or without (tests/test_reference.py).

The networks' own weight tensors never require grad (the autograd update's Parameter is a second
tensor over the same memory), so acting and the fast update build no graph without any
`torch.no_grad()`; at N = 1 that context manager would cost more than the greedy forward.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch.optim.adam import adam as functional_adam

from . import checks
from .networks import QNetwork
from .replay import Batch

__all__ = ["ALGOS", "UPDATES", "OPTIMIZERS", "Adam", "SGD", "DQN", "linear_epsilon", "td_target"]

ALGOS = ("dqn", "double", "dueling")
"""Algorithm names: DQN (eq. 4), Double DQN (eq. 5), Dueling DQN (eq. 6, DQN target)."""
UPDATES = ("fast", "autograd")
"""How `DQN.update` takes its gradient step: hand-written backward + fused Adam, or autograd."""
OPTIMIZERS = ("adam", "sgd")
"""The optimizers: Adam (the paper's), or plain SGD (no momentum), whose step scales with the
gradient, so with the rewards, where Adam's does not."""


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


class Adam:
    """Adam (no weight decay) on one flat tensor holding every agent's every weight.

    It calls torch's functional Adam, `torch.optim.adam.adam`: the kernels of
    `torch.optim.Adam` without its per-step Python bookkeeping, which costs more than a fused
    update of a small network. Adam is elementwise, so this is N independent optimizers.

    Args:
        param, grad: the flat weights and their gradient (same shape).
        lr: learning rate. fused: one fused kernel (fast) or the foreach kernels (the exact
            rounding of a per-layer `torch.optim.Adam(foreach=True)`).
    """

    def __init__(self, param: torch.Tensor, grad: torch.Tensor, lr: float, fused: bool = True,
                 betas=(0.9, 0.999), eps: float = 1e-8):
        self.param, self.grad, self.lr, self.fused, self.betas, self.eps = param, grad, lr, fused, betas, eps
        self.exp_avg, self.exp_avg_sq = torch.zeros_like(param), torch.zeros_like(param)
        self.steps = torch.zeros(())  # float32, as torch.optim.Adam keeps it

    def step(self) -> None:
        functional_adam([self.param], [self.grad], [self.exp_avg], [self.exp_avg_sq], [], [self.steps],
                        foreach=not self.fused, fused=self.fused, amsgrad=False, beta1=self.betas[0],
                        beta2=self.betas[1], lr=self.lr, weight_decay=0.0, eps=self.eps, maximize=False)

    def state_dict(self) -> dict:
        return {"exp_avg": self.exp_avg.clone(), "exp_avg_sq": self.exp_avg_sq.clone(), "steps": self.steps.clone()}

    def load_state_dict(self, state: dict) -> None:
        for name in ("exp_avg", "exp_avg_sq", "steps"):
            getattr(self, name).copy_(state[name])


class SGD:
    """Plain gradient descent, θ ← θ − lr·∇ (no momentum, no weight decay), on one flat tensor: the
    arithmetic of `torch.optim.SGD(foreach=False)` (one `add_` with alpha = −lr), so the fast and the
    autograd update stay equal bit for bit. It keeps no state."""

    def __init__(self, param: torch.Tensor, grad: torch.Tensor, lr: float):
        self.param, self.grad, self.lr = param, grad, lr

    def step(self) -> None:
        self.param.add_(self.grad, alpha=-self.lr)

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        pass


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
        elif optimizer == "sgd":
            self.optimizer = SGD(self.q_network.flat, self.q_network.grad_flat, lr)
        else:
            self.optimizer = Adam(self.q_network.flat, self.q_network.grad_flat, lr, fused=fused_adam)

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
        obs, action, y = self._inputs(batch)
        q = self.q_network.forward_with(self.parameters, obs).gather(-1, action).squeeze(-1)  # [n, b]
        if self.loss_kind == "mse":
            return (q - y).square().mean(dim=1)
        return F.smooth_l1_loss(q, y, reduction="none").mean(dim=1)

    def _inputs(self, batch: Batch):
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
            return self._fast_update(batch)
        self.optimizer.zero_grad()
        loss = self.loss(batch)
        loss.sum().backward()  # agents share no weights: each gets the gradient of its own loss
        if self.max_grad_norm is not None:
            self._clip_per_agent(self.q_network.views(self.parameters.grad), self.max_grad_norm)
        self.optimizer.step()
        return loss.detach().numpy()

    def _fast_update(self, batch: Batch) -> np.ndarray:
        """`update` with the gradient of `loss` written out: dL/dQ at the taken action, then
        `QNetwork.backward`, then the fused Adam."""
        obs, action, y = self._inputs(batch)
        q_all = self.q_network.forward_train(obs)
        diff = q_all.gather(-1, action).squeeze(-1) - y  # [n, b]
        inv_b = 1.0 / diff.shape[1]
        if self.loss_kind == "mse":
            per_agent = diff.square().mean(dim=1)
            grad = (diff * 2.0) * inv_b
        else:  # smooth L1 with β = 1
            abs_diff = diff.abs()
            per_agent = torch.where(abs_diff < 1, 0.5 * diff.square(), abs_diff - 0.5).mean(dim=1)
            grad = diff.clamp(-1.0, 1.0) * inv_b
        grad_q = torch.zeros_like(q_all).scatter_(-1, action, grad.unsqueeze(-1))
        self.q_network.backward(grad_q)
        if self.max_grad_norm is not None:
            self._clip_per_agent(self.q_network.views(self.q_network.grad_flat), self.max_grad_norm)
        self.optimizer.step()
        return per_agent.numpy()

    @staticmethod
    @torch.no_grad()
    def _clip_per_agent(grads: list[torch.Tensor], max_norm: float) -> None:
        """Scale each agent's gradient (the [n_agents, ...] tensors `grads`) to a global norm ≤ max_norm."""
        sq = torch.stack([g.pow(2).flatten(1).sum(1) for g in grads]).sum(0)
        scale = (max_norm / (sq.sqrt() + 1e-6)).clamp(max=1.0)
        for g in grads:
            g.mul_(scale.view(-1, *([1] * (g.dim() - 1))))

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
