"""One training loop for N agents in lockstep: env → act → MSR → replay → update (Algorithm 1).

`train(config)` builds one batch of agents (every seed × every MSR setting of the config),
steps all their envs together, and returns the record table (one row per agent per episode).
With `out_dir` it also writes `config.json`, `records.csv` and resumable checkpoints; every
file is written atomically, and a run resumed from its last checkpoint ends with the same
table as an uninterrupted one.

Each agent trains until it has finished `episodes` episodes; the batch stops when the last
one has. An agent that finished early keeps stepping with the others, unrecorded.
"""

from __future__ import annotations

import ast
import contextlib
import dataclasses
import inspect
import io
import json
import math
import numbers
import os
import textwrap
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from .dqn import ALGOS, DQN, linear_epsilon
from .envs import CHECKPOINTABLE_ENVS, ENV_IDS, make_batched
from .msr import MSRTransform
from .records import COLUMNS, atomic_write_bytes, write_records
from .replay import ReplayBuffer
from .rng import AgentRandom

__all__ = ["Config", "PRESETS", "Trainer", "torch_settings", "train", "agent_name", "field_docs", "save_models",
           "load_model"]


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
    """MSR's σ (eq. 9-10), a small positive shift that keeps ρ defined at zero reward"""
    episodes: int = 500
    """episodes per agent"""
    gamma: float = 0.9
    """discount γ (paper: 0.9 maze/UAV, 0.99 LunarLander)"""
    lr: float = 3e-3
    """Adam learning rate (paper: 1e-4 for UAV and LunarLander; the maze's is not given)"""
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
    """torch's fused Adam kernel (fast); off: its foreach kernel, bit-identical to per-layer torch.optim.Adam"""
    terminal_scale: float = 1.0
    """ablation: multiply the stored reward of terminating transitions by this (raw rewards unchanged)"""
    env_kwargs: dict = field(default_factory=dict)
    """keyword arguments for the environment's constructor"""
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
        def need(ok, name, allowed):
            if not ok:
                raise ValueError(f"{name} must be {allowed}, got {getattr(self, name)!r}")

        import gymnasium as gym
        need(isinstance(self.env, str) and (self.env in ENV_IDS or self.env in gym.registry), "env",
             f"one of {sorted(ENV_IDS)} or a registered Gymnasium id")
        need(self.algo in ALGOS, "algo", f"one of {ALGOS}")
        need(self.loss in ("mse", "huber"), "loss", "'mse' or 'huber'")
        for name in ("msr", "baseline", "fused_adam"):
            need(isinstance(getattr(self, name), (bool, np.bool_)), name, "True or False")
        need(len(self.seeds) > 0 and len(set(self.seeds)) == len(self.seeds) and min(self.seeds) >= 0,
             "seeds", "a non-empty list of distinct integers >= 0")
        need(len(self.eta) > 0 and all(math.isfinite(e) and e > 0 for e in self.eta), "eta", "finite and > 0")
        need(len({agent_name(self.algo, e, 0) for e in self.eta}) == len(self.eta), "eta",
             "distinct values (as printed with 6 significant digits)")
        need(len(self.hidden) > 0 and min(self.hidden) > 0, "hidden", "one or more widths > 0")
        for name, low in (("episodes", 1), ("batch_size", 1), ("buffer_size", 1), ("train_freq", 1),
                          ("target_update_interval", 1), ("threads", 1), ("learning_starts", 0),
                          ("eps_decay_steps", 0), ("checkpoint_every", 0)):
            need(_is_int(getattr(self, name)) and getattr(self, name) >= low, name, f"an integer >= {low}")
        need(self.batch_size <= min(self.buffer_size, 2**20), "batch_size", "at most buffer_size (and 2**20)")
        positive = ("sigma", "lr", "terminal_scale")
        for name, low, high in (("sigma", 0, math.inf), ("lr", 0, math.inf), ("terminal_scale", 0, math.inf),
                                ("gamma", 0, 1), ("eps_start", 0, 1), ("eps_end", 0, 1)):
            v = getattr(self, name)
            ok = _is_real(v) and math.isfinite(v) and (low < v if name in positive else low <= v) and v <= high
            need(ok, name, f"a finite number > {low}" if high == math.inf else f"a number in [{low}, {high}]")
        need(self.max_grad_norm is None or (_is_real(self.max_grad_norm) and self.max_grad_norm > 0),
             "max_grad_norm", "None or a number > 0")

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
    # steps of collection, ε over the first 100000 steps. 2000 episodes: what fits one sitting
    # (about 45 minutes a study part here), since live Box2D envs cannot be checkpointed.
    "lunar": {"gamma": 0.99, "lr": 1e-4, "buffer_size": 250_000, "eps_end": 0.01, "eps_decay_steps": 100_000,
              "learning_starts": 10_000, "target_update_interval": 1000, "hidden": (64, 64), "episodes": 2000,
              "checkpoint_every": 0},
    # Paper §4.1: batch 32, γ 0.9, lr 1e-4, replay 50000, ε 1 → 0.05 decaying with steps. Ours, fixed
    # on plain DQN only (10 seeds, 1500 episodes) before any MSR run and then frozen: MLP 64×64,
    # ε over 30000 steps, target copy every 500 steps, 1000 steps of collection. That gave E_c
    # 1203–1326 for all 10 seeds: learnable well inside 5000 episodes, not trivially early.
    "uav": {"gamma": 0.9, "lr": 1e-4, "buffer_size": 50_000, "eps_end": 0.05, "eps_decay_steps": 30_000,
            "learning_starts": 1000, "target_update_interval": 500, "hidden": (64, 64), "episodes": 5000},
}
"""Per-env hyperparameter presets over `Config`'s defaults (the maze's defaults are Config's own)."""


