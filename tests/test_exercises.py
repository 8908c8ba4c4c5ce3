"""The exercises: every stub is caught as unfinished, every solution passes its check, a wrong
answer gets a hint (not a traceback), and the notebooks hold exactly today's exercise cells."""

import json
from pathlib import Path

import pytest

from msr_tutorial import exercises
from msr_tutorial.exercises import EXERCISES, check

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("[0-9]*.ipynb"))


def _define(source: str, name: str):
    ns: dict = {}
    exec(exercises.SETUP, ns)
    exec(source, ns)
    return ns[name]


@pytest.mark.parametrize("exercise_id", list(EXERCISES))
def test_stub_is_unfinished_and_solution_passes(exercise_id, capsys):
    ex = EXERCISES[exercise_id]
    assert not check(exercise_id, _define(ex.stub, ex.call))
    assert "not written yet" in capsys.readouterr().out
    assert check(exercise_id, _define(ex.solution, ex.call))
    verdict = capsys.readouterr().out.rstrip("\n").split("\n")[-1]  # a solution may print first
    assert verdict.startswith("✓ "), verdict


def test_a_wrong_answer_gets_a_hint_and_a_failing_one_a_line(capsys):
    assert not check("00.1", lambda r_t, r_prev: (r_t - r_prev) / min(abs(r_t), abs(r_prev)))
    out = capsys.readouterr().out
    assert out.startswith("✗ not yet:") and "you left out λ" in out

    def broken(r_t, r_prev):
        return r_t / undefined_name  # noqa: F821

    assert not check("00.1", broken)
    out = capsys.readouterr().out
    assert "your code raised NameError" in out and "Traceback" not in out
    assert not check("00.2", lambda episodes, eta: [e for e in episodes][:1])
    assert "one array per episode" in capsys.readouterr().out
    # carrying r_prev over from the previous episode is recognised as such
    import numpy as np

    from msr_tutorial import msr_reward

    def carried(episodes, eta):
        flat = np.concatenate(episodes)
        out, start = msr_reward(flat, np.r_[np.nan, flat[:-1]], eta), 0
        parts = []
        for e in episodes:
            parts.append(out[start:start + len(e)])
            start += len(e)
        return parts

    assert not check("00.2", carried)
    assert "r_prev carried over" in capsys.readouterr().out


def test_unknown_exercise():
    with pytest.raises(ValueError, match="no exercise '9.9'"):
        check("9.9", None)


def test_every_exercise_is_tagged_and_short_enough():
    prefixes = {p.name.split("_")[0] for p in NOTEBOOKS}
    for ex in EXERCISES.values():
        assert ex.id.split(".")[0] in prefixes, ex.id
        assert ex.minutes > 0 and ex.level in exercises.LEVELS
        assert f"⏱ {ex.minutes} min" in ex.heading
        assert "NotImplementedError" in ex.stub and "NotImplementedError" not in ex.solution
        for source in (ex.stub, ex.solution):
            assert max(map(len, source.split("\n"))) <= 88, ex.id


def _sources(cells):
    return [(c["cell_type"], "".join(c["source"]), c["metadata"].get("tags", [])) for c in cells]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebooks_hold_todays_exercises_and_solutions(path):
    nb = json.loads(path.read_text())
    tagged = [c for c in nb["cells"] if exercises.TAG in c["metadata"].get("tags", [])]
    assert _sources(tagged) == _sources(exercises.notebook_cells(path)), \
        f"{path.name}: run `make exercises` to rewrite its exercise cells"
    assert nb["cells"][-len(tagged):] == tagged, f"{path.name}: the exercises come last"
    solved = ROOT / "notebooks" / "solutions" / f"{path.stem}_solutions.ipynb"
    assert solved.exists(), f"{solved} is missing: run `make exercises`"
    assert _sources(json.loads(solved.read_text())["cells"]) == \
        _sources(exercises.solutions_notebook(nb, path)["cells"])
    for c in nb["cells"]:  # the old pattern: an answer printed under its question
        assert not "".join(c["source"]).startswith("# Exercise"), path.name


