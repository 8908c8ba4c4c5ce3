"""Faults in data/: a committed file edited, damaged or missing, and what a user then sees.

data/ holds the full-length results the notebooks read. Whole but *wrong* files (one raw_return
edited) read back fine, so data/MANIFEST.sha256 lists every committed file's SHA-256: `read_part`,
`data_path` and the recording readers check the files they read against it, and doctor checks them
all. A fault must give one line naming the file and the way forward (`git checkout -- ...`, the make
target that remakes it), shown in a notebook as that line (not a traceback) in the first cell that
reads the file, with no later cell run. Files outside data/ (a user's own study) have no entry and
are read as before.

The fakes are built in tmp_path: a `data/` folder of links to the committed files (a copy of the
file a test edits: nothing is ever written through a link) and a copy of the manifest.
"""

import gzip
import hashlib
import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from msr_tutorial import doctor
from msr_tutorial.analysis import read_part

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data"
MANIFEST = "MANIFEST.sha256"
PART = "uav_study/short/dqn"


def _committed(under: str = "") -> list[str]:
    """The committed files of data/ (below `under`), relative to data/: git's list where this is a
    clone (a user's own untracked run under data/ is not committed data), else the folder's files."""
    if (ROOT / ".git").exists():
        out = subprocess.run(["git", "ls-files", "-z", "--", f"data/{under}"], cwd=ROOT, capture_output=True,
                             check=True).stdout.decode()
        names = [n[len("data/"):] for n in out.split("\0") if n]
    else:
        base = DATA / under
        names = [p.relative_to(DATA).as_posix() for p in base.rglob("*") if p.is_file()]
    return sorted(n for n in names if n not in ("README.md", MANIFEST) and (DATA / n).is_file())


def _data_copy(tmp_path: Path, *folders: str, copies=()) -> Path:
    """tmp_path/data with links to the committed files under `folders` of data/, real copies of
    the files `copies` (the ones a test edits) and a copy of the committed manifest; returns it."""
    data = tmp_path / "data"
    for name in (n for f in folders for n in _committed(f)):
        (data / name).parent.mkdir(parents=True, exist_ok=True)
        if name in copies:
            shutil.copy(DATA / name, data / name)
        else:
            (data / name).symlink_to(DATA / name)
    if (DATA / MANIFEST).is_file():
        shutil.copy(DATA / MANIFEST, data / MANIFEST)
    return data


def _edit_raw_return(path: Path, value: str = "999.0") -> None:
    """Set the first row's raw_return of a (gzipped) record table to `value`: a whole, readable
    table, one number wrong."""
    assert not path.is_symlink()
    lines = gzip.decompress(path.read_bytes()).decode().split("\n")
    col = lines[0].split(",").index("raw_return")
    row = lines[1].split(",")
    assert row[col] != value
    row[col] = value
    lines[1] = ",".join(row)
    path.write_bytes(gzip.compress("\n".join(lines).encode(), mtime=0))


def _flip_a_byte(path: Path) -> None:
    assert not path.is_symlink()
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x01
    path.write_bytes(bytes(data))


def _one_line(error: BaseException) -> str:
    """What IPython shows for `error` (it calls `_render_traceback_` where there is one): a single
    line, returned."""
    render = getattr(error, "_render_traceback_", None)
    assert render is not None, f"{type(error).__name__} would show as a traceback: {error}"
    lines = render()
    assert len(lines) == 1 and "\n" not in lines[0], lines
    return lines[0]


# Item 4: data/ can be verified.

