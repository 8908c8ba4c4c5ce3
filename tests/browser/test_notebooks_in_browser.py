"""What a student sees: notebooks 02, 00 and 03 opened, run and used in a real browser (see conftest);
04a and 04b opened. Every notebook opened is checked to open unmodified, with no news toast.

Screenshots (tests/browser/screenshots/):
- `02_eta_before.png`, `02_eta_after.png`: the η explorer before and after one → key on its slider;
  asserted: the pictures differ, the slider's readout goes from 2 to 2.38.
- `02_sequence_before.png`, `02_sequence_after.png`: the reward-sequence explorer before and after
  four ← keys (η 2 → 1); asserted: the pictures differ, the readout is 1, and the title of the
  figure the picture is drawn from says η = 1 and another count of modified transitions.
- `02_playground_before.png`, `02_playground_after.png`: the η playground's plot before and after
  Train (quick mode: η = 2, 2 seeds, 200 episodes), `02_playground.png` the whole widget after;
  asserted: nothing trained before the press, the plot changes (the curves appear), the progress
  bar fills, the E_c table and the paired table appear, and the button is enabled again.
- `00_doctor.png`: notebook 00's first code cell, `doctor.report()` (notebook 00 runs once for it
  and the exercise); asserted: all of its checks passed (one line per data/ folder:
  their number follows doctor.DATA_FILES) in the browser's kernel.
- `00_exercise_solved.png`: exercise 00.1's check cell after the test typed an answer into the stub
  and ran both; asserted: before, "not written yet"; after, "✓ all … cases match" with the crash's x.
- `03_fig8.png`: notebook 03's saved Fig. 8 as it opens (with the saved paired table and verdict
  asserted shown); `03_viewer.png`: its inline viewer after its replay cells ran; asserted (through
  the viewer's state, see `test_03_saved_results_show_and_the_replay_plays`): the file's blueprint,
  one recording, at its agent's first frame, paused.
"""

from __future__ import annotations

import io
import json
import re
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from playwright.sync_api import Error as PlaywrightError

RUN_TIMEOUT_S = 150
PLAYGROUND_TIMEOUT_S = 90
"""The η playground's quick-mode training (4 agents × 200 episodes) takes seconds; the margin is for
a loaded machine."""
SHOTS = Path(__file__).parent / "screenshots"
ROOT = Path(__file__).resolve().parents[2]


def open_notebook(page, lab, name: str):
    """Open `name` in JupyterLab (a fresh workspace) and wait for its kernel; check what shows before
    anything runs."""
    page.goto(lab.url(f"lab/tree/{name}") + "&reset")
    page.locator(".jp-Notebook .jp-Cell").first.wait_for(timeout=60_000)
    idle = page.get_by_text("Python (msr-tutorial) | Idle")
    select = page.get_by_role("button", name="Select", exact=True)  # JupyterLab asks when it is slow
    wait_for(lambda: idle.is_visible() or select.is_visible(), "the kernel", timeout=90)
    if select.is_visible():
        select.click()
        idle.wait_for(timeout=90_000)
    text = page.locator(".jp-Notebook").inner_text()
    for stale in ("VBox(children=", "Viewer object at 0x", "Error displaying widget"):  # saved widget leftovers
        assert stale not in text, f"{name} shows {stale!r} before it runs"
    # Nothing nags as it opens: the notebook is not "modified" (JupyterLab marks the tab so when it
    # rewrites a kernelspec that differs from the registered kernel's, and asks "Save your work?" on
    # close), and no "get notified about Jupyter news?" toast covers the outputs (course.py's settings).
    time.sleep(2)  # the kernelspec is rewritten, if at all, a moment after the kernel starts
    assert page.locator(".lm-TabBar-tab.jp-mod-dirty").count() == 0, f"{name} opens modified"
    assert page.get_by_text("Jupyter news").count() == 0, "JupyterLab asks about its news"


