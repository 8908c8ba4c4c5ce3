"""What one training run depends on: `Config` (a docstring per field), the per-env presets, and
the checks that turn a bad value into one clear line.

`Config` is saved as `config.json` beside a run's results, and `python -m msr_tutorial train
--help` prints each field's docstring.
"""

from __future__ import annotations

import ast
import inspect
import math
import numbers
import textwrap
from dataclasses import dataclass, field

import numpy as np

from . import checks
from .envs import ENV_IDS

__all__ = ["Config", "PRESETS", "ALGOS", "ALGO_NAMES", "UPDATES", "OPTIMIZERS", "MSR_ON", "agent_name", "field_docs"]

ALGOS = ("dqn", "double", "dueling")
"""Algorithm names: DQN (eq. 4), Double DQN (eq. 5), Dueling DQN (eq. 6, DQN target)."""
ALGO_NAMES = {"dqn": "DQN", "double": "Double DQN", "dueling": "Dueling DQN"}
"""Each algorithm's name in tables, figures and setting labels (`records.group_label`)."""
UPDATES = ("fast", "autograd")
"""How `dqn.DQN.update` takes its gradient step: hand-written backward + fused Adam, or autograd."""
OPTIMIZERS = ("adam", "sgd")
"""The optimizers: Adam (the paper's), or plain SGD (no momentum), whose step scales with the
gradient, so with the rewards, where Adam's does not."""
MSR_ON = ("all", "steps", "terminal")
"""`Config.msr_on`: the transitions MSR may rewrite (the ablation of its terminal and step parts)."""
MAX_AGENTS = 10_000
"""At most this many agents in one batch (seeds × MSR settings)."""
MAX_WIDTH = 4096
"""The widest hidden layer a config accepts (a batched network holds n_agents copies)."""


