"""`study … --jobs N`: a study's parts (or chunks of their seeds) side by side, each in its own process,
writing the files they write one after another: byte for byte, resumable, stopped cleanly by Ctrl-C."""

import importlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from helpers import cli

from msr_tutorial import jobs, split
from msr_tutorial.checkpoints import load_model

TINY = ["--seeds", "0", "--episodes", "30", "--eval-episodes", "2", "--no-progress"]


def files(root: Path) -> dict:
    """{relative path: bytes} of a study's files; config.json without `command` (it names --out and
    --jobs) and `chunks` (a merged part lists its chunks' commands)."""
    out = {}
    for p in sorted(root.rglob("*")):
        if p.is_file():
            data = p.read_bytes()
            if p.name == "config.json":
                meta = json.loads(data)
                meta.pop("command")
                meta.pop("chunks", None)
                data = json.dumps(meta, sort_keys=True).encode()
            out[str(p.relative_to(root))] = data
    return out


@pytest.mark.slow
def test_jobs_2_writes_the_files_of_jobs_1_byte_for_byte(tmp_path, capsys):
    args = ["study", "uav", "--parts", "dqn,dqn_terminal", *TINY]
    assert cli([*args, "--out", tmp_path / "seq", "--jobs", "1"], capsys)[0] == 0
    code, out, _ = cli([*args, "--out", tmp_path / "par", "--jobs", "2"], capsys)
    assert code == 0 and "dqn: 60 rows for 2 agents" in out and "dqn_terminal: 30 rows for 1 agents" in out
    seq, par = files(tmp_path / "seq"), files(tmp_path / "par")
    assert len(seq) == 11 and seq == par  # tables, evaluations, greedy evaluations, models, configs
    assert cli([*args, "--out", tmp_path / "par", "--jobs", "2"], capsys)[0] == 0  # complete: read back
    assert files(tmp_path / "par") == par


def test_chunks_of_seeds_side_by_side_merge_into_the_part(tmp_path, capsys):
    """`--chunk-seeds` (a study with fewer parts than cores): the tables byte for byte, the same models."""
    args = ["study", "uav", "--parts", "dqn", "--seeds", "0-1", "--episodes", "30", "--eval-episodes", "2",
            "--no-progress"]
    assert cli([*args, "--out", tmp_path / "seq", "--jobs", "1"], capsys)[0] == 0
    assert cli([*args, "--out", tmp_path / "ch", "--jobs", "2", "--chunk-seeds", "1"], capsys)[0] == 0
    assert not (tmp_path / "ch" / ".chunks").exists()
    seq, ch = files(tmp_path / "seq"), files(tmp_path / "ch")
    assert seq.keys() == ch.keys()
    for name in seq:
        if name.endswith(".pt"):  # re-serialized by the merge: the same weights, not the same bytes
            a, b = load_model(tmp_path / "seq" / name)[0], load_model(tmp_path / "ch" / name)[0]
            assert all(torch.equal(x, y) for x, y in zip(a.q_network.agent_params(0), b.q_network.agent_params(0)))
        else:
            assert seq[name] == ch[name], name


def test_a_part_that_fails_in_its_process_is_one_line(tmp_path, capsys):
    args = ["study", "uav", "--parts", "dqn,dqn_terminal", *TINY, "--out", tmp_path, "--jobs", "2"]
    (tmp_path / "short" / "dqn").mkdir(parents=True)
    (tmp_path / "short" / "dqn" / "config.json").write_text(json.dumps({"config": {"env": "maze"}, "complete": True}))
    code, _, err = cli(args, capsys)
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert "holds a run with another config" in err


def test_memory_caps_the_number_of_jobs(monkeypatch):
    from msr_tutorial.study import part_configs

    configs = list(part_configs("uav", parts=["dqn", "double"], seeds=(0,), episodes=30).values())
    monkeypatch.setattr(jobs, "cores", lambda: 8)
    assert jobs.jobs_for(None, configs) == (2, None)  # one per part at most
    need = jobs._need(configs[0])
    assert need > jobs.PROCESS_MEMORY
    room = (int(1.5 * need), "this machine's 1.5 parts", "")
    monkeypatch.setattr(importlib.import_module("msr_tutorial.train"), "memory_available", lambda: room)
    n, line = jobs.jobs_for(None, configs)
    assert n == 1 and line.startswith("--jobs: 2 parts at once would need about") and "running 1 at a time" in line


def test_jobs_must_be_a_count_and_local(tmp_path, capsys):
    code, _, err = cli(["study", "maze", "--out", tmp_path, "--jobs", "0"], capsys)
    assert code == 2 and "jobs (--jobs) must be an integer >= 1, got 0" in err
    code, _, err = cli(["study", "maze", "--out", tmp_path, "--jobs", "2", "--engine", "ray"], capsys)
    assert code == 2 and "--jobs goes with --engine local" in err