def run_cells(page, name: str, sources):
    """Clear the saved outputs, then run only the code cells that contain each of `sources`, in that
    order (each selected, Ctrl+Enter, waited for); none may raise. The browser tests check what these
    cells show; that every cell runs is nbval's test (tests/run.py runs every notebook), so a Run All
    here would repeat it on a 2-core machine's busiest minutes."""
    page.get_by_role("menuitem", name="Edit", exact=True).click()
    page.get_by_role("menuitem", name="Clear Outputs of All Cells", exact=True).click()
    prompts = page.locator(".jp-CodeCell .jp-InputArea-prompt")
    wait_for(lambda: all(t.strip() == "[ ]:" for t in prompts.all_text_contents()), "the outputs to clear")
    for source in sources:
        cell = code_cell(page, source)
        prompt = cell.locator(".jp-InputArea-prompt")
        start_cell(page, cell, prompt, f"{name}: the cell with {source!r}")
        deadline = time.time() + RUN_TIMEOUT_S
        while not re.fullmatch(r"\[\d+\]:", text := prompt.inner_text().strip()):
            assert time.time() < deadline, (
                f"{name}: the cell with {source!r} did not finish in {RUN_TIMEOUT_S} s (its prompt: {text!r})")
            time.sleep(0.5)
        errors = cell.locator(".jp-OutputArea-output[data-mime-type='application/vnd.jupyter.stderr']")
        tracebacks = [t for t in errors.all_inner_texts() if "Traceback" in t]
        assert tracebacks == [], f"{name}: the cell with {source!r} raised: {tracebacks[0][:500]}"


def start_cell(page, cell, prompt, what: str, tries: int = 3, started_within_s: float = 15):
    """Select `cell` (a click on its prompt, checked: JupyterLab marks it active) and run it from the
    Run menu, which acts on the active cell wherever the keyboard's focus is.

    Each try waits first until the cell stands still on the page: an output above it that grows after
    its cell finished (notebook 00's viewer, 200 px at its opening, then 620) moves the cells below,
    and a click aimed before the move lands on another cell. That happened in CI twice: once the
    click selected another cell and Ctrl+Enter ran that one (the prompt stayed "[ ]:" for 150 s),
    once the cell was never selected. JupyterLab shows "[*]:" the moment it sends the cell, so a
    prompt still "[ ]:" after `started_within_s` is a run that was not asked for: tried again."""
    for _ in range(tries):
        stands_still(cell, what)
        prompt.click()
        try:
            wait_for(lambda: "jp-mod-active" in (cell.get_attribute("class") or ""), f"{what} to be selected",
                     timeout=10)
        except AssertionError:
            continue
        page.get_by_role("menuitem", name="Run", exact=True).click()
        # the item's name ends with its shortcut; not "Run Selected Cell and ..."
        page.get_by_role("menuitem", name=re.compile(r"^Run Selected Cells?(?![s ]*and)")).click()
        deadline = time.time() + started_within_s
        while time.time() < deadline:
            if prompt.inner_text().strip() != "[ ]:":
                return
            time.sleep(0.5)
    raise AssertionError(f"{what} did not start: {tries} tries to select it and run it from the Run menu")


def stands_still(locator, what: str, still_s: float = 1.5, timeout: float = 60):
    """Wait until `locator` (scrolled into view) keeps its place and size for `still_s`."""
    locator.scroll_into_view_if_needed()
    last, since, deadline = None, time.time(), time.time() + timeout
    while time.time() < deadline:
        box = locator.bounding_box()
        if box != last:
            last, since = box, time.time()
        elif time.time() - since >= still_s:
            return
        time.sleep(0.25)
    raise AssertionError(f"{what} kept moving on the page for {timeout} s")


def code_cell(page, source: str):
    """The code cell whose text contains `source`, scrolled into view."""
    cell = page.locator(".jp-CodeCell").filter(has_text=source)
    assert cell.count() == 1, f"{cell.count()} cells contain {source!r}"
    cell.scroll_into_view_if_needed()
    return cell


def pixels(locator, path) -> np.ndarray:
    locator.scroll_into_view_if_needed()
    png = locator.screenshot(path=str(path))
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)


def redrawn(plot, before: np.ndarray, path, what: str, at_least: float = 0.001, timeout: float = 60):
    """Wait until the plot's picture differs from `before` in more than `at_least` of its pixels (a
    widget redraws in about a second here, later on a loaded machine); the last look is saved. A
    look that catches the picture being replaced (not attached to the page) is a look that failed."""

    def differs():
        try:
            return changed(before, pixels(plot, path)) > at_least
        except PlaywrightError:
            return False

    wait_for(differs, what, timeout=timeout, every=1)