def _is_int(v) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, (bool, np.bool_))


def _is_real(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_))


def _tuple_of(value, name: str, kind: type) -> tuple:
    """A scalar or a sequence of numbers → a tuple of `kind`; anything else → ValueError naming `name`."""
    values = (value,) if isinstance(value, numbers.Number) else value
    ok = not isinstance(values, (str, bytes)) and np.iterable(values)
    values = tuple(values) if ok else ()
    if not ok or not all(_is_int(v) if kind is int else _is_real(v) for v in values):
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


@contextlib.contextmanager
def torch_settings(threads: int):
    """Torch's CPU settings for training, restored afterwards: `threads` threads, and
    denormal floats flushed to zero (Adam's second moments of tiny gradients are otherwise
    denormal, and arithmetic on denormals is many times slower)."""
    old_threads = torch.get_num_threads()
    torch.set_num_threads(threads)
    torch.set_flush_denormal(True)
    try:
        yield
    finally:
        torch.set_flush_denormal(False)
        torch.set_num_threads(old_threads)


class Trainer:
    """The state of one lockstep run; `run()` trains until every agent has its episodes.

    Attributes a callback may read: `config`, `specs` (agent specs), `dqn`, `env`, `buffer`,
    `global_step`, `episode_count` [n].
    """

    def __init__(self, config: Config):
        self.config = c = config
        self.specs = c.agents()
        n = self.n_agents = len(self.specs)
        seeds = [s["seed"] for s in self.specs]
        self.env = make_batched(c.env, n, c.env_kwargs)
        obs_space, act_space = self.env.single_observation_space, self.env.single_action_space
        self.obs_dim, self.n_actions = int(np.prod(obs_space.shape)), int(act_space.n)
        self.dqn = DQN(c.algo, seeds, self.obs_dim, self.n_actions, c.hidden, c.lr, c.gamma, c.loss,
                       c.max_grad_norm, c.fused_adam)
        msr = MSRTransform([s["msr"] for s in self.specs], [1.0 if not s["msr"] else s["eta"] for s in self.specs],
                           c.sigma)
        self.buffer = ReplayBuffer(n, c.buffer_size, self.obs_dim, msr, c.terminal_scale)
        self.rand = AgentRandom(seeds)
        self.obs = self.env.reset(seeds)
        self.global_step = 0
        self.episode_count = np.zeros(n, np.int64)
        # The current episode's running sums, per agent.
        self.ep_return, self.ep_loss = np.zeros(n), np.zeros(n)
        self.ep_len, self.ep_modified, self.ep_updates = (np.zeros(n, np.int64) for _ in range(3))
        self.successes: list[list[bool]] = [[] for _ in range(n)]
        self.rows: list[tuple] = []
        self.final_params: dict[int, list[torch.Tensor]] = {}  # weights when the agent finished

    def _reset_accumulators(self, mask):
        for arr in (self.ep_return, self.ep_len, self.ep_modified, self.ep_updates, self.ep_loss):
            arr[mask] = 0

    @property
    def done(self) -> bool:
        return bool(np.all(self.episode_count >= self.config.episodes))

    def step(self) -> np.ndarray:
        """One global step for all agents; returns the indices of agents that finished an episode."""
        c, t = self.config, self.global_step
        eps = linear_epsilon(t, c.eps_start, c.eps_end, c.eps_decay_steps)
        explore = self.rand.uniform(t, AgentRandom.EXPLORE)[:, 0] < eps
        actions = self.rand.integers(t, AgentRandom.ACTION, self.n_actions)[:, 0]
        if not explore.all():
            actions = np.where(explore, actions, self.dqn.greedy_actions(self.obs))
        next_obs, reward, terminated, truncated, info = self.env.step(actions)
        done = terminated | truncated
        _, modified = self.buffer.add(self.obs, actions, reward, next_obs, terminated, done)
        self.ep_return += reward
        self.ep_len += 1
        self.ep_modified += modified
        self.global_step = t + 1
        if self.global_step >= c.learning_starts and self.buffer.size >= c.batch_size \
                and self.global_step % c.train_freq == 0:
            idx = self.rand.integers(t, AgentRandom.SAMPLE, self.buffer.size, c.batch_size)
            self.ep_loss += self.dqn.update(*self.buffer.sample(idx))
            self.ep_updates += 1
        if self.global_step % c.target_update_interval == 0:
            self.dqn.sync_target()
        finished = np.flatnonzero(done)
        if finished.size:
            self._record(finished, info["success"], eps)
            self.obs = self.env.reset_done(done)
        else:
            self.obs = next_obs
        return finished

    def _record(self, finished, success, eps):
        loss = self.ep_loss
        new = []
        for i in finished:
            if self.episode_count[i] >= self.config.episodes:
                continue
            self.episode_count[i] += 1
            if self.episode_count[i] == self.config.episodes:
                self.final_params[i] = self.dqn.q_network.agent_params(i)
            hist = self.successes[i]
            hist.append(bool(success[i]))
            s = self.specs[i]
            updates = self.ep_updates[i]
            new.append((s["agent"], s["seed"], self.config.algo, s["msr"], s["eta"], int(self.episode_count[i]),
                        float(self.ep_return[i]), int(self.ep_len[i]), bool(success[i]),
                        float(self.ep_return[i] / self.ep_len[i]), sum(hist[-100:]) / 100,
                        int(self.ep_modified[i]), float(eps),
                        float(loss[i] / updates) if updates else float("nan"), self.global_step))
        self.rows.extend(new)
        mask = np.zeros(self.n_agents, bool)
        mask[finished] = True
        self._reset_accumulators(mask)

    def table(self) -> dict:
        """The record table so far, rows sorted by agent order then episode."""
        order = {s["agent"]: k for k, s in enumerate(self.specs)}
        rows = sorted(self.rows, key=lambda r: (order[r[0]], r[5]))
        cols = list(zip(*rows)) if rows else [[] for _ in COLUMNS]
        dtypes = {str: str, bool: bool, int: np.int64, float: np.float64}
        return {name: np.array(col, dtype=dtypes[typ]) for (name, typ), col in zip(COLUMNS.items(), cols)}

    def run(self, callbacks=(), progress: bool = True, checkpoint=None) -> dict:
        """Step until every agent has `config.episodes` episodes; returns the record table.

        `callbacks`: callables `cb(trainer, rows)` called after steps that finished episodes,
        with the new rows. `checkpoint`: a callable `ck(trainer)` called every
        `config.checkpoint_every` global steps.
        """
        from tqdm.auto import tqdm

        c = self.config
        total = c.episodes * self.n_agents
        bar = tqdm(total=total, initial=int(np.minimum(self.episode_count, c.episodes).sum()),
                   desc=f"{c.env} {c.algo} x{self.n_agents}", unit="ep", disable=not progress)
        try:
            with torch_settings(c.threads):
                while not self.done:
                    n_rows = len(self.rows)
                    finished = self.step()
                    if finished.size and len(self.rows) > n_rows:
                        new = self.rows[n_rows:]
                        bar.update(len(new))
                        for cb in callbacks:
                            cb(self, new)
                    if checkpoint is not None and c.checkpoint_every and self.global_step % c.checkpoint_every == 0:
                        checkpoint(self)
        finally:
            bar.close()
        return self.table()


