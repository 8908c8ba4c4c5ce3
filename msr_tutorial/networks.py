"""Q-networks for N agents at once: every weight carries a leading agent axis.

One `torch.baddbmm` per layer computes all agents' layers in a single call, so N agents cost
one forward and one backward, not N. Agents never share parameters: agent i's gradient is
the gradient of its own loss. N = 1 is the plain single-network case.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

__all__ = ["BatchedLinear", "QNetwork"]


class BatchedLinear(nn.Module):
    """N independent linear layers: y[i] = x[i] @ W[i] + b[i].

    Shapes: x [n_agents, batch, in_features] → y [n_agents, batch, out_features].
    Initialized like `nn.Linear` (uniform ±1/sqrt(in_features)) from each agent's own seed.
    """

    def __init__(self, rngs, in_features: int, out_features: int):
        super().__init__()
        bound = 1.0 / math.sqrt(in_features)
        w = np.stack([rng.uniform(-bound, bound, (in_features, out_features)) for rng in rngs])
        b = np.stack([rng.uniform(-bound, bound, (1, out_features)) for rng in rngs])
        self.weight = nn.Parameter(torch.from_numpy(w).float())
        self.bias = nn.Parameter(torch.from_numpy(b).float())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.bias, x, self.weight)


class QNetwork(nn.Module):
    """Batched MLP Q-network, plain or dueling (paper Fig. 1).

    Plain: obs → [Linear, ReLU] × len(hidden) → Linear → Q(s, ·).
    Dueling (eq. 6): the same trunk, then a value head V(s) and an advantage head A(s, ·),
    combined with the mean-advantage subtraction of Wang et al. (2016),
    Q(s, a) = V(s) + A(s, a) − mean_a' A(s, a'), which makes V and A identifiable; the paper's
    eq. 6 writes the plain sum.

    Args:
        rngs: one `numpy.random.Generator` per agent (initial weights are drawn from it).
        obs_dim, n_actions: input and output sizes.
        hidden: widths of the hidden layers.
        dueling: use the dueling head.

    Shapes: obs [n_agents, batch, obs_dim] → Q [n_agents, batch, n_actions].
    """

    def __init__(self, rngs, obs_dim: int, n_actions: int, hidden=(64, 64), dueling: bool = False):
        super().__init__()
        sizes = [obs_dim, *hidden]
        self.trunk = nn.ModuleList(BatchedLinear(rngs, i, o) for i, o in zip(sizes[:-1], sizes[1:]))
        self.dueling = dueling
        # Dueling: one layer computes [V, A_1..A_n] (a width-1 matmul alone would round
        # differently with the batch size, and an agent's run should not depend on its batch).
        self.head = BatchedLinear(rngs, sizes[-1], n_actions + int(dueling))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        h = obs
        for layer in self.trunk:
            h = torch.relu(layer(h))
        out = self.head(h)
        if not self.dueling:
            return out
        value, adv = out[..., :1], out[..., 1:]
        return value + adv - adv.mean(dim=-1, keepdim=True)
