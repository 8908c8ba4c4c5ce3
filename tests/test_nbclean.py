"""Saved notebooks carry no widget state or live-only outputs (`make strip-notebooks` removes them)."""

import json
import re
from pathlib import Path

import pytest

from msr_tutorial.nbclean import clean, dumps, problems

ROOT = Path(__file__).resolve().parents[1]
# not the copies JupyterLab keeps in .ipynb_checkpoints/ (a student who ran `make lab` has them)
NOTEBOOKS = [p for p in sorted((ROOT / "notebooks").rglob("*.ipynb")) if ".ipynb_checkpoints" not in p.parts]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_committed_notebook_is_clean(path):
    import json

    assert problems(json.loads(path.read_text(encoding="utf-8"))) == [], \
        f"run `make strip-notebooks` (python -m msr_tutorial.nbclean {path.relative_to(ROOT)})"


def test_clean_removes_only_what_is_live():
    view = {"output_type": "display_data", "metadata": {},
            "data": {"application/vnd.jupyter.widget-view+json": {"model_id": "abc", "version_major": 2},
                     "text/plain": ["VBox(children=(HTML(value=''), <rerun_notebook.Viewer at 0x7f>))"]}}
    noise = {"output_type": "stream", "name": "stdout",
             "text": ["Starting asset server due to RERUN_NOTEBOOK_ASSET=serve-local\n",
                      "Loading assets into memory…\n", "Serving rerun notebook assets at http://localhost:41234\n",
                      "made by: make data\n"]}
    only_noise = {"output_type": "stream", "name": "stdout",
                  "text": ["Starting asset server due to RERUN_NOTEBOOK_ASSET=serve-local\n"]}
    picture = {"output_type": "display_data", "metadata": {},
               "data": {"image/png": "iVBOR", "text/plain": ["<Figure>"]}}
    nb = {"nbformat": 4, "nbformat_minor": 5,
          "metadata": {"kernelspec": {"name": "msr-tutorial"},
                       "widgets": {"application/vnd.jupyter.widget-state+json": {}}},
          "cells": [{"cell_type": "markdown", "id": "m", "metadata": {}, "outputs": [], "source": ["# title"]},
                    {"cell_type": "code", "id": "c", "metadata": {}, "execution_count": 3, "source": ["show(x)"],
                     "outputs": [noise, only_noise, view, picture]}]}
    assert len(problems(nb)) == 6  # the kernelspec too: it lacks the registered display name
    out = clean(nb)
    assert problems(out) == [] and clean(out) == out
    from msr_tutorial.nbclean import KERNELSPEC

    assert out["metadata"] == {"kernelspec": KERNELSPEC}
    assert out["cells"][0] == {"cell_type": "markdown", "id": "m", "metadata": {}, "source": ["# title"]}
    code = out["cells"][1]
    assert code["outputs"] == [{**noise, "text": ["made by: make data\n"]}, picture]
    assert code["source"] == ["show(x)"] and code["execution_count"] == 3
    assert dumps(out).endswith("}\n")


def test_every_notebook_names_the_kernel_make_lab_registers():
    """Else JupyterLab rewrites the kernelspec as the notebook opens: it opens "modified"."""
    from msr_tutorial import doctor
    from msr_tutorial.nbclean import KERNELSPEC

    assert doctor.KERNEL == KERNELSPEC["name"]
    assert f"'{KERNELSPEC['display_name']}'" in doctor.KERNEL_INSTALL
    import course

    assert (course.KERNEL, course.KERNEL_DISPLAY) == (KERNELSPEC["name"], KERNELSPEC["display_name"])
    nb = {"metadata": {"kernelspec": {"display_name": "msr-tutorial", "language": "python", "name": "msr-tutorial"}},
          "cells": []}
    assert any("kernelspec" in p for p in problems(nb))
    assert clean(nb)["metadata"]["kernelspec"] == KERNELSPEC and not problems(clean(nb))


MACHINE_PATH = re.compile(r"(?<![\w.])(/(?:home|root|work|tmp|Users|opt|private|var/folders)/|[A-Za-z]:\\\\Users\\\\)")
"""An absolute path that names one machine's layout (a home, a checkout, a temporary folder)."""


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_saved_outputs_carry_no_machine_specific_paths(path):
    """The committed outputs are a student's first view: "data/runs/...", never /root/msr/data/..."""
    for k, cell in enumerate(json.loads(path.read_text())["cells"]):
        for out in cell.get("outputs", []):
            texts = [out.get("text", "")] + [v for m, v in out.get("data", {}).items() if m.startswith("text/")]
            for text in texts:
                text = "".join(text) if isinstance(text, list) else text
                hit = MACHINE_PATH.search(text) or re.search(re.escape(str(ROOT)), text)
                assert not hit, f"{path.name} cell {k}: {text[max(0, hit.start() - 60):hit.end() + 60]!r}"


TABLE_ROW = re.compile(r"\S {2,}\S.*\S {2,}\S")
"""A printed line with two gaps of two or more spaces between its fields: a row of a table."""
TABLE_WIDTH = 100
"""JupyterLab wraps a wider output line at 1280 px, and a wrapped table no longer lines up."""


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_printed_tables_fit_100_characters(path):
    for k, cell in enumerate(json.loads(path.read_text())["cells"]):
        if "getsource" in "".join(cell["source"]):  # a listing of the core's code, at its own line length
            continue
        for out in cell.get("outputs", []):
            text = "".join(out.get("text", "")) + "".join(out.get("data", {}).get("text/plain", ""))
            wide = [line for line in text.splitlines() if len(line) > TABLE_WIDTH and TABLE_ROW.search(line)]
            assert not wide, f"{path.name} cell {k}: a table row of {len(wide[0])} characters: {wide[0][:80]!r}..."
