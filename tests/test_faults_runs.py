"""Faults of a run folder (reliability v3): two writers, a run that diverges, a completed run whose
digests were removed, budgets that cannot fit, and Python API calls of the wrong kind.

Each test states the fault and what must hold: one clear line (exit 2 from the command line, a
ValueError naming the parameter or file from the API), nothing marked complete that is not, no
second writer let in. Each failed before the fix it tests (the note of the reliability v3 issue
lists them).
"""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from helpers import QUICK, SMALL, cli, one_line_error

from msr_tutorial import Config, read_records, train
from msr_tutorial.locks import FolderBusy, exclusive, lock_file
from msr_tutorial.runs import accept_run
from msr_tutorial.study import merge_study_chunks, run_study
from msr_tutorial.train import Diverged

ROOT = Path(__file__).resolve().parents[1]
TINY_STUDY = ["--seeds", "0", "--episodes", "3", "--eval-episodes", "2", "--no-progress"]


# 2. A run that diverges is not a success ------------------------------------------------------------------------


@pytest.mark.parametrize("flag, value, words", [
    ("--lr", "1e10", ["lr must be a finite number in (0, 1)", "10000000000.0"]),
    ("--lr", "1e308", ["lr must be"]),
    ("--lr", "1", ["lr must be"]),
    ("--terminal-scale", "1e308", ["terminal_scale must be a finite number in (0, 1000]"]),
    ("--sigma", "1e308", ["sigma must be a finite number in (0, 1)"]),
])
def test_absurd_values_are_refused_up_front(tmp_path, capsys, flag, value, words):
    """Before: exit 0, "wrote 60 rows", every td_loss NaN (σ: a numpy overflow warning)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no RuntimeWarning on the way
        code, _, err = cli(["train", "--env", "maze", "--seeds", "0", "--episodes", "60", "--learning-starts", "32",
                            "--msr", flag, value, "--out", tmp_path / "o", "--no-progress"], capsys)
    one_line_error(code, err, *words)
    assert not (tmp_path / "o" / "config.json").exists()


class HugeRewards(gym.Env):
    """A one-state env whose rewards (1e25) are finite, but whose squared TD errors overflow float32."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(2, np.float32), {}

    def step(self, action):
        self.t += 1
        return np.zeros(2, np.float32), 1e25 * (1 + action), self.t >= 10, False, {}


gym.register("msr_test/HugeRewards-v0", entry_point=HugeRewards)


def test_a_run_that_diverges_stops_with_one_line_and_is_never_complete(tmp_path, capsys):
    """Before: exit 0, every td_loss NaN, config.json "complete": true. After: one line naming the
    agent, the step and the likely cause; the run stays incomplete and a --resume refuses at once."""
    args = ["train", "--env", "msr_test/HugeRewards-v0", "--seeds", "0-1", "--episodes", "40",
            "--learning-starts", "32", "--hidden", "8", "--buffer-size", "500", "--checkpoint-every", "100",
            "--out", tmp_path, "--no-progress"]
    code, out, err = cli(args, capsys)
    one_line_error(code, err, "agent dqn_s0 (and 1 more agents) diverged at global step 32", "TD loss is inf",
                   "likely cause: rewards too large", "not complete")
    saved = json.loads((tmp_path / "config.json").read_text())
    assert saved["complete"] is False and "diverged at global step 32" in saved["diverged"] and "wrote" not in out
    code, _, err = cli([*args, "--resume"], capsys)
    one_line_error(code, err, "holds a run that diverged", "another out_dir")
    with pytest.raises(Diverged, match="dqn_s0 .*diverged"):  # from Python, without a folder, too
        train(Config(env="msr_test/HugeRewards-v0", seeds=(0,), episodes=40, learning_starts=32, hidden=(8,),
                     buffer_size=500), progress=False)


def test_a_run_that_does_not_diverge_has_finite_losses_and_completes(done_run):
    table = read_records(done_run / "records.csv")
    assert json.loads((done_run / "config.json").read_text())["complete"] is True
    assert np.isfinite(table["td_loss"].dropna()).all() and table["td_loss"].notna().any()


# 3. The digests of a completed run cannot be bypassed ----------------------------------------------------------


