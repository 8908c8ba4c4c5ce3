"""`python -m msr_tutorial doctor`: the pre-flight checklist to run before the first notebook.

One line per check, `ok   <what>: <detail>` or `FAIL <what>: <detail> — <how to fix>`, then a
summary line; exit status 1 if any check fails. In a notebook: `from msr_tutorial.doctor import
report; report()`. The checks:

- Python is 3.11 (the version environment.txt is pinned for);
- every package of environment.txt is installed at its pinned version (and an extra's packages,
  e.g. gymnasium[box2d]'s, are installed);
- the Jupyter kernel `msr-tutorial` is registered and runs this Python;
- the files under data/ that the notebooks read are there and each is the one data/MANIFEST.sha256
  lists (its SHA-256: a whole file with one number edited would read back fine): a changed file, a
  file the manifest lacks and an entry whose file is missing fail. A file that is not the listed one
  (or every file, without the manifest) is also read back, to say what is wrong with it (recordings
  with the .rrd footer, models through `load_model`, tables complete and with their columns, run
  configs): a git-lfs pointer, an empty or a truncated file fails with its name. The listed bytes
  themselves read back whole (tests/test_doctor.py reads every committed file), so they are not
  read again;
- rerun's notebook viewer has its assets (widget.js, the viewer's wasm) on this machine, and
  RERUN_NOTEBOOK_ASSET does not send the browser to the internet for them;
- ipywidgets' and anywidget's JupyterLab extensions (the widgets' front end) are installed;
- which kernels torch computes with here (CPU capability, BLAS and MKL's branch, the setting of
  `MSR_KERNELS`) and whether the committed data's tables are this machine's bit for bit: the first
  `REPRO_EPISODES` episodes of `REPRO_PART` are trained again (a few seconds) and compared with the
  committed table (informational: on another CPU the digits differ, the statistics do not).

This module imports only the standard library at the top, and the package's modules inside the
data check, so `python msr_tutorial/doctor.py` runs (and says what is missing) even where
`import msr_tutorial` fails for want of a package.
"""

from __future__ import annotations

import gzip
import importlib.metadata
import importlib.util
import json
import os
import re
import shutil
import sys
import zlib
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Check", "checks", "report", "check_python", "check_platform", "check_packages", "check_kernel",
           "check_data", "check_viewer_assets", "check_widgets", "check_reproducibility", "DATA_FILES"]

ROOT = Path(__file__).resolve().parent.parent
"""The repository: environment.txt, data/, notebooks/."""

PYTHONS = ((3, 11), (3, 13))
"""The Pythons environment.txt is checked for, lowest and highest (course.py's `PYTHONS`: a test
ties them; data/ and the notebooks were made with 3.11)."""

KERNEL = "msr-tutorial"
"""The Jupyter kernel the notebooks name (`make` registers it)."""

KERNEL_INSTALL = f"python -m ipykernel install --sys-prefix --name {KERNEL} --display-name 'Python (msr-tutorial)'"

