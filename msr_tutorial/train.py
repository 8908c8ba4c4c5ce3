"""One training loop for N agents in lockstep: act → env → MSR → replay → update (Algorithm 1).

`Trainer.step` is the algorithm, top to bottom; `train(config)` runs a `Trainer` until every
agent has its episodes and returns the record table (one row per agent per episode, a pandas
DataFrame). With `out_dir` it also writes `config.json`, `records.csv` and resumable
checkpoints (`checkpoints.py`); a run resumed from its last checkpoint ends with the same table
as an uninterrupted one.

Each agent trains until it has finished `episodes` episodes; the batch stops when the last
one has. An agent that finished early keeps stepping with the others, unrecorded.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
from pathlib import Path

import numpy as np
import torch

from .config import Config
from .dqn import DQN, linear_epsilon
from .envs import make_env, success_of
from .kernels import describe, in_force, same_results
from .msr import MSRTransform
from .records import atomic_write_bytes, frame, remove_temporaries, write_records
from .replay import ReplayBuffer
from .rng import AgentRandom

__all__ = ["Trainer", "Diverged", "train", "accept_run", "torch_settings", "check_memory", "check_disk",
           "memory_needed", "read_run_config", "check_digests"]


class Trainer:
    """The state of one lockstep run of the config's agents; `run()` trains them all.

    Attributes a callback may read: `config`, `specs` (one dict per agent: agent, seed, msr, eta),
    `env` (a Gymnasium vector env, one sub-env per agent), `dqn`, `msr`, `buffer`, `global_step`,
    `episode_count` [n_agents].
    """

    def __init__(self, config: Config):
        self.config = c = config
        self.specs = c.agents()
        n = self.n_agents = len(self.specs)
        seeds = [s["seed"] for s in self.specs]
        self.env = make_env(c.env, n, c.env_kwargs)
        self.obs_dim = int(np.prod(self.env.single_observation_space.shape))
        self.n_actions = int(self.env.single_action_space.n)
        check_memory(c, n, self.obs_dim, self.n_actions)
        self.resumed_episodes = 0  # the slowest agent's episodes when the run (re)started: load_checkpoint sets it
        self.dqn = DQN.from_config(c, seeds, self.obs_dim, self.n_actions)
        self.msr = MSRTransform([s["msr"] for s in self.specs], [s["eta"] for s in self.specs], c.sigma)
        self.buffer = ReplayBuffer(n, c.buffer_size, self.obs_dim)
        self.rand = AgentRandom(seeds)
        self.obs = _float32(self.env.reset(seed=seeds)[0])
        self.global_step = 0
        self.episode_count = np.zeros(n, np.int64)
        # The running episode's sums, per agent.
        self.ep_return, self.ep_loss = np.zeros(n), np.zeros(n)
        self.ep_len, self.ep_modified, self.ep_updates = (np.zeros(n, np.int64) for _ in range(3))
        self.successes: list[list[bool]] = [[] for _ in range(n)]
        self.rows: list[dict] = []
        self.eval_rows: list[dict] = []  # greedy evaluations during training (config.eval_every)
        self.final_params: dict[int, list[torch.Tensor]] = {}  # weights when the agent finished
        self._eval_env = None  # the envs of the evaluations during training, made once (`_evaluate`)

    def step(self) -> np.ndarray:
        """One global step for every agent; returns the indices of agents that ended an episode."""
        c, t = self.config, self.global_step

        # 1. Act: ε-greedy, each agent from its own random numbers.
        epsilon = linear_epsilon(t, c.eps_start, c.eps_end, c.eps_decay_steps)
        explore = self.rand.uniform(t, AgentRandom.EXPLORE)[:, 0] < epsilon
        actions = self.rand.integers(t, AgentRandom.ACTION, self.n_actions)[:, 0]
        if not explore.all():
            actions = np.where(explore, actions, self.dqn.greedy_actions(self.obs))

        # 2. The environment answers with its raw reward. (Python ints: a Box2D env checks them
        # several times faster than numpy's.)
        next_obs, reward, terminated, truncated, info = self.env.step(actions.tolist())
        next_obs, done = _float32(next_obs), terminated | truncated

        # 3. MSR (eq. 8-13): the reward to store. The raw reward is untouched and kept for metrics.
        stored, modified = self.msr(reward, done)
        if c.msr_on != "all":  # the ablation: MSR on non-terminating (steps) or terminating transitions only
            raw = terminated if c.msr_on == "steps" else ~terminated
            stored, modified = np.where(raw, reward, stored), modified & ~raw
        if c.terminal_scale != 1.0:  # the ablation: stored terminal rewards scaled instead
            stored = np.where(terminated, stored * c.terminal_scale, stored)
        if c.reward_scale != 1.0:  # the ablation: every stored reward scaled
            stored = stored * c.reward_scale

        # 4. Store the transition; only `terminated` stops bootstrapping (a time limit does not).
        self.buffer.add(self.obs, actions, reward, stored, next_obs, terminated)
        self.global_step = t + 1

        # 5. Learn: one gradient step on each agent's own minibatch (eq. 4-6).
        if self.global_step >= c.learning_starts and self.buffer.size >= c.batch_size \
                and self.global_step % c.train_freq == 0:
            idx = self.rand.integers(t, AgentRandom.SAMPLE, self.buffer.size, c.batch_size)
            loss = self.dqn.update(self.buffer.sample(idx))
            if not np.isfinite(loss).all():  # NaN or inf: the weights have overflowed, and stay so
                raise Diverged(self, loss)
            self.ep_loss += loss
            self.ep_updates += 1

        # 6. Every C steps, θ⁻ ← θ.
        if self.global_step % c.target_update_interval == 0:
            self.dqn.sync_target()

        # 7. Record finished episodes and start new ones where an episode ended.
        self.ep_return += reward
        self.ep_len += 1
        self.ep_modified += modified
        finished = np.flatnonzero(done)
        if finished.size:
            self._record(finished, success_of(info, self.n_agents), epsilon)
            next_obs = _float32(self.env.reset(options={"reset_mask": done})[0])
        self.obs = next_obs

        # 8. Every eval_every steps, the greedy policies on held-out episodes (they only read θ).
        if c.eval_every and self.global_step % c.eval_every == 0:
            self._evaluate()
        return finished

    def _record(self, finished: np.ndarray, success: np.ndarray, epsilon: float) -> None:
        """Append one record-table row per agent in `finished` (until it has its episodes)."""
        for i in finished:
            if self.episode_count[i] >= self.config.episodes:
                continue
            self.episode_count[i] += 1
            if self.episode_count[i] == self.config.episodes:
                self.final_params[int(i)] = self.dqn.q_network.agent_params(i)
            history = self.successes[i]
            history.append(bool(success[i]))
            spec, updates = self.specs[i], self.ep_updates[i]
            self.rows.append({
                "agent": spec["agent"], "seed": spec["seed"], "algo": self.config.algo,
                "msr": spec["msr"], "eta": spec["eta"], "episode": int(self.episode_count[i]),
                "raw_return": float(self.ep_return[i]), "steps": int(self.ep_len[i]),
                "success": bool(success[i]), "avg_raw_reward": float(self.ep_return[i] / self.ep_len[i]),
                "hit_rate": sum(history[-100:]) / 100, "msr_modified": int(self.ep_modified[i]),
                "epsilon": float(epsilon),
                "td_loss": float(self.ep_loss[i] / updates) if updates else float("nan"),
                "global_step": self.global_step,
            })
        for acc in (self.ep_return, self.ep_len, self.ep_modified, self.ep_updates, self.ep_loss):
            acc[finished] = 0

    def _evaluate(self) -> None:
        """Append a greedy evaluation of every agent still training to `eval_rows`.

        Every evaluation runs in the same vector env (made again only when an agent has finished
        and the number of envs changes): each episode starts from `reset(seed=...)`, so an env
        reused gives the episodes a new one would. New envs at every evaluation (LunarLander:
        agents × episodes Box2D worlds) were freed only by the cyclic garbage collector, whole
        evaluations' worth of them at a time, and the process heap grew with them.
        """
        from .evaluate import evaluate_agents

        c = self.config
        running = np.flatnonzero(self.episode_count < c.episodes)
        if not running.size:
            return
        n_envs = running.size * c.eval_episodes
        if self._eval_env is None or self._eval_env.num_envs != n_envs:
            if self._eval_env is not None:
                self._eval_env.close()
            self._eval_env = make_env(c.env, n_envs, c.env_kwargs)
        self.eval_rows.extend(evaluate_agents(self, running, c.eval_episodes, env=self._eval_env))

    def evals(self):
        """The greedy evaluations during training so far (a DataFrame, `evaluate.EVALS_COLUMNS`)."""
        from .evaluate import EVALS_COLUMNS

        order = {s["agent"]: k for k, s in enumerate(self.specs)}
        return frame(sorted(self.eval_rows, key=lambda r: (order[r["agent"]], r["global_step"])), EVALS_COLUMNS)

    @property
    def done(self) -> bool:
        return bool(np.all(self.episode_count >= self.config.episodes))

    def table(self):
        """The record table so far (a DataFrame), rows in agent order, then by episode."""
        order = {s["agent"]: k for k, s in enumerate(self.specs)}
        return frame(sorted(self.rows, key=lambda r: (order[r["agent"]], r["episode"])))

    def run(self, callbacks=(), progress: bool = True, checkpoint=None):
        """Step until every agent has `config.episodes` episodes; returns the record table.

        `callbacks`: callables `cb(trainer, rows)` called after steps that finished episodes,
        with the new rows. `checkpoint`: a callable `ck(trainer)` called every
        `config.checkpoint_every` global steps.
        """
        from tqdm.auto import tqdm

        c = self.config
        bar = tqdm(total=c.episodes * self.n_agents, initial=int(np.minimum(self.episode_count, c.episodes).sum()),
                   desc=f"{c.env} {c.algo} x{self.n_agents}", unit="ep", disable=not progress)
        try:
            with torch_settings(c.threads):
                while not self.done:
                    n_rows = len(self.rows)
                    self.step()
                    if len(self.rows) > n_rows:
                        new = self.rows[n_rows:]
                        bar.update(len(new))
                        for cb in callbacks:
                            cb(self, new)
                    if checkpoint is not None and c.checkpoint_every and self.global_step % c.checkpoint_every == 0:
                        checkpoint(self)
        finally:
            bar.close()
        return self.table()


class Diverged(ValueError):
    """An agent's TD loss became NaN or inf: its weights overflowed float32, and every later update
    keeps them so. The run stops (it is never marked complete); the message names the agent, the
    step and the likely cause."""

    def __init__(self, trainer: Trainer, loss: np.ndarray):
        bad = np.flatnonzero(~np.isfinite(loss))
        c, i = trainer.config, int(bad[0])
        if c.lr > 0.01:
            cause, fix = f"the learning rate lr = {c.lr:g} (these networks train with 1e-4 to 3e-3)", "a smaller --lr"
        elif c.terminal_scale > 100:
            cause, fix = f"terminal_scale = {c.terminal_scale:g}", "a smaller --terminal-scale"
        else:
            cause, fix = "rewards too large for the learning rate", "a smaller --lr or a --max-grad-norm"
        more = f" (and {bad.size - 1} more agents)" if bad.size > 1 else ""
        self.agent, self.step = trainer.specs[i]["agent"], trainer.global_step
        super().__init__(f"agent {self.agent}{more} diverged at global step {self.step} (in its episode "
                         f"{int(trainer.episode_count[i]) + 1}): its TD loss is {loss[i]}, its weights overflowed; "
                         f"likely cause: {cause}. The run is not complete; train again with {fix}")


ROW_MEMORY = 2048
"""Bytes of memory one record-table row takes while a run is held in memory: the row's dict
(about 1.4 KB, measured with tracemalloc), its share of the final table and of the CSV text."""
ROW_DISK = {".csv": 128, ".gz": 32}
"""Bytes one row takes in records.csv (measured: 106) and in records.csv.gz (24), rounded up."""


def memory_needed(config: Config, n_agents: int, obs_dim: int, n_actions: int) -> int:
    """Bytes a run's networks and replay buffers take (a lower bound): online and target weights,
    their gradients and Adam's two moments (5 copies of float32 weights), and the preallocated
    buffer (two float32 observations, an int64 action, three float32 per transition)."""
    sizes = (obs_dim, *config.hidden, n_actions)
    weights = sum((a + 1) * b for a, b in zip(sizes, sizes[1:])) + (config.hidden[-1] + 1)  # + a dueling head
    per_transition = 2 * obs_dim * 4 + 8 + 3 * 4
    return n_agents * (5 * 4 * weights + config.buffer_size * per_transition)


def format_size(n: float) -> str:
    """A size in bytes as people read it: 12 KiB, 3.4 MiB, 1.9 GiB, 232.8 TiB."""
    for unit, size in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20)):
        if n >= size:
            return f"{n / size:,.1f} {unit}"
    return f"{n / 2**10:.0f} KiB"


def memory_available() -> tuple[int, str, str] | None:
    """(bytes, what they are, what else to do) this process can still allocate, as far as it can tell: the
    machine's memory, or, under a lower address-space limit (`ulimit -v`, RLIMIT_AS), the room
    left below it. None where neither can be read (not a POSIX system)."""
    try:
        room = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None
    what, hint = f"this machine's {format_size(room)}", ""
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_AS)[0]
        if soft != resource.RLIM_INFINITY:
            with open("/proc/self/statm") as f:  # the address space this process already holds
                used = int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
            if soft - used < room:
                room = max(soft - used, 0)
                what = (f"the {format_size(room)} of address space this process has left under its limit "
                        f"(ulimit -v, RLIMIT_AS: {format_size(soft)})")
                hint = "raise that limit, or "
    except (ImportError, OSError, ValueError):  # no resource module or no /proc: the machine's memory
        pass
    return room, what, hint


def check_memory(config: Config, n_agents: int, obs_dim: int, n_actions: int) -> None:
    """A clear error before any allocation when the run cannot fit the memory this process may use
    (instead of a MemoryError, or the kernel's OOM killer, after minutes of set-up): its networks
    and replay buffers, and its record table (`ROW_MEMORY` a row), each on its own."""
    available = memory_available()
    if available is None:
        return
    room, what, hint = available
    need = memory_needed(config, n_agents, obs_dim, n_actions)
    rows = n_agents * config.episodes * ROW_MEMORY
    if need > room:
        raise ValueError(f"the run needs at least {format_size(need)} for {n_agents} agents' networks and replay "
                         f"buffers, more than {what}: {hint}use fewer seeds or a smaller hidden or buffer_size")
    if need + rows > room:
        raise ValueError(f"the record table of {n_agents} agents x {config.episodes:,} episodes needs about "
                         f"{format_size(rows)} of memory (with the networks, {format_size(need + rows)}), more than "
                         f"{what}: "
                         f"{hint}use fewer episodes or seeds, or split the seeds over several runs")


def check_disk(config: Config, folder: Path, records_file: str) -> None:
    """A clear error up front when the record table (`ROW_DISK` a row, twice: the next copy is
    written before the last is replaced) cannot fit on the disk of `folder`."""
    import shutil

    need = 2 * len(config.agents()) * config.episodes * ROW_DISK[Path(records_file).suffix]
    free = shutil.disk_usage(folder).free
    if need > free:
        raise ValueError(f"the record table of {len(config.agents())} agents x {config.episodes:,} episodes needs "
                         f"about {format_size(need)} on disk, more than the {format_size(free)} free for out_dir "
                         f"{str(folder)!r}: "
                         f"use fewer episodes or seeds, or free space (or choose another out_dir)")


def _float32(obs: np.ndarray) -> np.ndarray:
    """Observations as the float32 the networks take (a no-op for our envs and LunarLander)."""
    return obs if obs.dtype == np.float32 else obs.astype(np.float32)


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


def train(config: Config, out_dir: str | os.PathLike | None = None, resume: bool = False,
          callbacks=(), progress: bool = True, command: str | None = None,
          model_dir: str | os.PathLike | None = None, records_file: str = "records.csv", jobs: int | None = 1):
    """Train the config's agents in one batch; return the record table (a DataFrame).

    `jobs` > 1 (None: every core) splits the seeds over that many processes (`jobs.SplitTrainer`):
    the same table, sooner on a machine with idle cores; for a quick look without `out_dir` or
    `model_dir` (a study's parts run side by side with `study --jobs`).

    With `out_dir`: writes `config.json` (with `command`, the line that made it, if given),
    `records.csv` (and with `config.eval_every`, `evals.csv.gz`) at every checkpoint and at the
    end, and `checkpoint.pt` every
    `config.checkpoint_every` global steps (removed when the run completes). `records_file`
    names the table (`records.csv.gz` for a compressed one). `resume=True`
    continues from `checkpoint.pt` if there is one; a finished run is not retrained.
    With `model_dir`, each agent's final Q-network is saved there (`save_models`).

    One process at a time writes a run folder: it is locked (`locks.exclusive`) for the whole
    call, and a second writer is refused with the first one's pid. A run whose TD loss turns NaN
    or inf stops with `Diverged` and stays incomplete.
    """
    from .checkpoints import check_writable
    from .locks import exclusive

    _check_arguments(config, out_dir, resume, model_dir)
    now = in_force()  # the kernels this run computes with (a clear error for an unknown MSR_KERNELS)
    if jobs != 1:
        if out_dir is not None or model_dir is not None:
            raise ValueError("jobs > 1 trains without a run folder: leave out out_dir and model_dir, or use jobs=1 "
                             "(a study's parts side by side: python -m msr_tutorial study NAME --jobs N)")
        from .jobs import SplitTrainer
        return SplitTrainer(config, jobs).run(callbacks, progress)
    if out_dir is None:
        trainer = Trainer(config)
        table = trainer.run(callbacks, progress)
        if model_dir is not None:
            from .checkpoints import save_models
            save_models(trainer, model_dir)
        return table
    out = Path(out_dir)
    check_writable(out, create=False)  # a path that cannot be a folder (a symlink loop, a file) says so first
    with exclusive(out, "the run folder (out_dir, --out)"):
        return _train_in(out, config, resume, callbacks, progress, command, model_dir, records_file, now)


def _check_arguments(config, out_dir, resume, model_dir) -> None:
    """One clear line for arguments of the wrong kind (from Python; the command line makes them right)."""
    if not isinstance(config, Config):
        example = f"Config(**{config!r})" if isinstance(config, dict) else "Config.for_env('maze', seeds=(0, 1))"
        raise ValueError(f"config must be a Config, e.g. {example[:80]}, got a {type(config).__name__}")
    for name, value in (("out_dir", out_dir), ("model_dir", model_dir)):
        if value is not None and not isinstance(value, (str, os.PathLike)):
            raise ValueError(f"{name} must be a folder's path (a str or os.PathLike), got {value!r}")
        if value is not None and not str(value).strip():
            raise ValueError(f"{name} must name a folder, got an empty path (use '.' for the current folder)")
    if resume and out_dir is None:
        raise ValueError("resume=True continues the run saved in out_dir: give out_dir (the run's folder), or "
                         "leave resume out")


def _train_in(out: Path, config: Config, resume: bool, callbacks, progress: bool, command, model_dir, records_file,
              now: dict):
    """`train` into `out`, whose lock the caller holds."""
    from .checkpoints import check_writable, load_checkpoint, save_checkpoint, save_models
    from .evaluate import write_evals

    ckpt, records_path, config_path = out / "checkpoint.pt", out / records_file, out / "config.json"
    meta = {"config": dataclasses.asdict(config), "command": command, "kernels": [now]}
    if config_path.exists():
        old = read_run_config(config_path)
        meta["command"] = old.get("command") or command
        meta["kernels"] = resumed_kernels(old.get("kernels"), meta["kernels"][0])
        if not resume:
            raise ValueError(f"out_dir {str(out)!r} already holds a run; pass resume=True (--resume) "
                             f"to continue it, or choose another out_dir")
        check_same_config(old["config"], config, config_path)
        if old.get("diverged"):
            raise ValueError(f"{out} holds a run that diverged ({old['diverged'].split('. ')[0]}); resumed, it would "
                             f"again (runs are deterministic): train with other values in another out_dir")
        if old["complete"] and records_path.exists():
            table = _completed_table(records_path, config)
            if config.eval_every:
                _completed_evals(out / "evals.csv.gz")
            check_digests(out, old, _table_names(config, records_path.name))  # is it the table the run wrote?
            if model_dir is None or _models_saved(config, model_dir):
                return table  # nothing to write (also on read-only media)
            # the models of a completed run are missing (a full disk, or --save-model added): the
            # run is deterministic, so it is retrained (from its checkpoint if one is left) to save them,
            # where the kernels are the run's own (elsewhere the retrained tables would differ)
            made_with = (old.get("kernels") or [None])[-1]
            if made_with is not None and not same_results(made_with, now):
                raise ValueError(f"the models of the completed run in {out} are missing, and this machine's "
                                 f"kernels ({describe(now)}) are not the run's ({describe(made_with)}): retrained "
                                 f"here its tables would change; save the models where the run was made, or "
                                 f"train afresh in another out_dir")
    check_writable(out)
    if model_dir is not None:
        check_writable(Path(model_dir), "model_dir (--save-model)")
        remove_temporaries(model_dir, [f"{s['agent']}.pt" for s in config.agents()])
    remove_temporaries(out, [ckpt.name, records_path.name, config_path.name, "evals.csv.gz"])
    check_disk(config, out, records_file)
    trainer = load_checkpoint(ckpt, config) if resume and ckpt.exists() else Trainer(config)
    atomic_write_bytes(config_path, json.dumps({**meta, "complete": False}, indent=2).encode())

    def write_tables(t: Trainer, table):
        write_records(records_path, table)
        if config.eval_every:
            write_evals(out / "evals.csv.gz", t.evals())

    def checkpoint(t: Trainer):
        # The tables first: if the disk fills, the last complete checkpoint is left as it was.
        write_tables(t, t.table())
        save_checkpoint(t, ckpt)

    try:
        table = trainer.run(callbacks, progress, checkpoint)
    except Diverged as e:  # said in config.json, so that a --resume refuses at once (it would diverge again)
        atomic_write_bytes(config_path, json.dumps({**meta, "complete": False, "diverged": str(e)},
                                                   indent=2).encode())
        raise
    # The results first (records, evaluations, then config.json saying they are complete), then
    # what is optional (the models): a full disk while saving the models loses no result.
    write_tables(trainer, table)
    atomic_write_bytes(config_path, json.dumps({**meta, "complete": True,
                                                "sha256": digests(out, _table_names(config, records_path.name))},
                                               indent=2).encode())
    if model_dir is not None:
        save_models(trainer, model_dir)
    ckpt.unlink(missing_ok=True)
    return table


def _table_names(config: Config, records_name: str) -> list[str]:
    """The tables a completed run's digests cover: its records, and its evaluations if it has them."""
    return [records_name] + (["evals.csv.gz"] if config.eval_every else [])


def resumed_kernels(saved, now: dict) -> list:
    """A run's `kernels` record after a resume: the kernels of every sitting that computed with
    others than the one before (one entry: the whole run computed with the same kernels). Runs
    made before the record start theirs with None (not known)."""
    kept = list(saved) if isinstance(saved, list) and saved else [None]
    return kept if same_results(kept[-1], now) else [*kept, now]


def digests(folder: Path, names) -> dict:
    """{name: SHA-256 hex digest} of the files `names` in `folder` (a completed run's config.json
    holds those of its tables, so that a changed value is found even where it is in range)."""
    import hashlib

    return {name: hashlib.sha256((Path(folder) / name).read_bytes()).hexdigest() for name in names}


DIGEST_TABLES = ("records.csv", "records.csv.gz", "evals.csv.gz")
"""The tables a completed run's digests must cover, where the run has them."""


def check_digests(folder: Path, saved: dict, names=None) -> None:
    """A clear error unless the completed run in `folder` (its config.json: `saved`) has well-formed
    SHA-256 digests of its tables `names` (None: those of `DIGEST_TABLES` in the folder) and each
    table still has its digest. A run whose digests are missing or malformed (config.json edited,
    or made by a version before digests were kept) is refused too: `accept_run` (the `accept`
    command) adds them for tables their owner vouches for."""
    import re

    folder = Path(folder)
    names = [n for n in DIGEST_TABLES if (folder / n).is_file()] if names is None else list(names)
    sha = saved.get("sha256")
    well_formed = isinstance(sha, dict) and all(isinstance(v, str) and re.fullmatch("[0-9a-f]{64}", v)
                                                for v in sha.values())
    if not well_formed or any(n not in sha for n in names):
        what = "no digests" if not sha else ("malformed digests" if not well_formed else
                                             f"no digest of {[n for n in names if n not in sha][0]}")
        raise ValueError(f"{folder / 'config.json'} marks its run complete but holds {what} of its tables "
                         f"('sha256'): it was edited, or made before digests were kept. If the tables are as the run "
                         f"wrote them, accept them explicitly: python -m msr_tutorial accept {folder}; else delete "
                         f"the folder and train afresh")
    for name, digest in sha.items():
        path = folder / name
        if path.is_file() and digests(folder, [name])[name] != digest:
            raise ValueError(f"{path} was changed after its run completed (its SHA-256 differs from the one in "
                             f"config.json); delete it and rerun the same command with --resume to remake it")


def accept_run(folder: str | os.PathLike) -> dict:
    """Add the SHA-256 digests of its tables to a completed run made before digests were kept (or
    whose config.json lost them), so that it can be resumed, merged and checked like a new one;
    returns them. The tables must read back whole and be that run's (every agent, episodes 1..N);
    whether a value in them was changed by hand cannot be told: that is what the caller vouches
    for. config.json records that the digests were accepted, when and by which command."""
    import datetime

    from .locks import exclusive

    folder = Path(folder)
    path = folder / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"no run in {folder}: it has no config.json")
    with exclusive(folder, "the run folder"):
        saved = read_run_config(path)
        if not saved["complete"]:
            raise ValueError(f"{folder} holds an unfinished run: finish it (rerun its command with --resume); "
                             f"its digests are written when it completes")
        config = Config(**saved["config"])
        records = next((n for n in ("records.csv.gz", "records.csv") if (folder / n).is_file()), None)
        if records is None:
            raise FileNotFoundError(f"{folder} has no records.csv(.gz): there is no table to accept")
        names = _table_names(config, records)
        try:
            check_digests(folder, saved, names)
        except ValueError as e:
            if "was changed after" in str(e):
                raise
        else:
            raise ValueError(f"{folder} has its digests already, and its tables match them: nothing to accept")
        _completed_table(folder / records, config)
        if config.eval_every:
            _completed_evals(folder / "evals.csv.gz")
        sha = digests(folder, names)
        when = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d")
        note = (f"added on {when} by `python -m msr_tutorial accept` (train.accept_run), after the run completed "
                f"without them: whoever ran it vouched for the tables; that they are the run's own was not checked")
        atomic_write_bytes(path, json.dumps({**saved, "sha256": sha, "sha256_accepted": note}, indent=2).encode())
    from . import manifest

    where = manifest.locate(path)
    if where is not None and (where[0] / manifest.NAME).is_file():  # committed data: its manifest entry too
        manifest.update([path])
    return sha


def read_run_config(path: Path) -> dict:
    """A run's config.json as a dict with `config` (a dict), `command` and `complete` (a bool); one
    clear line naming the file when it is not one (empty, truncated, `{}`, `[]`, a wrong type)."""
    fix = "restore it, or start afresh in another out_dir (or delete the folder)"
    try:
        old = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError) as e:
        raise ValueError(f"{path} is not a readable run config ({e}); {fix}") from None
    if not (isinstance(old, dict) and isinstance(old.get("config"), dict)):
        raise ValueError(f"{path} is not a run config (a JSON object with a 'config' object); {fix}")
    if not isinstance(old.get("complete", False), bool) or not isinstance(old.get("command") or "", str):
        raise ValueError(f"{path} is not a run config: 'complete' must be true or false and 'command' a string; "
                         f"{fix}")
    return {**old, "complete": old.get("complete", False)}