def test_the_committed_data_matches_its_manifest():
    """Fails when a file of data/ was changed, added or removed without `make manifest` (or the
    data target that writes it): that is its point."""
    manifest = DATA / MANIFEST
    assert manifest.is_file(), "data/MANIFEST.sha256 is missing: write it with `make manifest`"
    lines = manifest.read_text().splitlines()
    entries = {}
    for line in lines:
        m = re.fullmatch(r"([0-9a-f]{64})  (\S.*)", line)
        assert m, f"not a sha256sum line: {line!r}"
        entries[m[2]] = m[1]
    assert list(entries) == sorted(entries), "the manifest is not sorted by path"
    assert list(entries) == _committed(), "the manifest does not list exactly the committed files of data/"
    changed = [n for n, d in entries.items() if hashlib.sha256((DATA / n).read_bytes()).hexdigest() != d]
    assert not changed, f"changed since the manifest was written: {changed}"
    if shutil.which("sha256sum"):  # the manifest is sha256sum's format: `cd data && sha256sum -c` checks it too
        proc = subprocess.run(["sha256sum", "--check", "--quiet", "--strict", MANIFEST], cwd=DATA,
                              capture_output=True, text=True)
        assert proc.returncode == 0, proc.stdout + proc.stderr


@pytest.mark.parametrize("name, damage", [("records.csv.gz", _edit_raw_return),
                                          ("greedy_eval.csv.gz", _flip_a_byte)])
def test_read_part_catches_an_edited_or_damaged_file(tmp_path, name, damage):
    data = _data_copy(tmp_path, PART, copies={f"{PART}/{name}"})
    assert read_part(data / PART)["records"] is not None  # the copy itself reads
    damage(data / PART / name)
    with pytest.raises(ValueError) as e:
        read_part(data / PART)
    line = _one_line(e.value)
    assert f"{data / PART / name}" in line and "MANIFEST.sha256" in line, line
    assert f"git checkout -- data/{PART}/{name}" in line and "make uav-study" in line, line
    assert f"python -m msr_tutorial.manifest data/{PART}" in line, line  # if you remade it yourself


def test_files_outside_data_or_unlisted_are_read_as_before(tmp_path):
    """A user's own study (in /tmp, or a new run under data/) has no manifest entry: read as ever,
    edited value and all (doctor lists the unlisted one: see below)."""
    data = _data_copy(tmp_path, PART, copies={f"{PART}/records.csv.gz"})
    _edit_raw_return(data / PART / "records.csv.gz")
    mine = data / "uav_study" / "mine"
    shutil.copytree(data / PART, mine)
    elsewhere = shutil.copytree(data / PART, tmp_path / "my_study" / "dqn")
    for folder in (mine, elsewhere):
        assert read_part(folder)["records"]["raw_return"].iloc[0] == 999.0
    with pytest.raises(ValueError, match="MANIFEST.sha256"):  # the listed one still is not
        read_part(data / PART)


def test_doctor_catches_an_edited_raw_return(tmp_path):
    """The issue's case: one raw_return set to 999 in a committed table passed doctor."""
    data = _data_copy(tmp_path, "uav_study", copies={f"{PART}/records.csv.gz"})
    check = {c.what.split(" (")[0]: c for c in doctor.check_data(tmp_path)}["data/uav_study"]
    assert check.ok, check.line()
    _edit_raw_return(data / PART / "records.csv.gz")
    check = {c.what.split(" (")[0]: c for c in doctor.check_data(tmp_path)}["data/uav_study"]
    assert not check.ok, check.line()
    assert check.detail.startswith(f"data/{PART}/records.csv.gz ") and "SHA-256 differs" in check.detail, check.line()
    assert "git checkout -- data/uav_study" in check.fix and "make uav-study" in check.fix, check.line()
    assert str(tmp_path) not in check.detail


