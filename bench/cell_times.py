"""How long a student waits: every notebook run top to bottom in full mode (as committed, not the
tests' quick mode), each code cell timed, and the waits a notebook starts that are not a cell of
their own (a press of the η playground, 04a's ε bound recomputed live, the full runs that two
exercises ask for, with their solutions). Writes
`data/timing/cell_times.csv` (one row per cell that took more than `--over` seconds, one per
notebook with all its code cells, one per action) and, beside it, `cell_times.json`: the command,
the machine (CPU model, cores, the load average before and after) and the date.

Every time that the notebooks, README.md and WORKSHOP.md state for a cell or a notebook comes
from this table, and tests/test_stated_times.py fails where a stated time is off by more than 2x.
Run it on a quiet machine (nothing else computing): a loaded one makes every cell slower.

    python bench/cell_times.py [--notebooks 00,03] [--over 10] [--no-actions]

A cell's time is its kernel's: from the moment the kernel took the cell to its reply (nbclient's
`execution` metadata), so the kernel's start (a few seconds, once per notebook) is not in it.
The notebooks are run on copies: the committed ones and their outputs are left as they are.
`--notebooks` times some notebooks and keeps the other rows of an existing table.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from msr_tutorial.records import atomic_write_bytes, frame, read_table, write_table  # noqa: E402

OUT = ROOT / "data" / "timing" / "cell_times.csv"
COLUMNS = {"notebook": str, "kind": str, "cell_id": str, "code_cells": int, "seconds": float, "what": str}
"""One row per timed thing: kind "cell" (one code cell, `cell_id` its nbformat id), "notebook" (all
its code cells, `code_cells` of them, in one run; `cell_id` "all"), or "action" (a wait the notebook starts that is
not a cell: `cell_id` names it)."""
KERNEL = "msr-tutorial"


def _stamp(text: str) -> float:
    return datetime.fromisoformat(text.replace("Z", "+00:00")).timestamp()


def first_line(source: str) -> str:
    """The cell's first line of code (its comments and NBVAL marks skipped), at most 70 characters."""
    for line in source.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            return line[:70]
    return ""


def time_notebook(path: Path, over: float) -> list[dict]:
    """Run a copy of the notebook at `path` in full mode; its rows (cells over `over` s, the total)."""
    import nbformat  # here, not above: the tests read COLUMNS, and nbformat takes ~2.5 s to import
    from nbclient import NotebookClient

    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(nb, timeout=3600, kernel_name=KERNEL, record_timing=True,
                            resources={"metadata": {"path": str(path.parent)}})
    start = time.perf_counter()
    client.execute()
    wall = time.perf_counter() - start
    name, rows, total, n = path.stem, [], 0.0, 0
    for cell in nb.cells:
        if cell.cell_type != "code":
            continue
        t = cell.metadata["execution"]
        seconds = _stamp(t["shell.execute_reply"]) - _stamp(t["iopub.execute_input"])
        total, n = total + seconds, n + 1
        if seconds > over:
            rows.append({"notebook": name, "kind": "cell", "cell_id": cell.id, "code_cells": 1,
                         "seconds": round(seconds, 1), "what": first_line(cell.source)})
    rows.append({"notebook": name, "kind": "notebook", "cell_id": "all", "code_cells": n, "seconds": round(total, 1),
                 "what": f"all {n} code cells, top to bottom"})
    print(f"{name}: {n} code cells in {total:.1f} s (with the kernel's start {wall:.1f} s); "
          f"{len(rows) - 1} over {over:g} s", flush=True)
    return rows


