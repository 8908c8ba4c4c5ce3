"""A study's parts side by side on this machine's cores: `study NAME --jobs N`.

A study is a list of independent parts, each a deterministic batch of agents, so they can train
at the same time in separate processes and write exactly the files they write one after another
(a test holds this byte for byte). `run_study_jobs` runs up to N parts at once: this process and
N − 1 child processes (`multiprocessing`'s spawn start, as on macOS and Windows) take the parts from
one queue, under one progress bar; with `chunk_seeds` it also splits each part into chunks of its
seeds (for a study with fewer parts than cores, such as LunarLander's two), trained in OUT/.chunks/
and merged as on Ray (`cluster.chunk_roots`, `cluster.merge_part`). Finished parts and chunks are
kept, so the same command resumes; Ctrl-C or SIGTERM stop every process (each keeps its last
checkpoint).

(`split.SplitTrainer` does the same for one batch where a student waits for it.)

N defaults to the cores this process may use, capped by memory: each part's networks, replay
buffers and record table (`train.memory_needed`, `train.ROW_MEMORY`) plus `PROCESS_MEMORY` for the
process itself, summed over the N largest, must fit what `train.memory_available` reports.
"""

from __future__ import annotations

import os
import queue as queue_module
import signal
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .split import cores

__all__ = ["PROCESS_MEMORY", "cores", "jobs_for", "run_study_jobs"]

PROCESS_MEMORY = 512 * 2**20
"""Memory one part's process takes besides its networks, buffers and table: Python with torch,
numpy, pandas and gymnasium imported (measured: 356 MiB peak resident), rounded up."""


@dataclass(frozen=True)
class _Task:
    """One process's work: a whole part into OUT/<part>/, or one chunk of its seeds into ROOT."""

    name: str
    part: str
    root: str  # OUT for a whole part; the chunk's root (OUT/.chunks/<part>/seeds-…) for a chunk
    seeds: tuple | None  # None: the whole part
    config: object  # the part's Config (the chunk's: its seeds)
    schedule: str | None
    eval_episodes: int
    episodes: int | None
    checkpoint_every: int | None
    command: str | None

    @property
    def key(self) -> str:
        return self.part if self.seeds is None else f"{self.part} seeds {','.join(map(str, self.seeds))}"


def _need(config) -> int:
    """Bytes one part's process needs: `PROCESS_MEMORY` plus its networks, buffers and record table."""
    from .envs import make_env
    from .train import ROW_MEMORY, memory_needed

    env = make_env(config.env, 1, config.env_kwargs)
    try:
        obs_dim = int(np.prod(env.single_observation_space.shape))
        n_actions = int(env.single_action_space.n)
    finally:
        env.close()
    n = len(config.agents())
    return PROCESS_MEMORY + memory_needed(config, n, obs_dim, n_actions) + n * config.episodes * ROW_MEMORY


def jobs_for(wanted: int | None, configs: list) -> tuple[int, str | None]:
    """(how many of the tasks with `configs` to run at once, a line saying why if memory caps it):
    `wanted` (None: `cores()`), at most one per task, and no more than the memory this process may
    use holds with the largest tasks side by side."""
    from .train import format_size, memory_available

    n = max(1, min(cores() if wanted is None else wanted, len(configs)))
    if n == 1:
        return 1, None
    needs = sorted((_need(c) for c in configs), reverse=True)
    available = memory_available()
    if available is None:
        return n, None
    room, what, _ = available
    fit = n
    while fit > 1 and sum(needs[:fit]) > room:
        fit -= 1
    if fit == n:
        return n, None
    return fit, (f"--jobs: {n} parts at once would need about {format_size(sum(needs[:n]))} (each part's networks, "
                 f"replay buffers, table and process), more than {what}: running {fit} at a time")


