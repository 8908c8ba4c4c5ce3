"""environment.txt installs from binary wheels on every platform and Python the course claims
(course.py's `PLATFORMS` x `PYTHONS`), and still does not where it says it does not (`UNSUPPORTED`).

Each target is resolved by uv (pinned in environment.txt) for that platform's markers, e.g. pywinpty
for Windows, the CUDA packages that PyPI's torch asks for on Linux, with `--only-binary :all:`: a
package without a wheel for the target fails the test, named. This asks the package index (PyPI,
or UV_DEFAULT_INDEX / UV_INDEX_URL); where none can be reached (a room without internet) the tests
are skipped, saying so. Eleven resolutions (the nine and the two unsupported): about 10 s here.
"""

import functools
import os
import re
import subprocess
import sys
import urllib.request
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

import course

ROOT = Path(__file__).resolve().parent.parent
TARGETS = [(key, f"{v[0]}.{v[1]}") for key in course.PLATFORMS for v in course._pythons()]
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("platforms")]


def _index() -> str:
    return os.environ.get("UV_DEFAULT_INDEX") or os.environ.get("UV_INDEX_URL") or "https://pypi.org/simple/"


@functools.cache
def _reachable(url: str) -> str | None:
    """None, or why the index cannot be reached."""
    try:
        with urllib.request.urlopen(url.rstrip("/") + "/uv/", timeout=10) as answer:
            answer.read(1)
        return None
    except OSError as e:
        return f"{type(e).__name__}: {e}"


def resolve(key: str, python: str, out: Path, offline: bool = False) -> subprocess.CompletedProcess:
    cmd, env = course.lock_command(Path(sys.executable), key, python, ROOT / "environment.txt", out)
    cmd += ["--offline"] if offline else []
    return subprocess.run([str(c) for c in cmd], env=env, capture_output=True, text=True, timeout=600)


def missing_wheel(stderr: str) -> str:
    """The package uv names as having no wheel for the target, or ''."""
    found = re.search(r"Because (?:only )?([A-Za-z0-9_.-]+)(?:\{[^}]*\})?[=<>!~]=?\S* has no wheels", stderr)
    return found.group(1) if found else ""


@functools.cache
def _resolve_all(folder: Path) -> dict:
    """{(key, python): (returncode, stderr, the pinned list)} for every target and unsupported one.
    First one per platform from the index (Python 3.11, side by side), then the others from uv's
    cache, which those filled (the index pages list every file, so another Python or platform
    needs no new request; 9 s instead of 50 s here); one that fails offline for want of something
    in the cache asks the index again."""
    folder.mkdir(parents=True, exist_ok=True)

    def one(target, offline):
        out = folder / f"{target[0]}-{target[1]}.txt"
        done = resolve(*target, out, offline=offline)
        if offline and done.returncode != 0 and not missing_wheel(done.stderr):
            done = resolve(*target, out)  # not in the cache: ask the index
        return target, (done.returncode, done.stderr, out.read_text() if out.is_file() else "")

    first = [(key, "3.11") for key in [*course.PLATFORMS, *course.UNSUPPORTED]]
    rest = [t for t in TARGETS if t not in first]
    with ThreadPoolExecutor(max_workers=len(first)) as pool:
        got = dict(pool.map(lambda t: one(t, False), first))
    with ThreadPoolExecutor(max_workers=len(rest)) as pool:
        got.update(pool.map(lambda t: one(t, True), rest))
    return got


@pytest.fixture
def resolutions(tmp_path_factory):
    """`_resolve_all`, once per test process (the tests of this module may be run apart)."""
    why = _reachable(_index())
    if why:
        pytest.skip(f"no package index reachable at {_index()} ({why}): the platforms are checked where one is")
    return _resolve_all(tmp_path_factory.getbasetemp() / "platform-locks")


@pytest.mark.parametrize("key, python", TARGETS, ids=[f"{k}-py{p}" for k, p in TARGETS])
def test_environment_resolves_from_wheels_on_each_supported_platform(resolutions, key, python):
    code, stderr, pinned = resolutions[(key, python)]
    if code != 0:
        name = missing_wheel(stderr)
        pytest.fail(f"{course.PLATFORMS[key]['name']}, Python {python}: "
                    + (f"{name} has no wheel there" if name else "does not resolve")
                    + f" (uv: {stderr.strip().splitlines()[-1] if stderr.strip() else code})")
    pins = dict(line.split("==") for line in pinned.splitlines() if "==" in line)
    ours = dict(line.split("#")[0].strip().split("==") for line in (ROOT / "environment.txt").read_text().splitlines()
                if "==" in line.split("#")[0])
    for name, version in ours.items():  # every pin kept as it is (gymnasium[box2d] is listed as gymnasium)
        assert pins.get(name.split("[")[0]) == version, (name, pins.get(name.split("[")[0]))
    if key == "windows-x86_64":
        assert "pywinpty" in pins  # a Windows-only dependency (Jupyter's terminals): the markers were honoured


@pytest.mark.parametrize("key", list(course.UNSUPPORTED))
def test_each_unsupported_platform_fails_on_the_package_it_names(resolutions, key):
    code, stderr, _ = resolutions[(key, "3.11")]
    name, package = course.UNSUPPORTED[key][0], course.UNSUPPORTED[key][4]
    assert code != 0, f"{name} resolves now: move it to course.PLATFORMS (and say so in README)"
    assert missing_wheel(stderr) == package, stderr


def test_missing_wheel_reads_uvs_message():
    message = ("  cause: Because box2d{python_full_version < '3.14'}==2.3.10 has no wheels with a matching "
               "platform tag (e.g., `manylinux_2_28_aarch64`) and gymnasium[box2d]>=1.4.0 depends on ...")
    assert missing_wheel(message) == "box2d"
    assert missing_wheel("Because torch==2.13.0 has no wheels with a matching platform tag") == "torch"
    assert missing_wheel("error: Failed to fetch") == ""