_TRAINER_STATE = ("specs", "n_agents", "env", "obs_dim", "n_actions", "buffer", "rand", "obs", "global_step",
                  "episode_count", "ep_return", "ep_len", "ep_modified", "ep_updates", "ep_loss", "successes", "rows",
                  "final_params")
"""Everything a Trainer holds besides its config and networks: what a checkpoint must restore."""


def _save_checkpoint(trainer: Trainer, path: Path) -> None:
    state = {
        "config": dataclasses.asdict(trainer.config),
        "trainer": {k: getattr(trainer, k) for k in _TRAINER_STATE},
        "dqn": trainer.dqn.state_dict(),
    }
    buf = io.BytesIO()
    torch.save(state, buf)
    atomic_write_bytes(path, buf.getvalue())


def _as_json(config: Config) -> dict:
    return json.loads(json.dumps(dataclasses.asdict(config)))


def _saved_config(fields: dict, where: Path) -> dict:
    """A saved config as JSON, a field it lacks at its default; a clear error if it cannot be read."""
    unknown = sorted(set(fields) - {f.name for f in dataclasses.fields(Config)})
    if unknown:
        raise ValueError(f"{where} was written by another version of msr_tutorial: unknown config fields "
                         f"{unknown}; start afresh in another out_dir")
    try:
        return _as_json(Config(**fields))
    except ValueError as e:
        raise ValueError(f"{where} holds a config this version rejects ({e}); start afresh in another out_dir") \
            from None


