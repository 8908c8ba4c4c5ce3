"""The course's commands, with nothing but Python (3.11 to 3.13) and its standard library:

    python3 course.py lab       JupyterLab on notebooks/, opening 00_start_here
    python3 course.py test      unit tests + every notebook, top to bottom, in quick mode
    python3 course.py check     the fast tier of the unit tests (for contributors)
    python3 course.py doctor    pre-flight checklist: versions, the kernel, data/, viewer, widgets
    python3 course.py venv      only build .venv (the others do it on first use)
    python3 course.py wheelhouse [--platform P --python 3.X]   every wheel for an offline room
    python3 course.py site      the course as a static website in site/ (docs/build.py; no notebook runs)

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
PYTHONS = ((3, 11), (3, 13))
"""The Python versions the course runs on, lowest and highest: those environment.txt is checked for
(tests/test_platforms.py, on every platform of `PLATFORMS`; doctor's `PYTHONS` too). The committed
data/ and notebooks were made with 3.11."""
PLATFORMS = {
    "linux-x86_64": {"name": "Linux x86-64", "system": "Linux", "machines": ("x86_64", "amd64"),
                     "uv": "x86_64-unknown-linux-gnu",
                     "pip": ("manylinux_2_28_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64",
                             "manylinux_2_5_x86_64", "manylinux1_x86_64", "linux_x86_64")},
    "macos-arm64": {"name": "macOS arm64 (Apple silicon), macOS 14 or newer", "system": "Darwin",
                    "machines": ("arm64", "aarch64"), "uv": "aarch64-apple-darwin", "macos": "14.0",
                    "pip": ("macosx_14_0_arm64",)},
    "windows-x86_64": {"name": "Windows x86-64", "system": "Windows", "machines": ("amd64", "x86_64"),
                       "uv": "x86_64-pc-windows-msvc", "pip": ("win_amd64",)},
}
"""Where environment.txt installs from binary wheels alone, each Python of `PYTHONS` (checked by
tests/test_platforms.py with uv's resolver for that platform's markers): `uv` is uv's
--python-platform, `pip` the wheel tags `pip download --platform` takes for a wheelhouse."""
UNSUPPORTED = {
    "linux-aarch64": ("Linux aarch64 (ARM)", "Linux", ("aarch64", "arm64"), "aarch64-unknown-linux-gnu",
                      "box2d", "box2d (LunarLander's physics, gymnasium[box2d]) has no wheel for it"),
    "macos-x86_64": ("Intel macOS", "Darwin", ("x86_64",), "x86_64-apple-darwin",
                     "torch", "torch 2.13.0 has no wheel for it (PyTorch stopped building Intel macOS wheels)"),
}
"""Platforms a user may try that environment.txt does not install on: (name, system, machines,
uv's --python-platform, the package that has no wheel, why). The test checks that they still fail,
on that package."""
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


def this_platform(system: str | None = None, machine: str | None = None) -> str:
    """The key of `PLATFORMS` (or `UNSUPPORTED`) this machine is; CourseError where the course
    cannot install, saying why and what to use instead."""
    import platform

    system = system or platform.system()
    machine = (machine or platform.machine()).lower()
    for key, p in PLATFORMS.items():
        if system == p["system"] and machine in p["machines"]:
            return key
    names = ", ".join(p["name"] for p in PLATFORMS.values())
    for name, sys_, machines, *_, why in UNSUPPORTED.values():
        if system == sys_ and machine in machines:
            raise CourseError(f"{name} is not supported: {why}. The course installs on {names}; or read it "
                              f"without installing (the notebooks are committed with their outputs)")
    raise CourseError(f"{system} {machine} is not a platform the course is checked on ({names})")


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
    this_platform()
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


CUDA_ONLY = ("nvidia-", "triton", "cuda-")
"""Packages of torch's CUDA build on Linux (PyPI's torch): a wheelhouse takes the CPU build instead."""


def lock_command(py: Path, key: str, python: str, requirements: Path, out: Path) -> tuple[list, dict]:
    """uv's resolver for platform `key` of `PLATFORMS` (or `UNSUPPORTED`) and Python `python`
    (e.g. "3.12"), binary wheels only, the platform's markers honoured: every package that
    `requirements` needs there, pinned, into `out`. Returns (argv, environment)."""
    target = PLATFORMS[key]["uv"] if key in PLATFORMS else UNSUPPORTED[key][3]
    env = {**os.environ}
    if key in PLATFORMS and "macos" in PLATFORMS[key]:
        env["MACOSX_DEPLOYMENT_TARGET"] = PLATFORMS[key]["macos"]  # torch 2.13.0's wheel needs macOS 14
    return ([py, "-m", "uv", "pip", "compile", requirements, "--python-platform", target, "--python-version",
             python, "--only-binary", ":all:", "--no-header", "--no-annotate", "--quiet", "-o", out], env)


def download_command(py: Path, key: str, python: str, lock: Path, dest: Path, torch_index: str | None) -> list:
    """pip download of every wheel of `lock` (made by `lock_command`) for platform `key` and Python
    `python`, without resolving again (--no-deps: the lock already holds the platform's packages)."""
    abi = f"cp{python.replace('.', '')}"
    tags = [a for tag in PLATFORMS[key]["pip"] for a in ("--platform", tag)]
    return [py, "-m", "pip", "download", "--quiet", "--no-deps", "--only-binary=:all:", "--dest", dest, *tags,
            "--python-version", python, "--implementation", "cp", "--abi", abi, "--abi", "abi3", "--abi", "none",
            *(["--extra-index-url", torch_index] if torch_index else []), "-r", lock]


def build_wheelhouse(py: Path, key: str, python: str, dest: Path, torch_index: str | None = None,
                     root: Path = ROOT) -> Path:
    """Every wheel that environment.txt needs on platform `key` with Python `python`, into `dest`
    (for a room without internet: `course.py lab --wheelhouse DIR` there). Linux gets torch's CPU
    build: from `torch_index` (https://download.pytorch.org/whl/cpu) or where this machine's pip
    finds it; the CUDA build's packages are left out."""
    if key not in PLATFORMS:
        raise CourseError(f"--platform {key}: not one of {', '.join(PLATFORMS)}")
    if not any(f"{v[0]}.{v[1]}" == python for v in _pythons()):
        raise CourseError(f"--python {python}: the course supports {supported()}")
    dest.mkdir(parents=True, exist_ok=True)
    lock = dest / f"requirements-{key}-py{python}.txt"
    cmd, env = lock_command(py, key, python, root / "environment.txt", lock)
    _run(cmd, f"resolving environment.txt for {PLATFORMS[key]['name']}, Python {python}", env=env)
    if key.startswith("linux"):
        kept = [line for line in lock.read_text().splitlines() if not line.startswith(CUDA_ONLY)]
        lock.write_text("\n".join(kept) + "\n")
    _run(download_command(py, key, python, lock, dest, torch_index), f"downloading the wheels into {dest}")
    cuda = sorted(p.name for p in dest.iterdir() if p.name.lower().startswith(("nvidia_", "triton-")))
    if cuda or any(p.name.startswith("torch-") and "+cpu" not in p.name and key.startswith("linux")
                   for p in dest.iterdir()):
        raise CourseError(f"{dest} holds torch's CUDA build ({', '.join(cuda) or 'torch without +cpu'}): delete "
                          f"it and rerun with --torch-index https://download.pytorch.org/whl/cpu")
    wheels = [p for p in dest.iterdir() if p.suffix == ".whl"]
    size = sum(p.stat().st_size for p in wheels) / 2**20
    print(f"course.py: {dest}: {len(wheels)} wheels, {size:.0f} MB, for {PLATFORMS[key]['name']}, Python {python} "
          f"(the list: {lock.name})")
    return dest


def _pythons() -> list[tuple[int, int]]:
    """Every minor version from PYTHONS[0] to PYTHONS[1]."""
    return [(3, m) for m in range(PYTHONS[0][1], PYTHONS[1][1] + 1)]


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
    parser.add_argument("command", choices=("lab", "test", "check", "doctor", "venv", "wheelhouse", "site"))
    parser.add_argument("--wheelhouse", default=os.environ.get("WHEELHOUSE") or None,
                        help="install .venv from the wheels in this folder alone (no network)")
    parser.add_argument("--platform", default=None, choices=tuple(PLATFORMS),
                        help="wheelhouse: the laptops' platform (default: this machine's)")
    parser.add_argument("--python", default=None, metavar="3.X",
                        help=f"wheelhouse: the laptops' Python, {supported()} (default: this one's)")
    parser.add_argument("--dest", default=None, help="wheelhouse: the folder (default: wheelhouse); site: the "
                                                     "built site's folder (default: site)")
    parser.add_argument("--torch-index", default=os.environ.get("TORCH_INDEX") or None, metavar="URL",
                        help="wheelhouse for Linux: an index with torch's CPU build, e.g. "
                             "https://download.pytorch.org/whl/cpu (default: where pip finds torch here)")
    opts, rest = parser.parse_known_args(argv)  # the rest goes to pytest (test, check)
    if rest and opts.command not in ("test", "check"):
        parser.error(f"unrecognized arguments: {' '.join(rest)}")
    try:
        py = build_venv(opts.wheelhouse)
        env = {**os.environ, "RERUN_NOTEBOOK_ASSET": "serve-local"}
        if opts.command == "venv":
            return 0
        if opts.command == "wheelhouse":
            key = opts.platform or this_platform()
            python = opts.python or f"{sys.version_info[0]}.{sys.version_info[1]}"
            build_wheelhouse(py, key, python, Path(opts.dest or "wheelhouse").resolve(), opts.torch_index)
            return 0
        if opts.command == "site":
            return subprocess.call([str(py), str(ROOT / "docs" / "build.py"), "--out",
                                    str(Path(opts.dest or ROOT / "site").resolve())], cwd=ROOT)
        if opts.command == "lab":
            return subprocess.call([str(c) for c in lab_command(py, _is_root())], cwd=ROOT / "notebooks", env=env)
        if opts.command == "doctor":
            return subprocess.call([str(py), "-m", "msr_tutorial", "doctor"], cwd=ROOT)
        if opts.command == "test":
            return subprocess.call([str(py), str(ROOT / "tests" / "run.py"), *rest], cwd=ROOT, env=env)
        tier = "not slow and not browser and not ray and not notebook"
        return subprocess.call([str(py), "-m", "pytest", "-n", os.environ.get("TEST_JOBS", "auto"), "--dist",
                                "loadgroup", "-p", "no:nbval", "-m", tier, "tests", *rest], cwd=ROOT,
                               env={**env, "MSR_QUICK": "1"})
    except CourseError as e:
        print(f"course.py: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("course.py: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
