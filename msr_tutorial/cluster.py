"""Studies on a Ray cluster: each part split into chunks of seeds, one Ray task a chunk.

An agent's run depends only on its seed (a test holds this bit for bit), so a study part splits
exactly into chunks of its seeds that can train anywhere. `run_study_ray` runs each chunk as one
Ray task (`num_cpus=1`, retried if its worker dies) that trains, checkpoints and evaluates its
agents with the ordinary `study.run_study` into its own folder, OUT/.chunks/<part>/<seeds>/;
the driver then merges the chunks (`runs.merge_chunks`) into exactly the files a local run
writes in OUT/<part>/ and removes the chunk folders. Rerunning the same command skips finished
parts and chunks, and an interrupted chunk resumes from its checkpoint; its first line says what
it found in OUT/.chunks/ (`earlier_run`), and it goes on with that split of the seeds. A local
instance listens on 127.0.0.1 only (`_this_machine_only`).

Nothing here imports Ray until `run_study_ray` is called: `train`, `study --engine local` (the
default), the notebooks and the tests of everything else never start it.

On a cluster of several machines, OUT must be a path every node can write, and the same
filesystem (NFS, a mounted volume) for an interrupted chunk to resume on another node; a chunk's
results also come back to the driver with the task's return value, so a finished chunk is
merged even without a shared filesystem.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import signal
import socket
import threading
import time
from pathlib import Path

import numpy as np

from .checks import count
from .runs import merge_chunks
from .study import part_configs, part_folder, run_study

__all__ = ["run_study_ray", "chunks_of", "check_address", "chunk_roots", "merge_part", "is_complete", "chunk_command"]

CHUNKS = ".chunks"
"""OUT's folder for the chunks while a study runs on Ray (removed once its parts are merged)."""


def chunks_of(seeds, size: int) -> list[tuple[int, ...]]:
    """`seeds` in consecutive chunks of `size` (the last one may be smaller)."""
    seeds = tuple(seeds)
    return [seeds[k:k + size] for k in range(0, len(seeds), size)]


def _chunk_name(seeds) -> str:
    return "seeds-" + "_".join(str(s) for s in seeds)


def _chunk_seeds(folder: Path) -> tuple[int, ...] | None:
    """The seeds of a chunk folder (seeds-0_1: (0, 1)); None for any other name."""
    head, _, tail = folder.name.partition("-")
    seeds = tail.split("_")
    return tuple(int(s) for s in seeds) if head == "seeds" and all(s.isdigit() for s in seeds) else None


def _earlier_chunks(out: Path, name, schedule, part) -> list[Path]:
    """The chunk folders of `part` that an interrupted run left in OUT/.chunks/."""
    where = out / CHUNKS / part_folder(name, schedule, part)
    return sorted(d for d in where.iterdir() if d.is_dir()) if where.is_dir() else []


def _split(folders, seeds) -> list[tuple[int, ...]] | None:
    """The chunks of `folders` in order, if they split `seeds` as a run does (consecutive chunks, every
    seed once); else None. A run makes all its chunk folders before any trains, so an interrupted
    one leaves a whole split."""
    chunks, where = [_chunk_seeds(d) for d in folders], {s: k for k, s in enumerate(seeds)}
    if not chunks or any(c is None or c[0] not in where for c in chunks):
        return None
    chunks.sort(key=lambda c: where[c[0]])
    return chunks if tuple(s for c in chunks for s in c) == tuple(seeds) else None


def earlier_run(out, name: str, schedule, parts, configs) -> str | None:
    """One line on the chunk folders an interrupted run (Ctrl-C, a killed driver) left in OUT/.chunks/
    for `parts`, or None where there are none: the finished ones are reused as they are, the others
    resume from their checkpoints (`_run_chunks` goes on with the earlier split of the seeds, whatever
    --chunk-seeds or the CPUs say now); folders that do not split a part's seeds are not used."""
    out, finished, resume, other = Path(out), 0, 0, 0
    for part in parts:
        folders = _earlier_chunks(out, name, schedule, part)
        if _split(folders, configs[part].seeds) is None:
            other += len(folders)
            continue
        done = sum(is_complete(d / part_folder(name, schedule, part)) for d in folders)
        finished, resume = finished + done, resume + len(folders) - done
    found = finished + resume + other
    if not found:
        return None
    line = (f"found {found} chunk folder{'s' * (found != 1)} of an earlier run in {out / CHUNKS}/: {finished} "
            f"finished (reused), {resume} to resume")
    return line + (f", {other} of another split of the seeds (not used, removed after the merge)" if other else "")