@pytest.mark.slow
def test_ctrl_c_stops_every_part_and_keeps_their_checkpoints(tmp_path):
    """SIGINT to the process group (a terminal's Ctrl-C) while both parts train: exit 130, no part's
    process left, each part's last checkpoint kept for the same command to resume from (a resumed
    run equals an uninterrupted one: tests/test_train.py, tests/test_faults.py)."""
    args = [sys.executable, "-m", "msr_tutorial", "study", "uav", "--parts", "dqn,double", "--seeds", "0",
            "--episodes", "5000", "--eval-episodes", "2", "--checkpoint-every", "500", "--no-progress",
            "--out", str(tmp_path), "--jobs", "2"]  # minutes of work: interrupted long before its end
    # As from a terminal: SIGINT not ignored (a test run may have inherited it ignored, and a Python
    # started with SIGINT ignored keeps it so: no KeyboardInterrupt).
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    checkpoints = [tmp_path / "short" / p / "checkpoint.pt" for p in ("dqn", "double")]
    deadline = time.monotonic() + 240
    while not all(c.exists() for c in checkpoints) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    assert all(c.exists() for c in checkpoints), proc.poll()
    children = subprocess.run(["pgrep", "-g", str(proc.pid)], capture_output=True, text=True).stdout.split()
    assert len(children) >= 2  # the driver (training one part) and a worker process (the other)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "interrupted; run the same command again" in err and "Traceback" not in err
    for _ in range(100):  # none left (multiprocessing's resource tracker ends once the driver has)
        left = subprocess.run(["pgrep", "-a", "-g", str(proc.pid)], capture_output=True, text=True).stdout
        if not left:
            break
        time.sleep(0.1)
    assert not left
    for ckpt in checkpoints:
        assert ckpt.exists() and json.loads((ckpt.parent / "config.json").read_text())["complete"] is False


# --- SplitTrainer: one batch's seeds over this process and helpers (train(config, jobs=2), the playground)

SPLIT = dict(msr=True, eta=(2.0,), baseline=True, episodes=20, eval_every=200, eval_episodes=3)


def test_a_split_batch_is_the_one_batch_row_for_row():
    import pandas as pd

    from msr_tutorial import Config, train
    from msr_tutorial.train import Trainer

    config = Config.for_env("uav", seeds=(0, 1, 2), **SPLIT)
    whole = Trainer(config)
    table = whole.run(progress=False)
    seen = []
    trainer = split.SplitTrainer(config, 2)
    assert trainer.blocks == [(0, 1), (2,)]
    result = trainer.run(callbacks=[lambda s, rows: seen.extend((r["agent"], r["episode"]) for r in rows)],
                       progress=False)
    pd.testing.assert_frame_equal(result, table)
    pd.testing.assert_frame_equal(trainer.evals(), whole.evals())
    assert not trainer.evals().empty and trainer.done
    assert sorted(seen) == sorted(zip(table["agent"], table["episode"]))  # every row reaches the callbacks once
    assert {r["agent"] for r in trainer.rows if r["seed"] == 2}  # the helper's rows came back
    pd.testing.assert_frame_equal(train(config, jobs=2, progress=False), table)  # a warm helper: the same again


def test_a_split_batch_refuses_a_run_folder_and_bad_jobs(tmp_path):
    from msr_tutorial import Config, train

    config = Config.for_env("uav", seeds=(0, 1), **SPLIT)
    for kwargs in ({"out_dir": tmp_path / "run"}, {"model_dir": tmp_path / "models"}):
        try:
            train(config, jobs=2, **kwargs)
        except ValueError as e:
            assert "jobs > 1 trains without a run folder" in str(e) and "\n" not in str(e)
        else:
            raise AssertionError("a run folder with jobs=2 was accepted")
    try:
        split.SplitTrainer(config, 0)
    except ValueError as e:
        assert "jobs" in str(e)
    else:
        raise AssertionError("jobs=0 was accepted")
    assert split.SplitTrainer(config, 8).blocks == [(0,), (1,)]  # no more processes than seeds
    assert not (tmp_path / "run").exists()


def test_a_killed_helper_is_one_line_and_an_interrupt_stops_the_helpers():
    from msr_tutorial import Config

    config = Config.for_env("uav", seeds=(0, 1), msr=True, eta=(2.0,), baseline=True, episodes=300)
    split.warm_up(1)
    helper = split._HELPERS[0][0]

    def kill(split, rows):
        if helper.is_alive():
            os.kill(helper.pid, signal.SIGKILL)
            helper.join()

    try:
        split.SplitTrainer(config, 2).run(callbacks=[kill], progress=False)
    except ValueError as e:
        assert "helper process training seeds (1,)" in str(e) and "train again" in str(e) and "\n" not in str(e)
    else:
        raise AssertionError("a killed helper went unnoticed")
    assert not split._HELPERS  # not reused

    def interrupt(split, rows):
        raise KeyboardInterrupt

    try:
        split.SplitTrainer(config, 2).run(callbacks=[interrupt], progress=False)
    except KeyboardInterrupt:
        pass
    assert not split._HELPERS  # the helper that trained the other half was stopped, not left training


@pytest.mark.slow
def test_a_script_without_a_main_guard_trains_once(tmp_path):
    script = tmp_path / "script.py"
    script.write_text("from msr_tutorial import Config, train\n"
                      "table = train(Config.for_env('maze', seeds=(0, 1), episodes=5), jobs=2, progress=False)\n"
                      "print('trained', len(table))\n")
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split("\n").count("trained 10") == 1 and "leaked" not in done.stderr, done
