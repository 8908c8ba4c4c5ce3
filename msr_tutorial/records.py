"""The record table: one row per agent per episode, the one output every run yields.

Plots, tables, rerun recordings and notebooks all read this table; nothing downstream
recomputes what the run recorded. In memory it is a dict of equal-length numpy columns;
on disk a CSV (gzip-compressed when the name ends in `.gz`), written atomically.
"""

from __future__ import annotations

import csv
import gzip
import io
import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["COLUMNS", "atomic_write_bytes", "read_table", "write_table", "read_records", "write_records", "select",
           "group_label", "groups"]

COLUMNS = {
    "agent": str,            # e.g. "dqn_msr2_s3": algo, MSR setting, seed
    "seed": int,
    "algo": str,             # dqn | double | dueling
    "msr": bool,             # MSR on for this agent
    "eta": float,            # η (NaN without MSR)
    "episode": int,          # 1-based, per agent
    "raw_return": float,     # sum of the env's raw rewards
    "steps": int,            # episode length
    "success": bool,         # the env reported success (maze: goal reached)
    "avg_raw_reward": float, # raw_return / steps (paper §4.2 "episode average reward")
    "hit_rate": float,       # successes in the last 100 episodes / 100 (paper §3.1, §4.2)
    "msr_modified": int,     # transitions whose stored reward MSR changed
    "epsilon": float,        # ε at the episode's last step
    "td_loss": float,        # mean TD loss of the updates during the episode (NaN before learning starts)
    "global_step": int,      # batch step count at the episode's end
}
"""Column names and types of the record table, in file order."""


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write `data` to `path` via a temporary file and `os.replace`: never a half-written file."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; results are for sharing
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_table(path: str | os.PathLike, table: dict, columns) -> None:
    """Write a table (dict of columns) with `columns` (names, in order) as CSV, atomically; gzip
    if `path` ends in .gz."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    cols = [np.asarray(table[c]) for c in columns]
    for row in zip(*cols):
        w.writerow([repr(float(v)) if isinstance(v, np.floating) else
                    int(v) if isinstance(v, (np.bool_, np.integer)) else v for v in row])
    data = buf.getvalue().encode()
    atomic_write_bytes(path, gzip.compress(data, mtime=0) if str(path).endswith(".gz") else data)


def read_table(path: str | os.PathLike, columns: dict, what: str = "record table") -> dict:
    """Read a table written by `write_table` with `columns` ({name: type}) into typed numpy
    columns; `what` names the kind of table in the errors."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no {what} at {path}: run the command that makes it "
                                f"(see README, 'How data/ was made'), or check the path")
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt", newline="") as f:
        rows = list(csv.reader(f))
    header, body = (rows[0], rows[1:]) if rows else ([], [])
    if header != list(columns):
        raise ValueError(f"{path} is not the expected {what}: columns {header}, expected {list(columns)}")
    out = {}
    for j, (name, typ) in enumerate(columns.items()):
        vals = [r[j] for r in body]
        if typ is str:
            out[name] = np.array(vals, dtype=str)
        elif typ is bool:
            out[name] = np.array([v in ("1", "True") for v in vals], dtype=bool)
        else:
            out[name] = np.array(vals, dtype=np.float64 if typ is float else np.int64)
    return out


def write_records(path: str | os.PathLike, table: dict) -> None:
    """Write a record table (dict of columns) as CSV, atomically; gzip if `path` ends in .gz."""
    write_table(path, table, COLUMNS)


def read_records(path: str | os.PathLike) -> dict:
    """Read a record table written by `write_records` into a dict of typed numpy columns."""
    return read_table(path, COLUMNS)


def select(table: dict, **where) -> dict:
    """Rows of `table` whose columns equal the given values, e.g. `select(t, agent="dqn_s0")`."""
    n = len(table["agent"])
    mask = np.ones(n, bool)
    for col, val in where.items():
        mask &= table[col] == val
    return {c: v[mask] for c, v in table.items()}


def group_label(algo: str, msr: bool, eta: float) -> str:
    """'DQN', 'DQN + MSR (η=2)', 'Double DQN + MSR (η=0.5)', ...: one label per setting."""
    name = {"dqn": "DQN", "double": "Double DQN", "dueling": "Dueling DQN"}.get(algo, algo)
    return f"{name} + MSR (η={eta:g})" if msr else name


def groups(table: dict) -> dict[str, list[str]]:
    """{setting label: [agent, ...]} in table order (one agent per seed)."""
    out: dict[str, list[str]] = {}
    for agent in dict.fromkeys(table["agent"]):
        i = int(np.flatnonzero(table["agent"] == agent)[0])
        label = group_label(str(table["algo"][i]), bool(table["msr"][i]), float(table["eta"][i]))
        out.setdefault(label, []).append(str(agent))
    return out