def check_address(address: str) -> None:
    """A clear error, quickly, if HOST:PORT does not accept connections (Ray itself would retry a
    wrong address for minutes); `auto` is left to Ray, which fails at once without a cluster."""
    if address == "auto":
        return
    host, sep, port = address.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise ValueError(f"--address must be auto or HOST:PORT (a Ray head node's GCS, port 6379 by default), "
                         f"got {address!r}")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=5).close()
    except OSError as e:
        raise ValueError(f"--address {address}: no Ray cluster answers there ({e.strerror or e}); start one with "
                         f"`ray start --head` on that machine, or leave --address out for a local one") from None


def _ray():
    try:
        import ray
    except ImportError:
        raise ValueError("--engine ray needs Ray: pip install ray==2.60.0 (environment.txt), or use "
                         "--engine local") from None
    return ray


KERNEL_VARS = ("MSR_KERNELS", "MKL_CBWR", "ATEN_CPU_CAPABILITY")
"""The environment variables of a kernel setting, handed to every Ray worker."""

STARTUP_TRIES = 3
"""Tries to start a local Ray instance (Ray waits 30 s for its raylet each time; on a loaded
2-core machine one try can run out)."""


@contextlib.contextmanager
def _this_machine_only():
    """Ray's single-machine mode while a local instance starts: the node's address is 127.0.0.1, and
    with it gcs_server, the raylet, the agents and every worker listen on 127.0.0.1 only (on Linux they
    listen on every interface by default; a Ray gRPC server keeps to localhost only when its node's
    address is 127.0.0.1). `ray.init(_node_ip_address="127.0.0.1")` cannot do it: Ray replaces
    127.0.0.1 by the host's address unless this switch, Ray's default on Windows and macOS, is off.
    RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 sets it only when Ray is imported; set here for the start only,
    so that joining a cluster later in the same process (a notebook) keeps the host's address."""
    from ray._private import ray_constants

    before = ray_constants.ENABLE_RAY_CLUSTER
    ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        yield
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = before


def _init_ray(ray, address, runtime_env) -> None:
    """`ray.init` for a study: a local instance (address None) listens on 127.0.0.1 only
    (`_this_machine_only`), and one that does not come up in time is tried again, then one line with
    what to do, instead of an exception from Ray's internals. A cluster's addresses are Ray's own."""
    for attempt in range(1, STARTUP_TRIES + 1):
        try:
            with _this_machine_only() if address is None else contextlib.nullcontext():
                ray.init(address=address, num_cpus=None if address else os.cpu_count(), include_dashboard=False,
                         log_to_driver=False, logging_level="ERROR", configure_logging=False,
                         runtime_env=runtime_env)
            return
        except ConnectionError as e:
            raise ValueError(f"--address {address}: {e}; start a cluster with `ray start --head`, or leave "
                             f"--address out for a local one") from None
        except Exception as e:
            if address is not None or "timed out during startup" not in str(e):
                raise
            ray.shutdown()
            if attempt == STARTUP_TRIES:
                load = ", ".join(f"{v:.1f}" for v in os.getloadavg()) if hasattr(os, "getloadavg") else "?"
                raise ValueError(f"Ray's local instance did not start ({STARTUP_TRIES} tries of 30 s; load "
                                 f"average {load} on {os.cpu_count()} cores): rerun when the machine is less "
                                 f"busy (the study resumes), or use --engine local") from None


def _result_files(folder: Path) -> dict[str, bytes]:
    """A finished chunk's files (records, evaluations, config, models) as {relative path: bytes}."""
    files = [p for p in folder.rglob("*") if p.is_file() and not p.name.startswith(".")
             and p.name != "checkpoint.pt"]
    return {str(p.relative_to(folder)): p.read_bytes() for p in files}


def _write_missing(folder: Path, files: dict[str, bytes]) -> None:
    """Write a chunk's returned files where the driver keeps them (already there on a shared
    filesystem, or on this machine's local instance)."""
    from .records import atomic_write_bytes

    for rel, data in files.items():
        path = folder / rel
        if not (path.is_file() and path.read_bytes() == data):
            path.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_bytes(path, data)


def is_complete(folder: Path) -> bool:
    """Whether `folder` holds a finished run (a missing or unreadable config.json: not finished)."""
    from .runs import read_run_config

    try:
        return read_run_config(folder / "config.json")["complete"]
    except (OSError, ValueError):
        return False