def _load_checkpoint(path: Path, config: Config) -> Trainer:
    state = torch.load(path, weights_only=False)
    if _saved_config(state["config"], path) != _as_json(config):
        raise ValueError(f"the checkpoint {path} was made with another config; resume with the same "
                         f"arguments, or start afresh in another out_dir")
    trainer = Trainer.__new__(Trainer)
    trainer.__dict__.update(state["trainer"])
    trainer.config = config
    trainer.dqn = DQN(config.algo, [s["seed"] for s in trainer.specs], trainer.obs_dim, trainer.n_actions,
                      config.hidden, config.lr, config.gamma, config.loss, config.max_grad_norm, config.fused_adam)
    trainer.dqn.load_state_dict(state["dqn"])
    return trainer


MODEL_FORMAT = "msr_tutorial.model/1"


def save_models(trainer: Trainer, directory: str | os.PathLike) -> list[Path]:
    """Save each agent's Q-network (as it was when it finished its episodes) to DIR/<agent>.pt.

    A file holds the run's config, the agent's spec and its weights: a few hundred KB at most.
    """
    directory = Path(directory)
    _check_writable(directory)
    paths = []
    for i, spec in enumerate(trainer.specs):
        params = trainer.final_params.get(i) or trainer.dqn.q_network.agent_params(i)
        buf = io.BytesIO()
        torch.save({"format": MODEL_FORMAT, "config": dataclasses.asdict(trainer.config), "agent": spec,
                    "obs_dim": trainer.obs_dim, "n_actions": trainer.n_actions,
                    "episodes": int(trainer.episode_count[i]), "params": params}, buf)
        paths.append(directory / f"{spec['agent']}.pt")
        atomic_write_bytes(paths[-1], buf.getvalue())
    return paths


