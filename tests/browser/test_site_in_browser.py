"""The course's website in a real browser: `docs/build.py` builds it from the committed notebooks
into a temporary folder (the whole site, as `make site` does: about 40 s here), a plain static
server serves it on 127.0.0.1, and Chromium opens every page with every request to another machine
aborted and failed on (conftest's `page`).

Screenshots (tests/browser/screenshots/): `site_index.png` (the landing page), `site_02.png`
(lesson 02 around its static η slider), `site_00_viewer.png` (lesson 00's recording playing in the
page, rerun's web viewer served by the site).
"""

from __future__ import annotations

import functools
import http.server
import json
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from test_notebooks_in_browser import VIEWER_STATE, at_start, expose_viewers, shows_the_files_layout, wait_for

ROOT = Path(__file__).resolve().parents[2]
SHOTS = Path(__file__).parent / "screenshots"


VIEWERS = {"00_start_here.html", "01_maze_msr_idea.html", "03_lunar_lander.html", "04b_uav_table1.html"}
"""The lessons that show a recording (`show(recording)`)."""


class Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


class Server(http.server.ThreadingHTTPServer):
    def handle_error(self, request, client_address):
        if not isinstance(sys.exc_info()[1], ConnectionError):  # a page left before a picture came: fine
            super().handle_error(request, client_address)


@pytest.fixture(scope="session")
def site(tmp_path_factory):
    """The built site, served on 127.0.0.1: (its folder, its address). Session-scoped, so that it is
    built once per worker whatever the scheduling (it was built twice in a run while the xdist group
    "site" was not in effect: tests/test_tiers.py)."""
    out = tmp_path_factory.mktemp("site") / "site"
    build = subprocess.run([sys.executable, str(ROOT / "docs" / "build.py"), "--out", str(out)], cwd=ROOT,
                           capture_output=True, text=True, timeout=600)
    assert build.returncode == 0, f"docs/build.py failed:\n{build.stdout[-3000:]}\n{build.stderr[-3000:]}"
    print(build.stdout.strip().splitlines()[-1])
    server = Server(("127.0.0.1", 0), functools.partial(Quiet, directory=str(out)))
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield out, f"http://127.0.0.1:{server.server_address[1]}/"
    server.shutdown()


def pages(out: Path) -> list[str]:
    return sorted(str(p.relative_to(out)) for p in out.rglob("*.html") if "_static" not in p.parts)


IMAGES_LOADED = """() => [...document.images].filter((img) => !(img.complete && img.naturalWidth > 0))
  .map((img) => img.getAttribute('src'))"""
MATH = """() => ({formulas: document.querySelectorAll('.math').length,
  typeset: document.querySelectorAll('mjx-container').length,
  errors: document.querySelectorAll('mjx-merror').length})"""


def test_every_page_opens_with_its_images_and_math(site, page):
    """Every page: loads with no console error and no request to another machine, every image
    shown, every formula typeset by the site's own MathJax (no merror); the pages expected are all
    there (the seven lessons, their solutions, the workshop guide, how data/ was made); each lesson
    with a recording has its viewer's place."""
    out, url = site
    names = pages(out)
    lessons = sorted(p.stem for p in (ROOT / "notebooks").glob("[0-9]*.ipynb"))
    expected = {"index.html", "workshop.html", "data.html", "solutions/index.html",
                *(f"{n}.html" for n in lessons), *(f"solutions/{n}_solutions.html" for n in lessons)}
    assert expected <= set(names), sorted(expected - set(names))
    p = page.page
    # the viewers stay still here (an empty stand-in for their module): each would compile the 67 MB wasm
    # and draw on the CPU while the test reads its page; test_the_recording_plays_in_the_page plays one
    p.route("**/file_viewer.js", lambda route: route.fulfill(
        body="export default { render() {} };", content_type="text/javascript"))
    with_math = []
    for name in names:
        p.goto(url + name, wait_until="load")
        broken = p.evaluate(IMAGES_LOADED)
        assert broken == [], f"{name}: images that did not load: {broken}"
        if p.evaluate(MATH)["formulas"]:
            with_math.append(name)
            wait_for(lambda: p.evaluate(MATH)["typeset"] >= p.evaluate(MATH)["formulas"], f"MathJax on {name}",
                     timeout=30)
            assert p.evaluate(MATH)["errors"] == 0, (name, p.evaluate(MATH))
        if name == "index.html":
            assert "preregistered confirmation" in p.inner_text("main")
            table = p.locator("main table").filter(has_text="replicated")
            assert table.count() >= 1, "the landing page's verdict table"
            p.screenshot(path=str(SHOTS / "site_index.png"))
        if name in VIEWERS:
            assert p.locator(".msr-viewer").count() == 1, name
        if name.startswith("0") and not name.startswith("solutions/"):  # a lesson: its download link
            link = p.locator("a[href$='.ipynb']").first
            assert link.get_attribute("href").endswith(f"_sources/{name[:-5]}.ipynb"), link.get_attribute("href")
    assert {"00_start_here.html", "02_arctan_eta_explorer.html"} <= set(with_math), with_math  # eq. 8-13
    assert page.own_errors() == []


