"""data/MANIFEST.sha256: the SHA-256 of every committed file under data/, and the checks against it.

A table with one number edited, or a model with one weight changed, reads back whole: only a digest
tells it from the committed file. The manifest lists one `<sha256>  <path relative to data/>` line
per file, sorted by path: `sha256sum`'s format, so `cd data && sha256sum -c MANIFEST.sha256` checks
it too. The data targets of the Makefile rewrite the entries of what they make
(`python -m msr_tutorial.manifest data/uav_study`); `make manifest` rewrites them all. Not listed:
data/README.md, the manifest itself, names beginning with a dot (temporary files) and
`checkpoint.pt` (an unfinished run's, kept out of git).

`check(path)` is what readers call (`data_path`, `analysis.read_part`): for a path in the
repository's data/ folder (or in a copy of it: a folder named `data` holding a MANIFEST.sha256), a
missing file, or a listed one whose digest differs, is one line naming it and the way forward
(`git checkout -- data/...`, the make target that remakes it); a file the manifest does not list
(a user's own run under data/) is read as it is, and doctor reports it. Elsewhere (a study in /tmp)
`check` does nothing. The errors show in IPython and Jupyter as that line, not as a traceback.

This module imports only the standard library at the top (`update` imports the package's atomic
writer when it writes), so any module of the package can import it without a cycle.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import sys
from pathlib import Path

__all__ = ["NAME", "DATA", "DataFileError", "MissingDataFile", "ChangedDataFile", "read", "digest", "listable",
           "update", "locate", "check", "remake", "main"]

NAME = "MANIFEST.sha256"
DATA = Path(__file__).resolve().parent.parent / "data"
"""The repository's data/ folder (its manifest: DATA / NAME)."""

UNLISTED = ("README.md", NAME)
"""The files directly in data/ that the manifest does not list."""

_LINE = re.compile(r"([0-9a-f]{64}) [ *](\S(?:.*\S)?)")


class DataFileError(Exception):
    """A data file missing, or not the one the manifest lists. IPython (a notebook) shows it as its
    one line, not a traceback (it calls `_render_traceback_`): the line names the file and the way
    forward, and the frames of the package's readers would only hide it."""

    def _render_traceback_(self) -> list[str]:
        return [f"{type(self).__name__}: {self}"]


class MissingDataFile(DataFileError, FileNotFoundError):
    """A file of data/ that is not there (a FileNotFoundError, as before the manifest)."""


class ChangedDataFile(DataFileError, ValueError):
    """A file of data/ whose SHA-256 is not the manifest's (or a manifest that cannot be read)."""


def digest(path: str | os.PathLike) -> str:
    """The SHA-256 hex digest of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def read(manifest: str | os.PathLike) -> dict[str, str]:
    """{path relative to data/: SHA-256} of a manifest; a clear error naming it (and the line) if
    it is not in sha256sum's format."""
    manifest = Path(manifest)
    fix = f"restore it (git checkout -- data/{NAME}) or write it anew from the files (make manifest)"
    try:
        text = manifest.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ChangedDataFile(f"{manifest} is not a text file: {fix}") from None
    entries: dict[str, str] = {}
    for n, line in enumerate(text.splitlines(), 1):
        m = _LINE.fullmatch(line)
        if m is None or m[2] in entries:
            what = "names a file twice" if m else "is not `<sha256>  <path>`"
            raise ChangedDataFile(f"{manifest} line {n} {what}: {fix}")
        entries[m[2]] = m[1]
    return entries


def listable(folder: str | os.PathLike, data_dir: str | os.PathLike) -> list[Path]:
    """The files under `folder` (in `data_dir`) that the manifest lists, sorted (a file: itself)."""
    folder, data_dir = Path(os.path.abspath(folder)), Path(os.path.abspath(data_dir))
    if folder.is_file():
        candidates = [folder]
    else:
        candidates = [Path(top) / f for top, dirs, files in os.walk(folder) for f in files]
    out = []
    for path in candidates:
        rel = path.relative_to(data_dir)
        if (any(part.startswith(".") for part in rel.parts) or path.name == "checkpoint.pt"
                or rel.as_posix() in UNLISTED or not path.is_file()):
            continue
        out.append(path)
    return sorted(out)


