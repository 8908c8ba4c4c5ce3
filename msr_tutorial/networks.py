"""Q-networks for N agents at once: every weight carries a leading agent axis.

One `torch.baddbmm` per layer computes all agents' layers in a single call, so N agents cost
one forward and one backward, not N. Agents never share parameters: agent i's gradient is
the gradient of its own loss. N = 1 is the plain single-network case.

All parameters live in one flat tensor (`QNetwork.flat`, with views per layer), so an optimizer
updates every agent's every weight with a handful of elementwise ops. `DQN.loss` differentiates
the network with autograd (`forward_with`); the default fast update uses `forward_train` and the
hand-written backward of `fast.py`. Hidden layers write into buffers kept between calls
(`Scratch`, which says why).
"""

from __future__ import annotations

import math

import numpy as np
import torch

__all__ = ["QNetwork", "Scratch", "mlp_forward", "clip_per_agent"]


def mlp_forward(weights, biases, obs: torch.Tensor, head_mask: torch.Tensor | None = None,
                activations: list | None = None, scratch: Scratch | None = None, slot: str = ""):
    """Q(s, ·) of a batched MLP: [Linear, ReLU] × hidden, Linear; with `head_mask`, a dueling head.

    weights[l] [n_agents, in, out], biases[l] [n_agents, 1, out], obs [n_agents, batch, obs_dim]
    → Q [n_agents, batch, n_actions]. Appends each layer's input to `activations` if given.

    Dueling (eq. 6, Wang et al. 2016): after the shared trunk, two streams with a hidden layer
    each, V(s) from one and A(s, ·) from the other, combined as Q = V + A − mean_a A (the mean
    subtraction makes V and A identifiable; the paper's eq. 6 writes the plain sum). The streams'
    hidden layers are computed as one layer [trunk, 2·trunk] (its output is [h_V, h_A]) and their
    output layers as one block-diagonal layer [2·trunk, 1 + n_actions]: V reads only h_V, A only
    h_A. `head_mask` (1 on the two blocks, 0 elsewhere) is multiplied into that last weight, so
    its off-block entries stay 0 and get no gradient. One matmul per layer instead of two also
    keeps a width-1 V layer from rounding differently with the batch size: an agent's run must
    not depend on the batch it trains in.

    With `scratch` (no autograd), the hidden layers' outputs and the masked dueling weight are
    written into its tensors of `slot` (the same kernels, the same numbers); the returned
    Q-values are always a new tensor.
    """
    h = obs
    last = len(weights) - 1
    for layer, (w, b) in enumerate(zip(weights, biases)):
        if activations is not None:
            activations.append(h)
        if layer == last and head_mask is not None:
            w = w * head_mask if scratch is None else \
                torch.mul(w, head_mask, out=scratch((slot, "mask"), w.shape, w.dtype))
        if layer < last and scratch is not None:
            out = scratch((slot, layer), (*h.shape[:-1], w.shape[-1]), w.dtype)
            h = torch.baddbmm(b, h, w, out=out).relu_()
            continue
        h = torch.baddbmm(b, h, w)
        if layer < last:
            h = torch.relu(h)
    if head_mask is None:
        return h
    value, adv = h[..., :1], h[..., 1:]
    return value + adv - adv.mean(dim=-1, keepdim=True)


