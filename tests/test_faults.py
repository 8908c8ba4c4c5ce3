"""Faults a demanding user meets: a full disk, kills and signals, damaged or crafted files, bad input.

Each test states the fault and what must hold: one clear line (exit 2 from the command line, a
ValueError or OSError naming the file from the API), no lost result, no file left half-written
under its final name, no code run from a file. The full disk is a real tiny tmpfs where this
process may mount one (root); elsewhere a patched `os.fsync` raises ENOSPC, and the mount variants
are skipped.
"""

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from helpers import QUICK, cli, one_line_error

from msr_tutorial import Config, msr_reward, read_records, train
from msr_tutorial.checkpoints import load_model, read_checked, save_models, write_checked
from msr_tutorial.record import record_model, rollouts_from_recording
from msr_tutorial.records import COLUMNS, write_records
from msr_tutorial.runs import load_checkpoint
from msr_tutorial.train import Trainer, check_memory

COLUMNS_LIST = list(COLUMNS)

ROOT = Path(__file__).resolve().parents[1]
SMALL = dict(episodes=20, learning_starts=50, buffer_size=500, eps_decay_steps=300, hidden=(8,))


def leftovers(*dirs):
    return sorted(str(p) for d in dirs for p in Path(d).glob(".*") if p.name.endswith((".tmp", ".partial")))


def disk_full_after(monkeypatch, n_ok: int):
    """Let `n_ok` more files be written (fsync'd), then every write fails as on a full disk."""
    calls = {"n": 0}
    real = os.fsync

    def fsync(fd):
        calls["n"] += 1
        if calls["n"] > n_ok:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real(fd)

    monkeypatch.setattr(os, "fsync", fsync)


@pytest.fixture
def tiny_fs(tmp_path):
    """A 256 KB tmpfs (root only), and a function that fills it to leave `free` bytes."""
    mnt = tmp_path / "fs"
    mnt.mkdir()
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mnt)], capture_output=True)
    if proc.returncode:
        pytest.skip("cannot mount a tmpfs here (not root): the patched-fsync tests cover the same paths")

    def fill(free: int):
        (mnt / "filler").unlink(missing_ok=True)
        avail = os.statvfs(mnt).f_bavail * os.statvfs(mnt).f_frsize
        with open(mnt / "filler", "wb") as f:
            f.write(b"\0" * max(0, avail - free))

    yield mnt, fill
    subprocess.run(["umount", "-l", str(mnt)], check=False)


# 1. A full disk loses no result ----------------------------------------------------------------------------------


def test_full_disk_while_writing_the_table_is_one_line_and_leaves_the_checkpoint(tmp_path, monkeypatch, capsys):
    args = ["train", "--seeds", "0-1", *QUICK, "--episodes", "30", "--checkpoint-every", "100", "--out", tmp_path]
    # Writes: config.json, then records.csv and checkpoint.pt every 100 steps, ... the disk fills after 3.
    disk_full_after(monkeypatch, 3)
    code, _, err = cli(args, capsys)
    one_line_error(code, err, "cannot write", "No space left on device", "--resume")
    assert leftovers(tmp_path) == []
    load_checkpoint(tmp_path / "checkpoint.pt", Config(**json.loads((tmp_path / "config.json").read_text())["config"]))
    monkeypatch.undo()  # space freed
    assert cli([*args, "--resume"], capsys)[0] == 0
    assert cli(["train", "--seeds", "0-1", *QUICK, "--episodes", "30", "--out", tmp_path / "ref"], capsys)[0] == 0
    assert read_records(tmp_path / "records.csv").equals(read_records(tmp_path / "ref" / "records.csv"))


def test_full_disk_while_saving_models_keeps_the_results_and_a_rerun_saves_them(tmp_path, monkeypatch, capsys):
    out, models = tmp_path / "run", tmp_path / "models"
    args = ["train", "--seeds", "0-7", *QUICK, "--save-model", models, "--out", out]
    disk_full_after(monkeypatch, 1 + 1 + 1 + 3)  # config.json, records.csv, config.json (complete), 3 models
    code, _, err = cli(args, capsys)
    one_line_error(code, err, "cannot write", "No space left", "dqn_s3.pt")
    assert len(read_records(out / "records.csv")) == 8 * 5  # the results came first
    assert json.loads((out / "config.json").read_text())["complete"] is True
    assert len(list(models.glob("*.pt"))) == 3 and leftovers(out, models) == []
    monkeypatch.undo()
    code, stdout, _ = cli([*args, "--resume"], capsys)
    assert code == 0 and "saved 8 models" in stdout and len(list(models.glob("*.pt"))) == 8
    code, stdout, _ = cli([*args, "--resume"], capsys)  # nothing left to do: it says so
    assert code == 0 and "saved" not in stdout and "already complete" in stdout


