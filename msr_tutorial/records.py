"""The record table: one row per agent per episode, the one output every run yields.

Plots, tables, rerun recordings and notebooks all read this table; nothing downstream
recomputes what the run recorded. In memory it is a `pandas.DataFrame` with the columns and
types of `COLUMNS`; on disk a CSV (gzip-compressed when the name ends in `.gz`), written
atomically: floats as `repr(float)` (so they read back exactly), bools as 0/1, `\\n` line
ends, gzip with mtime 0 (the same table always gives the same bytes).

    table = read_records(data_path("maze_eta_sweep", "records.csv"))
    for label, rows in table.groupby(labels(table), sort=False):   # one group per setting
        ...
"""

from __future__ import annotations

import contextlib
import glob
import gzip
import io
import json
import os
import re
import tempfile
import warnings
import zlib
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["COLUMNS", "atomic_write_bytes", "remove_temporaries",
           "frame", "read_table", "write_table", "read_records", "write_records",
           "provenance", "select", "group_label", "labels"]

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

DTYPES = {str: "str", int: "int64", float: "float64", bool: "bool"}
"""The pandas dtype of each column type."""

BOOL_TEXT = {"0": False, "1": True, "False": False, "True": True}
"""How a bool is spelled in a file: written as 0/1; True/False are read too."""


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write `data` to `path` via a temporary file, fsync and `os.replace`: never a half-written file.

    On any failure (a full disk: ENOSPC, at write, fsync or close) the temporary file is removed, the
    file at `path` is left as it was (so the last complete checkpoint or table stays usable), and the
    OSError names `path` (a bare ENOSPC from `write` names no file).
    """
    path = Path(path)
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())  # a full disk shows here on filesystems that allocate late
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; results are for sharing
        os.replace(tmp, path)
    except BaseException as e:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        if isinstance(e, OSError):  # the same subclass for the same errno (FileNotFoundError, ...)
            raise OSError(e.errno, e.strerror or str(e), str(path)) from None
        raise


def remove_temporaries(directory: str | os.PathLike, names) -> list[Path]:
    """Remove the leftovers `atomic_write_bytes` leaves when its process is killed (`.<name>.*.tmp`,
    for each of `names`) in `directory`; returns what was removed. Called when a run starts: a
    SIGKILL runs no cleanup, so the next start does it."""
    directory, removed = Path(directory), []
    for name in names:
        for tmp in directory.glob(f".{glob.escape(name)}.*.tmp"):
            with contextlib.suppress(OSError):
                tmp.unlink()
                removed.append(tmp)
    return removed


def _column(values, typ, name: str) -> pd.Series:
    """`values` as a Series of `typ`'s dtype; a ValueError when that would change a value."""
    a = np.asarray(values)
    if a.size == 0:
        return pd.Series(np.array([], dtype=object if typ is str else DTYPES[typ]), dtype=DTYPES[typ])
    kind = a.dtype.kind
    if typ is str and kind in "USO":
        return pd.Series(a, dtype="str")
    if typ is float and kind in "iuf":
        return pd.Series(a, dtype="float64")
    if typ is int and (kind in "iu" or kind == "f" and np.all(np.isfinite(a) & (a == np.round(a)))):
        return pd.Series(a, dtype="int64")
    if typ is bool and (kind == "b" or kind in "iu" and np.isin(a, (0, 1)).all()):
        return pd.Series(a, dtype="bool")
    raise ValueError(f"column {name!r} must hold {typ.__name__} values, got {a.dtype} (e.g. {a.flat[0]!r})")


def _typed(table, columns: Mapping) -> pd.DataFrame:
    """A DataFrame with exactly `columns` ({name: type}), in order, in their dtypes."""
    missing = [c for c in columns if c not in table]
    if missing:
        raise ValueError(f"the table lacks the columns {missing}")
    _check_lengths(table, columns)
    return pd.DataFrame({c: _column(table[c], typ, c) for c, typ in columns.items()})


def _check_lengths(table, columns) -> None:
    """Every column as long as the first: ragged columns (a dict of lists) would otherwise be
    aligned by pandas into fewer rows, or padded, without a word."""
    lengths = {c: len(table[c]) if hasattr(table[c], "__len__") and not isinstance(table[c], str) else 1
               for c in columns}
    if len(set(lengths.values())) > 1:
        raise ValueError(f"the table's columns must all have the same length, got {lengths}")