def changed(a: np.ndarray, b: np.ndarray) -> float:
    """Share of pixels that differ (pictures of different sizes differ everywhere)."""
    return 1.0 if a.shape != b.shape else float((np.abs(a - b).sum(axis=2) > 30).mean())


def shown_text(cell, *needles: str) -> bool:
    """Whether the cell, scrolled into view, shows any of `needles`. JupyterLab draws a windowed cell's
    output a moment after it comes into view, and later on a loaded machine (over 20 s once, with
    the outputs there in the end), so a caller polls this with a generous timeout. A look that
    cannot scroll the cell into view within 5 s (the notebook still laying out the outputs of Run
    All: seen once beside a loaded kernel) is a failed look, not an error."""
    try:
        cell.scroll_into_view_if_needed(timeout=5000)
        text = cell.inner_text(timeout=5000)
    except PlaywrightError:
        return False
    return any(n in text for n in needles)


def wait_for(predicate, what: str, timeout: float = 20.0, every: float = 0.5):
    deadline = time.time() + timeout
    while not (value := predicate()):
        assert time.time() < deadline, f"timed out waiting for {what}"
        time.sleep(every)
    return value


SEQUENCE_TITLES = ("import gc, matplotlib.figure as mf; print(*sorted({ax.get_title() for f in gc.get_objects() "
                   "if issubclass(type(f), mf.Figure) for ax in f.axes if 'transitions modified' in ax.get_title()}), "
                   "sep=chr(10))")
"""The titles of the reward-sequence plots in the kernel: a plot's title is drawn into its picture,
which the page cannot read, so the test asks the figure the picture was drawn from. (`type`, not
`isinstance`: isinstance reads `__class__` of every object in the kernel, and torch's deprecated
`torch.distributed.reduce_op` answers that with a FutureWarning on stderr.)"""


def run_new_cell(page, code: str) -> str:
    """Add a cell at the end (as a student would: select the last cell, B), run `code` in it, and
    return what it printed (stdout and stderr, every output of the cell once it has run: on a loaded
    machine a stream can arrive in parts, stderr's before stdout's)."""
    last = page.locator(".jp-Notebook .jp-Cell").last
    last.scroll_into_view_if_needed()
    last.locator(".jp-InputPrompt").click()
    page.keyboard.press("Escape")
    page.keyboard.press("b")
    page.keyboard.press("Enter")
    page.keyboard.insert_text(code)
    page.keyboard.press("Shift+Enter")
    cell = page.locator(".jp-Notebook .jp-CodeCell").filter(has_text=code[:30]).last
    prompt = cell.locator(".jp-InputPrompt")
    wait_for(lambda: re.fullmatch(r"\[\d+\]:", prompt.inner_text().strip()), "the new cell to run", timeout=60)
    return "\n".join(cell.locator(".jp-OutputArea-output").all_inner_texts())


