"""The website's builder (docs/build.py) and its Sphinx extension (docs/_ext/msr_site.py), without
Sphinx: the staged pages and links, the one-line refusals, and that every cell of a lesson that needs a
kernel gets what stands in for it on the page. The built site in a browser: tests/browser/test_site_in_browser.py."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from msr_tutorial.widgets import ETA_SLIDER, eta_text, eta_values

ROOT = Path(__file__).resolve().parents[1]


def _load(path: Path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


build = _load(ROOT / "docs" / "build.py")
msr_site = _load(ROOT / "docs" / "_ext" / "msr_site.py")


def test_links_to_notebooks_become_links_between_pages():
    text = ("see [`05`](notebooks/05_what_holds.ipynb), [solutions](notebooks/solutions) and "
            "[`WORKSHOP.md`](WORKSHOP.md); [Ray](https://docs.ray.io) stays")
    assert build.site_links(text) == ("see [`05`](05_what_holds.ipynb), [solutions](solutions/index.md) and "
                                      "[`WORKSHOP.md`](workshop.md); [Ray](https://docs.ray.io) stays")


def test_readme_section_is_one_section_as_a_page():
    readme = "# title\n\n## A\n\ntext a\n\n### A.1\n\nmore\n\n## B\n\ntext b\n"
    assert build.readme_section(readme, "## A") == "# A\n\ntext a\n\n### A.1\n\nmore\n"
    assert build.readme_section(readme, "## B") == "# B\n\ntext b\n"
    with pytest.raises(build.SiteError, match=r"README.md has no line '## C'"):
        build.readme_section(readme, "## C")


def test_saved_output_html_refuses_in_one_line(tmp_path):
    nb = tmp_path / "x.ipynb"
    cell = {"cell_type": "code", "source": ["table = make()"], "outputs": [], "metadata": {}, "execution_count": None}
    nb.write_text(json.dumps({"cells": [cell]}))
    with pytest.raises(build.SiteError, match="0 code cells contain 'nothing'"):
        build.saved_output_html(nb, "nothing")
    with pytest.raises(build.SiteError, match="has no saved table: re-execute the notebook"):
        build.saved_output_html(nb, "make()")
    cell["outputs"] = [{"output_type": "execute_result", "data": {"text/html": ["<table>", "</table>"]}}]
    nb.write_text(json.dumps({"cells": [cell]}))
    assert build.saved_output_html(nb, "make()") == "<table></table>"


def test_stage_writes_every_page_from_the_committed_files(tmp_path):
    dest = build.stage(tmp_path / "src")
    lessons = sorted(p.name for p in (ROOT / "notebooks").glob("[0-9]*.ipynb"))
    assert sorted(p.name for p in dest.glob("[0-9]*.ipynb")) == lessons
    for nb in lessons:
        assert (dest / nb).read_bytes() == (ROOT / "notebooks" / nb).read_bytes()
        assert (dest / "solutions" / nb.replace(".ipynb", "_solutions.ipynb")).is_file()
    index = (dest / "index.md").read_text(encoding="utf-8")
    for page in ("workshop", "data", "solutions/index", *[nb[:-6] for nb in lessons]):
        assert (dest / f"{page}.md").is_file() or (dest / f"{page}.ipynb").is_file(), page
        assert page in index or page.startswith("solutions/") is False and page in index, page
    verdict = (dest / "_verdict.html").read_text(encoding="utf-8")
    assert "<table" in verdict and "replicated" in verdict
    for part in ("_findings.md", "_notebooks.md", "_quickstart.md", "data.md", "workshop.md"):
        text = (dest / part).read_text(encoding="utf-8")
        assert "](notebooks/" not in text and "](WORKSHOP.md)" not in text, part
    assert (dest / "data.md").read_text(encoding="utf-8").startswith("# How `data/` was made\n")
    assert not (dest / "build.py").exists()


def _lesson_code_cells():
    for nb in sorted((ROOT / "notebooks").glob("[0-9]*.ipynb")):
        for cell in json.loads(nb.read_text(encoding="utf-8"))["cells"]:
            if cell["cell_type"] == "code":
                yield nb.name, "".join(cell["source"]), cell.get("outputs", [])


def test_every_cell_that_needs_a_kernel_has_a_stand_in_on_its_page():
    """A lesson's cell whose output nbval ignores (`# NBVAL_IGNORE_OUTPUT`: widgets and viewers, whose
    output names a kernel's widget) and that is saved without one needs a kernel: a recording's viewer
    (the page plays it) or a widget (the page says so, and what stands in for it). A new widget cell
    without an entry in msr_site.WIDGETS fails here."""
    covered, viewers = set(), 0
    for name, source, outputs in _lesson_code_cells():
        if outputs or not source.startswith("# NBVAL_IGNORE_OUTPUT"):
            continue
        calls = msr_site.widget_calls(source)
        viewer = bool(msr_site.VIEWER_CALL.search(source))
        assert calls or viewer, f"{name}: a cell with no saved output that the site does not stand in for: {source!r}"
        covered.update(calls)
        viewers += viewer
    assert covered == set(msr_site.WIDGETS)  # no stale entry either
    assert viewers == len([s for _, s, _ in _lesson_code_cells() if msr_site.VIEWER_CALL.search(s)]) >= 4


def test_each_viewer_cell_names_its_recording_before_it():
    for nb in sorted((ROOT / "notebooks").glob("[0-9]*.ipynb")):
        names = []
        for cell in json.loads(nb.read_text(encoding="utf-8"))["cells"]:
            source = "".join(cell["source"])
            if cell["cell_type"] != "code":
                continue
            names += msr_site.RECORDING_NAME.findall(source)
            if msr_site.VIEWER_CALL.search(source):
                assert names and (ROOT / "data" / "recordings" / names[-1]).is_file(), (nb.name, names)


def test_static_slider_has_the_widgets_steps():
    """The site's η slider steps through exactly the values of the notebook's FloatLogSlider
    (`ETA_SLIDER`), and reads them as the widget does: 2, then 2.38 one step up."""
    values = eta_values()
    s = ETA_SLIDER
    assert len(values) == round((s["max"] - s["min"]) / s["step"]) + 1 == 25
    assert values[0] == s["base"] ** s["min"] and values[-1] == s["base"] ** s["max"]
    k = values.index(2.0)
    assert eta_text(values[k + 1]) == "2.38" and eta_text(values[k - 1]) == "1.68"
    assert all(b > a for a, b in zip(values, values[1:]))


def test_nbval_markers_are_dropped_from_the_shown_code():
    from docutils import nodes

    cell = nodes.container(nb_element="cell_code")
    source = nodes.container(nb_element="cell_code_source")
    source += nodes.literal_block("", "# NBVAL_CHECK_OUTPUT\nprint(1)")
    cell += source
    msr_site.drop_nbval_lines(cell)
    assert msr_site.cell_source(cell) == "print(1)"
