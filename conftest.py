"""The test tiers, for the unit tests and the notebooks alike (this file is at the root so that its
hooks see both `tests/` and `notebooks/`; the unit tests' fixtures are in tests/conftest.py).

Markers: `slow` (over ~10 s on the course machine), `browser` (drives Chromium), `ray` (starts a
local Ray cluster), `notebook` (a notebook cell under nbval). `make check` runs the fast tier
(`-m "not slow and not browser and not ray and not notebook"`), `make test` everything on every core
(pytest-xdist, `--dist loadgroup`, for tests/; the notebooks run in one process after them, since
a worker whose queue runs dry tears a notebook's kernel down between cells): tests that must not
run beside each other share an `xdist_group` (the Ray tests: `--address auto` would find another
test's cluster; the browser tests; those that bind the viewer's default ports; the files of
`WHOLE_FILES`), and each notebook's cells have one too, for whoever runs them under xdist.
"""

import pytest

collect_ignore_glob = ["notebooks/solutions/*.ipynb"]
"""The solutions notebooks are written from `msr_tutorial/exercises/` (`make exercises`), and every
solution already runs against its check in tests/test_exercises.py: nbval does not run them again
(a test checks that the committed ones hold exactly today's solutions)."""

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
        if "browser" in item.path.parts:  # one JupyterLab and one Chromium for all of them; the site's own
            item.add_marker(pytest.mark.browser)
            group = "site" if item.path.name == "test_site_in_browser.py" else "browser"
            item.add_marker(pytest.mark.xdist_group(group))
        if item.path.name in WHOLE_FILES:
            item.add_marker(pytest.mark.xdist_group(f"file {item.path.name}"))