def _remote_functions(ray):
    """The chunk task and the progress actor (defined here so that importing this module needs no Ray)."""

    @ray.remote(num_cpus=0)
    class Progress:
        """Episodes finished so far, per chunk: the driver's one progress bar reads their sum."""

        def __init__(self):
            self.done = {}

        def set(self, chunk: str, episodes: int):
            self.done[chunk] = episodes

        def total(self) -> int:
            return sum(self.done.values())

    @ray.remote(num_cpus=1, max_retries=3)
    def run_chunk(name, root, part, seeds, schedule, eval_episodes, episodes, checkpoint_every, command, progress):
        """Train, checkpoint and evaluate one chunk of a part's seeds into `root` (resuming what is
        there); returns the chunk's result files."""
        (Path(root) / ".worker").write_text(str(os.getpid()))  # for whoever watches the chunk (tests)
        last = [0.0]

        def report(trainer, rows):
            now = time.monotonic()
            if now - last[0] > 0.5 or trainer.done:
                last[0] = now
                done = int(np.minimum(trainer.episode_count, trainer.config.episodes).sum())
                progress.set.remote(root, done)

        run_study(name, root, [part], progress=False, command=command, eval_episodes=eval_episodes,
                  schedule=schedule, seeds=seeds, episodes=episodes, checkpoint_every=checkpoint_every,
                  callbacks=[report])
        return _result_files(Path(root) / part_folder(name, schedule, part))

    return run_chunk, Progress


def run_study_ray(name: str, out: str | os.PathLike, parts=None, progress: bool = True, command: str | None = None,
                  eval_episodes: int = 100, schedule: str | None = None, seeds=None, episodes: int | None = None,
                  checkpoint_every: int | None = None, chunk_seeds: int | None = None,
                  address: str | None = None) -> dict:
    """`study.run_study` on Ray: the same files in OUT (bit for bit), made by one Ray task per chunk
    of `chunk_seeds` seeds (None: one chunk per CPU of the cluster). `address`: `auto` or HOST:PORT
    of a running cluster; None starts a local Ray instance (no dashboard, listening on 127.0.0.1 only)
    and stops it at the end.
    Returns {part: record table}."""
    if chunk_seeds is not None:
        count(chunk_seeds, "chunk_seeds", 1)
    count(eval_episodes, "eval_episodes", 0)
    configs = part_configs(name, schedule, parts, seeds=seeds, episodes=episodes, checkpoint_every=checkpoint_every)
    out = Path(out)
    if address is not None:
        check_address(address)
    from .locks import exclusive

    with exclusive(out, "the study folder (--out)"):  # one study command at a time (its chunks are locked too)
        return _study_on_ray(name, out, configs, progress, command, eval_episodes, schedule, seeds, episodes,
                             checkpoint_every, chunk_seeds, address)


def _study_on_ray(name, out: Path, configs: dict, progress, command, eval_episodes, schedule, seeds, episodes,
                  checkpoint_every, chunk_seeds, address) -> dict:
    """`run_study_ray` into OUT, whose lock the caller holds."""
    todo = [part for part in configs if not is_complete(out / part_folder(name, schedule, part))]
    if todo:
        found = earlier_run(out, name, schedule, todo, configs)
        if found:  # first, before Ray's own lines
            print(found, flush=True)
        ray = _ray()
        package = str(Path(__file__).resolve().parent)
        on_term = signal.getsignal(signal.SIGTERM)
        # The workers compute with the driver's kernel setting (msr_tutorial.kernels).
        env_vars = {k: os.environ[k] for k in KERNEL_VARS if k in os.environ}
        _init_ray(ray, address, runtime_env={"py_modules": [package], "excludes": ["__pycache__"],
                                             "env_vars": env_vars})
        terminated = []
        if on_term is not None and threading.current_thread() is threading.main_thread():
            def on_sigterm(signum, frame):  # Ray's driver installs its own handler, which aborts the process
                terminated.append(signum)
                if callable(on_term):
                    on_term(signum, frame)
                raise KeyboardInterrupt

            signal.signal(signal.SIGTERM, on_sigterm if callable(on_term) else on_term)
        try:
            _run_chunks(ray, name, out, todo, configs, progress, command, eval_episodes, schedule, episodes,
                        checkpoint_every, chunk_seeds)
        except KeyboardInterrupt:
            if terminated:  # Ray turns the handler's exception into a KeyboardInterrupt: raise the caller's
                on_term(signal.SIGTERM, None)
            raise
        finally:
            ray.shutdown()
            if on_term is not None and threading.current_thread() is threading.main_thread():
                signal.signal(signal.SIGTERM, on_term)
    # Every part is now complete in OUT: read back, verified and evaluated as a local run does it.
    return run_study(name, out, list(configs), progress=False, command=command, eval_episodes=eval_episodes,
                     schedule=schedule, seeds=seeds, episodes=episodes, checkpoint_every=checkpoint_every)


