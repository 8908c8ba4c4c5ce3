"""`python -m msr_tutorial doctor`: every check passes in this venv, and each problem fails with its name."""

import io
import json
import os
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest

from msr_tutorial import doctor

ROOT = doctor.ROOT
URL = "https://app.rerun.io/version/0.41.0/notebook/widget.js"


@pytest.mark.slow
def test_every_check_passes_here_and_a_failing_one_is_one_line():
    """`python -m msr_tutorial doctor` in this venv: every check ok, in this order; then a failing check
    (a viewer asset URL): exit status 1, its line, no traceback, also as a plain script (no package
    import first)."""
    env = {k: v for k, v in os.environ.items() if k != "RERUN_NOTEBOOK_ASSET"}
    proc = subprocess.run([sys.executable, "-m", "msr_tutorial", "doctor"], capture_output=True, text=True,
                          timeout=120, env=env, cwd=ROOT)
    assert proc.returncode == 0 and proc.stderr == "", proc.stdout + proc.stderr
    lines = proc.stdout.splitlines()
    assert all(line.startswith("ok   ") for line in lines[:-1]), proc.stdout
    assert lines[-1] == f"all {len(lines) - 1} checks passed: this machine is ready for the notebooks"
    names = [line[5:].split(":")[0].split(" (")[0] for line in lines[:-1]]
    assert names == ["python", "platform", "packages", "kernel msr-tutorial", *[f"data/{f}" for f in doctor.DATA_FILES],
                     "rerun viewer assets", "widgets front end", "reproducibility"]
    proc = subprocess.run([sys.executable, str(ROOT / "msr_tutorial" / "doctor.py")], capture_output=True, text=True,
                          timeout=120, env={**env, "RERUN_NOTEBOOK_ASSET": URL}, cwd=ROOT)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    assert f"FAIL rerun viewer assets: RERUN_NOTEBOOK_ASSET={URL}" in proc.stdout
    # versions, packages, kernel; the data/ folders; assets, widgets, reproducibility
    total = 4 + len(doctor.DATA_FILES) + 3
    assert proc.stdout.splitlines()[-1] == f"1 of {total} checks failed: rerun viewer assets"


def test_report_exits_1_when_a_check_fails(monkeypatch):
    """A kernel that is not registered fails its check; `report` prints its line and the summary and
    returns 1 (the whole checklist with a failing check, from the command line: the test above)."""
    check = doctor.check_kernel("no-such-kernel-msr")
    assert not check.ok and check.line().startswith("FAIL kernel no-such-kernel-msr: not registered"), check.line()
    monkeypatch.setattr(doctor, "checks", lambda root, kernel: [doctor.check_python(), doctor.check_kernel(kernel)])
    out = io.StringIO()
    assert doctor.report(kernel="no-such-kernel-msr", file=out) == 1
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("ok   python") and lines[1] == check.line(), lines
    assert lines[-1] == "1 of 2 checks failed: kernel no-such-kernel-msr"


def test_another_python_fails(monkeypatch):
    monkeypatch.setattr(doctor, "PYTHONS", ((3, 98), (3, 99)))
    check = doctor.check_python()
    assert not check.ok and "the course supports Python 3.98 to 3.99" in check.line()


@pytest.mark.parametrize("system, machine, ok, words", [
    ("Linux", "x86_64", True, "Linux x86-64"), ("Windows", "AMD64", True, "Windows x86-64"),
    ("Darwin", "arm64", True, "macOS arm64"),
    ("Linux", "aarch64", False, "Linux aarch64 (ARM) is not supported: box2d"),
    ("Darwin", "x86_64", False, "Intel macOS is not supported: torch 2.13.0 has no wheel"),
    ("FreeBSD", "amd64", False, "FreeBSD amd64 is not a platform the course is checked on")])
def test_doctor_names_the_platform_or_why_it_is_unsupported(system, machine, ok, words):
    check = doctor.check_platform(system, machine)
    assert check.ok is ok and words in check.line(), check.line()