@pytest.mark.parametrize("edit", [lambda c: c.pop("sha256"), lambda c: c.update(sha256=[]),
                                  lambda c: c.update(sha256=None), lambda c: c.update(sha256={}),
                                  lambda c: c.update(sha256={"records.csv": "not a digest"}),
                                  lambda c: c.update(sha256={"evals.csv.gz": "0" * 64})],
                         ids=["deleted", "list", "null", "empty", "malformed", "other-file"])
def test_a_completed_run_without_well_formed_digests_is_refused(done_run, capsys, edit):
    """Before: with `sha256` deleted (or [] / null) a --resume trusted an edited table."""
    path = done_run / "records.csv"
    lines = path.read_text().splitlines()
    cells = lines[3].split(",")
    cells[6] = "999.0"  # raw_return of one episode, still in range
    path.write_text("\n".join([*lines[:3], ",".join(cells), *lines[4:]]) + "\n")
    config = json.loads((done_run / "config.json").read_text())
    edit(config)
    (done_run / "config.json").write_text(json.dumps(config))
    code, _, err = cli(["train", "--seeds", "0-1", *QUICK, "--out", done_run, "--resume"], capsys)
    one_line_error(code, err, "config.json marks its run complete but holds", "python -m msr_tutorial accept")


def test_an_old_run_without_digests_is_accepted_explicitly(done_run, capsys):
    config = json.loads((done_run / "config.json").read_text())
    digest = config.pop("sha256")
    (done_run / "config.json").write_text(json.dumps(config))  # as a run made before digests were kept
    code, out, _ = cli(["accept", done_run], capsys)
    assert code == 0 and "accepted records.csv" in out
    accepted = json.loads((done_run / "config.json").read_text())
    assert accepted["sha256"] == digest and "vouched" in accepted["sha256_accepted"]
    assert cli(["train", "--seeds", "0-1", *QUICK, "--out", done_run, "--resume"], capsys)[0] == 0
    code, _, err = cli(["accept", done_run], capsys)  # nothing left to accept
    one_line_error(code, err, "has its digests already")
    (done_run / "records.csv").write_text((done_run / "records.csv").read_text().replace(",1,", ",2,", 1))
    code, _, err = cli(["accept", done_run], capsys)  # digests that no longer match are not overwritten
    one_line_error(code, err, "was changed after its run completed")


def test_the_committed_runs_have_well_formed_digests():
    """Every completed run in data/ can be resumed and merged: its digests are there and match."""
    from msr_tutorial.runs import check_digests, read_run_config

    configs = sorted((ROOT / "data").rglob("config.json"))
    assert len(configs) >= 19
    for path in configs:
        check_digests(path.parent, read_run_config(path))


# 5. One writer per run folder ------------------------------------------------------------------------------------


HOLD = textwrap.dedent("""
    import sys, time
    from msr_tutorial.locks import exclusive
    with exclusive(sys.argv[1]):
        print("held", flush=True)
        time.sleep(600)
""")


@pytest.fixture
def holder():
    """Start a process that holds the lock of a folder until it is killed; yields (start, process)."""
    procs = []

    def start(folder):
        proc = subprocess.Popen([sys.executable, "-c", HOLD, str(folder)], stdout=subprocess.PIPE, text=True)
        procs.append(proc)
        assert proc.stdout.readline().strip() == "held"
        return proc

    yield start
    for p in procs:
        p.kill()
        p.wait()


def test_a_second_train_on_one_out_is_refused_naming_the_first(done_run, holder, capsys):
    """Before: two `train --resume` on one --out ran at once."""
    proc = holder(done_run)
    code, _, err = cli(["train", "--seeds", "0-1", *QUICK, "--out", done_run, "--resume"], capsys)
    one_line_error(code, err, f"is in use by pid {proc.pid}", "wait until it has finished")
    proc.send_signal(signal.SIGKILL)  # a killed writer leaves no lock behind
    proc.wait()
    assert cli(["train", "--seeds", "0-1", *QUICK, "--out", done_run, "--resume"], capsys)[0] == 0
    assert not lock_file(done_run).exists()  # released and removed at the end