def frame(rows, columns: Mapping = COLUMNS) -> pd.DataFrame:
    """A typed table from a list of rows, each a dict keyed by column name: `frame([])` is an empty
    table with the right dtypes. `columns`: {name: type}, the record table's by default."""
    keys = set(columns)
    for k, row in enumerate(rows):
        if row.keys() != keys:
            raise ValueError(f"row {k} lacks the keys {[c for c in columns if c not in row]} and has the unknown "
                             f"keys {[c for c in row if c not in keys]}")
    return pd.DataFrame({c: _column([row[c] for row in rows], typ, c) for c, typ in columns.items()})


def write_table(path: str | os.PathLike, table, columns) -> None:
    """Write `table` (a DataFrame or a dict of columns) as CSV, atomically; gzip if `path` ends in .gz.

    `columns`: the names to write, in order; a dict {name: type} also converts each column to its
    type first (a ValueError if a value would change).
    """
    if isinstance(columns, Mapping):
        df = _typed(table, columns)
    else:
        _check_lengths(table, columns)
        df = pd.DataFrame({c: table[c] for c in columns})
    data = _csv_text(df).encode()
    atomic_write_bytes(path, gzip.compress(data, mtime=0) if str(path).endswith(".gz") else data)


_NEEDS_QUOTES = re.compile(r'[,"\r\n]')


def _csv_text(df: pd.DataFrame) -> str:
    """The CSV text of `df`: bools as 0/1, floats as `repr` (the shortest text that reads back to
    the same float), a header line, "\n" after every row. Joined here where no text field needs
    quoting (the record tables); else pandas' `to_csv` writes the same fields (and quotes)."""
    fields, plain = [], not _NEEDS_QUOTES.search("".join(map(str, df.columns)))
    for c in df.columns:
        col = df[c]
        if col.dtype.kind == "b":
            fields.append(np.where(col.to_numpy(), "1", "0").tolist())
        elif col.dtype.kind == "f":
            fields.append(list(map(repr, col.tolist())))
        elif col.dtype.kind in "iu":
            fields.append(list(map(str, col.tolist())))
        else:
            values = col.tolist()
            distinct = set(values) if all(type(v) is str for v in values) else None  # a few names, many rows
            plain = (plain and distinct is not None and "" not in distinct
                     and not _NEEDS_QUOTES.search("".join(distinct)))
            fields.append(values)
    if plain:
        return ",".join(map(str, df.columns)) + "\n" + "".join([",".join(row) + "\n" for row in zip(*fields)])
    out = {c: pd.Series(f, index=df.index, dtype=object) for c, f in zip(df.columns, fields)}
    return pd.DataFrame(out, columns=list(df.columns)).to_csv(index=False, lineterminator="\n")


_INTEGER_BYTES = b"0123456789+-\n"


def _integers(col: pd.Series) -> pd.Series | None:
    """`col` as int64 when every value is `[+-]?\\d+` (what `_parse` accepts), else None (then
    `_parse` finds the first bad value). One pass over the joined text's bytes (`bytes.translate`
    deletes the allowed ones) instead of a regex per value (a third of the time to read a table):
    with nothing but ASCII digits and signs in it, `int()` accepts exactly those values (no space,
    no `_`, one sign at the start)."""
    values = col.to_numpy()
    try:
        text = "\n".join(values)
        if not text.isascii() or text.encode().translate(None, _INTEGER_BYTES):
            return None
        return pd.Series(values.astype(np.int64), index=col.index)
    except (TypeError, ValueError, OverflowError):
        return None


def _parse(col: pd.Series, typ, name: str, path: Path) -> pd.Series:
    """One column of file text as `typ`; a ValueError naming the file, row and column on bad text."""
    def bad(ok: np.ndarray, expected: str):
        k = int(np.argmin(ok))  # the first row that is not ok
        return ValueError(f"{path}: data row {k + 1}, column {name!r}: {col.iloc[k]!r} is not {expected}")

    if typ is str:
        return col.astype("str")
    if typ is bool:
        parsed = col.map(BOOL_TEXT)
        if parsed.isna().any():
            raise bad(parsed.notna().to_numpy(), "0 or 1")
        return parsed.astype("bool")
    if typ is int:
        fast = _integers(col)
        if fast is not None:
            return fast
        ok = col.str.fullmatch(r"[+-]?\d+").to_numpy(dtype=bool)
        if not ok.all():
            raise bad(ok, "an integer")
        try:
            return col.astype("int64")
        except (OverflowError, ValueError):
            raise bad(np.array([abs(int(v)) < 2**63 for v in col]), "a 64-bit integer") from None
    try:
        return pd.Series(col.to_numpy().astype(np.float64), index=col.index)  # exact, like float(text)
    except ValueError:
        raise bad(pd.to_numeric(col, errors="coerce").notna().to_numpy() | col.str.lower().isin(
            ["nan", "+nan", "-nan"]).to_numpy(), "a number") from None