def test_the_downloads_are_the_committed_notebooks(site):
    out, _ = site
    for nb in (ROOT / "notebooks").glob("[0-9]*.ipynb"):
        assert (out / "_sources" / nb.name).read_bytes() == nb.read_bytes(), nb.name


def test_search_finds_saltation(site, page):
    """Sphinx's own search (an index in the site, no server): "saltation" finds the lessons."""
    _, url = site
    p = page.page
    p.goto(url + "search.html?q=saltation", wait_until="load")
    results = p.locator("#search-results li")
    wait_for(lambda: results.count() > 0, "search results for 'saltation'", timeout=30)
    found = " ".join(results.all_inner_texts())
    assert "00 · " in found or "Start here" in found or "01" in found, found[:500]
    assert page.own_errors() == []


def test_the_static_eta_slider_moves(site, page):
    """Lesson 02's η explorer needs a kernel; the page says so and gives a slider over the
    pictures of each of its steps: moving it changes the picture and the readout."""
    _, url = site
    p = page.page
    p.goto(url + "02_arctan_eta_explorer.html", wait_until="load")
    assert p.locator(".msr-widget-note").count() == 4  # η explorer, sequences, curve selector, playground
    slider = p.locator(".msr-static-slider")
    img = slider.locator("img")
    before = img.get_attribute("src")
    assert slider.locator("output").inner_text() == "2"
    slider.locator("input").focus()
    p.keyboard.press("ArrowRight")
    assert slider.locator("output").inner_text() == "2.38"
    assert img.get_attribute("src") != before
    wait_for(lambda: p.evaluate("(el) => el.complete && el.naturalWidth > 0", img.element_handle()), "the new frame")
    slider.scroll_into_view_if_needed()
    p.screenshot(path=str(SHOTS / "site_02.png"))
    assert page.own_errors() == []


def test_the_recording_plays_in_the_page(site, page):
    """Lesson 00's recording in rerun's web viewer, loaded from the site itself (the wasm gzipped and
    unpacked in the page; this file's only browser test: JupyterLab's viewer test plays 03's): the
    file's own layout (its tab names and its five views), one recording, at the
    shown agent's first greedy frame, paused; no outside request (the update check is answered in
    the page)."""
    _, url = site
    p = page.page
    p.route("**/widget.js", expose_viewers)
    p.goto(url + "00_start_here.html", wait_until="load")
    viewer = p.locator(".msr-viewer")
    assert viewer.count() == 1
    viewer.locator("canvas").wait_for(timeout=120_000)

    def shown():
        got = p.evaluate(VIEWER_STATE)
        state = got.get("state", {})
        return got if state.get("views") and state.get("recordings") else None

    wait_for(shown, "the viewer to show the recording", timeout=240, every=2)
    got = wait_for(lambda: (g := shown()) and g["state"]["recordings"][0].get("play_state") == "paused" and g,
                   "the viewer to pause at the start", timeout=90, every=2)
    state, blueprint = got["state"], json.dumps(got["blueprint"], ensure_ascii=False)
    names = shows_the_files_layout(state, blueprint)
    assert len(state["views"]) == 5, names
    at_start(state["recordings"][0], ROOT / "data" / "recordings" / "maze_dqn_msr.rrd")
    viewer.scroll_into_view_if_needed()
    viewer.screenshot(path=str(SHOTS / "site_00_viewer.png"))
    assert page.outside == []  # not even the update check left the page
    assert page.own_errors() == []