def test_02_sliders_redraw_the_plots(page, lab):
    p = page.page
    open_notebook(p, lab, "02_arctan_eta_explorer.ipynb")
    # the cells of the three widgets and those they need (numpy, pyplot, the reward sequences)
    run_cells(p, "02", ["def rho_eq7(r_t, r_prev):", "draw_magnify(axes, eta=2.0)", "eta_explorer(eta=2.0)",
                        "sequences = {", "sequence_explorer(sequences, eta=2.0)", "eta_playground()"])

    cell = code_cell(p, "eta_explorer(eta=2.0)")
    readout = cell.locator(".widget-readout")
    plot = cell.locator(".widget-vbox .jp-OutputArea img")
    plot.scroll_into_view_if_needed()
    wait_for(lambda: readout.inner_text().strip() == "2", "the η readout", timeout=60)  # 3 significant digits
    before = pixels(plot, SHOTS / "02_eta_before.png")
    cell.locator(".noUi-handle").focus()
    p.keyboard.press("ArrowRight")
    wait_for(lambda: readout.inner_text().strip() == "2.38", "the η readout to move to 2.38", timeout=60)
    redrawn(plot, before, SHOTS / "02_eta_after.png", "the η explorer's plot to change")

    cell = code_cell(p, "sequence_explorer(sequences, eta=2.0)")
    readout = cell.locator(".widget-readout")
    plot = cell.locator(".widget-vbox .jp-OutputArea img")
    plot.scroll_into_view_if_needed()
    before = pixels(plot, SHOTS / "02_sequence_before.png")
    cell.locator(".noUi-handle").focus()
    for _ in range(4):  # 2**(1 - 4 * 0.25): η = 1
        p.keyboard.press("ArrowLeft")
    wait_for(lambda: readout.inner_text().strip() == "1", "the η readout to move to 1", timeout=60)
    redrawn(plot, before, SHOTS / "02_sequence_after.png", "the sequence explorer's plot to change")
    # its title changed with η, and so did its count (the static plot above keeps "maze, greedy η = 2")
    titles = run_new_cell(p, SEQUENCE_TITLES).splitlines()
    old = [t for t in titles if t.startswith("maze, greedy η = 2:")]
    new = [t for t in titles if t.startswith("maze, greedy η = 1:")]
    assert len(old) == 1 and len(new) == 1, titles
    count = re.compile(r"(\d+) of (\d+) transitions modified")
    (k_old, n_old), (k_new, n_new) = count.search(old[0]).groups(), count.search(new[0]).groups()
    assert n_old == n_new and k_old != k_new, (old, new)

    # the η playground: nothing trains until Train is pressed; then the curves and the tables appear
    cell = code_cell(p, "eta_playground()")
    box = cell.locator(".msr-eta-playground")
    plot = box.locator(".jp-OutputArea img")
    plot.wait_for(timeout=30_000)
    assert box.locator(".msr-playground-tables").count() == 0, "the playground trained before Train was pressed"
    before = pixels(plot, SHOTS / "02_playground_before.png")
    button = box.get_by_role("button", name="Train")
    button.click()
    tables = box.locator(".msr-playground-tables")
    tables.wait_for(timeout=PLAYGROUND_TIMEOUT_S * 1000)
    redrawn(plot, before, SHOTS / "02_playground_after.png", "the playground's plot to change", at_least=0.01)
    bar = box.locator(".progress-bar")
    wait_for(lambda: "width: 100%" in (bar.get_attribute("style") or ""), "the progress bar to fill", timeout=30)
    box.screenshot(path=str(SHOTS / "02_playground.png"))
    text = tables.inner_text()
    assert "E_c per setting" in text and "paired by seed" in text and "DQN + MSR (η=2)" in text, text
    assert "progress-bar-success" in (bar.get_attribute("class") or ""), bar.get_attribute("class")
    assert "agents × 200 episodes in" in box.inner_text()
    assert button.is_enabled()

    assert page.own_errors() == []


EXPOSE_VIEWERS = """
;(() => {
  const start = WebViewer.prototype.start;
  WebViewer.prototype.start = function (...args) {
    (window.__rerun_viewers ||= []).push(this);
    return start.apply(this, args);
  };
})();
"""
"""Appended to rerun_notebook's widget.js as the page loads it (the module's code is unchanged): every
viewer it starts is kept in `window.__rerun_viewers`, so the test can ask it what it shows."""

VIEWER_STATE = """async () => {
  const viewers = window.__rerun_viewers || [];
  if (!viewers.length) return {viewers: 0};
  const viewer = viewers[viewers.length - 1];  // the latest view (JupyterLab may draw an output anew)
  try {
    const state = await viewer.get_state();
    const blueprint = await viewer.get_blueprint();
    const plain = (x) => JSON.parse(JSON.stringify(x, (k, v) => typeof v === 'bigint' ? String(v) : v));
    return {viewers: viewers.length, state: plain(state), blueprint: plain(blueprint)};
  } catch (e) {
    return {viewers: viewers.length, error: String(e)};
  }
}"""


def expose_viewers(route):
    """Serve rerun_notebook's widget.js with EXPOSE_VIEWERS appended (for `page.route`)."""
    response = route.fetch()
    route.fulfill(response=response, body=response.text() + EXPOSE_VIEWERS)


def viewer_state(p, name: str):
    """After its cell ran: wait until the inline viewer of the cell `viewer = show(recording)` shows a
    recording, let it settle, save its picture and state (SHOTS/<name>_viewer.png, .json), and
    return (its state, its blueprint as JSON text)."""
    cell = code_cell(p, "viewer = show(recording)")
    assert "asset server" not in cell.inner_text() and "Serving rerun" not in cell.inner_text()
    cell.locator(".rerun_notebook canvas").wait_for(timeout=60_000)

    def shown():
        got = p.evaluate(VIEWER_STATE)
        views = got.get("state", {}).get("views", [])
        return got if views and got.get("state", {}).get("recordings") else None

    # up to 240 s: 120 s ran out once on a loaded machine
    wait_for(shown, "the viewer to show the recording", timeout=240, every=2)
    time.sleep(3)  # let it settle: a lost blueprint is replaced by the automatic one within frames
    got = p.evaluate(VIEWER_STATE)
    cell.locator(".rerun_notebook").screenshot(path=str(SHOTS / f"{name}_viewer.png"))
    (SHOTS / f"{name}_viewer_state.json").write_text(json.dumps(got, indent=1, ensure_ascii=False))
    return got["state"], json.dumps(got["blueprint"], ensure_ascii=False)