class QNetwork:
    """A batched MLP Q-network (plain or dueling, paper Fig. 1).

    Args:
        rngs: one `numpy.random.Generator` per agent; agent i's initial weights are drawn from
            rngs[i] alone, like `nn.Linear` (uniform ±1/sqrt(fan_in)), layer by layer.
        obs_dim, n_actions: input and output sizes.
        hidden: widths of the hidden layers.
        dueling: use the dueling head: after the hidden layers (the trunk), a value stream and
            an advantage stream with a hidden layer of the trunk's last width each (see
            `mlp_forward`).

    Attributes: `flat` (all parameters, one 1-D tensor), `weights`/`biases` (views into it,
    [n_agents, in, out] / [n_agents, 1, out]), and `grad_flat` with `grad_weights`/`grad_biases`
    of the same layout, filled by `fast.backward`; `head_mask` [1, 2·width, 1 + n_actions] (dueling)
    or None.
    """

    def __init__(self, rngs, obs_dim: int, n_actions: int, hidden=(64, 64), dueling: bool = False):
        self.n_agents, self.dueling = len(rngs), dueling
        width = hidden[-1] if hidden else obs_dim
        heads = [2 * width, 1 + n_actions] if dueling else [n_actions]  # dueling: [h_V, h_A], [V, A]
        self.sizes = [obs_dim, *hidden, *heads]
        self.shapes = [s for i, o in zip(self.sizes[:-1], self.sizes[1:]) for s in ((i, o), (1, o))]
        total = sum(self.n_agents * a * b for a, b in self.shapes)
        total += -total % 64  # padding: the fused optimizer kernel then takes no scalar tail
        self.flat = torch.zeros(total)
        self.grad_flat = torch.zeros(total)
        params, grads = self.views(self.flat), self.views(self.grad_flat)
        self.weights, self.biases = params[0::2], params[1::2]
        self.grad_weights, self.grad_biases = grads[0::2], grads[1::2]
        self.head_mask = None
        if dueling:
            self.head_mask = torch.zeros(1, 2 * width, 1 + n_actions)
            self.head_mask[:, :width, :1] = 1.0  # V ← h_V
            self.head_mask[:, width:, 1:] = 1.0  # A ← h_A
        for layer, (w, b) in enumerate(zip(self.weights, self.biases)):
            fan_in = w.shape[1] // 2 if self.head_mask is not None and layer == len(self.weights) - 1 else w.shape[1]
            bound = 1.0 / math.sqrt(fan_in)  # like nn.Linear; each dueling output reads one stream
            w.copy_(torch.from_numpy(np.stack([r.uniform(-bound, bound, w.shape[1:]) for r in rngs])))
            b.copy_(torch.from_numpy(np.stack([r.uniform(-bound, bound, b.shape[1:]) for r in rngs])))
        if self.head_mask is not None:
            self.weights[-1].mul_(self.head_mask)
        self.activations: list[torch.Tensor] = []
        self.scratch = Scratch()  # the hidden layers' outputs and gradients, reused (module docstring)

    def views(self, flat: torch.Tensor) -> list[torch.Tensor]:
        """`flat` (this network's layout) as [W_0, b_0, W_1, b_1, ...], each [n_agents, in, out] /
        [n_agents, 1, out]; views, not copies."""
        out, offset = [], 0
        for a, b in self.shapes:
            size = self.n_agents * a * b
            out.append(flat[offset:offset + size].view(self.n_agents, a, b))
            offset += size
        return out

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        """Q-values, no gradient bookkeeping: obs [n, batch, obs_dim] → [n, batch, n_actions]."""
        return mlp_forward(self.weights, self.biases, obs, self.head_mask, scratch=self.scratch, slot="call")

    def forward_with(self, flat: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
        """Q-values computed from the weights `flat` (e.g. a Parameter that autograd tracks)."""
        params = self.views(flat)
        return mlp_forward(params[0::2], params[1::2], obs, self.head_mask)

    def forward_train(self, obs: torch.Tensor) -> torch.Tensor:
        """Like `__call__`, keeping each layer's input in `activations` for the hand-written
        backward (`fast.backward`)."""
        self.activations = []
        return mlp_forward(self.weights, self.biases, obs, self.head_mask, self.activations, self.scratch, "train")

    def copy_from(self, other: QNetwork) -> None:
        self.flat.copy_(other.flat)

    def agent_params(self, i: int) -> list[torch.Tensor]:
        """Agent i's parameters (copies), [W_0, b_0, W_1, b_1, ...] without the agent axis."""
        return [p[i].clone() for p in self.views(self.flat)]

    def set_agent_params(self, i: int, params: list[torch.Tensor]) -> None:
        """Overwrite agent i's parameters with `params` (as returned by `agent_params`)."""
        views = self.views(self.flat)
        if len(params) != len(views) or any(p.shape != v.shape[1:] for p, v in zip(params, views)):
            raise ValueError(f"params do not fit this network: shapes {[tuple(p.shape) for p in params]}, "
                             f"expected {[tuple(v.shape[1:]) for v in views]}")
        for v, p in zip(views, params):
            v[i].copy_(p)


class Scratch:
    """Tensors reused from call to call: `scratch(slot, shape, dtype)` returns the same
    uninitialized tensor for the same slot, shape and dtype every time (a kernel writes it with
    `out=`).

    Why: torch allocates CPU tensors with `posix_memalign`, and glibc's malloc (2.36 here) does not
    reuse a freed aligned block for the next aligned request of the same size once small
    allocations have landed beside it (glibc bug 14581). A training step allocated a dozen such
    blocks and freed them again, between the small allocations of a Box2D env (LunarLander), and
    the process heap grew without bound, by tens of MB a minute, with almost all of it free.
    Reused buffers take the same kernels (`out=`) and give the same numbers bit for bit.

    Holds at most `limit` tensors; a new one beyond that drops the oldest (shapes that change
    from call to call, e.g. the running envs of an evaluation, keep no more than that alive).
    """

    def __init__(self, limit: int = 32):
        self.limit = limit
        self._tensors: dict[tuple, torch.Tensor] = {}

    def __call__(self, slot, shape, dtype: torch.dtype = torch.float32) -> torch.Tensor:
        key = (slot, tuple(shape), dtype)
        tensor = self._tensors.get(key)
        if tensor is None:
            if len(self._tensors) >= self.limit:
                del self._tensors[next(iter(self._tensors))]
            with torch.inference_mode(False):  # a normal tensor, also when first asked for under inference mode
                tensor = self._tensors[key] = torch.empty(key[1], dtype=dtype)
        return tensor

    def __len__(self) -> int:
        return len(self._tensors)


@torch.no_grad()
def clip_per_agent(grads: list[torch.Tensor], max_norm: float) -> None:
    """Scale each agent's gradient (the [n_agents, ...] tensors `grads`) to a global norm ≤ max_norm."""
    sq = torch.stack([g.pow(2).flatten(1).sum(1) for g in grads]).sum(0)
    scale = (max_norm / (sq.sqrt() + 1e-6)).clamp(max=1.0)
    for g in grads:
        g.mul_(scale.view(-1, *([1] * (g.dim() - 1))))
