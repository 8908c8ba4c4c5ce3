"""Studies: named lists of resumable training batches."""

import pytest

from msr_tutorial import read_records, study
from msr_tutorial.train import Config


def test_study_runs_parts_and_skips_finished_ones(tmp_path, monkeypatch):
    tiny = {"a": lambda: Config(seeds=(0,), msr=True, baseline=True, episodes=5, learning_starts=20, hidden=(8,)),
            "b": lambda: Config(algo="double", seeds=(1,), episodes=3, learning_starts=20, hidden=(8,))}
    monkeypatch.setitem(study.STUDIES, "tiny", tiny)
    tables = study.run_study("tiny", tmp_path, parts=["a"], progress=False)
    assert len(tables["a"]["agent"]) == 10 and not (tmp_path / "b").exists()
    assert sorted(p.name for p in (tmp_path / "a" / "models").iterdir()) == ["dqn_msr2_s0.pt", "dqn_s0.pt"]
    again = study.run_study("tiny", tmp_path, progress=False)  # a is complete: read back, b is trained
    assert (again["a"]["raw_return"] == read_records(tmp_path / "a" / "records.csv.gz")["raw_return"]).all()
    assert len(again["b"]["agent"]) == 3


def test_uav_study_is_table_1():
    parts = study.study_parts("uav")
    assert sorted(parts) == ["double", "dqn", "dueling"]
    for algo, config in parts.items():
        assert config.algo == algo and config.env == "uav" and config.episodes == 5000
        assert config.seeds == tuple(range(10)) and config.msr and config.baseline and config.eta == (2.0,)
        paper = (config.batch_size, config.gamma, config.lr, config.buffer_size, config.eps_end)
        assert paper == (32, 0.9, 1e-4, 50_000, 0.05)
    with pytest.raises(ValueError, match="study must be one of"):
        study.study_parts("nope")
