"""One batch's seeds over this process and helper processes, where a student waits for it.

`SplitTrainer(config, jobs)` is `train.Trainer`'s `run` with the seeds split in contiguous blocks:
this process trains the first, helper processes (started once, `warm_up`, and kept) the others,
streaming their finished episodes back for live redraws. An agent's run depends only on its seed,
so the record table is the one-batch trainer's, row for row. `train(config, jobs=2)` and the η
playground use it; a study's parts side by side are `jobs.run_study_jobs`.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import queue as queue_module
import signal
import sys
import time
from dataclasses import replace

import numpy as np

from .checks import count
from .evaluate import EVALS_COLUMNS
from .records import frame
from .train import Trainer

__all__ = ["SPLIT_JOBS", "SEND_EVERY", "cores", "warm_up", "shut_down", "SplitTrainer"]


def cores() -> int:
    """The CPU cores this process may run on (its affinity where the OS tells it)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


_HELPERS: list = []
"""This process's helper processes for `SplitTrainer`: [(process, task queue, message queue)], kept
between batches (a new one pays seconds of imports; a kept one starts at once)."""


SPLIT_JOBS = 4
"""`SplitTrainer`'s most processes by default: a student's batch is small, and each process holds
its own torch (about 360 MiB)."""


SEND_EVERY = 0.2
"""A helper sends the rows of its finished episodes at most this often (seconds), and at its end."""


