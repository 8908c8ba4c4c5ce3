"""The kernel setting (msr_tutorial.kernels): applied before torch, recorded by every run, and
chunks of a study computed with kernels that cannot give the same tables are never merged."""

import gzip
import json
import os
import platform
import subprocess
import sys

import pytest
from helpers import cli

from msr_tutorial import Config, cluster, kernels, train
from msr_tutorial.runs import resumed_kernels

X86_MKL = platform.machine() in kernels.X86_64 and kernels.in_force()["mkl_branch"] is not None
"""Where the compatible kernels exist and MKL's branch can be read back (Linux and macOS x86-64 builds)."""


def _env(**env) -> dict:
    """This environment without the kernel variables (the tests set them; a capability forced on
    the whole test run must not decide them), plus `env`."""
    unset = (*cluster.KERNEL_VARS, kernels.APPLIED)
    return {**{k: v for k, v in os.environ.items() if k not in unset}, **env}


def _python(code: str, **env):
    done = subprocess.run([sys.executable, "-c", code], env=_env(**env), capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


def _cli(*args, **env):
    return subprocess.run([sys.executable, "-m", "msr_tutorial", *args], env=_env(**env),
                          capture_output=True, text=True, timeout=300)


@pytest.mark.slow
@pytest.mark.skipif(not X86_MKL, reason="the compatible kernels are oneMKL's and ATen's x86-64 ones")
def test_the_compatible_setting_is_in_force_after_import():
    code = "import json, msr_tutorial; print(json.dumps(msr_tutorial.kernels.in_force()))"
    k = json.loads(_python(code, MSR_KERNELS="compatible"))
    assert (k["setting"], k["cpu_capability"], k["mkl_branch"]) == ("compatible", "AVX2", "COMPATIBLE")
    native = json.loads(_python(code, MSR_KERNELS="native"))
    assert native["setting"] == "native" and native["mkl_branch"] != "COMPATIBLE"


@pytest.mark.slow
@pytest.mark.skipif(not X86_MKL, reason="the compatible kernels are oneMKL's and ATen's x86-64 ones")
def test_a_setting_that_came_too_late_is_not_called_compatible():
    code = ("import os, torch; torch.ones(3).sum(); torch.ones(64, 64) @ torch.ones(64, 64); "
            "os.environ['MSR_KERNELS'] = 'compatible'; import msr_tutorial; "
            "print(msr_tutorial.kernels.in_force()['setting'])")
    assert _python(code).strip() == "compatible (not in force)"


def test_an_unknown_setting_is_one_line(tmp_path):
    done = _cli("train", "--episodes", "2", "--out", str(tmp_path / "run"), MSR_KERNELS="fastest")
    assert done.returncode == 2 and "MSR_KERNELS='fastest' is not a kernel setting" in done.stderr
    assert "Traceback" not in done.stderr


def test_a_run_records_the_kernels_it_computed_with(tmp_path):
    train(Config(seeds=(0,), episodes=3, hidden=(8,)), out_dir=tmp_path, progress=False)
    saved = json.loads((tmp_path / "config.json").read_text())
    assert saved["kernels"] == [kernels.in_force()]


@pytest.mark.slow
def test_a_child_process_asking_for_native_kernels_does_not_inherit_the_compatible_ones():
    code = "import msr_tutorial; print(msr_tutorial.kernels.in_force()['setting'])"
    parent = ("import os, subprocess, sys, msr_tutorial; "
              f"print(subprocess.run([sys.executable, '-c', {code!r}], capture_output=True, text=True, "
              "env={**os.environ, 'MSR_KERNELS': 'native'}).stdout.strip())")
    child = _python(parent, MSR_KERNELS="compatible").strip()
    assert child == "native"


def test_the_models_of_a_completed_run_are_not_remade_on_other_kernels(tmp_path):
    config = Config(seeds=(0,), episodes=3, hidden=(8,))
    train(config, out_dir=tmp_path, progress=False)
    saved = json.loads((tmp_path / "config.json").read_text())
    saved["kernels"] = [{**saved["kernels"][0], "cpu": "another CPU"}]
    (tmp_path / "config.json").write_text(json.dumps(saved))
    with pytest.raises(ValueError, match="retrained here its tables would change"):
        train(config, out_dir=tmp_path, resume=True, progress=False, model_dir=tmp_path / "models")


def test_a_resume_with_other_kernels_is_recorded():
    here = kernels.in_force()
    other = {**here, "cpu": "another CPU"}
    assert resumed_kernels([here], here) == [here]
    assert resumed_kernels([here], other) == [here, other]
    assert resumed_kernels(None, here) == [None, here]  # a run made before the record


def test_which_kernels_give_the_same_tables():
    a = {"setting": "native", "cpu_capability": "AVX512", "blas": "mkl", "mkl_branch": "OFF", "torch": "2.13.0+cpu",
         "numpy": "2.4.6", "machine": "x86_64", "cpu": "AMD EPYC"}
    assert kernels.same_results(a, dict(a))
    assert not kernels.same_results(a, {**a, "cpu": "Intel(R) Xeon(R) Platinum"})  # native: one CPU model only
    assert not kernels.same_results(a, {**a, "cpu_capability": "DEFAULT"})
    c = {**a, "setting": "compatible", "cpu_capability": "AVX2", "mkl_branch": "COMPATIBLE"}
    assert kernels.same_results(c, {**c, "cpu": "Intel(R) Xeon(R) Platinum"})  # compatible: any x86-64 CPU
    assert not kernels.same_results(c, {**c, "torch": "2.14.1+cpu"})
    assert kernels.same_results(c, {**c, "torch": "2.13.0", "machine": "AMD64"})  # a CUDA build; Windows
    assert not kernels.same_results(c, {**c, "numpy": "2.3.0"})
    assert kernels.same_results(None, None) and not kernels.same_results(None, a)


STUDY = ["study", "maze", "--parts", "eta_sweep", "--episodes", "3", "--eval-episodes", "1", "--no-progress"]
"""A chunk of the maze study's part on the command line (add --seeds and --out)."""


def _chunks(*runs):
    """Make chunks of the maze study's part side by side, each in a process of its own (a kernel
    setting holds for a whole process): each run is (root, seeds, env)."""
    started = [subprocess.Popen([sys.executable, "-m", "msr_tutorial", *STUDY, "--seeds", seeds, "--out", str(root)],
                                env=_env(**env), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
               for root, seeds, env in runs]
    for run in started:
        _, err = run.communicate(timeout=300)
        assert run.returncode == 0, err[-2000:]


def _merge_args(out, *roots):
    return [*STUDY, "--seeds", "0-1", "--out", str(out), "--merge-chunks", ",".join(str(r) for r in roots)]


@pytest.mark.slow
@pytest.mark.skipif(not X86_MKL, reason="forces ATen's capabilities of x86-64")
def test_chunks_made_with_other_kernels_are_not_merged(tmp_path, capsys):
    """A chunk made with ATen's default kernels beside one made with this CPU's: one line, nothing
    merged (the merge compares the chunks' kernels with each other, so it runs in this process).
    Two chunks made under the compatible setting: merged, the part run whole under it (the three
    runs and the merge in one process under that setting)."""
    _chunks((tmp_path / "a", "0", {}), (tmp_path / "b", "1", {"ATEN_CPU_CAPABILITY": "default"}))
    code, _, err = cli(_merge_args(tmp_path / "merged", tmp_path / "a", tmp_path / "b"), capsys)
    assert code == 2 and "was computed with other kernels" in err, err[-2000:]
    assert "MSR_KERNELS=compatible" in err and "Traceback" not in err
    assert not (tmp_path / "merged" / "eta_sweep" / "config.json").exists()

    runs = [[*STUDY, "--seeds", seeds, "--out", str(tmp_path / root)] for root, seeds in
            (("ca", "0"), ("cb", "1"), ("whole", "0-1"))]
    runs.append(_merge_args(tmp_path / "cmerged", tmp_path / "ca", tmp_path / "cb"))
    _python(f"from msr_tutorial.__main__ import main\nfor args in {runs!r}:\n    assert main(args) == 0, args",
            MSR_KERNELS="compatible")
    merged, whole = tmp_path / "cmerged" / "eta_sweep", tmp_path / "whole" / "eta_sweep"
    for name in ("records.csv.gz", "greedy_eval.csv.gz"):
        assert gzip.decompress((merged / name).read_bytes()) == gzip.decompress((whole / name).read_bytes())
    for run in ("ca", "cb", "whole", "cmerged"):
        setting = json.loads((tmp_path / run / "eta_sweep" / "config.json").read_text())["kernels"][0]["setting"]
        assert setting == "compatible", (run, setting)