def read_table(path: str | os.PathLike, columns: Mapping, what: str = "record table") -> pd.DataFrame:
    """Read a table written by `write_table` with `columns` ({name: type}) into a typed DataFrame;
    `what` names the kind of table in the errors (one line each, naming the file)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no {what} at {path}: run the command that makes it "
                                f"(see README, 'How data/ was made'), or check the path")
    data = path.read_bytes()
    if path.suffix == ".gz":
        try:
            data = gzip.decompress(data)
        except (OSError, EOFError, zlib.error) as e:
            raise ValueError(f"{path} is not a complete gzip file (its name ends in .gz): {e}") from None
    try:
        text = data.decode()
    except UnicodeDecodeError:
        hint = " (gzip-compressed? name it .gz)" if data[:2] == b"\x1f\x8b" else ""
        raise ValueError(f"{path} is not a text CSV{hint}") from None
    if not text.strip():
        raise ValueError(f"{path} is empty, not the expected {what}")
    table = _typed_read(data, text, columns)
    return table if table is not None else _checked_read(text, columns, path, what)


def _csv(text: str, **kwargs) -> pd.DataFrame:
    """pandas' C reader on `text`, every field as written (no NA spellings but `na_values`), a row
    longer than the header a `ParserWarning` raised (an error, not lost data)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", pd.errors.ParserWarning)
        return pd.read_csv(io.StringIO(text), keep_default_na=False, index_col=False, **kwargs)


def _checked_read(text: str, columns: Mapping, path: Path, what: str) -> pd.DataFrame:
    """The table in `text` with every field parsed from its text by `_parse`; a ValueError naming
    `path`, the row and the column at the first thing wrong."""
    try:
        raw = _csv(text, dtype=object, na_values=[])
    except pd.errors.ParserWarning:
        raise ValueError(f"{path} is not a well-formed {what}: its rows have more fields than its header") from None
    except (pd.errors.ParserError, ValueError) as e:
        raise ValueError(f"{path} is not a well-formed {what}: {str(e).strip()}") from None
    header = list(raw.columns)
    if header != list(columns):
        raise ValueError(f"{path} is not the expected {what}: columns {header}, expected {list(columns)}")
    for c, typ in columns.items():  # pandas writes NaN as an empty field: read it back as NaN
        if typ is float:
            raw[c] = raw[c].mask(raw[c] == "", "nan")
    empty = (raw == "").to_numpy()
    if empty.any():
        k, j = np.argwhere(empty)[0]
        raise ValueError(f"{path}: data row {k + 1} has no value for {header[j]!r} (a short or damaged row)")
    return pd.DataFrame({c: _parse(raw[c], typ, c, path) for c, typ in columns.items()})


_PLAIN_BYTES = bytes(range(ord("A"), ord("Z") + 1)) + bytes(range(ord("a"), ord("z") + 1)) + b"0123456789_.+-,\n"
"""What `write_table` writes into a record table: ASCII names, numbers, commas, line ends. A table
with any other byte is read by the checking path only."""


def _pandas_before(version: tuple[int, int]) -> bool:
    try:
        return tuple(int(x) for x in pd.__version__.split(".")[:2]) < version
    except ValueError:
        return True


_FLOAT_PARSER = {"float_precision": "round_trip"} if _pandas_before((3, 1)) else {}
"""pandas' float converter for `_typed_read`: from pandas 3.1 one correctly rounding converter for
every `float_precision` (the argument is deprecated); before it, "round_trip" (Python's own
`PyOS_string_to_double`, what `float` calls), as the default one may be an ulp off."""


