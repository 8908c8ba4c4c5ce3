"""`python -m msr_tutorial train`: it runs, writes its outputs, and rejects bad input cleanly."""

import subprocess
import sys

import pytest
from helpers import QUICK, cli

from msr_tutorial import read_records
from msr_tutorial.__main__ import main, parse_seeds


def test_train_writes_table_and_config(tmp_path, capsys):
    assert main(["train", "--env", "maze", "--algo", "double", "--msr", "--eta", "1,2", "--seeds", "0-1",
                 "--out", str(tmp_path), *QUICK]) == 0
    table = read_records(tmp_path / "records.csv")
    assert sorted(set(table["agent"])) == ["double_msr1_s0", "double_msr1_s1", "double_msr2_s0", "double_msr2_s1"]
    assert len(table["agent"]) == 4 * 5
    assert "python -m msr_tutorial train" in (tmp_path / "config.json").read_text()
    assert "wrote 20 rows" in capsys.readouterr().out


@pytest.mark.parametrize("args, message", [
    (["--algo", "ppo"], "algo must be one of"),
    (["--env", "nope"], "env must be one of"),
    (["--episodes", "0"], "episodes must be an integer >= 1"),
    (["--eta", "-1", "--msr"], "eta must be finite and > 0"),
    (["--seeds", "a-b"], "seeds must look like"),
    (["--env-kwargs", '{"bogus": 1}'], "env_kwargs {'bogus': 1} do not fit env 'maze'"),
    (["--record", "x.rrd", "--frame-every", "0"], "frame_every must be an integer >= 1"),
])
def test_bad_arguments_exit_2_without_traceback(tmp_path, capsys, args, message):
    """In this process (`main`, as `python -m msr_tutorial` runs it: any other exception than the
    exit would fail the test); the command line itself is the next test's."""
    code, _, err = cli(["train", "--out", tmp_path / "o", *QUICK, *args], capsys)
    assert code == 2 and message in err and "Traceback" not in err, err
    assert not (tmp_path / "o" / "records.csv").exists()


def test_a_bad_argument_on_the_command_line_is_one_line(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "msr_tutorial", "train", "--out", str(tmp_path / "o"), *QUICK,
                           "--algo", "ppo"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "algo must be one of" in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) <= 2, proc.stderr  # argparse's usage line, then the error


def test_unwritable_out_exits_2(tmp_path, capsys):
    (tmp_path / "f").write_text("")
    with pytest.raises(SystemExit) as e:
        main(["train", "--out", str(tmp_path / "f" / "x"), *QUICK])
    assert e.value.code == 2 and "is not a writable folder" in capsys.readouterr().err


def test_update_autograd_from_the_command_line(tmp_path):
    args = ["train", "--seeds", "0", "--msr", *QUICK]
    assert main([*args, "--out", str(tmp_path / "a"), "--update", "autograd", "--no-fused-adam"]) == 0
    assert main([*args, "--out", str(tmp_path / "f"), "--no-fused-adam"]) == 0
    a, f = read_records(tmp_path / "a" / "records.csv"), read_records(tmp_path / "f" / "records.csv")
    assert a.equals(f) and '"update": "autograd"' in (tmp_path / "a" / "config.json").read_text()


def test_parse_seeds():
    assert parse_seeds("0-3") == (0, 1, 2, 3) and parse_seeds("1,4-5") == (1, 4, 5)
