"""Saved notebooks carry no widget state or live-only outputs (`make strip-notebooks` removes them)."""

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