@dataclass
class Config:
    """Everything one training run depends on (saved as `config.json` beside its results)."""

    env: str = "maze"
    """environment: a short name (maze, lunar) or any registered Gymnasium id with Discrete actions"""
    algo: str = "dqn"
    """dqn (eq. 4), double (eq. 5) or dueling (eq. 6); one per batch"""
    seeds: tuple = (0,)
    """agent seeds (weights, env, exploration, minibatches); one agent per seed and MSR setting"""
    msr: bool = False
    """store MSR rewards in replay (Algorithm 1); metrics always use the raw reward"""
    eta: tuple = (2.0,)
    """MSR's η (eq. 11), > 0; several values train one agent group each, in the same batch"""
    baseline: bool = False
    """with msr: also train agents without MSR on the same seeds, in the same batch"""
    sigma: float = 1e-8
    """MSR's σ (eq. 9-10), a small positive shift that keeps ρ defined at zero reward, in (0, 1)"""
    episodes: int = 500
    """episodes per agent"""
    gamma: float = 0.9
    """discount γ (paper: 0.9 maze/UAV, 0.99 LunarLander)"""
    lr: float = 3e-3
    """the optimizer's learning rate, in (0, 1) (paper, Adam: 1e-4 for UAV and LunarLander; the maze's is
    not given)"""
    batch_size: int = 32
    """minibatch size per agent and gradient step (paper: 32)"""
    buffer_size: int = 50_000
    """replay capacity per agent (paper: 50000 UAV, 250000 LunarLander)"""
    learning_starts: int = 500
    """global steps of pure data collection before the first gradient step"""
    train_freq: int = 1
    """one gradient step every this many env steps (Algorithm 1: every step)"""
    target_update_interval: int = 200
    """C: copy the online network into the target network every C global steps"""
    eps_start: float = 1.0
    """ε at step 0"""
    eps_end: float = 0.05
    """final ε (paper: 0.05 UAV, 0.01 LunarLander)"""
    eps_decay_steps: int = 4000
    """global steps over which ε falls linearly from eps_start to eps_end"""
    hidden: tuple = (64, 64)
    """hidden layer widths of the Q-network"""
    loss: str = "mse"
    """mse (the paper's squared TD error) or huber"""
    max_grad_norm: float | None = None
    """clip each agent's gradient norm to this; None: no clipping"""
    fused_adam: bool = True
    """torch's fused Adam kernel (fast); off: its foreach kernel (rounds differently in the last bit)"""
    optimizer: str = "adam"
    """adam (the paper's) or sgd (plain gradient descent θ ← θ − lr·∇, no momentum: unlike Adam it is
    not invariant to the scale of the rewards; the mechanism study's control)"""
    update: str = "fast"
    """fast: the hand-written backward and one Adam over all weights (the default); autograd: the
    readable `DQN.loss` + `loss.sum().backward()` + `torch.optim.Adam` (the same table bit for bit)"""
    terminal_scale: float = 1.0
    """ablation: multiply the stored reward of terminating transitions by this, in (0, 1000] (raw rewards
    unchanged)"""
    reward_scale: float = 1.0
    """ablation: multiply every stored reward by this, in (0, 1000] (after MSR and terminal_scale; raw
    rewards unchanged)"""
    msr_on: str = "all"
    """ablation, with msr: the transitions MSR may rewrite: all (Algorithm 1), steps (non-terminating
    ones only) or terminal (terminating ones only)"""
    env_kwargs: dict = field(default_factory=dict)
    """keyword arguments for the environment's constructor"""
    eval_every: int = 0
    """greedy (ε = 0) evaluation of every agent every this many global steps, on `eval_episodes`
    held-out episodes shared by all agents, written to evals.csv.gz (0: none)"""
    eval_episodes: int = 20
    """episodes of each greedy evaluation during training"""
    checkpoint_every: int = 20_000
    """write a resumable checkpoint every this many global steps (needs out_dir; 0: never)"""
    threads: int = 1
    """torch CPU threads while training (1 is fastest for these small networks, see bench/)"""

    def __post_init__(self):
        self.seeds = _tuple_of(self.seeds, "seeds", int)
        self.eta = _tuple_of(self.eta, "eta", float)
        self.hidden = _tuple_of(self.hidden, "hidden", int)
        if not isinstance(self.env_kwargs, dict):
            raise ValueError(f"env_kwargs must be a dict of keyword arguments, got {self.env_kwargs!r}")
        self._validate()

    def _validate(self):
        import gymnasium as gym

        if not (isinstance(self.env, str) and (self.env in ENV_IDS or self.env in gym.registry)):
            raise ValueError(f"env must be one of {sorted(ENV_IDS)} or a registered Gymnasium id, "
                             f"got {self.env!r}")
        checks.choice(self.algo, "algo", ALGOS)
        checks.choice(self.loss, "loss", ("mse", "huber"))
        checks.choice(self.update, "update", UPDATES)
        checks.choice(self.optimizer, "optimizer", OPTIMIZERS)
        checks.choice(self.msr_on, "msr_on", MSR_ON)
        # Each check returns the value in its plain Python type, kept: a numpy int32 that passes here
        # would otherwise fail later (config.json cannot hold it).
        for name in ("msr", "baseline", "fused_adam"):
            setattr(self, name, checks.flag(getattr(self, name), name))
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must be a non-empty list of distinct integers >= 0, got {self.seeds!r}")
        for s in self.seeds:
            checks.seed(s, "seeds")
        if len(self.agents()) > MAX_AGENTS:
            raise ValueError(f"seeds and eta give {len(self.agents())} agents, more than the {MAX_AGENTS} "
                             f"one batch takes: split the seeds over several runs")
        if not all(math.isfinite(e) and e > 0 for e in self.eta):
            raise ValueError(f"eta must be finite and > 0, got {self.eta!r}")
        if len({agent_name(self.algo, e, 0) for e in self.eta}) != len(self.eta):
            raise ValueError(f"eta must be distinct values (as printed with 6 significant digits), "
                             f"got {self.eta!r}")
        for width in self.hidden:
            checks.count(width, "hidden", 1, MAX_WIDTH)
        for name, low in (("episodes", 1), ("batch_size", 1), ("buffer_size", 1), ("train_freq", 1),
                          ("target_update_interval", 1), ("threads", 1), ("learning_starts", 0),
                          ("eps_decay_steps", 0), ("checkpoint_every", 0), ("eval_every", 0),
                          ("eval_episodes", 1)):
            setattr(self, name, checks.count(getattr(self, name), name, low))
        if self.batch_size > min(self.buffer_size, 2**20):
            raise ValueError(f"batch_size must be at most buffer_size (and 2**20), got {self.batch_size!r}")
        # Upper bounds where a larger value cannot be meant: Adam steps of a learning rate >= 1 blow any
        # of these networks' weights up to inf within a few updates; σ is a small shift (eq. 9-10), and
        # one >= 1 outweighs the rewards it shifts (up to 1e308 it also overflows); a terminal scale
        # beyond 1000 (MSR's own factor is below π/2) squares past float32's range in the TD loss.
        for name, high in (("sigma", 1.0), ("lr", 1.0), ("terminal_scale", 1000.0), ("reward_scale", 1000.0)):
            setattr(self, name, checks.real(getattr(self, name), name, 0, high, low_open=True,
                                            high_open=not name.endswith("_scale")))
        if self.baseline and not self.msr:
            raise ValueError("baseline=True (--baseline) adds agents without MSR beside the MSR agents, so it needs "
                             "msr=True (--msr); without MSR every agent is a baseline already: leave baseline out")
        if self.msr_on != "all" and not self.msr:
            raise ValueError(f"msr_on={self.msr_on!r} (--msr-on) says which transitions MSR rewrites, so it needs "
                             f"msr=True (--msr); without MSR leave it at 'all'")
        for name in ("gamma", "eps_start", "eps_end"):
            setattr(self, name, checks.real(getattr(self, name), name, 0, 1))
        if self.max_grad_norm is not None:
            self.max_grad_norm = checks.real(self.max_grad_norm, "max_grad_norm", 0, low_open=True)

    @classmethod
    def for_env(cls, env: str = "maze", **overrides) -> Config:
        """The preset of `env` (see `PRESETS`) with `overrides` applied."""
        return cls(env=env, **{**PRESETS.get(env, {}), **overrides})

    def agents(self) -> list[dict]:
        """One spec per agent: name, seed, msr, eta (NaN without MSR); groups × seeds order."""
        groups = ([None] if (not self.msr or self.baseline) else []) + (list(self.eta) if self.msr else [])
        return [{"agent": agent_name(self.algo, eta, s), "seed": s, "msr": eta is not None,
                 "eta": float("nan") if eta is None else eta} for eta in groups for s in self.seeds]