ALL_NOTEBOOKS = [p for p in sorted((ROOT / "notebooks").glob("**/*.ipynb")) if ".ipynb_checkpoints" not in p.parts]


@pytest.mark.parametrize("path", ALL_NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_code_lines_fit_a_projector(path):
    for cell in json.loads(path.read_text())["cells"]:
        if cell["cell_type"] == "code":
            for line in "".join(cell["source"]).split("\n"):
                assert len(line) <= 88, f"{path.name}: {line!r}"


def test_the_verdict_is_true_or_false_and_shows_nothing_under_the_message(capsys):
    import numpy as np

    from msr_tutorial import msr_reward

    right = check("04a.1", lambda r, r_prev, eta: msr_reward(r, r_prev, eta) / r)
    wrong = check("04a.1", lambda r, r_prev, eta: np.pi / 2)
    assert right and not wrong and right._ipython_display_() is None
    assert capsys.readouterr().out.count("\n") == 2  # one line each


def test_the_capstones_wrong_answers_get_their_hints(capsys):
    import numpy as np

    from msr_tutorial.metrics import sign_flip_p

    def unsorted_holm(p):  # multiplies in the input's order instead of the sorted one
        p = np.asarray(p, dtype=float)
        return np.minimum(1, (len(p) - np.arange(len(p))) * p)

    assert not check("05.1", unsorted_holm)
    assert "Hint:" in capsys.readouterr().out
    assert not check("05.1", lambda p: np.minimum(1, len(p) * np.asarray(p)))  # Bonferroni is not Holm
    assert "expected" in capsys.readouterr().out

    def by_position(base, treated, margin):  # ignores the seeds and the NaN rules
        return float(np.mean(1 - treated.to_numpy() / base.to_numpy() >= margin))

    assert not check("05.2", by_position)
    assert "Hint:" in capsys.readouterr().out

    def with_replacement(differences, n, draws, rng):
        d = np.asarray(differences, dtype=float)
        return float(np.mean([sign_flip_p(rng.choice(d, n)) < 0.05 for _ in range(draws)]))

    def one_sided_floor(differences, n, draws, rng):  # 1/2^n: claims power at n = 5
        return 1.0 if n >= 5 else 0.0

    assert not check("05.3", one_sided_floor)
    assert "the smallest two-sided p with 5 seeds" in capsys.readouterr().out
    check("05.3", with_replacement)  # may pass: with replacement is close here; it must not raise
    capsys.readouterr()


def test_a_stub_keeps_imports_signatures_and_docstrings_and_raises_in_every_function():
    from msr_tutorial.exercises._base import solution_source, stub_of

    solution = '''import math

def helper(x):
    return x + 1

def answer(a, b=2):
    """The docstring stays."""
    total = helper(a) * b
    return math.sqrt(total)'''
    stub, name = stub_of(solution)
    assert name == "answer"
    assert stub == '''import math

def helper(x):
    raise NotImplementedError("write helper")

def answer(a, b=2):
    """The docstring stays."""
    raise NotImplementedError("write answer")'''
    source = "x = 1\n# solution 09.1\n" + solution + "\n# end solution 09.1\n"
    assert solution_source(source, "09.1") == solution
    with pytest.raises(ValueError, match="no '# solution 09.2'"):
        solution_source(source, "09.2")
    with pytest.raises(ValueError, match="must define a function"):
        stub_of("import math")


def test_a_one_sided_msr_reward_is_told_its_logic_error_first(capsys):
    """02.1: an answer that ignores the negative jumps hears that first, on a case whose numbers
    make it plain (r_prev = 10 → r_t = 1), not on a 4e-9 corner case that reads as rounding."""
    from msr_tutorial.exercises.nb02 import my_msr_reward

    def one_sided(r_t, r_prev, eta):
        return r_t if r_t < r_prev else my_msr_reward(r_t, r_prev, eta)

    assert not check("02.1", one_sided)
    out = capsys.readouterr().out
    assert "Hint: you left a saltation unchanged (x > eta OR x < -eta" in out
    assert "The first case that shows it: r_t=1.0, r_prev=10.0, eta=2.0" in out
