"""The record table on disk and in memory: typed DataFrames, byte-identical CSV files, clear errors."""

import csv
import gzip
import io
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import CELL_TIMES_COLUMNS
from hypothesis import given, settings
from hypothesis import strategies as st

from msr_tutorial.evaluate import EVAL_COLUMNS, EVALS_COLUMNS, eval_summary, read_eval, write_eval
from msr_tutorial.records import (
    COLUMNS,
    _checked_read,
    _typed_read,
    frame,
    group_label,
    labels,
    provenance,
    read_records,
    read_table,
    select,
    write_records,
    write_table,
)

ROOT = Path(__file__).resolve().parent.parent
TABLES = sorted(ROOT.glob("data/**/*.csv*")) + sorted(ROOT.glob("tests/data/*.csv.gz"))
DTYPES = {str: "str", int: "int64", float: "float64", bool: "bool"}


def text_of(path: Path) -> str:
    data = path.read_bytes()
    return (gzip.decompress(data) if path.suffix == ".gz" else data).decode()


def schema(path: Path) -> dict:
    from msr_tutorial.analysis import EPSILON_BOUND_COLUMNS

    if path.name.startswith("epsilon_bound."):
        return EPSILON_BOUND_COLUMNS
    if path.name.startswith("cell_times."):
        return CELL_TIMES_COLUMNS
    if path.name.startswith("evals."):
        return EVALS_COLUMNS
    return EVAL_COLUMNS if path.name.startswith("greedy_eval") or "eval_" in path.name else COLUMNS


def row(**changes) -> dict:
    base = dict(agent="dqn_s0", seed=0, algo="dqn", msr=False, eta=float("nan"), episode=1, raw_return=-1.5, steps=8,
                success=False, avg_raw_reward=-0.1875, hit_rate=0.0, msr_modified=0, epsilon=0.99,
                td_loss=float("nan"), global_step=8)
    return {**base, **changes}


def test_the_committed_tables_are_found():
    assert len(TABLES) >= 30