_UAV_PARTS = [f"{s}/{a}{t}" for s in ("short", "long") for a in ("dqn", "double", "dueling") for t in ("", "_terminal")]
_UAV_MODELS = [f"{s}/{a}/models/{a}_s{k}.pt" for s in ("short", "long") for a in ("dqn", "dueling") for k in range(10)]
DATA_FILES = {
    "recordings": ["maze_dqn_msr.rrd", "uav_dqn_msr.rrd", "lunar_dqn_msr.rrd"],
    "runs": [f"{run}_dqn_msr/config.json" for run in ("maze", "uav", "lunar")],
    "models": ["maze_dqn_msr/dqn_msr2_s0.pt"],
    "maze_eta_sweep": ["config.json", "records.csv"],
    "uav_calibration": [f"{run}/{f}" for run in ("short", "long_60000", "long_90000")
                        for f in ("config.json", "records.csv.gz")],
    "uav_study": [f"{p}/{f}" for p in _UAV_PARTS
                  for f in ("config.json", "records.csv.gz", "evals.csv.gz", "greedy_eval.csv.gz")]
                 + _UAV_MODELS + ["short/dqn/models/dqn_msr2_s0.pt", "epsilon_bound.csv", "epsilon_bound.json"],
    "lunar_study": [f"{p}/{f}" for p in ("dqn", "eta_sweep") for f in ("config.json", "records.csv.gz",
                                                                        "evals.csv.gz", "greedy_eval.csv.gz")]
                   + ["dqn/models/dqn_s3.pt"],
    "confirm": ["PREREGISTRATION.md"] + [f"{p}/{f}" for p in ("dqn", "double", "dueling", "lunar")
                                         for f in ("config.json", "records.csv.gz", "evals.csv.gz")],
    "mechanism": [f"{o}_{a}/{f}" for o in ("adam", "adam_lr155", "sgd") for a in ("msr", "terminal", "scaled")
                  for f in ("config.json", "records.csv.gz", "evals.csv.gz")],
    "uav_eta": [f"{a}_{p}/{f}" for a in ("dqn", "dueling") for p in ("eta", "steps_only", "terminal_only")
                for f in ("config.json", "records.csv.gz", "evals.csv.gz")],
}
"""{folder of data/: the files in it the notebooks open by name}. Every other file there is checked too."""

LFS_POINTER = b"version https://git-lfs.github.com/spec/"

REPRO_PART, REPRO_EPISODES = "uav_study/short/dqn", 150
"""The committed study part whose first episodes doctor trains again (20 agents, about 3 s):
an agent's first episodes do not depend on how many follow."""


@dataclass
class Check:
    """One line of the checklist."""

    what: str
    ok: bool
    detail: str
    fix: str = ""

    def line(self) -> str:
        if self.ok:
            return f"ok   {self.what}: {self.detail}"
        return f"FAIL {self.what}: {self.detail}" + (f" — {self.fix}" if self.fix else "")


def _shown(path) -> str:
    """A path as an ok line shows it: relative to the repository where it lies inside it (a saved
    notebook output then shows no one's home folder)."""
    try:
        return str(Path(path).absolute().relative_to(ROOT))
    except ValueError:
        return str(path)


def check_python() -> Check:
    """Python is one of `PYTHONS` (any patch release)."""
    version = ".".join(map(str, sys.version_info[:3]))
    low, high = (".".join(map(str, v)) for v in PYTHONS)
    if PYTHONS[0] <= tuple(sys.version_info[:2]) <= PYTHONS[1]:
        return Check("python", True, f"{version} ({_shown(sys.executable)})")
    return Check("python", False, f"{version} ({sys.executable}), the course supports Python {low} to {high}",
                 f"make the venv with one of them: delete .venv, then python{low} course.py venv")


def check_platform(system: str | None = None, machine: str | None = None) -> Check:
    """This machine is a platform environment.txt installs on (course.py's `PLATFORMS`, each
    checked by tests/test_platforms.py); where it is not, the package that has no wheel, and why."""
    import importlib.util
    import platform

    spec = importlib.util.spec_from_file_location("_course", ROOT / "course.py")
    course = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(course)
    system, machine = system or platform.system(), machine or platform.machine()
    try:
        key = course.this_platform(system, machine)
    except course.CourseError as e:
        return Check("platform", False, str(e), "use a supported laptop, or read the committed notebooks")
    return Check("platform", True, f"{course.PLATFORMS[key]['name']} ({system} {machine})")


def _pins(path: Path) -> list[tuple[str, str, list[str]]]:
    """(name, version, extras) of each `name[extras]==version` line of a requirements file."""
    pins = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        m = re.fullmatch(r"([A-Za-z0-9][A-Za-z0-9._-]*)\s*(?:\[([^\]]*)\])?\s*==\s*([^\s;]+)", line)
        if m is None:
            raise ValueError(f"{path.name} line {n} is not a pin (name==version): {line!r}")
        pins.append((m[1], m[3], [e.strip() for e in (m[2] or "").split(",") if e.strip()]))
    return pins


