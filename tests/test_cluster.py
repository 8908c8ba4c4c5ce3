"""Studies on Ray (`--engine ray`): the same files as a local run, bit for bit, on a local instance."""

import gzip
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import cli, one_line_error

from msr_tutorial import cluster, study
from msr_tutorial.checkpoints import load_model

pytestmark = [pytest.mark.slow, pytest.mark.ray]  # ../conftest.py: the tiers (one worker runs every Ray test)

SMALL = dict(seeds=(0, 1), episodes=20, eval_episodes=3)  # the maze study (6 settings) on 2 seeds


LONG = dict(seeds=(0, 1), episodes=150, eval_episodes=3, checkpoint_every=300)
"""The study that gets interrupted: long enough that a chunk checkpoints (every 300 steps) well before it
ends (its agents' 150 episodes take about 2,150 steps)."""
LONG_ARGS = ["--seeds", f"{LONG['seeds'][0]}-{LONG['seeds'][-1]}", "--episodes", str(LONG["episodes"]),
             "--eval-episodes", str(LONG["eval_episodes"]), "--checkpoint-every", str(LONG["checkpoint_every"])]
"""LONG on the command line."""


@pytest.fixture
def local_long(tmp_path):
    """The local run of LONG that the interrupted Ray study must end with."""
    out = tmp_path / "local"
    study.run_study("maze", out, progress=False, **LONG)
    return out


LOOPBACK = {"127.0.0.1", "::1", "::ffff:127.0.0.1"}


def listening(pid: int) -> tuple[list, set]:
    """([(process name, address)] of every listening TCP socket of process `pid` and its descendants,
    {their pids}); a process that ends meanwhile is left out."""
    import psutil

    root = psutil.Process(pid)
    sockets, pids = [], set()
    for p in [root, *root.children(recursive=True)]:
        try:
            sockets += [(p.name(), c.laddr) for c in p.net_connections("tcp") if c.status == psutil.CONN_LISTEN]
            pids.add(p.pid)
        except psutil.NoSuchProcess:
            pass
    return sockets, pids


def _same_part(a: Path, b: Path):
    """Two part folders hold the same results: tables byte for byte, models with the same weights."""
    for name in ("records.csv.gz", "greedy_eval.csv.gz"):
        assert gzip.decompress((a / name).read_bytes()) == gzip.decompress((b / name).read_bytes()), name
    models = sorted(p.name for p in (a / "models").iterdir())
    assert models == sorted(p.name for p in (b / "models").iterdir()) and len(models) == 12
    for name in models:
        (qa, sa, ca), (qb, sb, cb) = load_model(a / "models" / name), load_model(b / "models" / name)
        assert (sa["agent"], sa["seed"], ca) == (sb["agent"], sb["seed"], cb)
        assert all(np.array_equal(x, y) for x, y in zip(qa.q_network.agent_params(0), qb.q_network.agent_params(0)))


# The bad arguments come first in this file, so first among the Ray tests (one worker runs them in this order):
# `--address auto` must find no cluster on this machine, and an earlier test's may take a while to go away
# (once, under load, one was still there 60 s after the interrupted study's test).
def _ray_running() -> bool:
    """Whether a Ray cluster runs on this machine (its GCS server process; a zombie left by an
    ended cluster, which a container's init may be slow to reap, does not count)."""
    import psutil

    return any("gcs_server" in (p.info["name"] or "") and p.info["status"] != psutil.STATUS_ZOMBIE
               for p in psutil.process_iter(["name", "status"]))


@pytest.mark.parametrize("args, message", [
    (["--address", "127.0.0.1:1"], "--address 127.0.0.1:1: no Ray cluster answers there"),
    (["--address", "auto"], "--address auto: Could not find any running Ray instance"),
])
def test_bad_ray_arguments_are_one_line(tmp_path, args, message):
    if args == ["--address", "auto"]:  # `auto` finds any cluster on this machine (Ray scans the processes)
        deadline = time.monotonic() + 60  # an earlier test's cluster may still be shutting down
        while _ray_running() and time.monotonic() < deadline:
            time.sleep(1)
        if _ray_running():
            pytest.skip("a Ray cluster runs on this machine, so --address auto finds it")
    env = {**os.environ, "RAY_ADDRESS": ""}
    run = _cli("study", "maze", "--seeds", "0", "--episodes", "2", "--engine", "ray", *args,
               "--out", str(tmp_path / "out"), env=env)
    out, err = run.communicate(timeout=120)
    assert run.returncode == 2 and message in err and "Traceback" not in err, err
    assert not (tmp_path / "out" / "eta_sweep").exists()


@pytest.mark.parametrize("args, message", [
    (["--address", "nowhere"], "--address must be auto or HOST:PORT"),
    (["--chunk-seeds", "0"], "chunk_seeds must be"),
])
def test_ray_arguments_are_checked_before_ray_starts(tmp_path, capsys, args, message):
    """Refused before Ray is imported: the command line in this process (`helpers.cli`; the two above
    need Ray itself, in a process of their own)."""
    code, out, err = cli(["study", "maze", "--seeds", "0", "--episodes", "2", "--engine", "ray", *args,
                          "--out", tmp_path / "out"], capsys)
    one_line_error(code, err, message)
    assert not (tmp_path / "out" / "eta_sweep").exists()


def test_chunks_split_the_seeds_in_order():
    assert cluster.chunks_of(range(5), 2) == [(0, 1), (2, 3), (4,)]
    assert cluster.chunks_of((3, 1), 5) == [(3, 1)]