def test_a_wrong_or_missing_package_fails(tmp_path):
    (tmp_path / "environment.txt").write_text("# comment\ntorch==2.13.0  # the CPU build: 2.13.0+cpu passes\n"
                                              "numpy==0.0.1\nno-such-package-msr==1.0\ngymnasium[box2d]==1.4.0\n")
    check = doctor.check_packages(tmp_path)
    assert not check.ok
    assert check.detail == (f"2 not as pinned in environment.txt: numpy {np.__version__} (pinned 0.0.1), "
                            f"no-such-package-msr not installed (pinned 1.0)")
    assert "pip install -r" in check.fix
    (tmp_path / "environment.txt").write_text("numpy>=2\n")
    check = doctor.check_packages(tmp_path)
    assert not check.ok and "line 1 is not a pin (name==version): 'numpy>=2'" in check.detail


def test_a_missing_kernel_fails():
    check = doctor.check_kernel("no-such-kernel-msr")
    assert not check.ok and check.what == "kernel no-such-kernel-msr" and "not registered" in check.detail
    assert f"{sys.executable} -m ipykernel install --sys-prefix --name msr-tutorial" in check.fix


@pytest.mark.parametrize("python, message", [("/no/such/python", "its Python '/no/such/python' does not exist"),
                                             ("/bin/sh", "it runs /bin/sh, not this Python")])
def test_a_kernel_of_another_python_fails(tmp_path, monkeypatch, python, message):
    spec = tmp_path / "kernels" / "msr-other"
    spec.mkdir(parents=True)
    (spec / "kernel.json").write_text(json.dumps({"argv": [python, "-m", "ipykernel_launcher", "-f",
                                                           "{connection_file}"], "display_name": "x",
                                                  "language": "python"}))
    monkeypatch.setenv("JUPYTER_PATH", str(tmp_path))
    check = doctor.check_kernel("msr-other")
    assert not check.ok and message in check.detail, check.line()


def _truncate(path):
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _lfs(path):
    path.write_text("version https://git-lfs.github.com/spec/v1\noid sha256:0123\nsize 3890153\n")


DAMAGE = {"truncate": _truncate, "lfs": _lfs, "delete": lambda p: p.unlink(), "empty": lambda p: p.write_bytes(b"")}


@pytest.mark.slow  # about 6 s: every model loaded, every table unpacked
def test_every_committed_data_file_reads_back_whole():
    """What doctor's data check relies on when a file's SHA-256 is the listed one: the committed bytes
    read back whole with today's readers (`doctor._check_file`: recordings, models, tables, configs
    and the digests they hold)."""
    readers, seen = doctor._readers(), 0
    for folder in doctor.DATA_FILES:
        base = ROOT / "data" / folder
        for path in sorted(p for p in base.rglob("*") if p.is_file() and not any(
                part.startswith(".") for part in p.relative_to(base).parts)):
            doctor._check_file(path, readers)
            seen += 1
    assert seen > 600  # the 676 models among them


@pytest.mark.parametrize("folder, name, damage, message", [
    ("recordings", "lunar_dqn_msr.rrd", "truncate", "is incomplete (no .rrd footer"),
    ("recordings", "maze_dqn_msr.rrd", "delete", "is missing"),
    ("maze_eta_sweep", "records.csv", "truncate", "ends in a partial row"),
    ("maze_eta_sweep", "records.csv", "lfs", "is a git-lfs pointer, not the file itself"),
    ("uav_calibration", "short/records.csv.gz", "truncate", "is not a complete gzip file"),
    ("models", "maze_dqn_msr/dqn_msr2_s0.pt", "truncate", "cannot be read"),
    ("models", "maze_dqn_msr/dqn_s0.pt", "empty", "is empty"),
    ("runs", "uav_dqn_msr/config.json", "truncate", "is not a readable run config"),
])
def test_a_damaged_data_file_fails_with_its_name(tmp_path, folder, name, damage, message):
    shutil.copytree(ROOT / "data" / folder, tmp_path / "data" / folder)
    shutil.copy(ROOT / "data" / "MANIFEST.sha256", tmp_path / "data")  # the other folders' entries: missing there
    by_folder = {c.what.split(" (")[0]: c for c in doctor.check_data(tmp_path)}
    assert by_folder[f"data/{folder}"].ok  # the copy itself is whole
    DAMAGE[damage](tmp_path / "data" / folder / name)
    check = {c.what.split(" (")[0]: c for c in doctor.check_data(tmp_path)}[f"data/{folder}"]
    assert not check.ok and f"data/{folder}/{name}" in check.detail and message in check.detail, check.line()
    assert ("git lfs pull" if damage == "lfs" else f"git checkout -- data/{folder}") in check.fix
    assert str(tmp_path) not in check.detail