def test_full_tmpfs_train_and_models(tiny_fs, tmp_path, capsys):
    mnt, fill = tiny_fs
    fill(4096)  # room for config.json, not for the table of 20 agents: refused up front, with the sizes
    code, _, err = cli(["train", "--seeds", "0-19", *QUICK, "--checkpoint-every", "0", "--out", mnt / "a"], capsys)
    one_line_error(code, err, "the record table of 20 agents x 5 episodes needs about 25 KiB on disk", "KiB free")
    assert leftovers(mnt / "a") == []
    fill(4 * 4096)
    code, _, err = cli(["train", "--seeds", "0-7", *QUICK, "--save-model", mnt / "m", "--out", tmp_path / "b"], capsys)
    one_line_error(code, err, "No space left on device", ".pt")
    assert len(read_records(tmp_path / "b" / "records.csv")) == 40 and leftovers(mnt / "m") == []


# 2. A recording on a full disk is an error, never a truncated file under its name --------------------------------

MODEL = ROOT / "data/models/uav_dqn_msr/dqn_msr2_s0.pt"


@pytest.mark.slow
@pytest.mark.parametrize("free", [64 * 1024, 8 * 1024])
def test_full_tmpfs_recording_is_refused_up_front(tiny_fs, free):
    """With a few KB left, rerun's file writer used to block without end, deaf to Ctrl-C and SIGTERM:
    the room is now checked first (in a child process here, so that a hang fails the test)."""
    mnt, fill = tiny_fs
    fill(free)
    for args in (["record", "--model", MODEL, "--episodes", "20", "--out", mnt / "u.rrd"],
                 ["train", "--env", "uav", *QUICK, "--record", mnt / "t.rrd", "--out", mnt / "run"]):
        run = subprocess.run([sys.executable, "-m", "msr_tutorial", *map(str, args)], capture_output=True, text=True,
                             timeout=120, cwd=ROOT)
        one_line_error(run.returncode, run.stderr, "MiB free", "a recording needs at least 16 MiB", ".rrd",
                       "free space")
    assert not (mnt / "u.rrd").exists() and not (mnt / "t.rrd").exists() and leftovers(mnt) == []


