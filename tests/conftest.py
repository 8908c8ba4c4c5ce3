"""Shared fixtures of the unit tests. The test tiers (markers, which tests run beside which under
pytest-xdist) are in ../conftest.py, whose hooks see the notebooks too."""

import shutil

import pytest
from helpers import QUICK, cli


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