def _data_dir_of(path: Path) -> Path:
    """The data/ folder `path` lies in (or is): the repository's, or the nearest folder named data."""
    path = Path(os.path.abspath(path))
    if path == DATA or DATA in path.parents:
        return DATA
    for folder in (path, *path.parents):
        if folder.name == "data":
            return folder
    raise ValueError(f"{path} is not in a data/ folder: the manifest lists the files of data/ (give data/ or a "
                     f"file or folder in it)")


@contextlib.contextmanager
def _locked(folder: Path):
    """An exclusive lock on `folder` (flock on the folder itself: no lock file left in data/), so
    two data targets that finish together (`make -j`) do not lose each other's entries."""
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock
        yield
        return
    fd = os.open(folder, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def update(paths) -> Path:
    """Rewrite the manifest's entries for `paths` (files or folders in one data/ folder): entries
    at or under each path are dropped, and every listable file there now is added with its digest.
    The other entries stay as they were. Written atomically; returns the manifest's path."""
    from .records import atomic_write_bytes

    paths = [Path(os.path.abspath(p)) for p in paths]
    if not paths:
        raise ValueError("give the files or folders of data/ whose entries to write")
    data_dirs = {_data_dir_of(p) for p in paths}
    if len(data_dirs) > 1:
        raise ValueError(f"the paths lie in {len(data_dirs)} data/ folders ({', '.join(map(str, sorted(data_dirs)))}):"
                         f" give the paths of one")
    (data_dir,) = data_dirs
    manifest = data_dir / NAME
    with _locked(data_dir):
        entries = read(manifest) if manifest.is_file() else {}
        for path in paths:
            rel = _rel(path, data_dir)
            entries = {r: d for r, d in entries.items() if rel and r != rel and not r.startswith(rel + "/")}
            for file in listable(path, data_dir) if path.exists() else []:
                name = file.relative_to(data_dir).as_posix()
                if "\n" in name or "\\" in name or name != name.strip():
                    raise ValueError(f"{file}: a name with a line break, a backslash or outer spaces cannot be "
                                     f"listed (sha256sum would escape it); rename it")
                entries[name] = digest(file)
        atomic_write_bytes(manifest, "".join(f"{d}  {r}\n" for r, d in sorted(entries.items())).encode())
    return manifest


def locate(path: str | os.PathLike, data_dir: str | os.PathLike | None = None) -> tuple[Path, str] | None:
    """(data folder, path relative to it) where `path` lies in the repository's data/ (or in
    `data_dir`), or in a folder named data that holds a manifest (a copy of data/); else None."""
    path = Path(os.path.abspath(path))
    for base in ([Path(os.path.abspath(data_dir))] if data_dir is not None else []) + [DATA]:
        if path == base or base in path.parents:
            return base, _rel(path, base)
    for folder in (path, *path.parents):
        if folder.name == "data" and (folder / NAME).is_file():
            return folder, _rel(path, folder)
    return None


def _rel(path: Path, base: Path) -> str:
    """`path` relative to `base`, as the manifest writes it ("" for `base` itself)."""
    rel = path.relative_to(base).as_posix()
    return "" if rel == "." else rel


def remake(rel: str) -> str:
    """The command that remakes the file (or folder) `rel` of data/: its make target, after
    removing what keeps make from rerunning it (a finished part, the target file)."""
    parts = rel.split("/")
    if parts[0] == "timing":
        return "python bench/cell_times.py (on a quiet machine)"
    if rel.startswith("uav_study/epsilon_bound."):
        return "rm -f data/uav_study/epsilon_bound.csv && make data/uav_study/epsilon_bound.csv"
    if parts[0] in ("uav_study", "lunar_study"):
        target, depth = ("uav-study", 3) if parts[0] == "uav_study" else ("lunar-study", 2)
        return f"rm -rf data/{'/'.join(parts[:depth])} && make {target}" if len(parts) >= depth else f"make {target}"
    if parts[0] == "uav_calibration" and len(parts) >= 2:
        file = f"data/uav_calibration/{parts[1]}/records.csv.gz"
        return f"rm -f {file} && make {file}"
    if parts[0] == "maze_eta_sweep":
        return "rm -f data/maze_eta_sweep/records.csv && make data/maze_eta_sweep/records.csv"
    if len(parts) >= 2 and parts[0] in ("recordings", "models", "runs"):
        run = parts[1].removesuffix(".rrd")
        if run in ("maze_dqn_msr", "uav_dqn_msr", "lunar_dqn_msr"):
            return f"rm -f data/recordings/{run}.rrd && make data/recordings/{run}.rrd"
    return "make data; README, 'How data/ was made'"


def check(path: str | os.PathLike, data_dir: str | os.PathLike | None = None) -> Path:
    """`path` (a file or a folder), checked where it lies in a data/ folder (`locate`): missing,
    or a listed file with another SHA-256 (for a folder: any file listed under it), is a
    `DataFileError` naming it, the manifest and the way forward; an unlisted file passes. Elsewhere
    nothing is checked. Returns `path`."""
    path = Path(path)
    where = locate(path, data_dir)
    if where is None:
        return path
    base, rel = where
    manifest = base / NAME
    entries = read(manifest) if manifest.is_file() else {}
    if path.is_dir():
        under = [r for r in entries if not rel or r.startswith(rel + "/")]
        missing = [r for r in under if not (base / r).is_file()]
        if missing:
            it = "it" if len(missing) == 1 else "them"
            more = f" (and {len(missing) - 1} more under {path})" if len(missing) > 1 else ""
            restore = f"data/{missing[0] if len(missing) == 1 else rel}".rstrip("/")
            raise MissingDataFile(f"{base / missing[0]} is missing{more} (listed in {manifest}): restore {it} "
                                  f"(git checkout -- {restore}) or remake {it} ({remake(missing[0])})")
        for r in under:
            _same(base, r, entries[r], manifest)
    elif path.is_file():
        if rel in entries:
            _same(base, rel, entries[rel], manifest)
    else:
        listed = f" (listed in {manifest})" if rel in entries else ""
        raise MissingDataFile(f"{path} is missing{listed}: restore it (git checkout -- data/{rel}) or remake it "
                              f"({remake(rel)})")
    return path


def _same(base: Path, rel: str, want: str, manifest: Path) -> None:
    if digest(base / rel) != want:
        raise ChangedDataFile(f"{base / rel} is not the file {manifest} lists (its SHA-256 differs: edited or damaged "
                              f"since it was made): restore it (git checkout -- data/{rel}) or remake it "
                              f"({remake(rel)}); if you remade it yourself, list it: python -m msr_tutorial.manifest "
                              f"data/{rel.rpartition('/')[0] or rel}")


def main(argv=None) -> int:
    """`python -m msr_tutorial.manifest PATH...`: rewrite the manifest's entries for PATHs (files
    or folders of data/; `data` for all). Exit status 2, with one line, on an error."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] in ("-h", "--help"):
        print("usage: python -m msr_tutorial.manifest PATH...  (rewrite the entries of these files or folders of "
              f"data/ in data/{NAME}; `data` for every file)", file=sys.stderr if not argv else sys.stdout)
        return 2 if not argv else 0
    try:
        manifest = update(argv)
        total = len(read(manifest))
    except (OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    n = sum(len(listable(os.path.abspath(p), manifest.parent)) for p in argv if Path(p).exists())
    print(f"{manifest}: {n} entr{'y' if n == 1 else 'ies'} for {', '.join(argv)} ({total} in all)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
