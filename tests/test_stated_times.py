"""Every time the course states for a wait (a cell, a notebook, a press of the playground, an
exercise's full run) is the one `bench/cell_times.py` measured, `data/timing/cell_times.csv`,
within 2x either way; and no time is stated that is not listed here (a new one fails, naming it).

`CLAIMS` lists each statement as it is written (whitespace aside) in the notebooks (markdown and
code), the exercises' texts (msr_tutorial/exercises/), WORKSHOP.md and README.md's notebook
lines, and what it times. `NOT_WAITS` lists the times that are not a wait for the computer (a
student's reading or exercise time, the agenda's minutes) or are measured elsewhere (README's
studies and benchmarks name their own measurement; README is not scanned). The table names its
machine in cell_times.json.
"""

import json
import re
from pathlib import Path

import pytest
from helpers import CELL_TIMES_COLUMNS

from msr_tutorial.records import read_table

ROOT = Path(__file__).resolve().parent.parent
TABLE = ROOT / "data" / "timing" / "cell_times.csv"

LIVE = {"00": "82b35e37", "01": "b1eca036", "02": "5cb20c93", "03": "092df450", "04a": "13a71a6c"}
"""The live training cell of each notebook (its nbformat id)."""
NB = {"00": "00_start_here", "01": "01_maze_msr_idea", "02": "02_arctan_eta_explorer", "03": "03_lunar_lander",
      "04a": "04a_uav_task_and_learners", "04b": "04b_uav_table1", "05": "05_what_holds"}


def cell(nb):
    return (NB[nb], "cell", LIVE[nb])


def action(nb, name):
    return (NB[nb], "action", name)


def notebook(nb):
    return (NB[nb], "notebook", "all")


ALL = ("all notebooks", "notebook", "all")
"""Every notebook's code cells, top to bottom, summed."""

CLAIMS = [
    ("notebooks/01_maze_msr_idea.ipynb", "otherwise it takes about 10 s", cell("01")),
    ("notebooks/02_arctan_eta_explorer.ipynb", "take about 15 s on two cores", action("02", "playground press")),
    ("notebooks/02_arctan_eta_explorer.ipynb", "600 episodes (about 30 s)", action("02", "exercise 02.3 full run")),
    ("notebooks/solutions/02_arctan_eta_explorer_solutions.ipynb", "600 episodes (about 30 s)",
     action("02", "exercise 02.3 full run")),
    ("msr_tutorial/exercises/nb02.py", "600 episodes (about 30 s)", action("02", "exercise 02.3 full run")),
    ("notebooks/03_lunar_lander.ipynb", "300 episodes on 2 seeds, about 35 s here", cell("03")),
    ("notebooks/04a_uav_task_and_learners.ipynb", "24 000 episodes, about a minute on two cores",
     action("04a", "epsilon bound live")),
    ("notebooks/04a_uav_task_and_learners.ipynb", "1500 episodes on 2 seeds, about a minute", cell("04a")),
    ("notebooks/04a_uav_task_and_learners.ipynb", "(70 s on the course's 2-core machine", cell("04a")),
    ("msr_tutorial/exercises/nb04a.py", "1500 episodes (about a minute)", action("04a", "exercise 04a.3 full run")),
    ("notebooks/05_what_holds.ipynb", "runs top to bottom in under a minute", notebook("05")),
    ("notebooks/05_what_holds.ipynb", "(44 s on the course's 2-core machine", notebook("05")),
    ("README.md", "(44 s top to bottom on the 2-core machine", notebook("05")),
    ("WORKSHOP.md", "compute for about 5 minutes in all", ALL),
    ("WORKSHOP.md", "04a's live run, 70 s", cell("04a")),
    ("WORKSHOP.md", "03's live run, 35 s", cell("03")),
    ("WORKSHOP.md", "recomputing it live takes about a minute", action("04a", "epsilon bound live")),
    ("WORKSHOP.md", "its 25 code cells run in under a minute", notebook("05")),
    ("WORKSHOP.md", "the live run (15 s)", cell("00")),
    ("WORKSHOP.md", "one press of the η playground (about 15 s", action("02", "playground press")),
    ("WORKSHOP.md", "a batch of 30 agents, about 30 s", action("02", "exercise 02.3 full run")),
    ("WORKSHOP.md", "3 seeds × 1500 episodes, about a minute", action("04a", "exercise 04a.3 full run")),
    ("WORKSHOP.md", "The live run takes about a minute here", cell("04a")),
]

NOT_WAITS = [
    ("WORKSHOP.md", "more than a few seconds of training"),  # a rule for which answers are measured
    ("WORKSHOP.md", "93 minutes at 150 words a minute"),  # reading time
    ("WORKSHOP.md", "At 30 s a code cell outside the exercises to run it and read the output, 47 minutes"),
    ("WORKSHOP.md", "take 5–25 minutes each"),  # exercise time (the headings' ⏱)
    ("WORKSHOP.md", "4 h 20 min in all"),
    ("WORKSHOP.md", "write `msr_reward` (15 min)"),
    ("WORKSHOP.md", "the two explorers (a minute each to play with)"),
    ("WORKSHOP.md", "the learners' code (3 min of reading)"),
    ("WORKSHOP.md", "exercise 1 (2 min)"),
    ("WORKSHOP.md", "### 90 minutes"),
]