@pytest.mark.slow
def test_two_trains_at_once_one_is_refused(tmp_path):
    """Two real processes on one --out: while the first trains (its lock file is there; its run is
    minutes long), the second is refused in one line; then the first is stopped (SIGTERM)."""
    args = [sys.executable, "-m", "msr_tutorial", "train", "--seeds", "0-3", *QUICK, "--episodes", "100000",
            "--out", str(tmp_path), "--resume"]
    first = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for _ in range(600):
            if lock_file(tmp_path).exists() or first.poll() is not None:
                break
            time.sleep(0.1)
        assert lock_file(tmp_path).exists(), "the first run took no lock on its folder"
        second = subprocess.run(args, capture_output=True, text=True, timeout=300)
        assert first.poll() is None, "the first run ended before the second was refused"
        assert second.returncode == 2 and f"is in use by pid {first.pid}" in second.stderr, second.stderr
        assert second.stderr.count("\n") == 1
    finally:
        first.terminate()
        assert first.wait(timeout=120) == 143


def test_a_study_and_a_merge_on_a_busy_study_folder_are_refused(tmp_path, holder, capsys):
    """Before: two identical `study` on one root, and `study` racing `--merge-chunks`, all ran at once."""
    proc = holder(tmp_path / "study")
    code, _, err = cli(["study", "maze", "--out", tmp_path / "study", *TINY_STUDY], capsys)
    one_line_error(code, err, "the study folder (--out)", f"in use by pid {proc.pid}")
    with pytest.raises(FolderBusy, match="study folder"):
        merge_study_chunks("maze", tmp_path / "study", "eta_sweep", [tmp_path / "a"], seeds=(0,), episodes=3)
    with pytest.raises(FolderBusy):
        run_study("maze", tmp_path / "study", progress=False, seeds=(0,), episodes=3, eval_episodes=0)
    proc.kill()
    proc.wait()
    assert cli(["study", "maze", "--out", tmp_path / "study", *TINY_STUDY], capsys)[0] == 0


def test_a_second_recorder_of_one_recording_is_refused_before_training(tmp_path, holder, capsys):
    """Before: two recorders into one .rrd both failed ("not completely written") and one deleted the
    other's .partial."""
    rrd = tmp_path / "x.rrd"
    proc = holder(rrd)
    code, _, err = cli(["train", "--seeds", "0", *QUICK, "--record", rrd, "--out", tmp_path / "b"], capsys)
    one_line_error(code, err, "the recording (--record)", f"pid {proc.pid}")
    assert not (tmp_path / "b" / "config.json").exists()  # refused before any training


def test_the_lock_is_reentrant_in_one_process_and_exclusive_across(tmp_path):
    with exclusive(tmp_path), exclusive(tmp_path):  # a study's lock, then its part's train in the same folder
        assert lock_file(tmp_path).exists()
        proc = subprocess.run([sys.executable, "-c", HOLD, str(tmp_path)], capture_output=True, text=True, timeout=120)
        assert proc.returncode == 1 and f"in use by pid {os.getpid()}" in proc.stderr
    assert not lock_file(tmp_path).exists()


# 7, 9. Budgets that cannot fit ----------------------------------------------------------------------------------


