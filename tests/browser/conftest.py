"""A real browser against a real JupyterLab: Debian's Chromium driven by Playwright for Python.

`lab` starts JupyterLab on 127.0.0.1 the way `make lab` does (from a copy of notebooks/, so that
running them changes no committed file), with the kernel in quick mode (`MSR_QUICK=1`) and rerun's
viewer assets served locally. `page` is a fresh page in which every request to anywhere but this
machine is aborted and remembered; a test fails if its page made one. Screenshots go to
tests/browser/screenshots/ (not committed).
"""

from __future__ import annotations

import os
import secrets
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SHOTS = Path(__file__).parent / "screenshots"
CHROMIUM = os.environ.get("MSR_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
"""The browser: MSR_CHROMIUM (a Chromium or Chrome elsewhere, e.g. on macOS or Windows), else chromium on
PATH, else Debian's."""
CHROMIUM_ARGS = ["--use-gl=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist"]
LOCAL_HOSTS = {"127.0.0.1", "localhost", "[::1]"}
NOT_NEEDED = {
    "https://api.github.com/repos/rerun-io/rerun/releases/latest":
        "rerun's notebook viewer asks for rerun's latest release (an update hint); rerun_notebook 0.41 has no "
        "option against it, and blocked, the viewer works the same",
}
"""Requests to other machines that a page makes but does not need: aborted like the others, reported,
not failed on. Any other is a failure."""

if not Path(CHROMIUM).exists():  # .ci/run installs it; elsewhere: apt-get install chromium
    if os.environ.get("CI"):
        raise RuntimeError(f"no Chromium at {CHROMIUM}: .ci/run should have installed it (apt-get install chromium)")
    pytest.skip(f"no Chromium at {CHROMIUM}: apt-get install chromium (or MSR_CHROMIUM=the browser's path)",
                allow_module_level=True)
from playwright import sync_api  # noqa: E402  (environment.txt pins it)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Lab:
    """A running JupyterLab: `url(path)` is a page of it with the token."""

    def __init__(self, root: Path, port: int, token: str):
        self.root, self.port, self.token = root, port, token

    def url(self, path: str) -> str:
        return f"http://127.0.0.1:{self.port}/{path}?token={self.token}"


@pytest.fixture(scope="session")
def lab(tmp_path_factory):
    root = tmp_path_factory.mktemp("lab")
    notebooks = root / "notebooks"
    shutil.copytree(ROOT / "notebooks", notebooks, ignore=shutil.ignore_patterns(".ipynb_checkpoints"))
    port, token = _free_port(), secrets.token_hex(16)
    news = root / "settings" / "@jupyterlab" / "apputils-extension" / "notification.jupyterlab-settings"
    news.parent.mkdir(parents=True)
    news.write_text('{"fetchNews": "false"}')  # no "get notified about Jupyter news?" toast over the cells
    env = {**os.environ, "MSR_QUICK": "1", "RERUN_NOTEBOOK_ASSET": "serve-local",
           "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])),
           "JUPYTERLAB_SETTINGS_DIR": str(root / "settings"), "JUPYTERLAB_WORKSPACES_DIR": str(root / "workspaces"),
           "JUPYTER_RUNTIME_DIR": str(root / "runtime")}
    cmd = [str(Path(sys.executable).with_name("jupyter")), "lab", "--no-browser", "--ServerApp.ip=127.0.0.1",
           f"--port={port}", f"--ServerApp.token={token}", "--ServerApp.port_retries=0",
           "--LabApp.news_url=None", "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate"]
    if os.geteuid() == 0:  # as `make lab` does where make runs as root
        cmd.append("--allow-root")
    log = open(root / "lab.log", "w")
    proc = subprocess.Popen(cmd, cwd=notebooks, env=env, stdout=log, stderr=subprocess.STDOUT)
    lab = Lab(notebooks, port, token)
    deadline = time.time() + 90
    while True:
        try:
            urllib.request.urlopen(lab.url("api/status"), timeout=5)
            break
        except OSError:
            if proc.poll() is not None or time.time() > deadline:
                proc.kill()
                pytest.fail(f"JupyterLab did not start: {(root / 'lab.log').read_text()[-2000:]}")
            time.sleep(0.5)
    yield lab
    proc.terminate()
    try:
        proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
    log.close()


@pytest.fixture(scope="session")
def browser():
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield browser
        browser.close()


class Page:
    """A Playwright page plus what it did: `outside` (aborted requests to other machines), `errors`
    (console errors and uncaught exceptions)."""

    def __init__(self, page):
        self.page, self.outside, self.errors = page, [], []

    def own_errors(self) -> list[str]:
        """Console errors, less the failures of the aborted requests to other machines (those are
        listed and judged by themselves)."""
        blocked = ("net::ERR_FAILED", "TypeError: Failed to fetch") if self.outside else ()
        return [e for e in self.errors if not any(b in e for b in blocked)]


@pytest.fixture
def page(browser, request):
    context = browser.new_context(viewport={"width": 1400, "height": 1000})
    # 120 s for every action, not Playwright's 30: on a loaded 2-core machine (TEST_JOBS=3 once) a click's
    # wait for the page and a screenshot's wait for its fonts took longer than 30 s
    context.set_default_timeout(120_000)
    watched = Page(context.new_page())

    def route(r):
        host = r.request.url.split("/")[2].rsplit(":", 1)[0] if "://" in r.request.url else ""
        if r.request.url.startswith(("data:", "blob:")) or host in LOCAL_HOSTS:
            r.fallback()
        else:
            watched.outside.append(r.request.url)
            r.abort()

    watched.page.route("**/*", route)
    watched.page.on("console", lambda m: m.type == "error" and watched.errors.append(f"console: {m.text}"))
    watched.page.on("pageerror", lambda e: watched.errors.append(f"uncaught: {e}"))
    SHOTS.mkdir(exist_ok=True)
    yield watched
    watched.page.screenshot(path=str(SHOTS / f"last_{request.node.name}.png"))  # how the page ended
    context.close()
    for url in sorted(set(watched.outside) & set(NOT_NEEDED)):
        print(f"blocked, not needed: {url} ({NOT_NEEDED[url]})")
    needed = sorted(set(watched.outside) - set(NOT_NEEDED))
    assert needed == [], f"the page needed other machines: {needed}"
