"""course.py, the launcher that needs only Python: its paths, version range, staleness rule and
one-line refusals (building a real .venv is what `python3 course.py test` itself does in CI)."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import course

ROOT = Path(__file__).resolve().parents[1]


def test_the_venv_interpreter_is_where_each_system_puts_it():
    assert course.venv_python(Path("v"), windows=True) == Path("v") / "Scripts" / "python.exe"
    assert course.venv_python(Path("v"), windows=False) == Path("v") / "bin" / "python"


def test_the_supported_pythons_pass_and_doctor_agrees():
    from msr_tutorial import doctor

    course.check_python(course.PYTHONS[0])
    course.check_python(course.PYTHONS[1])
    assert course.PYTHONS == doctor.PYTHONS and course.supported() == "Python 3.11 to 3.13"


@pytest.mark.parametrize("version", [(3, 10), (3, 14), (2, 7)])  # the range's neighbours
def test_another_python_is_refused_naming_the_range(version):
    message = rf"Python {version[0]}\.{version[1]} is not supported: the course needs Python 3\.11 .*py -3\.11"
    with pytest.raises(course.CourseError, match=message):
        course.check_python(version)


def test_the_venv_is_rebuilt_when_an_input_is_newer_than_its_stamp(tmp_path):
    for name in course.INPUTS:
        (tmp_path / name).write_text("x")
    venv_dir = tmp_path / ".venv"
    assert course.is_stale(tmp_path, venv_dir)  # never built
    venv_dir.mkdir()
    stamp = venv_dir / course.STAMP_NAME
    stamp.touch()
    os.utime(stamp, (2_000_000_000, 2_000_000_000))
    assert not course.is_stale(tmp_path, venv_dir)
    os.utime(tmp_path / "environment.txt", (2_000_000_100, 2_000_000_100))  # a pin changed
    assert course.is_stale(tmp_path, venv_dir)


def test_a_missing_wheelhouse_is_one_line(tmp_path):
    assert course.wheelhouse_args(None) == []
    assert course.wheelhouse_args(str(tmp_path)) == ["--no-index", "--find-links", str(tmp_path.resolve())]
    with pytest.raises(course.CourseError, match="--wheelhouse nope: no such folder .*make wheelhouse"):
        course.wheelhouse_args("nope")


def test_lab_settings_turn_off_the_news_and_the_update_check(tmp_path):
    path = course.write_lab_settings(tmp_path)
    assert path == tmp_path / "share" / "jupyter" / "lab" / "settings" / "overrides.json"
    notification = json.loads(path.read_text())["@jupyterlab/apputils-extension:notification"]
    assert notification == {"fetchNews": "false", "checkForUpdates": False}


def test_lab_allows_root_only_for_root():
    assert "--allow-root" in course.lab_command(Path("py"), is_root=True)
    assert course.lab_command(Path("py"), is_root=False) == [Path("py"), "-m", "jupyterlab", "00_start_here.ipynb"]


def test_an_unknown_command_is_refused_without_a_traceback():
    proc = subprocess.run([sys.executable, str(ROOT / "course.py"), "bogus"], capture_output=True, text=True)
    assert proc.returncode == 2 and "invalid choice: 'bogus'" in proc.stderr and "Traceback" not in proc.stderr


def test_the_makefile_calls_course_py_for_the_readme_commands():
    makefile = (ROOT / "Makefile").read_text()
    for target in ("lab", "test", "check", "doctor"):
        assert f"\n{target}:\n\t" in makefile and f"$(COURSE) {target}" in makefile, target


@pytest.mark.parametrize("system, machine, key", [
    ("Linux", "x86_64", "linux-x86_64"), ("Darwin", "arm64", "macos-arm64"), ("Windows", "AMD64", "windows-x86_64")])
def test_each_supported_platform_is_recognised(system, machine, key):
    assert course.this_platform(system, machine) == key


@pytest.mark.parametrize("system, machine, words", [
    ("Linux", "aarch64", "Linux aarch64 (ARM) is not supported: box2d"),
    ("Darwin", "x86_64", "Intel macOS is not supported: torch 2.13.0 has no wheel"),
    ("SunOS", "sparc", "SunOS sparc is not a platform the course is checked on")])
def test_an_unsupported_platform_is_refused_in_one_line_naming_why(system, machine, words):
    with pytest.raises(course.CourseError, match=re.escape(words)):
        course.this_platform(system, machine)


def test_a_wheelhouse_for_another_platform_downloads_the_resolved_list_with_its_tags(tmp_path):
    """`course.py wheelhouse --platform windows-x86_64 --python 3.12`: uv's resolution for Windows
    (its markers), then pip download of exactly that list (--no-deps) with Windows' tags and ABI."""
    cmd, env = course.lock_command(Path("py"), "windows-x86_64", "3.12", Path("environment.txt"), tmp_path / "l.txt")
    assert cmd[:5] == [Path("py"), "-m", "uv", "pip", "compile"]
    assert cmd[cmd.index("--python-platform") + 1] == "x86_64-pc-windows-msvc" and "--only-binary" in cmd
    _, mac = course.lock_command(Path("py"), "macos-arm64", "3.11", Path("environment.txt"), tmp_path / "l.txt")
    assert mac["MACOSX_DEPLOYMENT_TARGET"] == "14.0"  # torch 2.13.0's wheel: macosx_14_0_arm64
    down = course.download_command(Path("py"), "windows-x86_64", "3.12", tmp_path / "l.txt", tmp_path, None)
    assert "--no-deps" in down and down[down.index("--platform") + 1] == "win_amd64"
    assert down[down.index("--abi") + 1] == "cp312" and down[down.index("--python-version") + 1] == "3.12"
    with pytest.raises(course.CourseError, match="--python 3.10: the course supports Python 3.11 to 3.13"):
        course.build_wheelhouse(Path("py"), "windows-x86_64", "3.10", tmp_path)