def test_doctor_fails_a_file_the_manifest_lacks_and_an_entry_without_its_file(tmp_path):
    data = _data_copy(tmp_path, "models", "runs")
    by_folder = {c.what.split(" (")[0]: c for c in doctor.check_data(tmp_path)}
    assert by_folder["data/models"].ok and by_folder["data/runs"].ok
    shutil.copytree(data / "runs" / "maze_dqn_msr", data / "runs" / "my_run")  # a new, whole run
    (data / "models" / "uav_dqn_msr" / "dqn_s0.pt").unlink()  # not one doctor names: only the manifest knows
    by_folder = {c.what.split(" (")[0]: c for c in doctor.check_data(tmp_path)}
    runs, models = by_folder["data/runs"], by_folder["data/models"]
    assert not runs.ok and re.match(r"data/runs/my_run/\S+ is not in data/MANIFEST.sha256", runs.detail), runs.line()
    assert "python -m msr_tutorial.manifest data/runs/my_run" in runs.fix, runs.line()
    assert not models.ok and models.detail.startswith("data/models/uav_dqn_msr/dqn_s0.pt is missing"), models.line()
    assert "MANIFEST.sha256" in models.detail and "git checkout -- data/models" in models.fix
    assert "make data/recordings/uav_dqn_msr.rrd" in models.fix, models.line()


def test_doctor_without_the_manifest_fails(tmp_path):
    data = _data_copy(tmp_path, "models")
    (data / MANIFEST).unlink(missing_ok=True)
    check = {c.what.split(" (")[0]: c for c in doctor.check_data(tmp_path)}["data/models"]
    assert not check.ok and "data/MANIFEST.sha256 is missing" in check.detail, check.line()
    assert "git checkout -- data/MANIFEST.sha256" in check.fix


def test_update_rewrites_only_the_entries_of_the_given_paths(tmp_path):
    from msr_tutorial import manifest

    data = tmp_path / "data"
    for name, text in (("a/x.csv", "1\n"), ("a/y.csv", "2\n"), ("b/z.csv", "3\n"), ("README.md", "readme\n"),
                       ("a/.x.csv.123.tmp", "partial"), ("a/checkpoint.pt", "unfinished")):
        (data / name).parent.mkdir(parents=True, exist_ok=True)
        (data / name).write_text(text)
    manifest.update([data])
    listed = (data / MANIFEST).read_text()
    assert listed == "".join(f"{hashlib.sha256(t.encode()).hexdigest()}  {n}\n"
                             for n, t in (("a/x.csv", "1\n"), ("a/y.csv", "2\n"), ("b/z.csv", "3\n")))
    (data / "a" / "y.csv").unlink()
    (data / "a" / "w.csv").write_text("4\n")
    (data / "b" / "z.csv").write_text("changed\n")  # not given below: its entry stays as it was
    manifest.update([data / "a"])
    entries = [line.split("  ")[1] for line in (data / MANIFEST).read_text().splitlines()]
    assert entries == ["a/w.csv", "a/x.csv", "b/z.csv"]
    assert hashlib.sha256(b"3\n").hexdigest() in (data / MANIFEST).read_text()
    assert not [p for p in data.iterdir() if p.name.startswith(".")]  # written atomically, nothing left over
    if shutil.which("sha256sum"):
        proc = subprocess.run(["sha256sum", "-c", MANIFEST], cwd=data, capture_output=True, text=True)
        assert proc.returncode == 1 and "b/z.csv: FAILED" in proc.stdout and "a/x.csv: OK" in proc.stdout


def test_the_manifest_command(tmp_path, capsys):
    from msr_tutorial import manifest

    data = tmp_path / "data"
    (data / "run").mkdir(parents=True)
    (data / "run" / "records.csv").write_text("1\n")
    assert manifest.main([str(data / "run")]) == 0
    assert capsys.readouterr().out.startswith(f"{data / MANIFEST}: 1 entry for {data / 'run'}")
    assert manifest.main([str(tmp_path / "elsewhere")]) == 2  # no data/ folder above it: one line, no traceback
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and "is not in a data/ folder" in err, err


MAKE_TARGETS = ["uav-calibration", "uav-study", "lunar-study", "data/maze_eta_sweep/records.csv",
                "data/recordings/maze_dqn_msr.rrd", "data/recordings/uav_dqn_msr.rrd",
                "data/recordings/lunar_dqn_msr.rrd"]