TIME = re.compile(r"(?<![\w.:{])(?:\d+(?:\.\d+)?(?:\s?[–-]\s?\d+(?:\.\d+)?)?\s?(?:s|sec|seconds?|min|minutes?)"
                  r"|a minute or two|(?:a few|several|two)\s+(?:minutes|seconds)|(?:a|an|one)\s+minute)(?!\w)")
"""A stated duration: "10 s", "15–25 s", "4.5 minutes", "a minute", "a few minutes", ..."""


def scanned() -> dict[str, str]:
    """{file: its text, whitespace collapsed}: what the claims are looked for in, and scanned."""
    out = {"WORKSHOP.md": (ROOT / "WORKSHOP.md").read_text(encoding="utf-8")}
    for path in sorted((ROOT / "msr_tutorial" / "exercises").glob("nb*.py")):
        out[path.relative_to(ROOT).as_posix()] = path.read_text(encoding="utf-8")
    for path in sorted((ROOT / "notebooks").glob("[0-9]*.ipynb")) + sorted(
            (ROOT / "notebooks" / "solutions").glob("*.ipynb")):
        cells = json.loads(path.read_text(encoding="utf-8"))["cells"]
        out[path.relative_to(ROOT).as_posix()] = "\n\n".join("".join(c["source"]) for c in cells)
    # an exercise's own time (its heading's ⏱, its decorator's minutes=): the student's, not a wait
    return {f: " ".join(re.sub(r"⏱ \d+ min|minutes=\d+", "", t).split()) for f, t in out.items()}


def stated(words: str) -> tuple[float, float]:
    """The seconds a statement gives, as (low, high): "about 10 s" (10, 10), "15–25 s" (15, 25),
    "under a minute" (0, 60), "about a minute" (60, 60), "a minute or two" (60, 120)."""
    found = TIME.search(words)
    assert found, f"no time in {words!r}"
    text = found.group(0)
    unit = 60 if re.search(r"min", text) else 1
    numbers = [float(x) for x in re.findall(r"\d+(?:\.\d+)?", text)]
    if not numbers:
        numbers = {"a minute or two": [1, 2], "a few minutes": [2, 5], "several minutes": [3, 10]}.get(text, [1])
    low, high = numbers[0] * unit, numbers[-1] * unit
    return (0.0, high) if re.search(r"\bunder\b", words) else (low, high)


@pytest.fixture(scope="module")
def measured() -> dict:
    table = read_table(TABLE, CELL_TIMES_COLUMNS, "cell-time table")
    out = {(r.notebook, r.kind, r.cell_id): r.seconds for r in table.itertuples()}
    out[ALL] = table.loc[table["kind"] == "notebook", "seconds"].sum()
    return out


@pytest.mark.parametrize("file, words, what", CLAIMS, ids=[f"{c[0].split('/')[-1]}: {c[1]}" for c in CLAIMS])
def test_each_stated_time_is_the_measured_one_within_2x(measured, file, words, what):
    text = scanned().get(file) if file != "README.md" else " ".join((ROOT / file).read_text().split())
    assert words in text, f"{file} no longer says {words!r}: update CLAIMS (and the time, from {TABLE.name})"
    assert what in measured, f"{TABLE.name} has no row {what}: rerun bench/cell_times.py"
    low, high = stated(words)
    seconds = measured[what]
    assert low / 2 <= seconds <= 2 * high, (f"{file}: {words!r} states {low:g}–{high:g} s, {TABLE.name} measured "
                                            f"{seconds:g} s (more than 2x off): state the measured time")


def test_no_time_is_stated_that_is_not_listed():
    listed = {}
    for file, words, *_ in CLAIMS + [(f, w) for f, w in NOT_WAITS]:
        listed.setdefault(file, []).append(words)
    unlisted = []
    for file, text in scanned().items():
        spans = [(m.start(), m.end()) for words in listed.get(file, []) for m in re.finditer(re.escape(words), text)]
        for found in TIME.finditer(text):
            if not any(a <= found.start() and found.end() <= b for a, b in spans):
                unlisted.append(f"{file}: ...{text[max(0, found.start() - 50):found.end() + 10]}...")
    assert not unlisted, "times stated but not in CLAIMS or NOT_WAITS:\n" + "\n".join(unlisted)


def test_the_table_names_its_machine_and_covers_every_notebook():
    about = json.loads(TABLE.with_suffix(".json").read_text())
    assert about["runs"] and all(r["cpu"] and r["cores"] for r in about["runs"])
    table = read_table(TABLE, CELL_TIMES_COLUMNS, "cell-time table")
    totals = table[table["kind"] == "notebook"]
    assert sorted(totals["notebook"]) == sorted(p.stem for p in (ROOT / "notebooks").glob("[0-9]*.ipynb"))
    for nb, rows in totals.groupby("notebook"):
        cells = json.loads((ROOT / "notebooks" / f"{nb}.ipynb").read_text(encoding="utf-8"))["cells"]
        assert rows["code_cells"].iloc[0] == sum(c["cell_type"] == "code" for c in cells), nb


def test_stated_reads_every_form():
    assert stated("about 10 s") == (10, 10) and stated("(15–25 s: read") == (15, 25)
    assert stated("under a minute") == (0, 60) and stated("about a minute") == (60, 60)
    assert stated("about 4.5 minutes") == (270, 270) and stated("a minute or two") == (60, 120)
