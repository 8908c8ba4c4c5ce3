"""The fast update (`update="fast"`, the default): `DQN.update`'s step with its gradient written out.

`dqn.DQN` is the learner to read: its `loss` goes through autograd and `torch.optim.Adam`. For
networks this small, autograd's and the per-tensor optimizer's bookkeeping cost more than the
arithmetic, so the default takes the same step by hand:

1. dL/dQ at the taken actions, from the TD error (`update`);
2. the backward pass through the batched MLP, three lines per layer (`backward`), into the
   network's flat gradient;
3. one optimizer step over the flat weights: torch's fused Adam kernel (`FlatAdam`), or plain SGD
   (`FlatSGD`).

2-3× faster than the autograd update at these sizes (bench/PROFILE.md), and the same numbers bit
for bit (tests/test_reference.py holds the two updates to the same record tables;
tests/test_replay_dqn.py checks `backward` against autograd).
"""

from __future__ import annotations

import numpy as np
import torch
from torch.optim.adam import adam as functional_adam

from .networks import clip_per_agent

__all__ = ["update", "backward", "flat_optimizer", "FlatAdam", "FlatSGD"]


def update(dqn, batch) -> np.ndarray:
    """`dqn.update(batch)` for `update="fast"`: dL/dQ at the taken action, then `backward`, then the
    flat optimizer's step. Returns each agent's TD loss [n] (the value `DQN.loss` computes)."""
    obs, action, y = dqn.td_inputs(batch)
    q_all = dqn.q_network.forward_train(obs)
    diff = q_all.gather(-1, action).squeeze(-1) - y  # [n, b]
    inv_b = 1.0 / diff.shape[1]
    if dqn.loss_kind == "mse":
        per_agent = diff.square().mean(dim=1)
        grad = (diff * 2.0) * inv_b
    else:  # smooth L1 with β = 1
        abs_diff = diff.abs()
        per_agent = torch.where(abs_diff < 1, 0.5 * diff.square(), abs_diff - 0.5).mean(dim=1)
        grad = diff.clamp(-1.0, 1.0) * inv_b
    grad_q = torch.zeros_like(q_all).scatter_(-1, action, grad.unsqueeze(-1))
    backward(dqn.q_network, grad_q)
    if dqn.max_grad_norm is not None:
        clip_per_agent(dqn.q_network.views(dqn.q_network.grad_flat), dqn.max_grad_norm)
    dqn.optimizer.step()
    return per_agent.numpy()


def backward(net, grad_q: torch.Tensor) -> None:
    """Write dL/dθ into `net.grad_flat` (a `networks.QNetwork`), given dL/dQ [n, batch, n_actions]
    of its last `forward_train`."""
    g = grad_q
    if net.dueling:  # Q = V + A − mean(A): dV = Σ_a dQ, dA = dQ − mean_a dQ
        g = torch.cat([grad_q.sum(-1, keepdim=True), grad_q - grad_q.mean(-1, keepdim=True)], dim=-1)
    for layer in range(len(net.weights) - 1, -1, -1):
        h = net.activations[layer]
        torch.bmm(h.transpose(1, 2), g, out=net.grad_weights[layer])  # dW = hᵀ g
        if net.head_mask is not None and layer == len(net.weights) - 1:
            net.grad_weights[layer].mul_(net.head_mask)  # the dueling head's blocks only
        torch.sum(g, dim=1, keepdim=True, out=net.grad_biases[layer])  # db = Σ_batch g
        if layer:  # through the ReLU: zero where its output h was 0 (autograd's own op)
            dh = torch.bmm(g, net.weights[layer].transpose(1, 2), out=net.scratch(("dh", layer), h.shape))
            g = torch.ops.aten.threshold_backward.grad_input(dh, h, 0, grad_input=net.scratch(("dz", layer), h.shape))


def flat_optimizer(optimizer: str, net, lr: float, fused: bool = True):
    """The fast update's optimizer ("adam" or "sgd") over `net`'s flat weights and gradient."""
    if optimizer == "sgd":
        return FlatSGD(net.flat, net.grad_flat, lr)
    return FlatAdam(net.flat, net.grad_flat, lr, fused=fused)


class FlatAdam:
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


class FlatSGD:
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