@pytest.mark.skipif(shutil.which("make") is None, reason="needs make")
@pytest.mark.parametrize("target", MAKE_TARGETS)
def test_the_data_targets_write_the_manifest_entries_of_what_they_make(target):
    """`make -n`: every train/study command's outputs (--out, --record, --save-model) are listed
    by a manifest command that follows it."""
    proc = subprocess.run(["make", "-n", "--always-make", target], cwd=ROOT, capture_output=True, text=True,
                          check=True)
    made, listed = [], []
    for line in proc.stdout.replace("\\\n", " ").splitlines():  # a recipe's continued lines as one
        if re.search(r"-m msr_tutorial (train|study) ", line):
            made += re.findall(r"--(?:out|record|save-model) (\S+)", line)
        elif "-m msr_tutorial.manifest " in line:
            listed += [p for p in line.split("-m msr_tutorial.manifest ", 1)[1].split() if made]
    assert made, proc.stdout
    for out in made:
        assert any(out == p or out.startswith(p.rstrip("/") + "/") for p in listed), (out, proc.stdout)


def test_the_notebook_readers_check_the_committed_files(tmp_path, monkeypatch):
    """data_path, every notebook's way to data/ (recordings and models included: the notebooks pass
    its result to `rollouts_from_recording`, `show` and `load_model`): an edited committed file is one
    line naming it and its make target; so is a missing one, for a folder any file listed under it."""
    import msr_tutorial
    from msr_tutorial.checkpoints import load_model

    rrd, model = "recordings/maze_dqn_msr.rrd", "models/maze_dqn_msr/dqn_msr2_s0.pt"
    data = _data_copy(tmp_path, "recordings", "models", "lunar_study", copies={rrd, model})
    monkeypatch.setattr(msr_tutorial, "DATA", data)
    assert msr_tutorial.data_path(*rrd.split("/")) == data / rrd
    assert msr_tutorial.data_path("lunar_study") == data / "lunar_study"
    _flip_a_byte(data / rrd)
    with pytest.raises(ValueError) as e:
        msr_tutorial.data_path(*rrd.split("/"))
    line = _one_line(e.value)
    assert f"{data / rrd}" in line and "make data/recordings/maze_dqn_msr.rrd" in line, line
    _flip_a_byte(data / model)  # checked by data_path, before load_model reads it
    with pytest.raises(ValueError) as e:
        load_model(msr_tutorial.data_path(*model.split("/")))
    assert "MANIFEST.sha256" in _one_line(e.value)
    (data / "lunar_study" / "eta_sweep" / "evals.csv.gz").unlink()  # a folder: every entry under it is there
    with pytest.raises(FileNotFoundError) as e:
        msr_tutorial.data_path("lunar_study")
    line = _one_line(e.value)
    assert f"{data / 'lunar_study/eta_sweep/evals.csv.gz'} is missing" in line, line
    assert "git checkout -- data/lunar_study/eta_sweep/evals.csv.gz" in line and "make lunar-study" in line, line


def test_read_part_names_a_missing_part_and_its_make_target(tmp_path, monkeypatch):
    """Even without the manifest (deleted): a missing file of the repository's data/ is one line."""
    from msr_tutorial import manifest

    data = _data_copy(tmp_path, PART)
    (data / MANIFEST).unlink(missing_ok=True)
    monkeypatch.setattr(manifest, "DATA", data)  # this copy stands for the repository's data/
    for name in ("records.csv.gz", "config.json"):
        (data / PART / name).unlink()
    with pytest.raises(FileNotFoundError) as e:
        read_part(data / PART)
    line = _one_line(e.value)
    assert f"{data / PART / 'records.csv.gz'} is missing" in line and "make uav-study" in line, line


# Item 8: a notebook with a study part missing stops at its first reading cell, with one line.