def time_actions() -> list[dict]:
    """The waits a notebook starts outside its cells, timed here as the kernel runs them (this
    process has paid its imports, as a kernel has)."""
    from msr_tutorial import data_path, split
    from msr_tutorial.analysis import epsilon_bound
    from msr_tutorial.widgets import PLAYGROUND_EPISODES, PLAYGROUND_SEEDS, playground_run

    rows = []
    if split.cores() > 1:  # the playground warms its helper when it is built, before a press
        split.warm_up(1)
        time.sleep(10)
    start = time.perf_counter()
    playground_run((2.0, 8.0))
    rows.append({"notebook": "02_arctan_eta_explorer", "kind": "action", "cell_id": "playground press",
                 "code_cells": 0, "seconds": round(time.perf_counter() - start, 1),
                 "what": f"Train with the defaults: η = 2 and 8, {PLAYGROUND_SEEDS} seeds, {PLAYGROUND_EPISODES} "
                         f"episodes"})
    split.shut_down()
    start = time.perf_counter()
    epsilon_bound(data_path("uav_study"))
    rows.append({"notebook": "04a_uav_task_and_learners", "kind": "action", "cell_id": "epsilon bound live",
                 "code_cells": 0, "seconds": round(time.perf_counter() - start, 1),
                 "what": "RECOMPUTE = True: 20 agents x 6 ε x 100 episodes"})
    from msr_tutorial.exercises.nb02 import sweep_16
    from msr_tutorial.exercises.nb04a import train_five_beams

    for notebook, name, run, what in (
            ("02_arctan_eta_explorer", "exercise 02.3 full run", lambda: sweep_16(range(10), 600),
             "sweep_16(range(10), 600): 30 maze agents x 600 episodes"),
            ("04a_uav_task_and_learners", "exercise 04a.3 full run", lambda: train_five_beams(range(3), 1500),
             "train_five_beams(range(3), 1500): 3 UAV agents x 1500 episodes")):
        start = time.perf_counter()
        run()
        rows.append({"notebook": notebook, "kind": "action", "cell_id": name, "code_cells": 0,
                     "seconds": round(time.perf_counter() - start, 1), "what": what})
    for r in rows:
        print(f"{r['notebook']} {r['cell_id']}: {r['seconds']} s", flush=True)
    return rows


def machine() -> dict:
    import torch

    from msr_tutorial.kernels import cpu_model

    return {"cpu": cpu_model(), "cores": os.cpu_count(), "python": sys.version.split()[0], "torch": torch.__version__}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--notebooks", default=None, help="comma-separated prefixes, e.g. 00,03 (default: all)")
    parser.add_argument("--over", type=float, default=5.0, help="list the cells slower than this (s; default 5)")
    parser.add_argument("--no-actions", action="store_true",
                        help="leave out the actions (the playground press, the ε bound, the exercises' runs)")
    args = parser.parse_args()
    paths = sorted((ROOT / "notebooks").glob("[0-9]*.ipynb"))
    if args.notebooks:
        wanted = args.notebooks.split(",")
        paths = [p for p in paths if any(p.name.startswith(w) for w in wanted)]
        if not paths:
            parser.error(f"--notebooks: no notebook starts with {args.notebooks!r}")
    os.environ.pop("MSR_QUICK", None)  # full mode, as committed
    os.environ.setdefault("RERUN_NOTEBOOK_ASSET", "serve-local")  # the viewer's assets from the wheel, offline
    run = {"command": "python bench/cell_times.py" + "".join(" " + shlex.quote(a) for a in sys.argv[1:]),
           "started": datetime.now(UTC).isoformat(timespec="seconds"), **machine(),
           "load_average_before": [round(x, 2) for x in os.getloadavg()]}
    # what this run will not time stays, with the runs that timed it (read first: a damaged table
    # stops the run before it starts, not after it)
    kept, runs = frame([], COLUMNS), []
    if OUT.is_file():
        kept = read_table(OUT, COLUMNS, "cell-time table")
        kept = kept[~kept["notebook"].isin({p.stem for p in paths})]
        if not args.no_actions:
            kept = kept[kept["kind"] != "action"]
        about = OUT.with_suffix(".json")
        old = json.loads(about.read_text())["runs"] if about.is_file() else []
        left = {n + (f" ({c})" if k == "action" else "") for n, c, k in zip(kept["notebook"], kept["cell_id"],
                                                                           kept["kind"])}
        runs = [{**r, "timed": sorted(set(r["timed"]) & left)} for r in old if set(r["timed"]) & left]
    rows = []
    for path in paths:
        rows += time_notebook(path, args.over)
    if not args.no_actions:
        rows += time_actions()
    run["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
    run["timed"] = sorted({r["notebook"] + (f" ({r['cell_id']})" if r["kind"] == "action" else "") for r in rows})
    table = pd.concat([kept, frame(rows, COLUMNS)], ignore_index=True).sort_values(
        ["notebook", "kind"], kind="stable").reset_index(drop=True)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    write_table(OUT, table, COLUMNS)
    about = {"about": "data/timing/cell_times.csv: made by these runs of bench/cell_times.py", "runs": runs + [run]}
    atomic_write_bytes(OUT.with_suffix(".json"), (json.dumps(about, indent=1, ensure_ascii=False) + "\n").encode())
    print(f"{OUT.relative_to(ROOT)}: {len(table)} rows")


if __name__ == "__main__":
    main()