def test_a_run_over_the_address_space_limit_is_one_line(tmp_path):
    """Before (`ulimit -v 3000000`): a numpy._ArrayMemoryError traceback; the check ignored RLIMIT_AS."""
    resource = pytest.importorskip("resource")
    if not Path("/proc/self/statm").exists():
        pytest.skip("needs /proc to tell the address space in use")

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (3_000_000 * 1024, resource.RLIM_INFINITY))

    proc = subprocess.run([sys.executable, "-m", "msr_tutorial", "train", "--seeds", "0-9999", "--episodes", "20",
                           "--out", str(tmp_path / "o"), "--no-progress"], preexec_fn=limit, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert "address space" in proc.stderr and "RLIMIT_AS: 2.9 GiB" in proc.stderr and "10000 agents" in proc.stderr


def test_a_budget_whose_table_cannot_fit_is_refused_with_its_size(tmp_path, capsys):
    """Before: `--episodes 1000000000000` started (ETA 12.6 M hours, rows piling up in memory)."""
    code, _, err = cli(["train", "--seeds", "0", "--episodes", "1000000000000", "--out", tmp_path, "--no-progress"],
                       capsys)
    one_line_error(code, err, "the record table of 1 agents x 1,000,000,000,000 episodes needs about", "TiB")
    with pytest.raises(ValueError, match="record table .* needs about .* of memory"):
        train(Config(seeds=(0,), episodes=10**12), progress=False)


# 10. Messages that name what the user gave ---------------------------------------------------------------------


@pytest.fixture
def read_only(tmp_path):
    """A read-only bind mount of a folder (root only): returns (writable source, read-only view)."""
    src, view = tmp_path / "src", tmp_path / "ro"
    src.mkdir()
    view.mkdir()
    if subprocess.run(["mount", "--bind", str(src), str(view)], capture_output=True).returncode:
        pytest.skip("cannot bind-mount here (not root)")
    if subprocess.run(["mount", "-o", "remount,bind,ro", str(view)], capture_output=True).returncode:
        subprocess.run(["umount", "-l", str(view)], check=False)
        pytest.skip("cannot remount read-only here")
    yield src, view
    subprocess.run(["umount", "-l", str(view)], check=False)


def test_study_on_read_only_media(read_only, capsys):
    """Before: a fresh study blamed `model_dir (--save-model)`, an option study does not have; a study
    already complete there was refused the same way. After: the first names --out, the second just
    reports the study complete."""
    src, view = read_only
    code, _, err = cli(["study", "maze", "--out", view / "new", *TINY_STUDY], capsys)
    one_line_error(code, err, "out_dir (--out)", "Read-only file system")
    assert "save-model" not in err
    assert cli(["study", "maze", "--out", src / "done", *TINY_STUDY], capsys)[0] == 0
    code, out, err = cli(["study", "maze", "--out", view / "done", *TINY_STUDY], capsys)
    assert code == 0 and "eta_sweep: 18 rows for 6 agents" in out, err


def test_a_symlink_loop_as_out_is_named(tmp_path, capsys):
    """Before: "File exists"."""
    (tmp_path / "loop").symlink_to(tmp_path / "loop")
    code, _, err = cli(["train", "--seeds", "0", *QUICK, "--out", tmp_path / "loop"], capsys)
    one_line_error(code, err, "is a symbolic link that leads to no folder")
    code, _, err = cli(["study", "maze", "--out", tmp_path / "loop", *TINY_STUDY], capsys)
    one_line_error(code, err, "symbolic link")


def test_an_empty_seed_range_echoes_what_was_given(tmp_path, capsys):
    """Before: "seeds must be a non-empty list ..., got ()". (argparse's refusal: its usage line, then the error.)"""
    code, _, err = cli(["train", "--seeds", "5-3", "--out", tmp_path], capsys)
    assert code == 2 and "Traceback" not in err
    assert "seeds '5-3': the range '5-3' is empty (5 > 3)" in err and "'3-5'" in err


# 11. The Python API: one line each, like the command line -------------------------------------------------------


def test_api_calls_of_the_wrong_kind(tmp_path):
    """Before: the baseline silently dropped; `resume` ignored; AttributeError; pathlib's TypeError."""
    with pytest.raises(ValueError, match=r"baseline=True .* needs msr=True"):
        Config(msr=False, baseline=True)
    with pytest.raises(ValueError, match="resume=True continues the run saved in out_dir: give out_dir"):
        train(Config(**SMALL), resume=True, progress=False)
    with pytest.raises(ValueError, match=r"config must be a Config, e.g. Config\(\*\*\{'env': 'maze'\}\)"):
        train({"env": "maze"})
    with pytest.raises(ValueError, match="out_dir must be a folder's path .* got 123"):
        train(Config(**SMALL), out_dir=123)
    with pytest.raises(ValueError, match="model_dir must be a folder's path"):
        train(Config(**SMALL), model_dir=4.5)
    assert not list(tmp_path.iterdir())


def test_accept_and_its_errors(tmp_path, capsys):
    code, _, err = cli(["accept", tmp_path / "none"], capsys)
    one_line_error(code, err, "no run in", "no config.json")
    with pytest.raises(FileNotFoundError):
        accept_run(tmp_path)

