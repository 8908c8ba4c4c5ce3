"""One training loop for N agents in lockstep: act → env → MSR → replay → update (Algorithm 1).

`Trainer.step` is the algorithm, top to bottom; `Trainer.run` steps until every agent has its
episodes and returns the record table (one row per agent per episode, a pandas DataFrame).
`runs.train(config)` (`msr_tutorial.train`) runs one, in memory or into a run folder with
resumable checkpoints; a run resumed from its last checkpoint ends with the same table as an
uninterrupted one.

Each agent trains until it has finished `episodes` episodes; the batch stops when the last
one has. An agent that finished early keeps stepping with the others, unrecorded.
"""

from __future__ import annotations

import contextlib
import os

import numpy as np
import torch

from .config import Config
from .dqn import DQN, linear_epsilon
from .envs import make_env, success_of
from .msr import MSRTransform, ablate
from .records import frame
from .replay import ReplayBuffer
from .rng import AgentRandom

__all__ = ["Trainer", "EpisodeLog", "Diverged", "torch_settings", "check_memory", "memory_needed", "memory_available",
           "format_size", "ROW_MEMORY"]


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
        self.log = EpisodeLog(c, self.specs)  # the running episodes and the record table's rows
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
        stored, modified = ablate(reward, stored, modified, terminated, c.msr_on, c.terminal_scale,
                                  c.reward_scale)  # the ablations (msr.ablate): off by default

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
            self.log.add_loss(loss)

        # 6. Every C steps, θ⁻ ← θ.
        if self.global_step % c.target_update_interval == 0:
            self.dqn.sync_target()

        # 7. Record finished episodes and start new ones where an episode ended.
        self.log.add_step(reward, modified)
        finished = np.flatnonzero(done)
        if finished.size:
            for i in self.log.finish(finished, success_of(info, self.n_agents), epsilon, self.global_step):
                self.final_params[i] = self.dqn.q_network.agent_params(i)  # its last episode: its weights
            next_obs = _float32(self.env.reset(options={"reset_mask": done})[0])
        self.obs = next_obs

        # 8. Every eval_every steps, the greedy policies on held-out episodes (they only read θ).
        if c.eval_every and self.global_step % c.eval_every == 0:
            self._evaluate()
        return finished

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
    def episode_count(self) -> np.ndarray:
        """Episodes each agent has finished (int64 [n_agents]; `log.episode_count`)."""
        return self.log.episode_count

    @property
    def rows(self) -> list[dict]:
        """The record table's rows so far, in the order the episodes ended (`log.rows`)."""
        return self.log.rows

    @property
    def done(self) -> bool:
        return self.log.done

    def table(self):
        """The record table so far (a DataFrame), rows in agent order, then by episode."""
        return self.log.table()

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


class EpisodeLog:
    """The record table as it is written: each agent's running episode (its sums of raw reward,
    steps, MSR rewrites and TD loss) and, when it ends, one row (`records.COLUMNS`) until the agent
    has `config.episodes` of them. `Trainer.step` feeds it; checkpoints save and restore its arrays."""

    def __init__(self, config: Config, specs: list[dict]):
        self.config, self.specs = config, specs
        n = len(specs)
        self.episode_count = np.zeros(n, np.int64)
        self.ep_return, self.ep_loss = np.zeros(n), np.zeros(n)
        self.ep_len, self.ep_modified, self.ep_updates = (np.zeros(n, np.int64) for _ in range(3))
        self.successes: list[list[bool]] = [[] for _ in range(n)]
        self.rows: list[dict] = []

    def add_step(self, raw_reward: np.ndarray, modified: np.ndarray) -> None:
        """One step of every agent's running episode."""
        self.ep_return += raw_reward
        self.ep_len += 1
        self.ep_modified += modified

    def add_loss(self, loss: np.ndarray) -> None:
        """One gradient step's TD loss [n_agents]."""
        self.ep_loss += loss
        self.ep_updates += 1

    def finish(self, finished: np.ndarray, success: np.ndarray, epsilon: float, global_step: int) -> list[int]:
        """End the episodes of the agents in `finished`: a row each (while the agent still has
        episodes to go), and fresh sums. Returns the agents whose last episode this was."""
        last = []
        for i in finished:
            if self.episode_count[i] >= self.config.episodes:
                continue
            self.episode_count[i] += 1
            if self.episode_count[i] == self.config.episodes:
                last.append(int(i))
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
                "global_step": global_step,
            })
        for acc in (self.ep_return, self.ep_len, self.ep_modified, self.ep_updates, self.ep_loss):
            acc[finished] = 0
        return last

    @property
    def done(self) -> bool:
        return bool(np.all(self.episode_count >= self.config.episodes))

    def table(self):
        """The record table so far (a DataFrame), rows in agent order, then by episode."""
        order = {s["agent"]: k for k, s in enumerate(self.specs)}
        return frame(sorted(self.rows, key=lambda r: (order[r["agent"]], r["episode"])))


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


