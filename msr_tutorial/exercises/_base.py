"""An exercise and how one is declared: `@exercise(id, title, minutes, level, question)` on its
check registers it, with its solution read from the module's source between the markers
`# solution <id>` and `# end solution <id>` (real code: imported, linted and run by the tests),
and its stub generated from that solution."""

from __future__ import annotations

import ast
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

LEVELS = {1: "★☆☆ easy", 2: "★★☆ medium", 3: "★★★ harder"}
REGISTRY: dict[str, Exercise] = {}
"""Every exercise, by id, in the order its module declares it (`exercises.EXERCISES`)."""


@dataclass(frozen=True)
class Exercise:
    id: str
    title: str
    minutes: int
    level: int
    question: str
    stub: str
    solution: str
    run: Callable  # run(answer) -> the success message, or raises Wrong
    call: str  # the name of what the stub defines, passed to check()

    @property
    def heading(self) -> str:
        return f"### Exercise {self.id} · {self.title} · ⏱ {self.minutes} min · {LEVELS[self.level]}"


class Wrong(Exception):
    """A wrong answer: the message says where and gives a hint."""


def close(mine, ref, rel: float = 1e-9, abs_: float = 1e-12) -> bool:
    return math.isclose(float(mine), float(ref), rel_tol=rel, abs_tol=abs_)


def as_series(answer, name: str) -> pd.Series:
    """The answer as a Series (a one-column DataFrame is taken as its column), or Wrong."""
    if isinstance(answer, pd.DataFrame) and answer.shape[1] == 1:
        answer = answer.iloc[:, 0]
    if not isinstance(answer, pd.Series):
        raise Wrong(f"{name} should return a pandas Series, it returned {type(answer).__name__}")
    return answer


def solution_source(source: str, exercise_id: str) -> str:
    """The solution cell: the lines between `# solution <id>` and `# end solution <id>`."""
    lines = source.split("\n")
    try:
        start = lines.index(f"# solution {exercise_id}") + 1
        end = lines.index(f"# end solution {exercise_id}", start)
    except ValueError:
        raise ValueError(f"exercise {exercise_id}: its module has no '# solution {exercise_id}' … "
                         f"'# end solution {exercise_id}' block") from None
    return "\n".join(lines[start:end]).strip("\n")


def stub_of(solution: str) -> tuple[str, str]:
    """The stub of a solution cell, and the name of the function it defines last: the cell with
    each function's body after its docstring replaced by `raise NotImplementedError("write <name>")`."""
    tree = ast.parse(solution)
    lines = solution.split("\n")
    out, last, name = [], 0, None
    for node in tree.body:
        if isinstance(node, ast.FunctionDef):
            first = node.body[0]
            has_doc = isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) \
                and isinstance(first.value.value, str)
            out += lines[last:first.end_lineno if has_doc else node.lineno]
            out.append(f'{" " * (node.col_offset + 4)}raise NotImplementedError("write {node.name}")')
            last, name = node.end_lineno, node.name
    if name is None:
        raise ValueError(f"a solution must define a function, got:\n{solution}")
    return "\n".join(out + lines[last:]).strip("\n"), name


def exercise(exercise_id: str, title: str, minutes: int, level: int, question: str):
    """Register the decorated check `run(answer)` as exercise `exercise_id`."""
    if level not in LEVELS:
        raise ValueError(f"level must be one of {sorted(LEVELS)}, got {level!r}")

    def register(run: Callable) -> Callable:
        if exercise_id in REGISTRY:
            raise ValueError(f"exercise {exercise_id} is declared twice")
        solution = solution_source(Path(sys.modules[run.__module__].__file__).read_text(), exercise_id)
        stub, call = stub_of(solution)
        REGISTRY[exercise_id] = Exercise(exercise_id, title, minutes, level, question.strip("\n"), stub, solution,
                                         run, call)
        return run

    return register