def shows_the_files_layout(state: dict, blueprint: str) -> list[str]:
    """The viewer shows the recording's own blueprint (`record.make_blueprint`: its two tabs and our
    view names, which rerun's automatic layout has not), as one recording; returns the views' names."""
    names = sorted(v.get("name") or "" for v in state["views"])
    assert "rollouts (timeline: frame)" in blueprint and "training (timeline: episode)" in blueprint, names
    assert {"reward: raw vs MSR", "Q(s, ·)", "episodic return (raw)", "hit rate"} <= set(names), names
    assert len(state["recordings"]) == 1, f"{len(state['recordings'])} recordings in the viewer's sources"
    return names


def at_start(recording: dict, path: Path) -> None:
    """The viewer opened the file `path` at the first frame of the shown agent's first greedy
    episode (`record.start_frame`), paused, as `record.FILE_VIEWER_ESM` asks it to; left alone it
    follows the file to its last frame."""
    from msr_tutorial.record import start_frame

    where, first = recording.get("current_time", {}), start_frame(path)
    assert first > 0  # the shown agent is not the file's first: frame 0 would show another's episode
    assert (recording.get("play_state"), where.get("timeline"), where.get("time")) == ("paused", "frame", str(first)), \
        (recording.get("play_state"), where, first)


SALTATION_X = ("def saltation_x(r_t, r_prev, sigma=1e-8): return ((r_t + sigma) - (r_prev + sigma)) "
               "/ min(abs(r_t + sigma), abs(r_prev + sigma)) + np.sign(r_t - r_prev)")
"""A right answer to exercise 00.1 on one line (the editor indents typed newlines)."""


def student_solves_an_exercise(p):
    """Exercise 00.1 as a student does it: the check says the stub is not written yet; replace the
    stub's text in the editor, Shift+Enter twice (the stub, then its check), and the check passes."""
    check_cell = code_cell(p, 'check("00.1", saltation_x)')
    wait_for(lambda: shown_text(check_cell, "✗"), "the check's output", timeout=90)
    assert "not written yet" in check_cell.inner_text(), check_cell.inner_text()
    cells = p.locator(".jp-CodeCell")
    k = [i for i, t in enumerate(cells.all_inner_texts()) if 'NotImplementedError("write saltation_x")' in t]
    assert len(k) == 1, k
    stub = cells.nth(k[0])  # by position: its text is about to change
    stub.scroll_into_view_if_needed()
    stub.locator(".cm-content").click()
    p.keyboard.press("Control+a")
    p.keyboard.insert_text(SALTATION_X)
    p.keyboard.press("Shift+Enter")  # runs the answer, selects the check cell
    p.keyboard.press("Shift+Enter")  # runs the check
    wait_for(lambda: "✓ all" in check_cell.inner_text(), "the check of exercise 00.1 to pass", timeout=60)
    assert "The crash has x = -15.56" in check_cell.inner_text(), check_cell.inner_text()
    check_cell.screenshot(path=str(SHOTS / "00_exercise_solved.png"))


def test_00_doctor_and_an_exercise(page, lab):
    """Notebook 00 in the browser (the cells of the two checks, `run_cells`): its first cell, the doctor,
    passes every check, and a student solves exercise 00.1 in the editor. Its inline viewer is not
    loaded here: the same `show` plays 03's recording in JupyterLab (the larger file, 5.3 MB through
    the widget's state, against 00's 0.5 MB) and 00's own on the course's website
    (test_site_in_browser.py); each load compiles the viewer's 67 MB of wasm on this 2-core machine."""
    p = page.page
    open_notebook(p, lab, "00_start_here.ipynb")
    run_cells(p, "00", ["report();", "from msr_tutorial.exercises import check",
                        'raise NotImplementedError("write saltation_x")', 'check("00.1", saltation_x)'])
    doctor = code_cell(p, "report();")  # the pre-flight checklist, the notebook's first code cell
    wait_for(lambda: shown_text(doctor, "checks passed", "FAIL"), "the doctor's output", timeout=90)
    from msr_tutorial import doctor as checklist

    total = 4 + len(checklist.DATA_FILES) + 3  # python, platform, packages, kernel; data/; assets, widgets, repro
    assert f"all {total} checks passed" in doctor.inner_text(), doctor.inner_text()[-800:]
    doctor.screenshot(path=str(SHOTS / "00_doctor.png"), timeout=60_000)
    student_solves_an_exercise(p)
    assert page.own_errors() == []