def _first_data_cell(notebook: dict) -> int:
    """The index of a notebook's first code cell that calls data_path (each notebook's first read of data/)."""
    return next(i for i, c in enumerate(notebook["cells"])
                if c["cell_type"] == "code" and "data_path(" in "".join(c["source"]))


def test_notebook_04b_with_a_part_missing_stops_with_one_line_in_its_first_reading_cell(tmp_path, monkeypatch):
    """Run All (nbclient stops at the first error, as JupyterLab's kernel aborts the queued cells):
    the first cell that reads data/ fails with one line naming the missing file and `make
    uav-study`; no later cell runs, so none fails with a NameError."""
    import nbformat
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError

    missing = "uav_study/short/double"
    data = _data_copy(tmp_path, "uav_study")
    shutil.rmtree(data / missing)
    path = next((ROOT / "notebooks").glob("04b_*.ipynb"))
    nb = nbformat.read(path, as_version=4)
    first = _first_data_cell(nb)
    nb.cells.insert(0, nbformat.v4.new_code_cell(f"import msr_tutorial, pathlib\n"
                                                 f"msr_tutorial.DATA = pathlib.Path({str(data)!r})"))
    first += 1
    for cell in nb.cells:  # the saved outputs of the full run: a cell that runs now gets its own
        if cell.cell_type == "code":
            cell.outputs, cell.execution_count = [], None
    monkeypatch.setenv("MSR_QUICK", "1")
    monkeypatch.setenv("RERUN_NOTEBOOK_ASSET", "serve-local")
    client = NotebookClient(nb, kernel_name="msr-tutorial", timeout=300,
                            resources={"metadata": {"path": str(path.parent)}})
    with pytest.raises(CellExecutionError):
        client.execute()
    errors = [(i, o) for i, c in enumerate(nb.cells) if c.cell_type == "code"
              for o in c.get("outputs", []) if o["output_type"] == "error"]
    assert [i for i, _ in errors] == [first], errors
    (i, error), = errors
    assert len(error["traceback"]) == 1, "\n".join(error["traceback"])
    line = error["traceback"][0]
    assert f"{data / missing}/" in line and "make uav-study" in line and "git checkout -- data/" in line, line
    assert all(not c.get("outputs") and c.get("execution_count") is None
               for c in nb.cells[first + 1:] if c.cell_type == "code")  # nothing after it ran: no NameError


@pytest.mark.parametrize("number", ["00", "01", "02", "03", "04a"])
def test_each_notebooks_first_reading_cell_fails_with_one_line(tmp_path, monkeypatch, number, capsys):
    """Notebooks 00-04a: the file (or a file of the folder) the first data_path(...) of the first
    reading cell names is removed; that cell, run by IPython, fails at once with one line naming it
    and its make target (their later reads go through what that cell returned, checked there)."""
    from IPython.core.interactiveshell import InteractiveShell

    import msr_tutorial

    path = next((ROOT / "notebooks").glob(f"{number}_*.ipynb"))
    nb = json.loads(path.read_text())
    source = "".join(nb["cells"][_first_data_cell(nb)]["source"])
    args = re.search(r"data_path\(([^)]*)\)", source)[1]
    named = "/".join(re.findall(r'"([^"]*)"', args))
    data = _data_copy(tmp_path, named.split("/")[0])
    removed = named if (data / named).is_file() else _committed(named)[-1]
    (data / removed).unlink()
    monkeypatch.setattr(msr_tutorial, "DATA", data)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    shell = InteractiveShell.instance()
    try:
        result = shell.run_cell("from msr_tutorial import data_path\n" + source)
    finally:
        InteractiveShell.clear_instance()
    shown = capsys.readouterr().out.strip()
    assert isinstance(result.error_in_exec, FileNotFoundError), (result.error_in_exec, shown)
    assert len(shown.splitlines()) == 1, shown
    from msr_tutorial import manifest

    assert f"{data / removed} is missing" in shown and manifest.remake(removed) in shown, shown
