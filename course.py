"""The course's commands, with nothing but Python (3.11) and its standard library:

    python3 course.py lab       JupyterLab on notebooks/, opening 00_start_here
    python3 course.py test      unit tests + every notebook, top to bottom, in quick mode
    python3 course.py check     the fast tier of the unit tests (for contributors)
    python3 course.py doctor    pre-flight checklist: versions, the kernel, data/, viewer, widgets
    python3 course.py venv      only build .venv (the others do it on first use)

On Windows `py course.py lab`. Each command first builds `.venv` where it is missing or older than
environment.txt or pyproject.toml: `python -m venv`, the pinned environment.txt, this package
(editable), the Jupyter kernel `msr-tutorial` ("Python (msr-tutorial)") and JupyterLab's settings
for this venv (no news or update checks). `--wheelhouse DIR` (or WHEELHOUSE=DIR) installs from the
wheels in DIR alone, with no network (`make wheelhouse` makes one). The Makefile's targets call
this file: one implementation.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
STAMP_NAME = ".installed"
KERNEL = "msr-tutorial"
KERNEL_DISPLAY = "Python (msr-tutorial)"
PYTHONS = ((3, 11), (3, 11))
"""The Python versions the course runs on, lowest and highest: those environment.txt is checked for
(doctor's `PYTHON` too)."""
LAB_SETTINGS = {"@jupyterlab/apputils-extension:notification": {"fetchNews": "false", "checkForUpdates": False}}
"""JupyterLab's defaults for this venv (overrides.json): no "get notified about Jupyter news?" toast
over the outputs, no update check (a room without internet)."""
INPUTS = ("environment.txt", "pyproject.toml")
"""What .venv is built from: a newer one rebuilds it."""


class CourseError(Exception):
    """A one-line refusal: printed without a traceback, exit status 2."""


def venv_python(root: Path = VENV, windows: bool = os.name == "nt") -> Path:
    """The venv's interpreter: Scripts\\python.exe on Windows, bin/python elsewhere."""
    return root / "Scripts" / "python.exe" if windows else root / "bin" / "python"


def supported() -> str:
    """"Python 3.11", or "Python 3.11 to 3.13": `PYTHONS` in words."""
    low, high = (f"{v[0]}.{v[1]}" for v in PYTHONS)
    return f"Python {low}" if low == high else f"Python {low} to {high}"


def check_python(version: tuple = tuple(sys.version_info[:2])) -> None:
    if not PYTHONS[0] <= tuple(version) <= PYTHONS[1]:
        low = f"{PYTHONS[0][0]}.{PYTHONS[0][1]}"
        raise CourseError(f"Python {version[0]}.{version[1]} is not supported: the course needs {supported()} "
                          f"(the versions environment.txt is checked for); run this file with it, e.g. "
                          f"python{low} course.py ... (Windows: py -{low} course.py ...)")


def is_stale(root: Path = ROOT, venv_dir: Path = VENV) -> bool:
    """Whether .venv must be (re)built: no stamp of a finished install, or an input newer than it."""
    stamp = venv_dir / STAMP_NAME
    if not stamp.is_file():
        return True
    return any((root / name).stat().st_mtime > stamp.stat().st_mtime for name in INPUTS)


def _run(cmd: list, what: str, **kw) -> None:
    print(f"course.py: {what}", flush=True)
    if subprocess.call([str(c) for c in cmd], **kw) != 0:
        raise CourseError(f"{what} failed (the lines above say why); fix that and run the same command again")


def wheelhouse_args(wheelhouse: str | None) -> list[str]:
    if not wheelhouse:
        return []
    path = Path(wheelhouse).resolve()
    if not path.is_dir():
        raise CourseError(f"--wheelhouse {wheelhouse}: no such folder (make one with `make wheelhouse` on a "
                          f"machine with internet)")
    return ["--no-index", "--find-links", str(path)]


def build_venv(wheelhouse: str | None = None, root: Path = ROOT, venv_dir: Path = VENV) -> Path:
    """.venv with everything the notebooks and tests need; returns its interpreter. Does nothing
    when it is already built from today's inputs."""
    py = venv_python(venv_dir)
    if not is_stale(root, venv_dir) and py.exists():
        return py
    check_python()
    offline = wheelhouse_args(wheelhouse)
    if not py.exists():
        print(f"course.py: creating {venv_dir}", flush=True)
        venv.EnvBuilder(with_pip=True).create(venv_dir)
    pip = [py, "-m", "pip", "install", "--quiet", *offline]
    _run([*pip, "-r", root / "environment.txt"], "installing environment.txt (a few minutes the first time)")
    _run([*pip, "--no-deps", "--no-build-isolation", "-e", root], "installing msr_tutorial (editable)")
    _run([py, "-m", "ipykernel", "install", "--sys-prefix", "--name", KERNEL, "--display-name", KERNEL_DISPLAY],
         f"registering the Jupyter kernel {KERNEL}")
    write_lab_settings(venv_dir)
    (venv_dir / STAMP_NAME).touch()
    return py


def write_lab_settings(venv_dir: Path = VENV) -> Path:
    path = venv_dir / "share" / "jupyter" / "lab" / "settings" / "overrides.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(LAB_SETTINGS) + "\n", encoding="utf-8")
    return path


def lab_command(py: Path, is_root: bool) -> list:
    """JupyterLab on notebooks/ (cwd), opening 00; --allow-root only where it runs as root."""
    return [py, "-m", "jupyterlab", *(["--allow-root"] if is_root else []), "00_start_here.ipynb"]


def _is_root() -> bool:
    return hasattr(os, "geteuid") and os.geteuid() == 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="course.py", description=__doc__,
                                     epilog="test and check pass any further arguments on to pytest",
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("command", choices=("lab", "test", "check", "doctor", "venv"))
    parser.add_argument("--wheelhouse", default=os.environ.get("WHEELHOUSE") or None,
                        help="install .venv from the wheels in this folder alone (no network)")
    opts, rest = parser.parse_known_args(argv)  # the rest goes to pytest (test, check)
    if rest and opts.command not in ("test", "check"):
        parser.error(f"unrecognized arguments: {' '.join(rest)}")
    try:
        py = build_venv(opts.wheelhouse)
        env = {**os.environ, "RERUN_NOTEBOOK_ASSET": "serve-local"}
        if opts.command == "venv":
            return 0
        if opts.command == "lab":
            return subprocess.call([str(c) for c in lab_command(py, _is_root())], cwd=ROOT / "notebooks", env=env)
        if opts.command == "doctor":
            return subprocess.call([str(py), "-m", "msr_tutorial", "doctor"], cwd=ROOT)
        if opts.command == "test":
            return subprocess.call([str(py), str(ROOT / "tests" / "run.py"), *rest], cwd=ROOT, env=env)
        tier = "not slow and not browser and not ray and not notebook"
        return subprocess.call([str(py), "-m", "pytest", "-n", os.environ.get("TEST_JOBS", "auto"), "--dist",
                                "loadgroup", "-m", tier, "tests", *rest], cwd=ROOT,
                               env={**env, "MSR_QUICK": "1"})
    except CourseError as e:
        print(f"course.py: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("course.py: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