def test_several_damaged_files_make_one_line(tmp_path):
    shutil.copytree(ROOT / "data" / "models", tmp_path / "data" / "models")
    shutil.copy(ROOT / "data" / "MANIFEST.sha256", tmp_path / "data")
    for p in sorted((tmp_path / "data" / "models").rglob("*.pt")):
        _lfs(p)
    check = {c.what: c for c in doctor.check_data(tmp_path)}["data/models"]
    assert not check.ok and "(and 5 more: lunar_dqn_msr/dqn_s3.pt, maze_dqn_msr/dqn_msr2_s0.pt, " in check.detail


def test_the_listed_data_files_cover_what_the_notebooks_name():
    listed = {f"{folder}/{n}" for folder, names in doctor.DATA_FILES.items() for n in names}
    named = set()
    for path in sorted((ROOT / "notebooks").glob("*.ipynb")):
        for cell in json.loads(path.read_text())["cells"]:
            for args in re.findall(r"data_path\(([^)]*)\)", "".join(cell["source"])):
                named.add("/".join(re.findall(r'"([^"]*)"', args)))
    assert named and {n.split("/")[0] for n in named} == set(doctor.DATA_FILES)
    for n in named:  # a file the notebooks open is listed; a folder they open holds listed files
        assert n in listed or any(f.startswith(n + "/") for f in listed), n


def test_viewer_assets_missing_or_fetched_from_the_web(tmp_path, monkeypatch):
    monkeypatch.delenv("RERUN_NOTEBOOK_ASSET", raising=False)
    check = doctor.check_viewer_assets(tmp_path)
    assert not check.ok and "static/widget.js, static/re_viewer_bg.wasm missing or damaged" in check.detail
    monkeypatch.setenv("RERUN_NOTEBOOK_ASSET", URL)
    check = doctor.check_viewer_assets()
    assert not check.ok and "the browser would fetch the viewer from there" in check.detail
    monkeypatch.setenv("RERUN_NOTEBOOK_ASSET", "inline")
    assert doctor.check_viewer_assets().ok


def test_widget_extensions_missing(tmp_path):
    check = doctor.check_widgets([tmp_path])
    assert not check.ok
    assert "JupyterLab extension @jupyter-widgets/jupyterlab-manager, anywidget not installed" in check.detail


def _part_copy(tmp_path, records):
    """A copy of doctor.REPRO_PART's config.json with `records` as its table, under tmp_path/data."""
    from msr_tutorial import write_records

    folder = tmp_path / "data" / doctor.REPRO_PART
    folder.mkdir(parents=True)
    shutil.copy(ROOT / "data" / doctor.REPRO_PART / "config.json", folder / "config.json")
    write_records(folder / "records.csv.gz", records)
    return folder


@pytest.mark.slow
def test_reproducibility_says_whether_this_machine_gives_the_committed_digits(tmp_path):
    import dataclasses

    from msr_tutorial import Config, kernels, train

    config = Config(**json.loads((ROOT / "data" / doctor.REPRO_PART / "config.json").read_text())["config"])
    here = train(dataclasses.replace(config, episodes=doctor.REPRO_EPISODES, eval_every=0,
                                      checkpoint_every=0), progress=False)
    _part_copy(tmp_path, here)
    check = doctor.check_reproducibility(tmp_path)
    assert check.ok and kernels.describe(kernels.in_force()) in check.detail
    assert "are the committed ones bit for bit" in check.detail, check.detail
    other = here.assign(td_loss=here["td_loss"] * (1 + 1e-6))  # what another CPU's kernels give
    shutil.rmtree(tmp_path / "data")
    _part_copy(tmp_path, other)
    check = doctor.check_reproducibility(tmp_path)
    assert check.ok and "differ in td_loss" in check.detail and "the paired verdicts held" in check.detail


def test_reproducibility_with_an_unknown_kernel_setting_fails(monkeypatch):
    monkeypatch.setenv("MSR_KERNELS", "turbo")
    check = doctor.check_reproducibility()
    assert not check.ok and "MSR_KERNELS='turbo' is not a kernel setting" in check.detail