def _worker(tasks, messages) -> None:
    """A child process: take tasks from `tasks` until None and train each (the imports, seconds of
    them, paid once per process, not per part), sending ("progress", key, episodes done) now and
    then and ("done", key) or ("error", key, kind, message, errno, filename) after each."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group: the parent stops us
    while (task := tasks.get()) is not None:
        messages.put(_train_task(task, messages.put))


def _train_task(task: _Task, send) -> tuple:
    """Train one task here, `send`ing its progress; returns its last message (Ctrl-C is not caught)."""
    from .study import run_parts, run_study

    last = [0.0]

    def report(trainer, rows):
        now = time.monotonic()
        if now - last[0] > 0.5 or trainer.done:
            last[0] = now
            send(("progress", task.key, int(np.minimum(trainer.episode_count, trainer.config.episodes).sum())))

    try:
        if task.seeds is None:
            run_parts(task.name, task.root, task.schedule, {task.part: task.config}, False, task.command,
                      task.eval_episodes, [report])
        else:
            run_study(task.name, task.root, [task.part], progress=False, command=task.command,
                      eval_episodes=task.eval_episodes, schedule=task.schedule, seeds=task.seeds,
                      episodes=task.episodes, checkpoint_every=task.checkpoint_every, callbacks=[report])
    except OSError as e:
        return ("error", task.key, "os", e.strerror or str(e), e.errno, e.filename)
    except ValueError as e:
        return ("error", task.key, "value", str(e), None, None)
    except Exception as e:  # anything else: its type and message, for one line in the parent
        return ("error", task.key, "crash", f"{type(e).__name__}: {e}", None, None)
    return ("done", task.key)


def _raise(message: tuple) -> None:
    """The error a child reported, raised here as the same kind (so the command line words it the same)."""
    _, key, kind, text, code, filename = message
    if kind == "os":
        raise OSError(code, text, filename)
    if kind == "value":
        raise ValueError(text)
    raise ValueError(f"the process of {key} failed ({text})")


def _run_tasks(tasks: list[_Task], n: int, total: int, initial: int, progress: bool, desc: str) -> None:
    """Run `tasks` on `n` workers, this process and n − 1 child processes, all taking tasks from one
    queue, with one progress bar over `total` episodes. (This process trains too: a child's imports
    take seconds, during which a core would otherwise wait.)"""
    import multiprocessing

    from tqdm.auto import tqdm

    ctx = multiprocessing.get_context("spawn")
    todo, messages = ctx.Queue(), ctx.Queue()
    for task in tasks:
        todo.put(task)
    for _ in range(n):
        todo.put(None)  # one stop sign per worker, after the tasks
    workers = [ctx.Process(target=_worker, args=(todo, messages), name=f"msr-study-{k}") for k in range(n - 1)]
    for w in workers:
        w.start()
    left, done = {t.key for t in tasks}, {}
    bar = tqdm(total=total, initial=initial, desc=desc, unit="ep", disable=not progress)

    def handle(message) -> None:
        if message[0] == "progress":
            done[message[1]] = message[2]
            bar.n = initial + sum(done.values())
            bar.refresh()
        elif message[0] == "done":
            left.discard(message[1])
        else:
            _raise(message)

    def pump(wait: float = 0.0) -> None:
        """Handle what the children sent; a child that died without a word is an error."""
        try:
            handle(messages.get(timeout=wait) if wait else messages.get_nowait())
            while True:
                handle(messages.get_nowait())
        except queue_module.Empty:
            pass
        dead = [w for w in workers if not w.is_alive() and w.exitcode not in (0, None)]
        if dead:  # killed (the OOM killer, a signal): its task never reports
            raise ValueError(f"a study process ended with exit status {dead[0].exitcode} (killed?); run the same "
                             f"command again: it resumes from the last checkpoints")

    def here(message) -> None:  # this process's own task: its progress, and the children's meanwhile
        handle(message)
        pump()

    try:
        while (task := todo.get()) is not None:
            handle(_train_task(task, here))
        while left:
            pump(wait=0.5)
        for w in workers:
            w.join()
    finally:
        for w in workers:  # Ctrl-C, SIGTERM or an error: stop the others (each keeps its last checkpoint)
            if w.is_alive():
                w.terminate()
        for w in workers:
            w.join(timeout=30)
            if w.is_alive():
                w.kill()
                w.join()
        bar.close()


def run_study_jobs(name: str, out: str | os.PathLike, parts=None, jobs: int | None = None,
                   chunk_seeds: int | None = None, progress: bool = True, command: str | None = None,
                   eval_episodes: int = 100, schedule: str | None = None, seeds=None, episodes: int | None = None,
                   checkpoint_every: int | None = None, on_cap=print) -> dict:
    """`study.run_study` with up to `jobs` parts (or chunks of `chunk_seeds` seeds) at once, here and
    in child processes (None: `cores()`, capped by memory; `on_cap` gets the line saying so). The same
    files as `run_study` byte for byte; returns {part: record table}."""
    from .checks import count
    from .cluster import chunk_command, chunk_roots, is_complete, merge_part
    from .locks import exclusive
    from .study import part_configs, part_folder, run_parts

    if jobs is not None:
        count(jobs, "jobs (--jobs)", 1)
    if chunk_seeds is not None:
        count(chunk_seeds, "chunk_seeds (--chunk-seeds)", 1)
    count(eval_episodes, "eval_episodes", 0)
    configs = part_configs(name, schedule, parts, seeds=seeds, episodes=episodes, checkpoint_every=checkpoint_every)
    out = Path(out)
    with exclusive(out, "the study folder (--out)"):
        todo = [p for p in configs if not is_complete(out / part_folder(name, schedule, p))]
        tasks, roots, initial = [], {}, 0
        for part in todo:
            config = configs[part]
            if chunk_seeds is None:
                tasks.append(_Task(name, part, str(out), None, config, schedule, eval_episodes, episodes,
                                   checkpoint_every, command))
                continue
            roots[part] = chunk_roots(out, name, schedule, part, config.seeds, chunk_seeds)
            for chunk, root in roots[part]:
                chunk_config = replace(config, seeds=chunk)
                if is_complete(root / part_folder(name, schedule, part)):
                    initial += len(chunk_config.agents()) * chunk_config.episodes
                    continue
                tasks.append(_Task(name, part, str(root), chunk, chunk_config, schedule, eval_episodes, episodes,
                                   checkpoint_every, chunk_command(name, part, chunk, root, schedule, episodes,
                                                                  eval_episodes)))
        n, capped = jobs_for(jobs, [t.config for t in tasks])
        if capped and on_cap is not None:
            on_cap(capped)
        if n > 1 and len(tasks) > 1:
            total = sum(len(configs[p].agents()) * configs[p].episodes for p in todo)
            _run_tasks(tasks, n, total, initial, progress, f"{name} x{len(tasks)} {'chunks' if roots else 'parts'}, "
                                                            f"{n} at once")
            progress = False  # the parts are done: what follows only reads them back
        elif roots:  # one at a time, here
            for task in tasks:
                if (message := _train_task(task, lambda m: None))[0] == "error":
                    _raise(message)
        for part in roots:
            merge_part(out, name, schedule, part, configs[part], [root for _, root in roots[part]], command)
        # Every part: trained here one after another (jobs 1), or read back, verified and evaluated.
        return run_parts(name, out, schedule, configs, progress, command, eval_episodes, ())