IGNORED_ON_RESUME = ("threads", "checkpoint_every")
"""Config fields a run may resume with another value of: they do not change its results."""


def check_same_config(saved: dict, config: Config, where: Path) -> None:
    """A clear error, naming the fields that differ, unless `saved` (a config.json's or a
    checkpoint's config) is `config` up to `IGNORED_ON_RESUME`."""
    from .checkpoints import saved_config

    old, new = saved_config(saved, where), saved_config(dataclasses.asdict(config), where)
    differ = [k for k in new if k not in IGNORED_ON_RESUME and old.get(k) != new[k]]
    if differ:
        detail = ", ".join(f"{k}: saved {old.get(k)!r}, given {new[k]!r}" for k in differ)
        raise ValueError(f"{where} holds a run with another config ({detail}); resume with the same arguments, "
                         f"or choose another out_dir")


def _completed_table(path: Path, config: Config):
    """The record table of a completed run, verified before it is trusted: every agent of the
    config with episodes 1..N, in order (a table cut short, or of another run, is an error)."""
    from .records import read_records

    fix = "delete it and rerun the same command with --resume to remake it"
    try:
        table = read_records(path)
    except ValueError as e:
        raise ValueError(f"{e}; {fix}") from None
    agents, n = [s["agent"] for s in config.agents()], config.episodes
    expected_agent = np.repeat(agents, n)
    expected_episode = np.tile(np.arange(1, n + 1), len(agents))
    if len(table) != len(expected_agent):
        raise ValueError(f"{path} holds {len(table)} rows, but the completed run has {len(agents)} agents x {n} "
                         f"episodes = {len(expected_agent)}; {fix}")
    if not (np.array_equal(table["agent"].to_numpy(dtype=str), expected_agent)
            and np.array_equal(table["episode"].to_numpy(), expected_episode)):
        raise ValueError(f"{path} does not hold the completed run's agents {agents} with episodes 1-{n} in order; "
                         f"{fix}")
    bad = np.flatnonzero(table["steps"].to_numpy() < 1)
    if bad.size:
        raise ValueError(f"{path}: data row {bad[0] + 1} has steps {table['steps'].iloc[bad[0]]} (an episode has at "
                         f"least one step); {fix}")
    return table


