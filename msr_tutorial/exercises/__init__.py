"""The notebooks' exercises as content: one module per notebook (`nb00` … `nb05`) holds, for each
exercise, its solution as real code between `# solution <id>` markers, its check, and its
question, time and difficulty (`@exercise`); the stub a student fills in (it raises
`NotImplementedError`) is generated from the solution (`_base.stub_of`).

In a notebook, `check("00.1", saltation_x)` runs the student's function on inputs the check
builds itself (from the environment, the core or the committed files under data/), compares it
with the expected answer and prints either what went wrong with a hint, or what the right answer
shows. It returns True only when the answer is right, so the solutions notebooks can `assert` it.

The exercise cells of each notebook and the solutions notebooks are written from `EXERCISES` by
`python -m msr_tutorial.exercises` (`make exercises`); a test checks that the committed notebooks
match it. Exercise ids are "<notebook>.<number>", e.g. "04b.2".
"""

from __future__ import annotations

import json
import uuid
from pathlib import Path

from . import nb00, nb01, nb02, nb03, nb04a, nb04b, nb05  # noqa: F401  (each registers its exercises)
from ._base import LEVELS, REGISTRY, Exercise, Wrong

__all__ = ["EXERCISES", "LEVELS", "Exercise", "Verdict", "check", "notebook_cells", "solutions_notebook", "write"]

HERE = Path(__file__).resolve().parent
EXERCISES: dict[str, Exercise] = dict(REGISTRY)
"""Every exercise by id ("<notebook>.<number>", e.g. "04b.2"), in notebook order."""


class Verdict:
    """What `check` returns: true if the answer is right (`assert check(...)`), and shown as
    nothing in a notebook (the printed message says it all; no `True` under it)."""

    def __init__(self, ok: bool):
        self.ok = ok

    def __bool__(self) -> bool:
        return self.ok

    def __repr__(self) -> str:
        return f"Verdict({self.ok})"

    def _ipython_display_(self) -> None:
        pass


def check(exercise_id: str, answer) -> Verdict:
    """Check an exercise's answer (usually the function the stub cell defines); print the verdict.

    Returns a `Verdict`, true if the answer is right. Never raises for a wrong or unfinished
    answer: the message says what to do.
    """
    if exercise_id not in EXERCISES:
        raise ValueError(f"no exercise {exercise_id!r}; the exercises are {', '.join(EXERCISES)}")
    ex = EXERCISES[exercise_id]
    try:
        message = ex.run(answer)
        ok = True
    except NotImplementedError:
        message, ok = f"not written yet: fill in `{ex.call}` above, run its cell, then rerun this one", False
    except Wrong as wrong:
        message, ok = f"not yet: {wrong}", False
    except Exception as error:  # the student's code failed: one line, no traceback
        where = _student_frame(error)
        message = f"your code raised {type(error).__name__}: {error}{where}. Fix it and rerun both cells"
        ok = False
    print(("✓ " if ok else "✗ ") + message)
    return Verdict(ok)


def _student_frame(error: BaseException) -> str:
    """' (line N of your cell)' for the innermost frame that is not this module's, if any."""
    tb, line = error.__traceback__, None
    while tb is not None:
        if Path(tb.tb_frame.f_code.co_filename).parent != HERE:  # not a check of this package
            line = tb.tb_lineno
        tb = tb.tb_next
    return f" (line {line} of your cell)" if line else ""


# ----------------------------------------------------------------------------------------------
# Notebook cells: the exercises section of a notebook and the solutions notebooks.

INTRO = """## Exercises

Each exercise has a stub cell (it raises `NotImplementedError` until you fill it in) and a
check cell that runs your answer on its own inputs and says what is wrong, with a hint, or what
the right answer shows. Time and difficulty are in each heading; the solved versions are in
`notebooks/solutions/{name}`."""
SETUP = """import numpy as np
from msr_tutorial import msr_reward
from msr_tutorial.exercises import check"""
TAG = "exercise"