def load_model(path: str | os.PathLike):
    """Load a model saved by `save_models`: returns (DQN with one agent, agent spec, Config)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no model file at {path}: train with --save-model to make one")
    try:
        state = torch.load(path, weights_only=False)
    except Exception as e:  # not a torch file at all
        raise ValueError(f"{path} is not a model saved by msr_tutorial: {e}") from None
    if not isinstance(state, dict) or state.get("format") != MODEL_FORMAT:
        raise ValueError(f"{path} is not a model saved by msr_tutorial (format {MODEL_FORMAT})")
    config = Config(**state["config"])
    spec = state["agent"]
    dqn = DQN(config.algo, [spec["seed"]], state["obs_dim"], state["n_actions"], config.hidden, config.lr,
              config.gamma, config.loss, config.max_grad_norm, config.fused_adam)
    dqn.q_network.set_agent_params(0, state["params"])
    dqn.sync_target()
    return dqn, spec, config


def _check_writable(out: Path) -> None:
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write_test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise ValueError(f"out_dir {str(out)!r} is not writable: {e.strerror or e}") from None


def train(config: Config, out_dir: str | os.PathLike | None = None, resume: bool = False,
          callbacks=(), progress: bool = True, command: str | None = None,
          model_dir: str | os.PathLike | None = None, records_file: str = "records.csv") -> dict:
    """Train the config's agents in one batch; return the record table (dict of columns).

    With `out_dir`: writes `config.json` (with `command`, the line that made it, if given),
    `records.csv` at every checkpoint and at the end, and `checkpoint.pt` every
    `config.checkpoint_every` global steps (removed when the run completes). `records_file`
    names the table (`records.csv.gz` for a compressed one). `resume=True`
    continues from `checkpoint.pt` if there is one; a finished run is not retrained.
    With `model_dir`, each agent's final Q-network is saved there (`save_models`).
    """
    if model_dir is not None:
        _check_writable(Path(model_dir))
    if out_dir is None:
        trainer = Trainer(config)
        table = trainer.run(callbacks, progress)
        if model_dir is not None:
            save_models(trainer, model_dir)
        return table
    out = Path(out_dir)
    _check_writable(out)
    ckpt, records_path, config_path = out / "checkpoint.pt", out / records_file, out / "config.json"
    meta = {"config": dataclasses.asdict(config), "command": command}
    if config.checkpoint_every and config.env not in CHECKPOINTABLE_ENVS:
        raise ValueError(f"checkpoint_every must be 0 for env {config.env!r}: its live Gymnasium envs "
                         f"cannot be checkpointed (checkpoints work for {sorted(CHECKPOINTABLE_ENVS)})")
    if config_path.exists():
        old = json.loads(config_path.read_text())
        meta["command"] = old.get("command") or command
        if not resume:
            raise ValueError(f"out_dir {str(out)!r} already holds a run; pass resume=True (--resume) "
                             f"to continue it, or choose another out_dir")
        # A config saved before a field existed compares with that field's default.
        if _saved_config(old["config"], config_path) != _as_json(config):
            raise ValueError(f"out_dir {str(out)!r} holds a run with another config; resume with the same "
                             f"arguments, or choose another out_dir")
        if old.get("complete") and records_path.exists():
            from .records import read_records
            return read_records(records_path)
    trainer = _load_checkpoint(ckpt, config) if resume and ckpt.exists() else Trainer(config)
    atomic_write_bytes(config_path, json.dumps({**meta, "complete": False}, indent=2).encode())

    def checkpoint(t: Trainer):
        _save_checkpoint(t, ckpt)
        write_records(records_path, t.table())

    table = trainer.run(callbacks, progress, checkpoint)
    if model_dir is not None:
        save_models(trainer, model_dir)
    write_records(records_path, table)
    atomic_write_bytes(config_path, json.dumps({**meta, "complete": True}, indent=2).encode())
    ckpt.unlink(missing_ok=True)
    return table

