"""Reliability of the services the package starts: `replay --web`'s viewer (its ports), the local
Ray instance (that it joins a cluster with Ray's own addresses; where it listens: tests/test_cluster.py)
and a rerun after a killed Ray driver (what it says it found)."""

from __future__ import annotations

import contextlib
import errno
import os
import re
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from urllib.parse import unquote

import pytest
from helpers import cli, one_line_error

ROOT = Path(__file__).resolve().parents[1]
RRD = ROOT / "data/recordings/maze_dqn_msr.rrd"


# 1. replay --web serves its own ports, or says it cannot ---------------------------------------------------


@contextlib.contextmanager
def taken(*ports, patience: float = 10.0):
    """Each of `ports` taken on 127.0.0.1 while the block runs: by a listening socket of this test, or,
    where someone else has held it for `patience` seconds, by them. A port busy for a moment only (a
    test on another worker probing it with `viewer._free`, a viewer shutting down) is waited for and
    then held here, and one in TIME_WAIT is held too: else it could count as free during the block
    (`viewer._free` binds with SO_REUSEADDR, as rerun does), and the viewer under test take it."""
    with contextlib.ExitStack() as stack:
        for port in ports:
            s = stack.enter_context(socket.socket())
            if os.name == "posix":  # as rerun binds: a port left in TIME_WAIT can be held here too
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            deadline = time.monotonic() + patience
            while True:
                try:
                    s.bind(("127.0.0.1", port))
                    s.listen()
                    break
                except OSError as e:
                    if e.errno != errno.EADDRINUSE:
                        raise
                    if time.monotonic() > deadline:
                        break
                    time.sleep(0.1)
        yield


class Viewer:
    """Stands in for rerun's viewer: records its command; exits at once with `status`, after writing
    `message` to the stderr it was given (as rerun does when a port is taken)."""

    def __init__(self, status=0, message=""):
        self.status, self.message, self.calls = status, message, []

    def __call__(self, cmd, **kwargs):
        self.calls.append(cmd)
        if self.message:
            os.write(kwargs["stderr"], self.message.encode())
        return self

    def wait(self, timeout=None):
        return self.status

    def poll(self):
        return self.status


def ports_of(url):
    """(web viewer port, gRPC port) of a `replay --web` address."""
    web = re.search(r"http://[^:/]+:(\d+)/", url)
    grpc = re.search(r"rerun\+http://[^:/]+:(\d+)/proxy", unquote(url))
    return int(web.group(1)), int(grpc.group(1))


def option(cmd, name):
    return int(cmd[cmd.index(name) + 1])


@pytest.mark.xdist_group("viewer ports")
def test_replay_web_with_the_default_ports_taken_serves_and_prints_free_ones(monkeypatch, capsys):
    from msr_tutorial.__main__ import GRPC_PORT, WEB_VIEWER_PORT

    viewer = Viewer()
    monkeypatch.setattr(subprocess, "Popen", viewer)
    with taken(WEB_VIEWER_PORT, GRPC_PORT):
        code, out, err = cli(["replay", "--web", RRD], capsys)
    assert code == 0 and out.count("\n") == 1, err
    web, grpc = ports_of(out)
    assert WEB_VIEWER_PORT != web != grpc != GRPC_PORT
    cmd = viewer.calls[-1]
    assert (option(cmd, "--web-viewer-port"), option(cmd, "--port")) == (web, grpc)  # the address it serves


@pytest.mark.xdist_group("viewer ports")
def test_replay_web_with_a_taken_port_given_is_one_line(monkeypatch, capsys):
    from msr_tutorial.__main__ import WEB_VIEWER_PORT

    viewer = Viewer()
    monkeypatch.setattr(subprocess, "Popen", viewer)
    with taken(WEB_VIEWER_PORT, WEB_VIEWER_PORT + 7):
        code, out, err = cli(["replay", "--web", "--port", WEB_VIEWER_PORT, RRD], capsys)
        one_line_error(code, err, f"--port {WEB_VIEWER_PORT} is taken on 127.0.0.1", "leave --port out")
        code, out, err = cli(["replay", "--web", "--grpc-port", WEB_VIEWER_PORT + 7, RRD], capsys)
        one_line_error(code, err, f"--grpc-port {WEB_VIEWER_PORT + 7} is taken", "leave --grpc-port out")
    assert out == "" and viewer.calls == []  # no address printed, no viewer started
    code, out, err = cli(["replay", "--web", "--port", "70000", RRD], capsys)
    one_line_error(code, err, "--port must be an integer in [1, 65535], got 70000")
    code, out, err = cli(["replay", "--web", "--port", "9500", "--grpc-port", "9500", RRD], capsys)
    one_line_error(code, err, "--port and --grpc-port must differ, got 9500 for both")
    code, out, err = cli(["replay", "--port", "9500", RRD], capsys)
    one_line_error(code, err, "--port and --grpc-port go with --web")
    assert viewer.calls == []