@pytest.mark.slow
@pytest.mark.parametrize("path", TABLES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_committed_table_reads_back_and_rewrites_to_the_same_bytes(path, tmp_path):
    """Every table under data/ and tests/data/: read, then written again (uncompressed, so the
    comparison is of the CSV bytes), gives the file's own bytes; and the values are those of a
    plain `csv` + `float()` parse of the text, as the numpy reader before pandas gave them."""
    columns = schema(path)
    table = read_table(path, columns)
    assert {c: str(t) for c, t in table.dtypes.items()} == {c: DTYPES[t] for c, t in columns.items()}, path
    write_table(tmp_path / "again.csv", table, columns)
    text = text_of(path)
    assert (tmp_path / "again.csv").read_text() == text, path
    if path.parent.name == "data":  # the small tables: value by value against the stdlib parse
        rows = list(csv.reader(io.StringIO(text)))[1:]
        for j, (c, typ) in enumerate(columns.items()):
            expected = [typ(r[j]) if typ is not bool else r[j] == "1" for r in rows]
            np.testing.assert_array_equal(table[c], np.array(expected), err_msg=f"{path} {c}")


def read_both(text: str, columns) -> tuple:
    """(`_typed_read`'s table or None, `_checked_read`'s table or None where it raises); wherever the
    typed read gives a table, the checked read gives the same, bit for bit (NaN's bits too)."""
    typed = _typed_read(text.encode(), text, columns)
    try:
        checked = _checked_read(text, columns, Path("t.csv"), "table")
    except ValueError:
        checked = None
    if typed is not None:
        assert checked is not None, f"the typed read took a table the checked read refuses:\n{text}"
        pd.testing.assert_frame_equal(typed, checked, check_exact=True)
        for c in columns:
            if typed[c].dtype == np.float64:
                assert (typed[c].to_numpy().view(np.int64) == checked[c].to_numpy().view(np.int64)).all(), (c, text)
    return typed, checked


def test_the_committed_tables_of_each_kind_take_the_typed_read():
    """The reading path that parses floats in pandas' C reader is the one data/'s tables take (their
    values are checked in test_every_committed_table_reads_back_and_rewrites_to_the_same_bytes)."""
    for path in [ROOT / "data/uav_study/short/dqn/records.csv.gz", ROOT / "data/uav_study/short/dqn/evals.csv.gz",
                 ROOT / "data/uav_study/short/dqn/greedy_eval.csv.gz", ROOT / "data/maze_eta_sweep/records.csv",
                 ROOT / "data/uav_study/epsilon_bound.csv"]:
        typed, checked = read_both(text_of(path), schema(path))
        assert typed is not None, path


SMALL = {"name": str, "n": int, "ok": bool, "x": float, "y": float}


def _halfway(x: float) -> str:
    """The exact decimal halfway between `x` and the next float up: `float` rounds it to even."""
    from decimal import Decimal

    return str((Decimal(x) + Decimal(np.nextafter(x, np.inf))) / 2)


GOOD_FLOAT = st.one_of(st.floats().map(repr), st.floats(min_value=0.0, max_value=1e308).map(_halfway),
                       st.from_regex(r"[+-]?[0-9]{1,20}(\.[0-9]{0,30})?([eE][+-]?[0-9]{1,3})?", fullmatch=True))
ODD_FLOAT = st.one_of(
    st.from_regex(r"[+-]?\d{0,3}(\.\d{0,3})?([eE][+-]?\d{0,3})?", fullmatch=True),
    st.sampled_from(["NaN", "-nan", "+nan", "inf", "-Infinity", "INF", "1_0", "", " 1.5", "1.5 ", "0x1p3", "\u0663",
                     "nan(1)", "1e999", "-1e-999", "4.9e-324", "2.4703282292062328e-324", ".5", "5.", "-0"]))
GOOD_FIELDS = {"name": st.from_regex(r"[A-Za-z0-9_]{1,8}", fullmatch=True),
               "n": st.integers(-2**63, 2**63 - 1).map(str), "ok": st.sampled_from(["0", "1", "True", "False"]),
               "x": GOOD_FLOAT, "y": GOOD_FLOAT}
ODD_FIELDS = {"name": st.sampled_from(["", "a b", 'x"y', "é", "a,b"]),
              "n": st.one_of(st.integers(-2**64, 2**64).map(str), st.sampled_from(
                  ["+5", "-0", "007", "1.0", "1e3", " 5", "5 ", "", "1_0", "\u0663", "+", "--1"])),
              "ok": st.sampled_from(["2", "", "yes", " 1", "true"]), "x": ODD_FLOAT, "y": ODD_FLOAT}


@st.composite
def rows(draw):
    """(clean, up to six rows of `SMALL`'s fields): in half the texts (clean) every field is as
    `write_table` writes it or a valid number of another spelling (long, halfway), in the others any
    field may be odd."""
    clean = draw(st.booleans())
    field = {c: GOOD_FIELDS[c] if clean else st.one_of(GOOD_FIELDS[c], ODD_FIELDS[c]) for c in SMALL}
    return clean, [",".join(draw(field[c]) for c in SMALL) for _ in range(draw(st.integers(0, 6)))]


@settings(max_examples=200, deadline=None)
@given(drawn=rows(), damage=st.sampled_from(["", "no newline", "short row", "long row", "blank line"]))
def test_the_typed_read_gives_the_checked_reads_table_or_leaves_it_to_it(drawn, damage):
    """On random texts (floats' reprs, exact halfway decimals, long and odd numbers, NaN and inf
    spelled as `float` and pandas read them or not, spaces, non-ASCII digits, missing and extra
    fields): where `_typed_read` gives a table it is `_checked_read`'s, bit for bit; where the
    checked read refuses a text, the typed read leaves it to it (read_both); and it reads every clean,
    whole text itself."""
    clean, rows = drawn
    lines = ["name,n,ok,x,y", *rows]
    if damage == "short row" and rows:
        lines[1] = lines[1].rsplit(",", 1)[0]
    elif damage == "long row" and rows:
        lines[-1] += ",7"
    elif damage == "blank line":
        lines.insert(1, "")
    text = "\n".join(lines) + ("" if damage == "no newline" else "\n")
    typed, _ = read_both(text, SMALL)
    assert typed is not None or not clean or damage, text


def test_the_typed_read_on_texts_where_float_and_pandas_differ():
    """Texts `float` reads and pandas' converter does not (or reads otherwise): left to the checked
    read, which gives `float`'s values; and the plain ones through the typed read."""
    for x in ["1_0", "NaN", "-nan", " 1.5", "\u0663"]:
        typed, checked = read_both(f"name,n,ok,x,y\na,1,0,{x},2.5\n", SMALL)
        assert typed is None and checked is not None, x
        assert np.array_equal(checked["x"], [float(x)], equal_nan=True)
    for n in ["1.0", "1e3", " 5"]:  # pandas reads these as integers; `_parse` refuses them
        assert read_both(f"name,n,ok,x,y\na,{n},0,1.5,2.5\n", SMALL) == (None, None), n
    typed, _ = read_both("name,n,ok,x,y\na,-3,1,nan,\nb,+4,True,-0.0,1e-320\n", SMALL)
    assert typed is not None and typed["n"].tolist() == [-3, 4] and typed["ok"].tolist() == [True, True]
    assert np.signbit(typed["x"][1]) and typed["y"][1] == 1e-320 and typed[["x", "y"]].iloc[0].isna().all()


def test_text_that_needs_quotes_is_written_as_pandas_writes_it(tmp_path):
    table = pd.DataFrame({"agent": ["a,b", 'say "hi"', "plain", ""], "x": [0.1, float("nan"), 1e16, -0.0],
                          "n": [1, 2, 3, 4], "ok": [True, False, True, False]})
    write_table(tmp_path / "t.csv", table, ["agent", "x", "n", "ok"])
    expected = table.assign(x=[repr(v) for v in table["x"]], ok=table["ok"].astype(int))
    assert (tmp_path / "t.csv").read_text() == expected.to_csv(index=False, lineterminator="\n")
    write_table(tmp_path / "plain.csv", table.iloc[2:3], ["agent", "x", "n", "ok"])
    assert (tmp_path / "plain.csv").read_text() == "agent,x,n,ok\nplain,1e+16,3,1\n"


def test_gzip_files_are_deterministic_and_atomic(tmp_path):
    table = read_records(ROOT / "tests/data/v2_uav_dqn.csv.gz")
    write_records(tmp_path / "a.csv.gz", table)
    first = (tmp_path / "a.csv.gz").read_bytes()
    write_records(tmp_path / "a.csv.gz", table)
    assert (tmp_path / "a.csv.gz").read_bytes() == first == gzip.compress(gzip.decompress(first), mtime=0)
    assert gzip.decompress(first).decode() == text_of(ROOT / "tests/data/v2_uav_dqn.csv.gz")
    assert [p.name for p in tmp_path.iterdir()] == ["a.csv.gz"]  # no temporary file left behind


def test_float_edge_values_round_trip_exactly(tmp_path):
    values = [0.1 + 0.2, -0.0, 1e16, 1e-5, 5e-324, 1.7976931348623157e308, float("inf"), float("-inf"), float("nan")]
    table = frame([row(episode=k + 1, raw_return=v, td_loss=v) for k, v in enumerate(values)])
    write_records(tmp_path / "t.csv", table)
    lines = (tmp_path / "t.csv").read_text().splitlines()
    assert [line.split(",")[6] for line in lines[1:]] == [repr(v) for v in values]
    again = read_records(tmp_path / "t.csv")
    np.testing.assert_array_equal(again["raw_return"], table["raw_return"])
    assert np.signbit(again["raw_return"][1])
    pd.testing.assert_frame_equal(again, table)


def test_frame_builds_typed_tables_from_rows():
    empty = frame([])
    assert list(empty.columns) == list(COLUMNS) and len(empty) == 0
    assert {c: str(t) for c, t in empty.dtypes.items()} == {c: DTYPES[t] for c, t in COLUMNS.items()}
    table = frame([row(), row(episode=2, success=np.bool_(True), td_loss=np.float64(0.5), seed=np.int64(0))])
    assert {c: str(t) for c, t in table.dtypes.items()} == {c: DTYPES[t] for c, t in COLUMNS.items()}
    expected = read_records(ROOT / "tests/data/v2_uav_dqn.csv.gz")
    assert dict(table.dtypes) == dict(expected.dtypes)
    np.testing.assert_array_equal(table["eta"], frame([row(), row()])["eta"])  # NaN compares equal to NaN
    np.testing.assert_array_equal(table["td_loss"], [np.nan, 0.5])
    np.testing.assert_array_equal(table["agent"], ["dqn_s0", "dqn_s0"])
    with pytest.raises(ValueError, match=r"row 1 lacks the keys \['steps'\] and has the unknown keys \['step'\]"):
        frame([row(), {**{k: v for k, v in row().items() if k != "steps"}, "step": 8}])
    with pytest.raises(ValueError, match="column 'seed' must hold int values"):
        frame([row(seed=0.5)])
    with pytest.raises(ValueError, match="column 'msr' must hold bool values"):
        frame([row(msr=2)])


def test_writing_checks_columns_and_types(tmp_path):
    table = frame([row()])
    with pytest.raises(ValueError, match=r"lacks the columns \['td_loss'\]"):
        write_records(tmp_path / "t.csv", table.drop(columns="td_loss"))
    with pytest.raises(ValueError, match="column 'steps' must hold int values"):
        write_records(tmp_path / "t.csv", table.assign(steps=8.5))
    write_records(tmp_path / "t.csv", table.assign(steps=8.0, extra=1))  # integral floats and extra columns: fine
    assert read_records(tmp_path / "t.csv")["steps"].tolist() == [8]


GOOD = "\n".join(["agent,seed,algo,msr,eta,episode,raw_return,steps,success,avg_raw_reward,hit_rate,msr_modified,"
                  "epsilon,td_loss,global_step",
                  "dqn_s0,0,dqn,0,nan,1,-1.5,8,0,-0.1875,0.0,0,0.99,nan,8",
                  "dqn_s0,0,dqn,0,nan,2,-1.5,8,0,-0.1875,0.0,0,0.98,nan,16"]) + "\n"


@pytest.mark.parametrize("name, content, message", [
    ("short.csv", GOOD.rsplit(",", 1)[0] + "\n", "data row 2 has no value for 'global_step'"),
    ("long.csv", GOOD + "dqn_s0,0,dqn,0,nan,3,-1.5,8,0,-0.1875,0.0,0,0.97,nan,24,7\n", "not a well-formed record"),
    ("wide.csv", GOOD.replace("\n", ",7\n").replace("global_step,7", "global_step"), "more fields than its header"),
    ("header.csv", GOOD.replace("seed", "sed", 1), "not the expected record table: columns"),
    ("eval.csv", GOOD, "not the expected record table"),
    ("plain.csv.gz", GOOD, "not a complete gzip file"),
    ("cut.csv.gz", gzip.compress(GOOD.encode(), mtime=0)[:-12], "not a complete gzip file"),
    ("packed.csv", gzip.compress(GOOD.encode(), mtime=0), r"not a text CSV \(gzip-compressed\? name it .gz\)"),
    ("empty.csv", "", "is empty"),
    ("int.csv", GOOD.replace(",0,dqn", ",zero,dqn", 1), "data row 1, column 'seed': 'zero' is not an integer"),
    ("float.csv", GOOD.replace("-1.5", "-1.5x", 1), "data row 1, column 'raw_return': '-1.5x' is not a number"),
    ("bool.csv", GOOD.replace("dqn,0,nan", "dqn,yes,nan", 1), "column 'msr': 'yes' is not 0 or 1"),
    ("huge.csv", GOOD.replace(",8\n", ",99999999999999999999\n", 1), "is not a 64-bit integer"),
])
def test_damaged_files_give_one_line_naming_the_file(tmp_path, name, content, message):
    path = tmp_path / name
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    if name == "eval.csv":
        with pytest.raises(ValueError) as info:
            read_eval(path)
        assert "evaluation table" in str(info.value)
        return
    with pytest.raises(ValueError, match=message) as info:
        read_records(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_missing_file_and_header_only_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="no record table at"):
        read_records(tmp_path / "none.csv")
    (tmp_path / "h.csv").write_text(GOOD.splitlines()[0] + "\n")
    empty = read_records(tmp_path / "h.csv")
    assert len(empty) == 0 and dict(empty.dtypes) == dict(frame([]).dtypes)


def test_provenance_reads_the_command_beside_a_table(tmp_path):
    study = ROOT / "data/uav_study/long/dqn"
    command = "python -m msr_tutorial study uav --schedule long --parts dqn --out data/uav_study --no-progress"
    assert provenance(study / "records.csv.gz") == f"made by: {command}"
    assert provenance(study) == provenance(study / "greedy_eval.csv.gz")
    with pytest.raises(FileNotFoundError, match="no config.json at"):
        provenance(tmp_path / "records.csv")
    (tmp_path / "config.json").write_text(json.dumps({"config": {}}))
    with pytest.raises(ValueError, match="not a run's config"):
        provenance(tmp_path)


def test_labels_and_select():
    rows = [row(agent=f"dqn{'_msr2' if m else ''}_s{s}", seed=s, msr=m, eta=2.0 if m else float("nan"), episode=e)
            for m in (False, True) for s in (3, 1) for e in (1, 2)]
    table = frame(rows + [row(agent="double_s0", algo="double", episode=e) for e in (1, 2)])
    assert labels(table).tolist() == ["DQN"] * 4 + ["DQN + MSR (η=2)"] * 4 + ["Double DQN"] * 2
    agents = table["agent"].groupby(labels(table), sort=False).unique()
    assert agents.map(list).to_dict() == {"DQN": ["dqn_s3", "dqn_s1"], "Double DQN": ["double_s0"],
                                          "DQN + MSR (η=2)": ["dqn_msr2_s3", "dqn_msr2_s1"]}
    assert [k for k, _ in table.groupby(labels(table), sort=False)] == ["DQN", "DQN + MSR (η=2)", "Double DQN"]
    rows = select(table, agent="dqn_msr2_s1")
    assert rows["episode"].tolist() == [1, 2] and rows["seed"][0] == 1  # numbered from 0
    assert group_label("dueling", True, 0.5) == "Dueling DQN + MSR (η=0.5)"
    assert labels(frame([])).tolist() == []


def test_evaluation_table_round_trip_and_summary(tmp_path):
    committed = ROOT / "tests/data/v1_eval_uav.csv.gz"
    table = read_eval(committed)
    write_eval(tmp_path / "e.csv.gz", table)
    assert gzip.decompress((tmp_path / "e.csv.gz").read_bytes()).decode() == text_of(committed)
    summary = eval_summary(table, solved=0.0)
    first = table["agent"].iloc[0]
    mine = table[table["agent"] == first]
    assert summary.index[0] == first and summary.loc[first, "episodes"] == len(mine)
    assert summary.loc[first, "mean_return"] == pytest.approx(mine["raw_return"].mean())
    assert summary.loc[first, "solved_share"] == (mine["raw_return"] >= 0).mean()
    assert "solved_share" not in eval_summary(table)
    write_table(tmp_path / "t.csv", {"a": np.arange(2)}, ["a"])  # a plain dict of columns writes too
    assert (tmp_path / "t.csv").read_text() == "a\n0\n1\n"


def test_a_table_saved_again_by_pandas_reads_back(tmp_path):
    """pandas writes NaN (eta without MSR) as an empty field; it reads back as NaN, not as a short row."""
    import pandas as pd

    from msr_tutorial import Config, read_records, train, write_records

    table = train(Config(seeds=(0,), msr=True, baseline=True, episodes=3, learning_starts=20, hidden=(8,)),
                  progress=False)
    write_records(tmp_path / "r.csv", table)
    pd.read_csv(tmp_path / "r.csv").to_csv(tmp_path / "again.csv", index=False)
    assert "dqn_s0,0,dqn,0,," in (tmp_path / "again.csv").read_text()  # the empty eta
    back = read_records(tmp_path / "again.csv")
    assert back["eta"].isna().sum() == 3 and back["raw_return"].equals(table["raw_return"])