def _extra_missing(name: str, extra: str) -> list[str]:
    """The packages that `name[extra]` needs (for this Python) and that are not installed."""
    try:
        from packaging.requirements import Requirement
    except ImportError:  # cannot read the markers: leave the extra unchecked
        return []
    missing = []
    for text in importlib.metadata.requires(name) or []:
        req = Requirement(text)
        if req.marker is None or not req.marker.evaluate({"extra": extra}):
            continue
        try:
            version = importlib.metadata.version(req.name)
        except importlib.metadata.PackageNotFoundError:
            missing.append(f"{req.name} (for {name}[{extra}]) not installed")
            continue
        if not req.specifier.contains(version, prereleases=True):
            missing.append(f"{req.name} {version} (for {name}[{extra}], which needs {req.specifier})")
    return missing


def check_packages(root: Path = ROOT) -> Check:
    """Every pin of `root`/environment.txt installed at its version (a local label, e.g. torch's
    `+cpu`, is allowed, as pip allows it)."""
    path = root / "environment.txt"
    fix = f"install the pinned set: {sys.executable} -m pip install -r {path}"
    venv = root / ".venv" / "bin" / "python"
    if sys.prefix == sys.base_prefix and venv.exists():  # not in a venv, and the project's is there
        fix = f"run it in the project's venv: {venv} -m msr_tutorial doctor (python3 course.py doctor)"
    try:
        pins = _pins(path)
    except (OSError, ValueError) as e:
        return Check("packages", False, f"cannot read the pins: {e}", "restore environment.txt")
    wrong = []
    for name, pinned, extras in pins:
        try:
            installed = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            wrong.append(f"{name} not installed (pinned {pinned})")
            continue
        if installed.split("+")[0] != pinned.split("+")[0] or ("+" in pinned and installed != pinned):
            wrong.append(f"{name} {installed} (pinned {pinned})")
            continue
        for extra in extras:
            wrong.extend(_extra_missing(name, extra))
    if wrong:
        return Check("packages", False, f"{len(wrong)} not as pinned in environment.txt: " + ", ".join(wrong), fix)
    return Check("packages", True, f"all {len(pins)} of environment.txt at their pinned versions")


def _same_python(a: str, b: str) -> bool:
    """Whether two interpreter paths are one Python: the same path, or links in one folder (a venv's
    `python` and `python3`) to the same file. Links to one file from two venvs are two Pythons."""
    a, b = os.path.abspath(a), os.path.abspath(b)
    return a == b or (os.path.dirname(a) == os.path.dirname(b) and os.path.realpath(a) == os.path.realpath(b))


def check_kernel(name: str = KERNEL) -> Check:
    """The Jupyter kernel `name` is registered and runs this Python."""
    what = f"kernel {name}"
    fix = f"register it for this Python: {KERNEL_INSTALL.replace('python', sys.executable, 1)}"
    try:
        from jupyter_client.kernelspec import KernelSpecManager, NoSuchKernel
    except ImportError as e:
        return Check(what, False, f"jupyter_client does not import ({e})", "install environment.txt (see packages)")
    try:
        spec = KernelSpecManager().get_kernel_spec(name)
    except NoSuchKernel:
        return Check(what, False, "not registered (the notebooks run in it)", fix)
    except Exception as e:  # a damaged kernel.json
        return Check(what, False, f"its kernel.json cannot be read ({type(e).__name__}: {e})", fix)
    python = spec.argv[0] if spec.argv else ""
    python = shutil.which(python) or python
    if not python or not os.path.exists(python):
        return Check(what, False, f"registered in {spec.resource_dir}, but its Python {python!r} does not exist", fix)
    if not _same_python(python, sys.executable):
        return Check(what, False, f"registered in {spec.resource_dir}, but it runs {python}, not this Python "
                                  f"({sys.executable}): the notebooks would run in another environment", fix)
    return Check(what, True, f"registered in {_shown(spec.resource_dir)}, runs this Python")


def _notebooks(root: Path) -> dict[str, str]:
    """{notebook number ('00', '04b', ...): the text of its code cells}."""
    out = {}
    for path in sorted((root / "notebooks").glob("*.ipynb")):
        try:
            cells = json.loads(path.read_text(encoding="utf-8"))["cells"]
        except (OSError, ValueError, KeyError, TypeError):
            continue
        out[path.stem.split("_")[0]] = "\n".join("".join(c.get("source", "")) for c in cells
                                                 if c.get("cell_type") == "code")
    return out