def _helper(tasks, messages) -> None:
    """A helper process: train each (job, config) from `tasks` until None, streaming ("rows", job,
    rows) now and then, then ("done", job, evaluation rows) or ("error", job, message)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # an interrupted kernel stops us itself
    while (task := tasks.get()) is not None:
        if not _helper_task(*task, messages):
            return  # a helper that failed once is not reused


def _helper_task(job, config, messages) -> bool:
    """Train `config` here for batch `job`, streaming its rows to `messages`; False if it failed."""
    pending, last = [], [time.monotonic()]

    def send(trainer, rows):
        pending.extend(rows)
        if time.monotonic() - last[0] >= SEND_EVERY:
            messages.put(("rows", job, pending.copy()))
            pending.clear()
            last[0] = time.monotonic()

    try:
        trainer = Trainer(config)
        trainer.run(callbacks=[send], progress=False)
    except Exception as e:  # one line in the kernel
        messages.put(("error", job, str(e) if isinstance(e, ValueError) else f"{type(e).__name__}: {e}"))
        return False
    messages.put(("rows", job, pending))
    messages.put(("done", job, trainer.eval_rows))
    return True


@contextlib.contextmanager
def _main_script_hidden():
    """While a helper starts: spawn would run the main script again in it (so a script without an
    `if __name__ == "__main__":` guard would train twice); a helper needs nothing from it."""
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    if path is None or getattr(main, "__spec__", None) is not None:  # a notebook, `python -c`, `python -m`
        yield
        return
    del main.__file__
    try:
        yield
    finally:
        main.__file__ = path


def warm_up(n: int = 1) -> None:
    """Start `n` helper processes now (if they are not running), so that a `SplitTrainer` a moment
    later does not wait for their imports (the η playground calls this when it is built)."""
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    _HELPERS[:] = [h for h in _HELPERS if h[0].is_alive()]
    if n > len(_HELPERS) and not _HELPERS:
        atexit.unregister(shut_down)
        atexit.register(shut_down)  # before multiprocessing's own exit handler (atexit runs last in, first out)
    while len(_HELPERS) < n:
        tasks, messages = ctx.Queue(), ctx.Queue()
        process = ctx.Process(target=_helper, args=(tasks, messages), name="msr-helper", daemon=True)
        with _main_script_hidden():
            process.start()
        _HELPERS.append((process, tasks, messages))


def shut_down() -> None:
    """At exit: ask every helper to end, and wait for it (a killed one leaves its queues' semaphores)."""
    for _, tasks, _ in _HELPERS:
        tasks.put(None)
    for helper in list(_HELPERS):
        helper[0].join(timeout=5)
        _stop(helper)


def _stop(helper) -> None:
    process = helper[0]
    if process.is_alive():
        process.terminate()
    process.join(timeout=10)
    if helper in _HELPERS:
        _HELPERS.remove(helper)


class SplitTrainer:
    """`train.Trainer`'s `run` for one batch, with its seeds split over `jobs` processes: this one and
    `jobs` − 1 helpers (`warm_up`), each training a contiguous block of the seeds as its own batch.

    An agent's run depends only on its seed, so the record table (and `evals()`) are the one-batch
    trainer's, row for row (a test holds this). Callbacks `cb(split, rows)` get this object (its
    `rows`, `table()`, `episode_count`, `done`, `config`: all processes together) and the rows new
    since the last call, this process's and the helpers' (theirs arrive at most every `SEND_EVERY`
    seconds). Interrupting it (Ctrl-C, a kernel interrupt) stops the helpers as well.

    `jobs` (None: `cores()`, at most `SPLIT_JOBS`) is capped by the number of seeds; with one job it
    is the plain `Trainer` here.
    """

    def __init__(self, config, jobs: int | None = None):
        self.config = config
        n = max(1, min(min(cores(), SPLIT_JOBS) if jobs is None else count(jobs, "jobs", 1), len(config.seeds)))
        self.blocks = [tuple(int(s) for s in b) for b in np.array_split(np.array(config.seeds), n)]
        self.specs = config.agents()
        self.n_agents = len(self.specs)
        self._index = {spec["agent"]: k for k, spec in enumerate(self.specs)}
        self.rows: list = []
        self.eval_rows: list = []
        self.episode_count = np.zeros(self.n_agents, dtype=np.int64)

    @property
    def done(self) -> bool:
        return bool(np.all(self.episode_count >= self.config.episodes))

    def table(self):
        """The record table so far, rows in agent order, then by episode (as `Trainer.table`)."""
        return frame(sorted(self.rows, key=lambda r: (self._index[r["agent"]], r["episode"])))

    def evals(self):
        """The greedy evaluations during training so far (as `Trainer.evals`)."""
        return frame(sorted(self.eval_rows, key=lambda r: (self._index[r["agent"]], r["global_step"])), EVALS_COLUMNS)

    def _add(self, rows) -> None:
        self.rows.extend(rows)
        for r in rows:
            self.episode_count[self._index[r["agent"]]] += 1

    def run(self, callbacks=(), progress: bool = True):
        """Train every block until each agent has `config.episodes` episodes; returns the record table."""
        from tqdm.auto import tqdm

        c = self.config
        if len(self.blocks) > 1:
            warm_up(len(self.blocks) - 1)
        helpers = list(_HELPERS[:len(self.blocks) - 1])
        job = (os.getpid(), time.monotonic_ns())
        for helper, block in zip(helpers, self.blocks[1:]):
            helper[1].put((job, replace(c, seeds=block)))
        open_jobs = set(range(len(helpers)))
        bar = tqdm(total=c.episodes * self.n_agents, desc=f"{c.env} {c.algo} x{self.n_agents}", unit="ep",
                   disable=not progress)  # as Trainer.run's

        def collect(wait: float = 0.0) -> list:
            """The rows the helpers sent since the last call (waiting up to `wait` s for the first)."""
            new = []
            for k in sorted(open_jobs):
                process, _, messages = helpers[k]
                try:
                    while True:
                        message = messages.get(timeout=wait) if wait and not new else messages.get_nowait()
                        if message[1] != job:
                            continue  # left over from an earlier batch
                        if message[0] == "rows":
                            new.extend(message[2])
                        elif message[0] == "done":
                            self.eval_rows.extend(message[2])
                            open_jobs.discard(k)
                            break
                        else:
                            _stop(helpers[k])
                            raise ValueError(f"seeds {self.blocks[k + 1]} in a helper process: {message[2]}")
                except queue_module.Empty:
                    if k in open_jobs and not process.is_alive():
                        _stop(helpers[k])
                        raise ValueError(f"the helper process training seeds {self.blocks[k + 1]} ended with exit "
                                         f"status {process.exitcode} (killed?); train again") from None
            return new

        def report(new) -> None:
            if new:
                self._add(new)
                bar.update(len(new))
                for cb in callbacks:
                    cb(self, new)

        try:
            here = Trainer(replace(c, seeds=self.blocks[0]))
            here.run(callbacks=[lambda _t, rows: report(list(rows) + collect())], progress=False)
            self.eval_rows.extend(here.eval_rows)
            while open_jobs:
                report(collect(wait=0.1))
        except BaseException:
            for k in open_jobs:  # stop what still trains (a kept helper would train on, and block the next batch)
                _stop(helpers[k])
            raise
        finally:
            bar.close()
        return self.table()