def _typed_read(data: bytes, text: str, columns: Mapping) -> pd.DataFrame | None:
    """The table in `text` (`data` decoded) with its float columns parsed by pandas' C reader, or
    None where this path cannot promise `_checked_read`'s result (which then reads it, and names
    what is wrong).

    It reads only tables as `write_table` writes them: ASCII names, numbers, commas and "\\n" (no
    space, quote or other character: `_PLAIN_BYTES`), the header `columns`, as many fields in every
    row as in the header, every line ended. A float field is then "", "nan" (NaN: what `float`
    gives for "nan", and "" as `_checked_read` reads it) or text that pandas' converter parses or
    refuses; where it parses it, it is `float(text)`, bit for bit (both round correctly:
    tests/test_records.py compares them on random texts, halfway cases and subnormals among them,
    and every committed table rewrites to its own bytes); text it refuses (e.g. "1_0", "NaN", which
    `float` reads) sends the table to `_checked_read`. Every other column is read as text and
    parsed by `_parse`, as there. 2.2 times as fast as `_checked_read` on a UAV part (0.27 s
    instead of 0.6: most of that went in turning float text into floats one value at a time)."""
    if not text.endswith("\n") or data.translate(None, _PLAIN_BYTES):
        return None
    header, names = text[:text.index("\n")].split(","), list(columns)
    if header != names or text.count(",") != (len(names) - 1) * text.count("\n"):
        return None
    floats = [c for c, typ in columns.items() if typ is float]
    try:  # the header is `columns`, and a float column that is not all floats raises: both as asked
        raw = _csv(text, dtype={c: np.float64 if c in floats else object for c in names},
                   na_values={c: ["", "nan"] for c in floats}, **_FLOAT_PARSER)
    except (ValueError, TypeError, pd.errors.ParserError, pd.errors.ParserWarning):
        return None
    out = {}
    for c, typ in columns.items():
        if typ is float:
            out[c] = raw[c]
            continue
        if typ is str and (raw[c] == "").any():  # a missing value (in the others `_parse` refuses it)
            return None
        try:
            out[c] = _parse(raw[c], typ, c, Path())
        except ValueError:
            return None
    return pd.DataFrame(out)


def write_records(path: str | os.PathLike, table) -> None:
    """Write a record table (DataFrame) as CSV, atomically; gzip if `path` ends in .gz."""
    write_table(path, table, COLUMNS)


def read_records(path: str | os.PathLike) -> pd.DataFrame:
    """Read a record table written by `write_records` into a DataFrame with `COLUMNS`' dtypes."""
    return read_table(path, COLUMNS)


def provenance(path: str | os.PathLike) -> str:
    """'made by: <command>': the command that made a table, from the `config.json` beside it.

    `path`: a table file (its folder's config.json) or a run folder.
    """
    path = Path(path)
    config = (path if path.is_dir() else path.parent) / "config.json"
    if not config.is_file():
        raise FileNotFoundError(f"no config.json at {config}: the folder of a run (train --out, study --out) "
                                f"holds one beside its tables")
    try:
        command = json.loads(config.read_text())["command"]
    except (ValueError, KeyError, TypeError):
        raise ValueError(f"{config} is not a run's config (a JSON object with a 'command')") from None
    return f"made by: {command}"


def select(table: pd.DataFrame, **where) -> pd.DataFrame:
    """Rows whose columns equal the given values, e.g. `select(t, agent="dqn_s0")`, numbered from 0."""
    mask = np.ones(len(table), bool)
    for col, val in where.items():
        mask &= (table[col] == val).to_numpy()
    return table[mask].reset_index(drop=True)


def group_label(algo: str, msr: bool, eta: float) -> str:
    """'DQN', 'DQN + MSR (η=2)', 'Double DQN + MSR (η=0.5)', ...: one label per setting."""
    from .config import ALGO_NAMES

    name = ALGO_NAMES.get(algo, algo)
    return f"{name} + MSR (η={eta:g})" if msr else name


def labels(table: pd.DataFrame) -> pd.Series:
    """The setting label (`group_label`) of every row, named "setting": `table.groupby(labels(table),
    sort=False)` gives the settings in table order."""
    codes = table.groupby(["algo", "msr", "eta"], sort=False, dropna=False).ngroup().to_numpy()
    first = table.iloc[np.unique(codes, return_index=True)[1]]  # one row per setting, in code order
    names = np.array([group_label(a, m, e) for a, m, e in zip(first["algo"], first["msr"], first["eta"])], object)
    return pd.Series(names[codes], index=table.index, name="setting", dtype="str")