class _Unreadable(Exception):
    """A data file that fails its check (the message names it)."""


def _gunzip(path: Path) -> bytes:
    """The contents of a .gz file, or `_Unreadable` if it is not a complete gzip stream."""
    try:
        return gzip.decompress(path.read_bytes())
    except (OSError, EOFError, zlib.error) as e:
        raise _Unreadable(f"{path} is not a complete gzip file ({e})") from None


def _table(path: Path, columns) -> None:
    """A CSV(.gz) table: a complete gzip stream, the header `columns`, and whole rows to its end."""
    data = _gunzip(path) if path.suffix == ".gz" else path.read_bytes()
    header = data.partition(b"\n")[0].decode(errors="replace").strip().split(",")
    if header != list(columns):
        raise _Unreadable(f"{path} does not have the columns of its table ({', '.join(header[:3])}, ...)")
    last = data.rstrip(b"\n").rpartition(b"\n")[2]
    if not data.endswith(b"\n") or last.count(b",") != len(header) - 1:
        raise _Unreadable(f"{path} ends in a partial row (cut short?)")


def _check_file(path: Path, readers: dict) -> None:
    """Raise `_Unreadable` (or the package's reader's error) unless `path` reads back whole."""
    with open(path, "rb") as f:
        head = f.read(len(LFS_POINTER))
    if head.startswith(LFS_POINTER):
        raise _Unreadable(f"{path} is a git-lfs pointer, not the file itself")
    if not head:
        raise _Unreadable(f"{path} is empty")
    name = path.name
    if name.endswith(".rrd"):
        readers["rrd"](path, complete=True)
    elif name.endswith(".pt"):
        readers["model"](path)
    elif name == "config.json":
        saved = readers["config"](path)
        if not saved["complete"]:
            raise _Unreadable(f"{path} belongs to a run that did not complete")
        readers["digests"](path.parent, saved)
    elif name.split(".")[0] in readers["tables"] and name.endswith((".csv", ".csv.gz")):
        _table(path, readers["tables"][name.split(".")[0]])
    elif name.endswith(".gz"):
        _gunzip(path)


def _readers() -> dict:
    """The package's own readers of data files (importing it needs numpy, pandas, torch, ...)."""
    from msr_tutorial.checkpoints import load_model
    from msr_tutorial.evaluate import EVAL_COLUMNS, EVALS_COLUMNS
    from msr_tutorial.record import check_recording_file
    from msr_tutorial.records import COLUMNS
    from msr_tutorial.runs import check_digests, read_run_config

    return {"rrd": check_recording_file, "model": load_model, "config": read_run_config, "digests": check_digests,
            "tables": {"records": COLUMNS, "evals": EVALS_COLUMNS, "greedy_eval": EVAL_COLUMNS}}


def _manifest(root: Path):
    """(the entries of `root`/data/MANIFEST.sha256, or None, and the problem that makes it None)."""
    from msr_tutorial import manifest

    path = root / "data" / manifest.NAME
    if not path.is_file():
        return None, f"{path} is missing: the files cannot be checked against their SHA-256"
    try:
        return manifest.read(path), ""
    except (OSError, ValueError) as e:
        return None, str(e).split(": restore")[0]