def _completed_evals(path: Path) -> None:
    """A completed run's evaluations during training must read back (a clear error if not)."""
    from .evaluate import read_evals

    try:
        read_evals(path)
    except (ValueError, FileNotFoundError) as e:
        raise ValueError(f"{e}; delete the run's records.csv and rerun the same command with --resume to remake "
                         f"both") from None


def _models_saved(config: Config, model_dir) -> bool:
    """Whether every agent's model file is in `model_dir` (False if one is missing: the caller
    saves them); each one there is loaded and must be that agent's model of this config, else a
    clear error naming it (a damaged file, or another run's)."""
    from .checkpoints import load_model

    fix = "delete it and rerun the same command with --resume to save it again"
    complete = True
    for spec in config.agents():
        path = Path(model_dir) / f"{spec['agent']}.pt"
        if not path.is_file():
            complete = False
            continue
        try:
            _, saved_spec, saved_config = load_model(path)
            check_same_config(dataclasses.asdict(saved_config), config, path)
        except ValueError as e:
            raise ValueError(f"{str(e).split('; ')[0]}; {fix}") from None
        if saved_spec.get("agent") != spec["agent"] or saved_spec.get("seed") != spec["seed"]:
            raise ValueError(f"{path} holds the model of agent {saved_spec.get('agent')!r}, not "
                             f"{spec['agent']!r}; {fix}")
    return complete