def _cell(kind: str, source: str, meta: dict) -> dict:
    lines = source.split("\n")
    cell = {"cell_type": kind, "id": uuid.uuid5(uuid.NAMESPACE_URL, json.dumps(meta) + source).hex[:8],
            "metadata": {TAG: meta, "tags": [TAG]},  # sorted, as Jupyter saves it
            "source": [line + "\n" for line in lines[:-1]] + [lines[-1]]}
    if kind == "code":
        cell.update(execution_count=None, outputs=[])
    return cell


def _prefix(notebook: str | Path) -> str:
    return Path(notebook).name.split("_")[0]


def notebook_exercises(notebook: str | Path) -> list[Exercise]:
    prefix = _prefix(notebook)
    return [ex for ex in EXERCISES.values() if ex.id.split(".")[0] == prefix]


def notebook_cells(notebook: str | Path, solved: bool = False) -> list[dict]:
    """The exercises section of a notebook: intro, setup, and per exercise its question, the stub
    (or, `solved`, the solution) and the check."""
    name = Path(notebook).stem + "_solutions.ipynb"
    cells = [_cell("markdown", INTRO.format(name=name), {"part": "intro"}),
             _cell("code", SETUP, {"part": "setup"})]
    for ex in notebook_exercises(notebook):
        meta = {"id": ex.id, "minutes": ex.minutes, "level": ex.level}
        cells.append(_cell("markdown", f"{ex.heading}\n\n{ex.question}", {**meta, "part": "question"}))
        cells.append(_cell("code", ex.solution if solved else ex.stub, {**meta, "part": "answer"}))
        checked = f'check("{ex.id}", {ex.call})'
        cells.append(_cell("code", f"assert {checked}" if solved else checked, {**meta, "part": "check"}))
    return cells


def _reuse(old_cells: list[dict], new_cells: list[dict]) -> list[dict]:
    """`new_cells`, each replaced by the old cell of the same id and source (which keeps its
    outputs, and its metadata as Jupyter saved it)."""
    old = {c["id"]: c for c in old_cells}
    return [old[c["id"]] if c["id"] in old and "".join(old[c["id"]]["source"]) == "".join(c["source"]) else c
            for c in new_cells]


def with_exercises(nb: dict, notebook: str | Path) -> dict:
    """`nb` with its exercise cells (those tagged "exercise") replaced by today's, at the end; a
    cell whose source did not change keeps its outputs."""
    tagged = [c for c in nb["cells"] if TAG in c.get("metadata", {}).get("tags", [])]
    keep = [c for c in nb["cells"] if TAG not in c.get("metadata", {}).get("tags", [])]
    return {**nb, "cells": keep + _reuse(tagged, notebook_cells(notebook))}


def solutions_notebook(nb: dict, notebook: str | Path) -> dict:
    """The solutions notebook of `notebook`: its title, then the solved exercises (self-contained:
    every check builds its own inputs)."""
    title = "".join(nb["cells"][0]["source"]).split("\n")[0].lstrip("# ")
    head = _cell("markdown", f"# Solutions · {title}\n\nThe exercises of [`{Path(notebook).name}`](../"
                             f"{Path(notebook).name}), solved; each check cell asserts its answer.",
                 {"part": "title"})
    return {**nb, "cells": [head] + notebook_cells(notebook, solved=True)}


def _dump(nb: dict, path: Path) -> None:
    path.write_text(json.dumps(nb, indent=1, ensure_ascii=False) + "\n")


def write(notebooks: list[Path]) -> None:
    """Write the exercise cells into `notebooks` and their solutions notebooks into notebooks/solutions/."""
    for path in notebooks:
        nb = json.loads(path.read_text())
        if not notebook_exercises(path):
            continue
        _dump(with_exercises(nb, path), path)
        out = path.parent / "solutions" / (path.stem + "_solutions.ipynb")
        out.parent.mkdir(exist_ok=True)
        new = solutions_notebook(nb, path)
        if out.exists():  # keep the executed outputs of unchanged cells
            new["cells"] = _reuse(json.loads(out.read_text())["cells"], new["cells"])
        _dump(new, out)