@pytest.fixture(autouse=True)
def _timing(request):
    start = time.time()
    yield
    print(f"{request.node.name}: {time.time() - start:.0f} s")


def test_03_saved_results_show_and_the_replay_plays(page, lab):
    """Notebook 03 as a student opens it: before anything runs, the saved Fig. 8, the paired table and
    the verdict show; then its replay cells run (`run_cells`) and the inline viewer shows
    data/recordings/lunar_dqn_msr.rrd in the layout saved with it, as one recording, at the shown
    agent's first frame, paused.

    How the viewer's assertion tells the file's layout from rerun's own: the test asks the viewer
    itself, through rerun's web viewer API (`WebViewer.get_state`, `get_blueprint`: "the blueprint
    of what is on screen"), which views and containers it shows. The file's blueprint has two tabs
    named "rollouts (timeline: frame)" and "training (timeline: episode)" and views with our
    names ("reward: raw vs MSR", "Q(s, ·)", ...); rerun's automatic layout, which a lost blueprint
    falls back to, has no such names (one unnamed grid container; views named after entity paths,
    "…/charts/hit_rate") and a view per entity group.
    Fails (on notebook 00, where this test was until 2026-12-23) on the `show` of 2026-12-14 (the file
    sent as a message once the kernel heard "ready", the size set after the widget's opening) in 7 of 13
    runs on a loaded machine: the page had lost every change and message after the widget's opening (the
    viewer at its minimum size, 200 px, on rerun's welcome page, no file); see `record.show`. The `show`
    before it (re-logging the file through a recording stream with `log_file_from_path`) failed this
    test in both runs tried: once on the blueprint (the automatic grid, 10 views named after entity
    paths, no tab names), once, when that load won the race for the blueprint, on the second, empty
    recording in the viewer's sources.
    """
    p = page.page
    p.route("**/widget.js", expose_viewers)
    open_notebook(p, lab, "03_lunar_lander.ipynb")
    fig8 = code_cell(p, 'ax.set_title("Fig. 8: DQN, DQN + MSR')
    fig8.locator(".jp-OutputArea img").wait_for(timeout=90_000)
    fig8.screenshot(path=str(SHOTS / "03_fig8.png"))
    table = code_cell(p, "stats = paired(tables")
    wait_for(lambda: shown_text(table, "mean return, episodes 4001–5000"), "the saved paired table", timeout=90)
    assert "η = 10" in table.inner_text(), table.inner_text()[:500]
    verdict = p.locator(".jp-MarkdownCell").filter(has_text="Verdict: η = 5 and η = 1 on 10 seeds")
    wait_for(lambda: verdict.count() == 1, "the verdict's cell")
    wait_for(lambda: shown_text(verdict, "no significant difference"), "the verdict's text", timeout=90)

    run_cells(p, "03", ['STUDY = data_path("lunar_study")', 'recording = data_path("recordings", "lunar_dqn_msr.rrd")',
                        "viewer = show(recording)"])
    state, blueprint = viewer_state(p, "03")
    shows_the_files_layout(state, blueprint)
    at_start(state["recordings"][0], ROOT / "data" / "recordings" / "lunar_dqn_msr.rrd")
    assert page.own_errors() == []


def test_the_uav_notebooks_open_without_a_nag(page, lab):
    """04a, then 04b in the same page, as they open (`open_notebook`'s checks: not modified, no news
    toast, no saved widget leftovers); 00, 02 and 03 are opened by the tests above."""
    for name in ("04a_uav_task_and_learners.ipynb", "04b_uav_table1.ipynb"):
        open_notebook(page.page, lab, name)
    assert page.own_errors() == []
