"""One writer per folder: an exclusive lock held for the life of the command that writes there.

Two processes writing one run folder (two `train --resume` on one `--out`, two identical `study`
commands, `study` racing `--merge-chunks`, two recorders of one `.rrd`) would each read the
other's half-finished state. `exclusive(folder)` takes an OS lock on a lock file in the folder
(`fcntl.flock` on POSIX, `msvcrt.locking` on Windows) and refuses a second writer with one line
naming the process that holds it; the OS releases the lock when its process ends, also on
SIGKILL, so a killed run never leaves a folder locked.

The lock file holds the holder's pid and command line (for that message); on POSIX it is removed
when the lock is released (a stale one, left by a kill, is simply taken over). A folder that
cannot be written (read-only media) is not locked: no writer can use it either, and reading a
finished run there needs no lock.
"""

from __future__ import annotations

import contextlib
import errno
import os
import sys
import threading
from pathlib import Path

__all__ = ["LOCK_NAME", "FolderBusy", "exclusive", "lock_file"]

LOCK_NAME = ".lock"
"""The lock file of a folder (a dot file: the data checks and Ray's chunk transfer leave it out)."""

_held: dict[str, list] = {}
"""{lock file: [open file, depth]}: the locks this process holds (it may take one again, e.g. a
study's part lock inside the study's; a second open of the same file would conflict with itself)."""
_guard = threading.Lock()


class FolderBusy(ValueError):
    """Another process holds the lock of a folder; the message names it and what to do."""


def lock_file(target: str | os.PathLike) -> Path:
    """The lock file of `target`: FOLDER/.lock for a folder, or .NAME.lock beside a file such as a
    recording (the file itself is replaced atomically, so it cannot hold the lock)."""
    target = Path(target)
    return target / LOCK_NAME if target.suffix != ".rrd" else target.with_name(f".{target.name}.lock")


def _try_lock(f) -> bool:
    if sys.platform.startswith("win"):
        import msvcrt

        try:
            f.seek(0)
            msvcrt.locking(f.fileno(), msvcrt.LK_NBLCK, 1)
            return True
        except OSError:
            return False
    import fcntl

    try:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        return True
    except OSError as e:
        if e.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
            return False
        raise


def _holder(path: Path) -> str:
    """Who holds the lock at `path`, as its file says ("pid 1234: python -m msr_tutorial ...")."""
    with contextlib.suppress(OSError, UnicodeDecodeError):
        text = path.read_text().strip().splitlines()
        if text:
            return text[0][:300]
    return "another process"


def _acquire(path: Path, what: str, target: Path):
    """The open, locked lock file at `path`, or None where it cannot be made (a read-only folder)."""
    for _ in range(20):  # the file can be removed by its holder between our open and our lock: retry
        try:
            f = open(path, "a+")
        except OSError as e:
            if e.errno in (errno.EROFS, errno.EACCES, errno.EPERM, errno.ENOENT, errno.ENOTDIR):
                return None  # cannot write there: there is nothing to protect from us
            raise
        if not _try_lock(f):
            f.close()
            raise FolderBusy(f"{what} {str(target)!r} is in use by {_holder(path)}; wait until it has finished "
                             f"(or stop it), then run this command again")
        if sys.platform.startswith("win"):
            break
        try:
            same = os.fstat(f.fileno()).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        f.close()  # we locked a file its holder had just removed: take the one now there
    else:
        raise FolderBusy(f"{what} {str(target)!r}: its lock file {path} keeps changing; run this command again")
    f.seek(0)
    f.truncate()
    f.write(f"pid {os.getpid()}: {' '.join(sys.argv) or 'python'}\n")
    f.flush()
    return f


@contextlib.contextmanager
def exclusive(target: str | os.PathLike, what: str = "the folder"):
    """Hold the lock of `target` (a folder, made if missing; or a `.rrd` file's) while the block
    runs; `FolderBusy` if another process holds it. `what` names `target` in that message (e.g.
    "run folder (--out)")."""
    target = Path(target)
    if target.suffix != ".rrd":
        with contextlib.suppress(OSError):  # a folder that cannot be made: the writes will say so
            target.mkdir(parents=True, exist_ok=True)
    path = lock_file(target)
    key = os.path.abspath(path)
    with _guard:
        if key in _held:
            _held[key][1] += 1
            entry = _held[key]
        else:
            f = _acquire(path, what, target)
            entry = _held[key] = [f, 1]
    try:
        yield
    finally:
        with _guard:
            entry[1] -= 1
            if entry[1] == 0:
                del _held[key]
                f = entry[0]
                if f is not None:
                    if not sys.platform.startswith("win"):
                        with contextlib.suppress(OSError):
                            path.unlink()  # while still locked: a waiting process then retries (see _acquire)
                    f.close()