def test_a_viewer_that_does_not_start_is_one_line_and_no_address(monkeypatch, capsys):
    """A port taken between the check and rerun's bind: rerun exits at once; no address is left standing."""
    monkeypatch.setattr(subprocess, "Popen", Viewer(1, "\x1b[33m WARN\x1b[0m noise\nError: Failed to create server: "
                                                      "Address already in use (os error 98)\n"))
    code, out, err = cli(["replay", "--web", RRD], capsys)
    one_line_error(code, err, "rerun's viewer did not start (exit status 1): Failed to create server: Address "
                              "already in use", "run the same command again")
    assert out == "" and "\x1b" not in err


@pytest.mark.slow
@pytest.mark.xdist_group("viewer ports")
def test_the_real_viewer_serves_the_address_it_prints():
    """With the default web port taken, the printed address's ports are listened on by the rerun process
    that `replay --web` started (not by whoever holds the defaults)."""
    psutil = pytest.importorskip("psutil")
    from msr_tutorial.__main__ import WEB_VIEWER_PORT

    with taken(WEB_VIEWER_PORT):
        run = subprocess.Popen([sys.executable, "-m", "msr_tutorial", "replay", "--web", str(RRD)], cwd=ROOT,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            line = []
            reader = threading.Thread(target=lambda: line.append(run.stdout.readline()), daemon=True)
            reader.start()
            reader.join(timeout=60)
            assert line and line[0].startswith("rerun's web viewer: http://127.0.0.1:"), (line, run.poll())
            listening = {c.laddr.port for p in psutil.Process(run.pid).children(recursive=True)
                         for c in p.net_connections("tcp") if c.status == psutil.CONN_LISTEN}
            web, grpc = ports_of(line[0])
            assert web != WEB_VIEWER_PORT and {web, grpc} <= listening, (line[0], listening)
        finally:
            run.terminate()
            run.communicate(timeout=30)
    assert run.returncode == 143


# 6. a local Ray instance listens on this machine only: tests/test_cluster.py (its study test looks at the
# sockets of the study's Ray processes while they run)


@pytest.mark.ray
def test_joining_a_cluster_keeps_rays_own_addresses(monkeypatch):
    """Only a local instance is made single-machine: with --address, Ray chooses the node's address as
    ever (the cluster's nodes must reach the driver), and the switch is back after a local start."""
    pytest.importorskip("ray")
    from ray._private import ray_constants

    from msr_tutorial import cluster

    seen = []

    class Ray:
        def init(self, address, **kw):
            seen.append((address, ray_constants.ENABLE_RAY_CLUSTER))

    before = ray_constants.ENABLE_RAY_CLUSTER
    cluster._init_ray(Ray(), "auto", runtime_env={})
    cluster._init_ray(Ray(), None, runtime_env={})
    assert seen == [("auto", before), (None, False)] and ray_constants.ENABLE_RAY_CLUSTER == before


# 12. a rerun after a killed Ray driver says what it found in OUT/.chunks/ and goes on with it --------------


class InProcessRay:
    """Ray as `cluster._run_chunks` uses it, each task run at once in this process: records the seeds
    of every chunk it trains."""

    class exceptions:
        RayTaskError = type("RayTaskError", (Exception,), {})

    class Ref:
        def __init__(self, value):
            self.value = value

    def __init__(self):
        self.trained = []

    def init(self, **kwargs):
        pass

    def shutdown(self):
        pass

    def cluster_resources(self):
        return {"CPU": 1}

    def remote(self, **options):
        ray = self

        class Remote:
            def __init__(self, target):
                self.target = target

            def remote(self, *args):
                if isinstance(self.target, type):  # an actor: its methods' .remote run at once too
                    actor = self.target()
                    return type("Handle", (), {m: Remote(getattr(actor, m)) for m in ("set", "total")})()
                if self.target.__name__ == "run_chunk":
                    ray.trained.append(args[3])
                return ray.Ref(self.target(*args))

        return Remote

    def wait(self, refs, num_returns, timeout):
        return refs[:num_returns], refs[num_returns:]

    def get(self, ref):
        return ref.value

    def cancel(self, ref, force):
        pass


def leave_chunks(out, seeds=(0, 1)):
    """OUT/.chunks/ as a run of the maze study's part in chunks of one seed leaves it when its driver is
    killed: the first chunk finished (trained as its Ray task trains it), the others begun (the worker's
    pid file, nothing checkpointed yet)."""
    from msr_tutorial import cluster, study

    chunks = out / cluster.CHUNKS / "eta_sweep"
    study.run_study("maze", chunks / f"seeds-{seeds[0]}", ["eta_sweep"], progress=False, seeds=seeds[:1],
                    episodes=20, eval_episodes=3)
    for seed in seeds[1:]:
        (chunks / f"seeds-{seed}").mkdir()
        (chunks / f"seeds-{seed}" / ".worker").write_text("12345")
    return chunks


def test_the_line_on_an_earlier_runs_chunks(tmp_path):
    from msr_tutorial import cluster, study

    configs = study.part_configs("maze", None, ["eta_sweep"], seeds=(0, 1, 2), episodes=20)
    assert cluster.earlier_run(tmp_path, "maze", None, ["eta_sweep"], configs) is None  # nothing left: no line
    leave_chunks(tmp_path, (0, 1, 2))
    assert cluster.earlier_run(tmp_path, "maze", None, ["eta_sweep"], configs) == (
        f"found 3 chunk folders of an earlier run in {tmp_path}/.chunks/: 1 finished (reused), 2 to resume")
    other = study.part_configs("maze", None, ["eta_sweep"], seeds=(0, 1, 2, 3), episodes=20)
    assert cluster.earlier_run(tmp_path, "maze", None, ["eta_sweep"], other).endswith(
        ": 0 finished (reused), 0 to resume, 3 of another split of the seeds (not used, removed after the merge)")


def test_a_rerun_goes_on_with_the_earlier_split_of_the_seeds(tmp_path):
    from msr_tutorial import cluster

    for names, seeds, split in ((["seeds-0_1", "seeds-2"], (0, 1, 2), [(0, 1), (2,)]),
                                (["seeds-10", "seeds-2"], (2, 10), [(2,), (10,)]),  # in the seeds' order
                                (["seeds-0", "seeds-2"], (0, 1, 2), None),  # seed 1 in no chunk
                                (["seeds-0_1", "seeds-1"], (0, 1), None),  # seed 1 twice
                                (["seeds-0", "notes"], (0,), None)):
        assert cluster._split([tmp_path / n for n in names], seeds) == split, names


@pytest.mark.slow
def test_the_rerun_after_a_killed_driver_says_first_what_it_found_and_reuses_it(tmp_path, monkeypatch, capsys):
    """The same command again (here with another --chunk-seeds): its first line counts the chunk
    folders; the finished chunk is not trained again, the begun one is, and the part equals a local run."""
    from msr_tutorial import cluster, study

    leave_chunks(tmp_path / "ray")
    ray = InProcessRay()
    monkeypatch.setattr(cluster, "_ray", lambda: ray)
    code, out, err = cli(["study", "maze", "--seeds", "0-1", "--episodes", "20", "--eval-episodes", "3",
                          "--engine", "ray", "--chunk-seeds", "2", "--out", tmp_path / "ray", "--no-progress"], capsys)
    assert code == 0, err
    assert out.splitlines()[0] == (f"found 2 chunk folders of an earlier run in {tmp_path / 'ray'}/.chunks/: "
                                   f"1 finished (reused), 1 to resume")
    assert ray.trained == [(1,)] and not (tmp_path / "ray" / cluster.CHUNKS).exists()
    study.run_study("maze", tmp_path / "local", progress=False, seeds=(0, 1), episodes=20, eval_episodes=3)
    from test_cluster import _same_part

    _same_part(tmp_path / "local" / "eta_sweep", tmp_path / "ray" / "eta_sweep")