def chunk_roots(out: Path, name: str, schedule, part: str, seeds, size: int) -> list[tuple[tuple[int, ...], Path]]:
    """The chunks a study splits `part`'s `seeds` into, each with its root OUT/.chunks/<part>/seeds-…/
    (made here): the split an interrupted run left on disk if there is one (`earlier_run`), else
    consecutive chunks of `size` seeds. The chunk's own run is ROOT/<part>/ (`part_folder`)."""
    out = Path(out)
    chunks = _split(_earlier_chunks(out, name, schedule, part), seeds) or chunks_of(seeds, size)
    roots = []
    for chunk in chunks:
        root = out / CHUNKS / part_folder(name, schedule, part) / _chunk_name(chunk)
        root.mkdir(parents=True, exist_ok=True)
        roots.append((chunk, root))
    return roots


def merge_part(out: Path, name: str, schedule, part: str, config, roots, command) -> None:
    """Merge the finished chunks `roots` of `part` into OUT/<part>/ (`runs.merge_chunks`, byte for
    byte the part run whole), then remove the chunks, and OUT/.chunks/ once it is empty."""
    out = Path(out)
    merge_chunks([root / part_folder(name, schedule, part) for root in roots], out / part_folder(name, schedule, part),
                 config, command)
    shutil.rmtree(out / CHUNKS / part_folder(name, schedule, part), ignore_errors=True)
    for folder in sorted((out / CHUNKS).rglob("*"), reverse=True) + [out / CHUNKS]:
        if folder.is_dir() and not any(folder.iterdir()):
            folder.rmdir()


def _run_chunks(ray, name, out, todo, configs, progress, command, eval_episodes, schedule, episodes,
                checkpoint_every, chunk_seeds):
    from tqdm.auto import tqdm

    run_chunk, Progress = _remote_functions(ray)
    size = chunk_seeds or max(1, math.ceil(max(len(configs[p].seeds) for p in todo)
                                           / max(1, int(ray.cluster_resources().get("CPU", 1)))))
    reporter = Progress.remote()
    jobs, folders, done_before = {}, {part: [] for part in todo}, 0
    for part in todo:
        for chunk, root in chunk_roots(out, name, schedule, part, configs[part].seeds, size):
            folder = root / part_folder(name, schedule, part)
            folders[part].append(root)
            if is_complete(folder):
                done_before += len(configs[part].agents()) // len(configs[part].seeds) * len(chunk) \
                    * configs[part].episodes
                continue  # a finished chunk of an interrupted study
            command_line = chunk_command(name, part, chunk, root, schedule, episodes, eval_episodes)
            ref = run_chunk.remote(name, str(root), part, chunk, schedule, eval_episodes, episodes,
                                   checkpoint_every, command_line, reporter)
            jobs[ref] = folder
    total = sum(len(c.agents()) * c.episodes for p, c in configs.items() if p in todo)
    bar = tqdm(total=total, initial=done_before, desc=f"{name} on Ray x{len(jobs)} chunks", unit="ep",
               disable=not progress)
    pending = list(jobs)
    try:
        while pending:
            ready, pending = ray.wait(pending, num_returns=1, timeout=1.0)
            for ref in ready:
                try:
                    files = ray.get(ref)
                except ray.exceptions.RayTaskError as e:  # the chunk's own error, as a local run gives it
                    cause = getattr(e, "cause", None)
                    if isinstance(cause, (ValueError, OSError)):
                        raise cause from None
                    raise
                _write_missing(jobs[ref], files)
            bar.n = done_before + ray.get(reporter.total.remote())
            bar.refresh()
    except BaseException:
        for ref in pending:
            ray.cancel(ref, force=True)
        raise
    finally:
        bar.close()
    for part in todo:
        merge_part(out, name, schedule, part, configs[part], folders[part], command)


def chunk_command(name, part, seeds, root, schedule, episodes, eval_episodes) -> str:
    """The local command that makes the same chunk (a record of what each task ran)."""
    import shlex

    args = ["python", "-m", "msr_tutorial", "study", name, "--parts", part, "--seeds", ",".join(map(str, seeds))]
    args += ["--schedule", schedule] if schedule else []
    args += ["--episodes", str(episodes)] if episodes is not None else []
    return shlex.join(args + ["--eval-episodes", str(eval_episodes), "--out", str(root)])
