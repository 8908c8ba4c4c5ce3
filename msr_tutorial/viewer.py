"""`replay --web`'s viewer process: free ports picked before anything is printed, and the address
printed only once the viewer is serving it.

Two viewers cannot share a port. Rerun's viewer with a taken port exits at once ("Address already
in use"), and another viewer already listening there would answer the printed address with *its*
recording (a second student on a shared machine, a second replay). So the ports are checked first
(a port given explicitly and taken is an error; ports left out are the first free ones from
rerun's defaults up), and a viewer that exits at once, its port taken in between, is one line
with rerun's reason instead of an address left standing.
"""

from __future__ import annotations

import collections
import contextlib
import errno
import os
import re
import socket
import subprocess
import sys
import threading
import time

from .checks import count

__all__ = ["pick_ports", "launch", "wait_serving"]

PORT_TRIES = 100
"""Ports tried from a default up when a port is left out (9090-9189, 9876-9975)."""

STARTUP_S = 10.0
"""How long the viewer gets to listen on its ports before its address is printed anyway (it binds them
in well under a second; a loaded machine may take longer)."""


def _free(bind: str, port: int) -> bool:
    """Whether a server can listen on `bind`:`port` now, tried the way rerun binds (SO_REUSEADDR on POSIX,
    as Rust's standard library sets it: a port left in TIME_WAIT by an earlier viewer counts as free)."""
    try:
        family, kind, proto, _, address = socket.getaddrinfo(bind, port, type=socket.SOCK_STREAM)[0]
        with socket.socket(family, kind, proto) as s:
            if os.name == "posix":
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind(address)
        return True
    except OSError as e:
        if e.errno == errno.EADDRINUSE:
            return False
        if e.errno == errno.EACCES:
            raise ValueError(f"port {port} needs administrator rights on this machine; give one above 1023") \
                from None
        raise ValueError(f"--bind {bind}: cannot listen there ({e.strerror or e}); give an address of this "
                         f"machine, or leave --bind out for 127.0.0.1") from None


def _pick(bind: str, given, default: int, flag: str, other=None) -> int:
    """`given` if it is free, else an error that names it; None: the first free port from `default` up."""
    if given is None:
        for port in range(default, default + PORT_TRIES):
            if port != other and _free(bind, port):
                return port
        raise ValueError(f"no free port in {default}-{default + PORT_TRIES - 1} on {bind}; give one with {flag}")
    given = count(given, flag, 1, 65535)
    if given == other or not _free(bind, given):
        raise ValueError(f"{flag} {given} is taken on {bind} (another viewer?); give another {flag}, or leave "
                         f"{flag} out to pick a free one")
    return given


def pick_ports(bind: str, port, grpc_port, defaults: tuple[int, int]) -> tuple[int, int]:
    """(web viewer port, gRPC port) for a viewer listening on `bind`: the ones given (each checked), the
    others the first free ones from `defaults` up."""
    if port is not None and port == grpc_port:
        raise ValueError(f"--port and --grpc-port must differ, got {port} for both")
    grpc_given = None if grpc_port is None else _pick(bind, grpc_port, defaults[1], "--grpc-port")
    web = _pick(bind, port, defaults[0], "--port", other=grpc_given)
    return web, grpc_given if grpc_given is not None else _pick(bind, None, defaults[1], "--grpc-port", other=web)


def _listening(viewer, host: str, ports) -> set[int]:
    """Which of `ports` the viewer listens on: its own sockets where psutil can see them (a port that
    another process took in between does not count), else those that accept a connection at `host`."""
    try:
        import psutil
    except ImportError:
        psutil = None
    if psutil is not None:
        try:
            return {c.laddr.port for c in psutil.Process(viewer.pid).net_connections("tcp")
                    if c.status == psutil.CONN_LISTEN}
        except psutil.NoSuchProcess:
            return set()  # it has ended: the next wait says how
        except psutil.AccessDenied:
            pass
    answering = set()
    for port in ports:
        with contextlib.suppress(OSError), socket.create_connection((host, port), timeout=0.5):
            answering.add(port)
    return answering


class _Stderr:
    """The viewer's stderr: kept until it has started (its last line is the reason if it does not), then
    passed on to this process's stderr, with every later line."""

    def __init__(self, fd: int):
        self.lines, self.started, self.lock = collections.deque(maxlen=20), False, threading.Lock()
        self.thread = threading.Thread(target=self._read, args=(fd,), daemon=True)
        self.thread.start()

    def _read(self, fd: int) -> None:
        with os.fdopen(fd, errors="replace") as pipe:
            for line in pipe:
                with self.lock:
                    if self.started:
                        sys.stderr.write(line)
                    else:
                        self.lines.append(line)

    def pass_on(self) -> None:
        with self.lock:
            self.started = True
            sys.stderr.writelines(self.lines)

    def reason(self) -> str:
        """The last line without colours, log prefix (time, level, module) and `Error: `."""
        self.thread.join(timeout=2)  # the viewer has exited: its stderr ends
        text = re.sub(r"\x1b\[[0-9;]*m", "", self.lines[-1] if self.lines else "").strip()
        text = re.sub(r"^\S+Z\s+[A-Z]+\s+\S+:\s*", "", text)
        return text.removeprefix("Error: ") or "it printed no reason"


def launch(cmd: list[str], env: dict):
    """Start the viewer `cmd`, its stderr kept until `wait_serving` has seen it start: (process, stderr)."""
    read, write = os.pipe()
    try:
        viewer = subprocess.Popen(cmd, env=env, stderr=write)
    except BaseException:
        os.close(read)
        raise
    finally:
        os.close(write)
    return viewer, _Stderr(read)


def wait_serving(viewer, stderr: _Stderr, host: str, ports: tuple[int, int]) -> None:
    """Return once the viewer listens on `ports` (or `STARTUP_S` has passed); a viewer that exits with an
    error first is a `ValueError` with rerun's reason, so that no address is printed for it."""
    status = _wait(viewer, host, ports)
    if status:
        raise ValueError(f"rerun's viewer did not start (exit status {status}): {stderr.reason()}; run the same "
                         f"command again (it picks free ports), or give another --port")
    stderr.pass_on()


def _wait(viewer, host: str, ports) -> int | None:
    """The viewer's exit status if it ends before it listens on `ports`, else None once it does (or once
    `STARTUP_S` has passed: it is still running and may yet)."""
    deadline = time.monotonic() + STARTUP_S
    while time.monotonic() < deadline:
        try:
            return viewer.wait(timeout=0.1)
        except subprocess.TimeoutExpired:
            if set(ports) <= _listening(viewer, host, ports):
                return None
    return None