def check_data(root: Path = ROOT) -> list[Check]:
    """One line per folder of `DATA_FILES`: its named files are there, every file in it is the one
    data/MANIFEST.sha256 lists (one that is not, or every file without the manifest, must also read
    back whole: `_check_file`, whose error is the more telling line), and every file listed there
    under it is there (files whose name begins with a dot, temporary ones, are left out)."""
    notebooks = _notebooks(root)
    try:
        readers = _readers()
        from msr_tutorial import manifest
    except Exception as e:  # a package of environment.txt is missing (see packages)
        return [Check("data", False, f"cannot be checked: msr_tutorial does not import ({e})",
                      "install environment.txt (see packages)")]
    data = root / "data"
    entries, unreadable = _manifest(root)
    out = []
    for folder, named in DATA_FILES.items():
        base = data / folder
        used = [nb for nb, code in notebooks.items() if f'data_path("{folder}"' in code or f"data/{folder}" in code]
        what = f"data/{folder}" + (f" (notebook{'s' * (len(used) > 1)} {', '.join(used)})" if used else "")
        files = sorted((p for p in base.rglob("*") if p.is_file() and not any(
            part.startswith(".") for part in p.relative_to(base).parts)) if base.is_dir() else [],
            key=lambda p: (p.parent.parts, p.name == "config.json", p.name))  # a table's own fault before
        # the config's digest of it: the more telling line comes first
        # (path, message, kind): kind says the way forward (`_data_fix`)
        problems = [] if entries is not None else [(data / manifest.NAME, unreadable, "manifest")]
        listed = [] if entries is None else [data / r for r in entries if r.startswith(f"{folder}/")]
        for path in sorted({base / n for n in named} | set(listed)):
            if not path.is_file():
                where = f" (listed in {data / manifest.NAME})" if path in listed else ""
                problems.append((path, f"{path} is missing{where}", "changed"))
        for path in files:
            rel = path.relative_to(data).as_posix()
            if entries is not None and rel in entries and manifest.digest(path) == entries[rel]:
                continue  # the very bytes listed, which read back whole when they were made (tests/test_doctor.py)
            try:
                _check_file(path, readers)
            except Exception as e:  # our readers' one-line errors (and anything else a damaged file raises)
                message = (str(e).split("; ")[0] if isinstance(e, (ValueError, OSError, _Unreadable))
                           else f"{path} cannot be read ({type(e).__name__}: {e})")
                problems.append((path, message, "lfs" if "git-lfs pointer" in message else "changed"))
                continue
            if entries is None:
                continue
            if rel not in entries:
                problems.append((path, f"{path} is not in {data / manifest.NAME}", "unlisted"))
            else:  # listed, and its SHA-256 was not the listed one (above)
                problems.append((path, f"{path} is not the file {data / manifest.NAME} lists (its SHA-256 differs: "
                                       f"edited or damaged since it was made)", "changed"))
        if not problems:
            out.append(Check(what, True, f"{len(files)} files, all readable and as in {manifest.NAME}"))
            continue
        detail = problems[0][1].replace(f"{root}{os.sep}", "")
        if len(problems) > 1:
            more = [str(p.relative_to(base)) if base in p.parents else str(p.relative_to(root))
                    for p, _, _ in problems[1:4]] + ["..."] * (len(problems) > 4)
            detail += f" (and {len(problems) - 1} more: {', '.join(more)})"
        out.append(Check(what, False, detail, _data_fix(folder, problems, data)))
    return out


def _data_fix(folder: str, problems: list, data: Path) -> str:
    """The way forward for a folder's problems: after the worst kind, the first of that kind."""
    from msr_tutorial import manifest

    kinds = [kind for _, _, kind in problems]
    if "lfs" in kinds:
        return "fetch the files themselves: git lfs pull"
    if "manifest" in kinds:
        return f"restore it: git checkout -- data/{manifest.NAME} (or, if data/ was remade, write it: make manifest)"
    if "changed" in kinds:
        first = next(p for p, _, kind in problems if kind == "changed").relative_to(data).as_posix()
        return (f"restore them (git checkout -- data/{folder}) or remake them ({manifest.remake(first)}; README, "
                f"'How data/ was made')")
    first = next(p for p, _, kind in problems if kind == "unlisted").relative_to(data)
    return (f"if you made it, list it: python -m msr_tutorial.manifest data/{first.parent.as_posix()} "
            f"(else remove it)")


def _begins(path: Path, magic: bytes) -> bool:
    with open(path, "rb") as f:
        return f.read(len(magic)) == magic


ASSET_MODES = ("serve-local", "inline")
"""RERUN_NOTEBOOK_ASSET values that take the viewer's assets from this machine; unset, msr_tutorial
sets serve-local before rerun is imported (`scenes.import_rerun`)."""