PRESETS: dict[str, dict] = {
    "maze": {},
    # Paper §3.3: batch 32, γ 0.99, lr 1e-4, replay 250000, ε 1 → 0.01 decaying with steps, at most
    # 1000 steps per episode (LunarLander-v3's own limit). The paper gives no network or target
    # period; ours, chosen before any run and not tuned: MLP 64×64 (a common size for LunarLander,
    # and 1.5× the throughput of 128×128 here, see bench/), target copy every 1000 steps, 10000
    # steps of collection, ε over the first 100000 steps. The paper's 5000 episodes; a checkpoint
    # every 250000 global steps (about 10-15 minutes of work for a study part here; LunarLander runs
    # resume through `envs.replayable`: explicit reset seeds and action replay).
    "lunar": {"gamma": 0.99, "lr": 1e-4, "buffer_size": 250_000, "eps_end": 0.01, "eps_decay_steps": 100_000,
              "learning_starts": 10_000, "target_update_interval": 1000, "hidden": (64, 64), "episodes": 5000,
              "checkpoint_every": 250_000},
    # Paper §4.1: batch 32, γ 0.9, lr 1e-4, replay 50000, ε 1 → 0.05 decaying with steps. Ours, fixed
    # on plain DQN only (10 seeds, 1500 episodes; data/uav_calibration/short, committed before the
    # first UAV study's MSR data) and unchanged since: MLP 64×64,
    # ε over 30000 steps, target copy every 500 steps, 1000 steps of collection. That gave E_c
    # 1203–1326 for all 10 seeds: learnable well inside 5000 episodes, not trivially early.
    "uav": {"gamma": 0.9, "lr": 1e-4, "buffer_size": 50_000, "eps_end": 0.05, "eps_decay_steps": 30_000,
            "learning_starts": 1000, "target_update_interval": 500, "hidden": (64, 64), "episodes": 5000},
}
"""Per-env hyperparameter presets over `Config`'s defaults (the maze's defaults are Config's own)."""


def _tuple_of(value, name: str, kind: type) -> tuple:
    """A scalar or a sequence of numbers → a tuple of `kind`; anything else → ValueError naming `name`."""
    values = (value,) if isinstance(value, numbers.Number) else value
    ok = not isinstance(values, (str, bytes)) and np.iterable(values)
    values = tuple(values) if ok else ()
    if not ok or not all(checks.is_int(v) if kind is int else checks.is_real(v) for v in values):
        what = "an integer or a sequence of integers" if kind is int else "a number or a sequence of numbers"
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return tuple(kind(v) for v in values)


def agent_name(algo: str, eta: float | None, seed: int) -> str:
    """E.g. `dqn_s3` without MSR, `dqn_msr2_s3` with η = 2, `dqn_msr0p5_s3` with η = 0.5."""
    tag = "" if eta is None else f"_msr{eta:g}".replace(".", "p")
    return f"{algo}{tag}_s{seed}"


def field_docs(cls=Config) -> dict[str, str]:
    """The docstring under each dataclass field (used for `--help`)."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body
    docs = {}
    for node, nxt in zip(body, body[1:]):
        if (isinstance(node, ast.AnnAssign) and isinstance(nxt, ast.Expr)
                and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str)):
            docs[node.target.id] = nxt.value.value
    return docs
