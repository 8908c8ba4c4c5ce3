"""Shared fixtures and the test tiers.

Markers (registered here, set on the tests that need them; notebooks are marked when collected):
- `slow`: a test of over ~10 s on the course machine (a real study, a real viewer, a whole table);
- `browser`: drives Chromium (skipped, saying why, where none is installed);
- `ray`: starts a local Ray cluster;
- `notebook`: a notebook cell under nbval.

`make check` runs the fast tier (`-m "not slow and not browser and not ray and not notebook"`),
`make test` everything, on every core (pytest-xdist, `--dist loadgroup`). Tests that must not run
beside each other share an `xdist_group` and so a worker: each notebook's cells (one kernel, in
order), the tests that start Ray, the browser tests, those that bind the viewer's default ports,
and the files of `WHOLE_FILES`.
"""

import shutil

import pytest
from helpers import QUICK, cli

WHOLE_FILES = {"test_reference.py": "its module fixture trains every case again in a subprocess",
               "test_record.py": "its module fixtures record three runs"}
"""Test files whose module-scoped fixtures are costly: one worker runs each whole (a fixture of a
module runs once in every worker that runs one of its tests)."""

TIERS = {"slow": "takes over ~10 s here (a real study, a viewer, a whole table)",
         "browser": "drives Chromium", "ray": "starts a local Ray cluster", "notebook": "a notebook cell under nbval"}


def pytest_configure(config):
    for name, text in TIERS.items():
        config.addinivalue_line("markers", f"{name}: {text}")


@pytest.hookimpl(tryfirst=True)  # before pytest-xdist reads the groups
def pytest_collection_modifyitems(config, items):
    for item in items:
        if str(item.fspath).endswith(".ipynb"):
            item.add_marker(pytest.mark.notebook)
            item.add_marker(pytest.mark.xdist_group(f"notebook {item.fspath.basename}"))
            continue
        if item.get_closest_marker("ray"):
            item.add_marker(pytest.mark.xdist_group("ray"))
        if "browser" in item.path.parts:  # one JupyterLab and one Chromium for all of them
            item.add_marker(pytest.mark.browser)
            item.add_marker(pytest.mark.xdist_group("browser"))
        if item.path.name in WHOLE_FILES:
            item.add_marker(pytest.mark.xdist_group(f"file {item.path.name}"))


@pytest.fixture(scope="session")
def finished_run(tmp_path_factory):
    """A finished tiny run (seeds 0-1, `helpers.QUICK`), trained once per session: read it, never
    change it (`done_run` gives a copy to change)."""
    out = tmp_path_factory.mktemp("finished") / "run"
    capsys = _Quiet()
    assert cli(["train", "--seeds", "0-1", *QUICK, "--out", out], capsys)[0] == 0
    return out


@pytest.fixture
def done_run(finished_run, tmp_path):
    """A copy of `finished_run` in this test's tmp_path, to damage, resume or lock."""
    out = tmp_path / "run"
    shutil.copytree(finished_run, out)
    return out


class _Quiet:
    """Stands in for capsys where a session fixture runs the command line (capsys is per test)."""

    def readouterr(self):
        return "", ""