def check_viewer_assets(package_dir: Path | None = None) -> Check:
    """rerun_notebook's static files are installed (its `serve-local` mode serves them from this
    machine), and RERUN_NOTEBOOK_ASSET keeps the viewer offline. `package_dir`: rerun_notebook's
    folder (default: the installed one; it is not imported, which would start its asset server)."""
    what = "rerun viewer assets"
    fix = "install environment.txt (rerun-notebook, see packages)"
    if package_dir is None:
        spec = importlib.util.find_spec("rerun_notebook")
        if spec is None or not spec.origin:
            return Check(what, False, "rerun_notebook is not installed", fix)
        package_dir = Path(spec.origin).parent
    static = Path(package_dir) / "static"
    missing = [f"static/{n}" for n, magic in (("widget.js", b""), ("re_viewer_bg.wasm", b"\0asm"))
               if not (static / n).is_file() or (static / n).stat().st_size == 0 or not _begins(static / n, magic)]
    if missing:
        return Check(what, False, f"{', '.join(missing)} missing or damaged in {package_dir}",
                     f"reinstall it: {sys.executable} -m pip install --force-reinstall --no-deps rerun-notebook")
    mode = os.environ.get("RERUN_NOTEBOOK_ASSET")
    if mode is not None and mode not in ASSET_MODES:
        return Check(what, False, f"RERUN_NOTEBOOK_ASSET={mode}: the browser would fetch the viewer from there",
                     "unset it (msr_tutorial then serves the assets from this machine) or set it to serve-local")
    size = (static / "re_viewer_bg.wasm").stat().st_size / 2**20
    return Check(what, True, f"widget.js and re_viewer_bg.wasm ({size:.0f} MB) installed, served from this machine "
                             f"(RERUN_NOTEBOOK_ASSET={mode or 'serve-local, set by msr_tutorial'}): no internet needed "
                             f"({OUTSIDE_REQUESTS})")


OUTSIDE_REQUESTS = ("rerun's pages ask for outside addresses the course does not need: the inline viewer "
                    "api.github.com for rerun's latest release (an update hint), replay --web's page tel.rerun.io "
                    "(rerun's usage analytics; `rerun analytics disable` turns off the native viewer's); blocked "
                    "or offline, the viewers work the same")
"""What rerun 0.41's viewers request from other machines, which neither option of rerun_notebook nor of
`rerun --serve-web` turns off (README, 'Offline setup'); the browser test blocks them and checks the
viewer works."""


WIDGET_EXTENSIONS = ("@jupyter-widgets/jupyterlab-manager", "anywidget")
"""The JupyterLab extensions the notebooks' widgets need: ipywidgets' (jupyterlab_widgets) and
anywidget's (rerun's viewer is an anywidget)."""


def check_widgets(paths: list[Path] | None = None) -> Check:
    """The `WIDGET_EXTENSIONS` are installed in a labextensions folder of Jupyter's data path
    (`paths`, default `jupyter_core.paths.jupyter_path("labextensions")`)."""
    what = "widgets front end"
    if paths is None:
        try:
            from jupyter_core.paths import jupyter_path
            paths = [Path(p) for p in jupyter_path("labextensions")]
        except ImportError:
            paths = [Path(sys.prefix) / "share" / "jupyter" / "labextensions"]
    found, missing = [], []
    for ext in WIDGET_EXTENSIONS:
        package = next((p / ext / "package.json" for p in paths if (p / ext / "package.json").is_file()), None)
        if package is None:
            missing.append(ext)
            continue
        try:
            found.append(f"{ext} {json.loads(package.read_text())['version']}")
        except (OSError, ValueError, KeyError, TypeError):
            missing.append(f"{ext} (its package.json is damaged)")
    if missing:
        return Check(what, False, f"JupyterLab extension {', '.join(missing)} not installed (widgets would show as "
                                  f"text, rerun's viewer not at all)",
                     f"install environment.txt: {sys.executable} -m pip install -r {ROOT / 'environment.txt'} "
                     f"(ipywidgets brings jupyterlab_widgets, rerun-notebook anywidget); then restart JupyterLab")
    return Check(what, True, ", ".join(found))