def _cli(*args, **kw):
    return subprocess.Popen([sys.executable, "-m", "msr_tutorial", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kw)


@pytest.mark.ray
@pytest.mark.slow
def test_an_interrupted_ray_study_resumes_and_a_killed_chunk_is_retried(tmp_path, local_long):
    """A study on Ray, two failures in it, and the result:
    1. SIGTERM to the driver after one chunk has checkpointed: the line says how to go on (exit 143),
       and nothing is merged from the unfinished study.
    2. The same command again skips what is done and resumes the rest; there the interrupted chunk
       (seed 1's) is killed (SIGKILL to its Ray worker) after a checkpoint it wrote in this run: Ray
       runs the task again and it resumes from that checkpoint.
    The merged part equals the local run (its tables byte for byte, its models' weights, its file names),
    the chunks are removed once merged, one progress bar counted every chunk's episodes, the local Ray
    instance listened on the loopback address only, and the same command once more, on the finished
    study, does not start Ray. (One test for all of it: each Ray driver takes ~25 s to start alone and
    2-4 times as long beside the other tests.)"""
    args = ["study", "maze", *LONG_ARGS, "--engine", "ray", "--chunk-seeds", "1", "--out", str(tmp_path / "ray")]
    chunks = tmp_path / "ray" / cluster.CHUNKS / "eta_sweep"
    run = _cli(*args, "--no-progress")
    deadline = time.monotonic() + 240
    while not (chunks / "seeds-1" / "eta_sweep" / "checkpoint.pt").exists() and time.monotonic() < deadline \
            and run.poll() is None:
        time.sleep(0.05)
    run.send_signal(signal.SIGTERM)
    out, err = run.communicate(timeout=120)
    assert run.returncode == 143 and "terminated (SIGTERM); run the same command again" in err, err[-2000:]
    assert not (tmp_path / "ray" / "eta_sweep").exists()  # nothing merged from an unfinished study

    started = time.time_ns()
    again = _cli(*args)
    worker, checkpoint = chunks / "seeds-1" / ".worker", chunks / "seeds-1" / "eta_sweep" / "checkpoint.pt"
    deadline, killed = time.monotonic() + 240, None
    while killed is None and time.monotonic() < deadline and again.poll() is None:
        try:  # this run's worker (not the first run's file), after a checkpoint of its own
            pid, written = worker.read_text().strip(), worker.stat().st_mtime_ns
            if pid.isdigit() and started < written < checkpoint.stat().st_mtime_ns:
                killed = int(pid)
                sockets, ours = listening(again.pid)  # while Ray runs: where its processes listen
                os.kill(killed, signal.SIGKILL)
        except (FileNotFoundError, ProcessLookupError):
            pass
        time.sleep(0.05)
    out, err = again.communicate(timeout=300)
    assert killed is not None, f"the chunk finished before it could be killed: {err[-2000:]}"
    assert again.returncode == 0, err[-2000:]
    # the local instance `study --engine ray` started listens on the loopback address only: every listening
    # TCP socket of the driver and of Ray's processes (gcs_server, raylet, agents, the workers)
    assert {"gcs_server", "raylet"} <= {name for name, _ in sockets} and killed in ours, sockets
    assert [s for s in sockets if s[1].ip not in LOOPBACK] == [], sockets
    assert "eta_sweep: 1800 rows for 12 agents" in out
    assert "1800/1800" in err and err.count("maze on Ray") >= 1  # one bar over all chunks' episodes
    _same_part(local_long / "eta_sweep", tmp_path / "ray" / "eta_sweep")
    assert not (tmp_path / "ray" / cluster.CHUNKS).exists()  # merged, then the chunks are removed
    assert sorted(p.name for p in (tmp_path / "ray" / "eta_sweep").iterdir()) == sorted(
        p.name for p in (local_long / "eta_sweep").iterdir())
    # finished: read back, not run. Ray would take RAY_ADDRESS (nothing answers there) and fail if it started.
    third = _cli(*args, "--no-progress", env={**os.environ, "RAY_ADDRESS": "127.0.0.1:1"})
    out, err = third.communicate(timeout=120)
    assert third.returncode == 0 and "eta_sweep: 1800 rows for 12 agents" in out, err[-2000:]


def test_ray_options_need_the_ray_engine(tmp_path, capsys):
    """--address is Ray's (--chunk-seeds is also local now: tests/test_jobs.py), --jobs the local engine's
    (the command line in this process, `helpers.cli`)."""
    code, out, err = cli(["study", "maze", "--address", "127.0.0.1:1", "--out", tmp_path], capsys)
    one_line_error(code, err, "--address goes with --engine ray")
    code, out, err = cli(["study", "maze", "--engine", "ray", "--jobs", "2", "--out", tmp_path], capsys)
    one_line_error(code, err, "--jobs goes with --engine local")


def test_a_local_instance_that_does_not_start_in_time_is_one_line(tmp_path, monkeypatch):
    """Ray's "node timed out during startup" (a loaded machine) is tried again, then one line."""
    tries = []

    class SlowRay:
        def init(self, **kw):
            tries.append(kw["runtime_env"]["env_vars"])
            raise Exception("The current node timed out during startup. This could happen because ...")

        def shutdown(self):
            pass

    monkeypatch.setattr(cluster, "_ray", SlowRay)
    monkeypatch.setenv("MSR_KERNELS", "compatible")
    with pytest.raises(ValueError, match="Ray's local instance did not start .* use --engine local"):
        cluster.run_study_ray("maze", tmp_path, progress=False, **SMALL)
    assert len(tries) == cluster.STARTUP_TRIES
    assert tries[0]["MSR_KERNELS"] == "compatible"  # the workers compute with the driver's kernel setting