def test_a_recording_cut_short_is_not_renamed_into_place(tmp_path, monkeypatch):
    import rerun as rr

    real = rr.RecordingStream.disconnect

    def disconnect_and_lose_the_tail(self):
        real(self)
        for tmp in tmp_path.glob(".*.partial"):
            data = tmp.read_bytes()
            tmp.write_bytes(data[: len(data) // 2])

    monkeypatch.setattr(rr.RecordingStream, "disconnect", disconnect_and_lose_the_tail)
    with pytest.raises(OSError, match="not completely written"):
        record_model(MODEL, tmp_path / "u.rrd", episodes=2)
    assert list(tmp_path.iterdir()) == []


def test_a_training_recording_lost_to_a_full_disk_is_remade_by_resume(tmp_path, monkeypatch, capsys):
    from msr_tutorial import record

    args = ["train", "--seeds", "0", "--msr", *QUICK, "--episodes", "10", "--record-every", "5",
            "--record", tmp_path / "r.rrd", "--out", tmp_path / "r"]

    def cut_short(path, complete=False):
        raise ValueError("no footer")

    monkeypatch.setattr(record, "check_recording_file", cut_short)
    code, _, err = cli(args, capsys)
    one_line_error(code, err, "r.rrd", "not completely written", "--resume")
    assert not (tmp_path / "r.rrd").exists() and len(read_records(tmp_path / "r" / "records.csv")) == 10
    monkeypatch.undo()
    code, out, _ = cli([*args, "--resume"], capsys)
    assert code == 0 and f"wrote {tmp_path / 'r.rrd'}" in out
    assert [r.stage for r in rollouts_from_recording(tmp_path / "r.rrd", "dqn_msr2_s0")] == [5, 10]


# 3. --record with --resume keeps the rollouts from before the interruption ---------------------------------------


def test_record_and_resume_keep_the_earlier_stages(tmp_path, monkeypatch, capsys):
    base = ["train", "--seeds", "0", "--msr", *QUICK, "--episodes", "30", "--checkpoint-every", "50",
            "--record-every", "5"]
    assert cli([*base, "--record", tmp_path / "full.rrd", "--out", tmp_path / "full"], capsys)[0] == 0

    real_run = Trainer.run

    def run_and_stop(self, callbacks=(), progress=True, checkpoint=None):  # Ctrl-C past half way
        def stop(t, rows):
            if t.episode_count.min() >= 17:
                raise KeyboardInterrupt

        return real_run(self, [*callbacks, stop], progress, checkpoint)

    monkeypatch.setattr(Trainer, "run", run_and_stop)
    code, _, err = cli([*base, "--record", tmp_path / "r.rrd", "--out", tmp_path / "r"], capsys)
    monkeypatch.undo()
    assert code == 130 and "--resume" in err and not (tmp_path / "r.rrd").exists()
    assert leftovers(tmp_path) == [] and list(tmp_path.glob(".r.rrd.stages/stage_*.pt"))
    assert cli([*base, "--record", tmp_path / "r.rrd", "--out", tmp_path / "r", "--resume"], capsys)[0] == 0
    stages = [r.stage for r in rollouts_from_recording(tmp_path / "r.rrd", "dqn_msr2_s0")]
    assert stages == [r.stage for r in rollouts_from_recording(tmp_path / "full.rrd", "dqn_msr2_s0")]
    assert stages == [5, 10, 15, 20, 25, 30]
    assert not list(tmp_path.glob(".*.stages"))  # removed once the recording is written


# 4 and 5. Checkpoints and models are checked (SHA-256) and read weights-only ------------------------------------


@pytest.fixture
def interrupted(tmp_path):
    config = Config(seeds=(0,), checkpoint_every=50, **SMALL)

    def stop(trainer, rows):
        if trainer.global_step > 120:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(config, tmp_path, callbacks=[stop], progress=False)
    return config, tmp_path / "checkpoint.pt"


def test_changed_bytes_in_a_checkpoint_are_detected(interrupted):
    config, ckpt = interrupted
    envelope = torch.load(ckpt, weights_only=True)
    envelope["payload"][-5000:-4996] ^= 0xFF  # 4 bytes of the weights and buffers
    torch.save(envelope, ckpt)
    with pytest.raises(ValueError, match=f"checkpoint {ckpt} is damaged .*checksum.*delete it"):
        train(config, ckpt.parent, resume=True, progress=False)


@pytest.mark.parametrize("damage", ["empty", "truncated", "random", "flipped"])
def test_a_damaged_checkpoint_is_one_line_from_the_command_line(interrupted, damage, capsys):
    config, ckpt = interrupted
    data = ckpt.read_bytes()
    data = {"empty": b"", "truncated": data[: len(data) // 2], "random": np.random.default_rng(0).bytes(5000),
            "flipped": data[:3000] + bytes(b ^ 0xFF for b in data[3000:3004]) + data[3004:]}[damage]
    ckpt.write_bytes(data)
    expected = "is empty" if damage == "empty" else "cannot be read|is damaged|not a file saved by torch"
    with pytest.raises(ValueError, match=expected):
        load_checkpoint(ckpt, config)
    code, _, err = cli(["train", "--seeds", "0", "--episodes", "20", "--learning-starts", "50", "--buffer-size", "500",
                        "--eps-decay-steps", "300", "--hidden", "8", "--checkpoint-every", "50", "--no-progress",
                        "--out", ckpt.parent, "--resume"], capsys)
    one_line_error(code, err, str(ckpt), "delete it")


def test_changed_bytes_in_a_model_file_are_detected(tmp_path):
    trainer = Trainer(Config(seeds=(0,), **SMALL))
    (path,) = save_models(trainer, tmp_path)
    load_model(path)
    envelope = torch.load(path, weights_only=True)
    envelope["payload"][-600:-596] ^= 0x55
    torch.save(envelope, path)
    with pytest.raises(ValueError, match="model file .* is damaged .*checksum"):
        load_model(path)
    state = read_checked(ROOT / "data/models/maze_dqn_msr/dqn_msr2_s0.pt", "model file", "", legacy=True)
    assert state["format"] == "msr_tutorial.model/1"  # the files saved before the checksum still load


class _Payload:
    def __reduce__(self):
        return os.system, (f"touch {_Payload.marker}",)


def test_a_crafted_model_file_runs_no_code(tmp_path):
    _Payload.marker = tmp_path / "ran"
    torch.save({"format": "msr_tutorial.model/1", "evil": _Payload()}, tmp_path / "m.pt")
    with pytest.raises(ValueError, match="cannot be read .*UnpicklingError"):
        load_model(tmp_path / "m.pt")
    # the same pickle inside a checked envelope, with a checksum that matches: still refused
    import hashlib
    import io
    buf = io.BytesIO()
    torch.save({"format": "msr_tutorial.model/1", "evil": _Payload()}, buf)
    data = buf.getvalue()
    torch.save({"format": "msr_tutorial.sha256/1", "sha256": hashlib.sha256(data).hexdigest(),
                "payload": torch.frombuffer(bytearray(data), dtype=torch.uint8)}, tmp_path / "e.pt")
    with pytest.raises(ValueError, match="cannot be read .*UnpicklingError"):
        load_model(tmp_path / "e.pt")
    assert not (tmp_path / "ran").exists()


# 6. Damaged run files give one line naming the file and the way forward -----------------------------------------


@pytest.fixture
def done_run_args(done_run):
    """`conftest.done_run` (a copy of the session's finished run) and the command that made it."""
    return ["train", "--seeds", "0-1", *QUICK, "--out", done_run], done_run


@pytest.mark.parametrize("content", ["{}", "[]", '{"config": {"seeds": [0, 1]', "",
                                     '{"config": {}, "complete": "yes"}'])
def test_a_damaged_config_json_names_the_file(done_run_args, content, capsys):
    args, out = done_run_args
    (out / "config.json").write_text(content)
    code, _, err = cli([*args, "--resume"], capsys)
    one_line_error(code, err, str(out / "config.json"))


def _cut(lines):
    return lines[:-1]


def _short_row(lines):
    return lines[:5] + [lines[5].rsplit(",", 3)[0]] + lines[6:]


def _garbage_bool(lines):
    return lines[:3] + [lines[3].replace(",dqn,0,", ",dqn,maybe,")] + lines[4:]


@pytest.mark.parametrize("edit, words", [
    (_cut, ["holds 9 rows", "2 agents x 5 episodes = 10"]),
    (_short_row, ["data row 5"]),
    (_garbage_bool, ["data row 3", "'maybe' is not 0 or 1"]),
])
def test_a_completed_run_verifies_its_table_before_trusting_it(done_run_args, edit, words, capsys):
    args, out = done_run_args
    lines = (out / "records.csv").read_text().splitlines()
    (out / "records.csv").write_text("\n".join(edit(lines)) + "\n")
    code, stdout, err = cli([*args, "--resume"], capsys)
    one_line_error(code, err, str(out / "records.csv"), "delete it and rerun", *words)
    (out / "records.csv").unlink()  # the way forward works: the run is remade
    assert cli([*args, "--resume"], capsys)[0] == 0 and len(read_records(out / "records.csv")) == 10


def test_a_value_changed_by_hand_in_a_completed_table_is_found(done_run_args, capsys):
    """A return edited to another plausible number passes every range check: the table's SHA-256 in
    config.json finds it."""
    args, out = done_run_args
    assert "sha256" in json.loads((out / "config.json").read_text())
    lines = (out / "records.csv").read_text().splitlines()
    fields = lines[4].split(",")
    fields[COLUMNS_LIST.index("raw_return")] = "999.0"
    (out / "records.csv").write_text("\n".join(lines[:4] + [",".join(fields)] + lines[5:]) + "\n")
    code, _, err = cli([*args, "--resume"], capsys)
    one_line_error(code, err, str(out / "records.csv"), "changed after its run completed", "delete it and rerun")
    (out / "records.csv").unlink()
    assert cli([*args, "--resume"], capsys)[0] == 0


def _negative_steps(lines):
    fields = lines[5].split(",")
    fields[7] = "-5"  # steps
    return lines[:5] + [",".join(fields)] + lines[6:]


def test_a_completed_run_refuses_impossible_values(done_run_args, capsys):
    args, out = done_run_args
    lines = (out / "records.csv").read_text().splitlines()
    (out / "records.csv").write_text("\n".join(_negative_steps(lines)) + "\n")
    code, _, err = cli([*args, "--resume"], capsys)
    one_line_error(code, err, str(out / "records.csv"), "data row 5 has steps -5", "delete it and rerun")


@pytest.mark.parametrize("damage", ["empty", "random", "other agent"])
def test_a_completed_run_verifies_its_model_files(tmp_path, damage, capsys):
    args = ["train", "--seeds", "0-1", *QUICK, "--out", tmp_path / "run", "--save-model"]
    assert cli(args, capsys)[0] == 0
    models = tmp_path / "run" / "models"
    target = models / "dqn_s0.pt"
    if damage == "empty":
        target.write_bytes(b"")
    elif damage == "random":
        target.write_bytes(np.random.default_rng(0).bytes(5000))
    else:
        target.write_bytes((models / "dqn_s1.pt").read_bytes())
    code, _, err = cli([*args, "--resume"], capsys)
    one_line_error(code, err, str(target), "delete it and rerun")
    target.unlink()  # the way forward works: the model is saved again
    assert cli([*args, "--resume"], capsys)[0] == 0 and load_model(target)[1]["agent"] == "dqn_s0"


def test_a_completed_run_verifies_its_evaluations(tmp_path, capsys):
    args = ["train", "--seeds", "0-1", *QUICK, "--eval-every", "50", "--eval-episodes", "2", "--out", tmp_path]
    assert cli(args, capsys)[0] == 0
    evals = tmp_path / "evals.csv.gz"
    import gzip
    evals.write_bytes(gzip.decompress(evals.read_bytes()))  # plain text under a .gz name
    code, _, err = cli([*args, "--resume"], capsys)
    one_line_error(code, err, str(evals), "rerun the same command with --resume")


def test_a_gz_name_with_plain_content(tmp_path):
    (tmp_path / "r.csv.gz").write_text(",".join(COLUMNS) + "\n")
    with pytest.raises(ValueError, match="r.csv.gz is not a complete gzip file"):
        read_records(tmp_path / "r.csv.gz")


# 8. Sizes past what the machine holds are refused before any allocation ----------------------------------------


def test_oversized_runs_are_refused_up_front(tmp_path, capsys):
    for extra in (["--seeds", str(2**63)], ["--seeds", "0-100000"], ["--hidden", "100000,100000"]):
        code, _, err = cli(["train", *QUICK, *extra, "--out", tmp_path / "x"], capsys)
        one_line_error(code, err)
    with pytest.raises(ValueError, match="needs at least .* (GiB|TiB) .*fewer seeds"):
        check_memory(Config(seeds=range(10_000), hidden=(4096, 4096)), 10_000, 4, 4)


# 9. Leftovers: temporary files of killed runs are cleaned, SIGTERM is handled ------------------------------------


def test_stale_temporaries_of_a_killed_run_are_removed_at_the_next_start(interrupted):
    config, ckpt = interrupted
    out = ckpt.parent
    for name in (".checkpoint.pt.abc123.tmp", ".records.csv.x.tmp", ".config.json.y.tmp"):
        (out / name).write_bytes(b"half")
    (out / "mine.tmp").write_bytes(b"not ours")
    train(config, out, resume=True, progress=False)
    assert leftovers(out) == [] and (out / "mine.tmp").exists()


def test_an_error_while_recording_leaves_no_partial_file(tmp_path, monkeypatch, capsys):
    from msr_tutorial import scenes

    def fail(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(scenes.UAVScene, "rollouts", fail)
    code, _, err = cli(["record", "--model", MODEL, "--out", tmp_path / "u.rrd"], capsys)
    assert code == 130 and "no recording was written" in err and "--resume" not in err
    assert list(tmp_path.iterdir()) == []


def test_rerun_failing_to_write_the_first_messages_is_one_line(tmp_path, monkeypatch, capsys):
    """With no space at all, rerun's `save` itself fails (a RuntimeError from its file writer)."""
    import rerun as rr

    def no_space(self, *a, **k):
        raise RuntimeError("Failed to encode LogMsg: Failed to write: No space left on device (os error 28)")

    monkeypatch.setattr(rr.RecordingStream, "save", no_space)
    code, _, err = cli(["record", "--model", MODEL, "--out", tmp_path / "u.rrd"], capsys)
    one_line_error(code, err, "u.rrd")
    assert "Traceback" not in err and list(tmp_path.iterdir()) == []


def test_a_directory_as_the_recording_is_refused_up_front(tmp_path, capsys):
    (tmp_path / "d.rrd").mkdir()
    code, _, err = cli(["record", "--model", MODEL, "--out", tmp_path / "d.rrd"], capsys)
    one_line_error(code, err, "d.rrd", "is a directory")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.rrd"]


def test_sigterm_is_handled_like_ctrl_c(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "msr_tutorial", "train", "--seeds", "0", "--episodes", "100000",
                             "--checkpoint-every", "200", "--no-progress", "--record", str(tmp_path / "r.rrd"),
                             "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    deadline = time.time() + 60
    while not (out / "checkpoint.pt").exists() and time.time() < deadline:
        time.sleep(0.1)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143 and "terminated (SIGTERM); continue with the same command plus --resume" in err
    assert "Traceback" not in err and leftovers(out, tmp_path) == [] and (out / "checkpoint.pt").exists()


# 10. Each command's interruption message fits it ---------------------------------------------------------------


def test_interrupted_study_and_replay_do_not_advise_resume(monkeypatch, tmp_path, capsys):
    from msr_tutorial import jobs

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(jobs, "run_study_jobs", interrupted)
    code, _, err = cli(["study", "uav", "--out", tmp_path], capsys)
    assert code == 130 and "--resume" not in err and "run the same command again" in err
    monkeypatch.setattr(subprocess, "Popen", interrupted)
    code, _, err = cli(["replay", ROOT / "data/recordings/maze_dqn_msr.rrd"], capsys)
    assert code == 130 and "--resume" not in err


# 11. replay --web listens on this machine only, unless told; replay checks the file ----------------------------


class FakeViewer:
    """Stands in for the `rerun` viewer process: records its command; `wait` may raise (Ctrl-C)."""

    def __init__(self, calls, interrupt=False):
        self.calls, self.interrupt, self.terminated = calls, interrupt, False

    def __call__(self, cmd, **kwargs):
        self.calls.append(cmd)
        self.kwargs = kwargs
        return self

    def wait(self, timeout=None):
        if self.interrupt and not self.terminated:
            raise KeyboardInterrupt
        return 0

    def poll(self):
        return 0 if self.terminated or not self.interrupt else None

    def terminate(self):
        self.terminated = True


def test_an_interrupted_replay_closes_its_viewer(monkeypatch, capsys):
    viewer = FakeViewer([], interrupt=True)
    monkeypatch.setattr(subprocess, "Popen", viewer)
    code, _, err = cli(["replay", "--web", ROOT / "data/recordings/maze_dqn_msr.rrd"], capsys)
    assert code == 130 and "the viewer was closed" in err and viewer.terminated  # no server left listening


def test_replay_binds_localhost_and_checks_the_file(monkeypatch, tmp_path, capsys):
    calls = []
    monkeypatch.setattr(subprocess, "Popen", FakeViewer(calls))
    rrd = ROOT / "data/recordings/maze_dqn_msr.rrd"
    assert cli(["replay", "--web", rrd], capsys)[0] == 0
    assert calls[-1][-4:] == ["--serve-web", "--bind", "127.0.0.1", str(rrd)]
    assert cli(["replay", "--web", "--bind", "0.0.0.0", rrd], capsys)[0] == 0 and "0.0.0.0" in calls[-1]
    assert cli(["replay", rrd], capsys)[0] == 0 and "--bind" not in calls[-1]
    (tmp_path / "x.rrd").write_text("not a recording")
    code, _, err = cli(["replay", tmp_path / "x.rrd"], capsys)
    one_line_error(code, err, "is not a rerun recording")
    (tmp_path / "cut.rrd").write_bytes(rrd.read_bytes()[: rrd.stat().st_size // 2])  # a copy cut short
    code, _, err = cli(["replay", tmp_path / "cut.rrd"], capsys)
    one_line_error(code, err, "cut.rrd is incomplete", "remake it")
    assert len(calls) == 3


def test_messages_name_the_option_the_user_gave(tmp_path, capsys):
    code, _, err = cli(["train", *QUICK, "--record", tmp_path / "x.rrd", "--record-every", "0", "--out",
                        tmp_path / "a"], capsys)
    one_line_error(code, err, "record_every (--record-every) must be an integer >= 1")
    for seed, episodes, words in (("99999999999999999999", "1", "seed must be an integer in"),
                                  (str(2**63 - 1), "2", "seed + episodes - 1 must be at most")):
        code, _, err = cli(["record", "--model", MODEL, "--seed", seed, "--episodes", episodes, "--out",
                            tmp_path / "r.rrd"], capsys)
        one_line_error(code, err, words)
    (tmp_path / "afile").write_text("")
    code, _, err = cli(["train", *QUICK, "--save-model", tmp_path / "afile", "--out", tmp_path / "b"], capsys)
    one_line_error(code, err, "model_dir (--save-model)", "is a file, not a folder", "give another folder")
    code, _, err = cli(["train", *QUICK, "--out", tmp_path / "afile"], capsys)
    one_line_error(code, err, "out_dir (--out)", "is a file, not a folder")
    code, _, err = cli(["record", "--model", ROOT / "data/maze_eta_sweep/config.json", "--out", tmp_path / "r.rrd"],
                       capsys)
    one_line_error(code, err, "config.json is not a file saved by torch", "save it again")
    assert "Error:" not in err  # no Python exception text inside the line


def test_a_full_disk_mentions_a_checkpoint_only_where_there_is_one(tmp_path, monkeypatch, capsys):
    disk_full_after(monkeypatch, 0)  # not even config.json
    code, _, err = cli(["train", *QUICK, "--out", tmp_path / "a"], capsys)
    one_line_error(code, err, "No space left", "--resume")
    assert "checkpoint" not in err


def test_replay_web_prints_one_line_and_runs_the_viewer_itself(monkeypatch, capsys):
    """One line: the viewer's address with its options (no welcome screen, no saved state); rerun's own
    INFO lines off; the viewer binary started directly (terminating a `python -m rerun` wrapper would
    leave the viewer running)."""
    from msr_tutorial.__main__ import WEB_VIEWER_OPTIONS, rerun_binary

    calls = []
    viewer = FakeViewer(calls)
    monkeypatch.setattr(subprocess, "Popen", viewer)
    monkeypatch.delenv("RUST_LOG", raising=False)
    code, out, _ = cli(["replay", "--web", ROOT / "data/recordings/maze_dqn_msr.rrd"], capsys)
    assert code == 0 and out.count("\n") == 1
    cmd = calls[-1]  # 9090 and 9876 unless another viewer on this machine holds them
    port, grpc = cmd[cmd.index("--web-viewer-port") + 1], cmd[cmd.index("--port") + 1]
    assert f"http://127.0.0.1:{port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy" + WEB_VIEWER_OPTIONS in out
    assert cmd[0] == rerun_binary() and Path(rerun_binary()).is_file()
    assert viewer.kwargs["env"]["RUST_LOG"] == "warn"


# 12. --out '', a refused resume names the field, --threads does not block a resume -----------------------------


def test_out_and_resume_checks(done_run_args, capsys):
    args, out = done_run_args
    for command in (["train", *QUICK], ["study", "uav"]):
        code, _, err = cli([*command, "--out", ""], capsys)
        one_line_error(code, err, "--out must name a folder")
    code, _, err = cli([*args, "--resume", "--gamma", "0.5"], capsys)
    one_line_error(code, err, "gamma: saved 0.9, given 0.5")
    assert cli([*args, "--resume", "--threads", "2"], capsys)[0] == 0
    assert cli([*args, "--resume", "--checkpoint-every", "7"], capsys)[0] == 0  # does not change results either


# 13. The API checks what it is given ---------------------------------------------------------------------------


def test_api_inputs(tmp_path):
    table = {c: [1, 2] for c in COLUMNS}
    table["agent"] = ["a"]
    with pytest.raises(ValueError, match="same length"):
        write_records(tmp_path / "r.csv", table)
    config = Config(episodes=np.int32(3), lr=np.float32(0.5), msr=np.bool_(True))
    assert type(config.episodes) is int and type(config.lr) is float and type(config.msr) is bool
    json.dumps(config.__dict__)
    for bad in ("10", b"10", ["1", "2"], True):
        with pytest.raises(ValueError, match="r_t must be"):
            msr_reward(bad, 1.0, 2)
    with pytest.raises(ValueError, match="eta must be"):
        msr_reward(1.0, 1.0, "2")
    assert write_checked and msr_reward(np.float32(10), 1, 2) == pytest.approx(14.4415, abs=1e-3)