_TRAINED_AGAIN: dict = {}
"""`check_reproducibility`'s reruns, by config and kernels (a second doctor in one process trains nothing)."""


def check_reproducibility(root: Path = ROOT, part: str = REPRO_PART, episodes: int = REPRO_EPISODES) -> Check:
    """The kernels in force, and whether `part`'s first `episodes` episodes come out of this
    machine bit for bit (ok either way: it says what a rerun here gives; a failure only where the
    check cannot run)."""
    import dataclasses

    import numpy as np

    from msr_tutorial import Config, kernels, read_records, train

    what = "reproducibility"
    try:
        here = kernels.in_force()
    except ValueError as e:
        return Check(what, False, str(e).split(" (README")[0], f"unset {kernels.ENV_VAR} or set it to one of "
                     f"{', '.join(kernels.SETTINGS)}")
    from msr_tutorial.runs import read_run_config

    folder = root / "data" / part
    try:
        config = Config(**read_run_config(folder / "config.json")["config"])
        committed = read_records(folder / "records.csv.gz")
    except (OSError, ValueError, KeyError, TypeError) as e:
        return Check(what, False, f"data/{part} cannot be read ({e})", "see the data/ lines above")
    config = dataclasses.replace(config, episodes=episodes, eval_every=0, checkpoint_every=0)
    key = json.dumps([dataclasses.asdict(config), here], sort_keys=True, default=str)
    if key not in _TRAINED_AGAIN:  # once per process: the same config on the same kernels gives the same table
        _TRAINED_AGAIN[key] = train(config, progress=False)
    rerun = _TRAINED_AGAIN[key].copy()
    committed = committed[committed["episode"] <= episodes].reset_index(drop=True)
    differ = [c for c in rerun.columns if not np.array_equal(rerun[c].to_numpy(), committed[c].to_numpy(),
                                                             equal_nan=rerun[c].dtype.kind == "f")]
    detail = f"{kernels.describe(here)}; data/{part}'s first {episodes} episodes, trained again here, "
    if not differ:
        return Check(what, True, detail + "are the committed ones bit for bit: reruns give the committed digits")
    return Check(what, True, detail + f"differ in {', '.join(differ)}: data/ was made on a CPU whose kernels "
                 f"round differently, so a rerun's digits differ here (in a study part rerun so, the paired "
                 f"verdicts held: README, 'Reproducibility')")


def checks(root: Path = ROOT, kernel: str = KERNEL) -> list[Check]:
    """Every check, in order; none raises (a check that cannot run is a failed check)."""
    out = []
    for name, run in (("python", check_python), ("platform", check_platform),
                      ("packages", lambda: check_packages(root)),
                      (f"kernel {kernel}", lambda: check_kernel(kernel)), ("data", lambda: check_data(root)),
                      ("rerun viewer assets", check_viewer_assets), ("widgets front end", check_widgets),
                      ("reproducibility", lambda: check_reproducibility(root))):
        try:
            result = run()
        except Exception as e:  # a check's own bug: a failed line, not a traceback
            result = Check(name, False, f"could not be checked ({type(e).__name__}: {e})")
        out.extend(result if isinstance(result, list) else [result])
    return out


def report(root: Path = ROOT, kernel: str = KERNEL, file=None) -> int:
    """Print the checklist (one line per check, then a summary); 0 if every check passed, else 1."""
    results = checks(root, kernel)
    for r in results:
        print(r.line(), file=file)
    failed = [r.what.split(" (")[0] for r in results if not r.ok]
    if failed:
        print(f"{len(failed)} of {len(results)} checks failed: {', '.join(failed)}", file=file)
        return 1
    print(f"all {len(results)} checks passed: this machine is ready for the notebooks", file=file)
    return 0


if __name__ == "__main__":  # `python msr_tutorial/doctor.py`: the package's folder off the path, the repository on it
    if sys.path and Path(sys.path[0]).resolve() == Path(__file__).resolve().parent:
        sys.path[0] = str(ROOT)
    sys.exit(report())
