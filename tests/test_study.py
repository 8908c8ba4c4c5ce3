"""Studies: named lists of resumable training batches."""

import numpy as np
import pytest

from msr_tutorial import Config, read_records, study
from msr_tutorial.checkpoints import load_model
from msr_tutorial.evaluate import EVAL_SEED, eval_summary, evaluate_models, read_eval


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


def test_uav_study_is_table_1_plus_the_terminal_ablation():
    parts = study.study_parts("uav")
    assert sorted(parts) == ["double", "double_terminal", "dqn", "dqn_terminal", "dueling", "dueling_terminal"]
    for algo in ("dqn", "double", "dueling"):
        ablation = parts.pop(f"{algo}_terminal")
        assert ablation.algo == algo and not ablation.msr and ablation.seeds == tuple(range(10))
        assert ablation.terminal_scale == study.UAV_TERMINAL_GAIN
        assert {**vars(ablation), "msr": True, "baseline": True, "terminal_scale": 1.0} == vars(parts[algo])
    for algo, config in parts.items():
        assert config.algo == algo and config.env == "uav" and config.episodes == 5000
        assert config.seeds == tuple(range(10)) and config.msr and config.baseline and config.eta == (2.0,)
        paper = (config.batch_size, config.gamma, config.lr, config.buffer_size, config.eps_end)
        assert paper == (32, 0.9, 1e-4, 50_000, 0.05)
        assert (config.eval_every, config.eval_episodes) == (2500, 50)
        assert config.eps_decay_steps == study.UAV_SCHEDULES["short"] == 30_000  # the default schedule
    long = study.study_parts("uav", "long")
    assert sorted(long) == sorted(study.study_parts("uav"))
    for part, config in long.items():  # the long schedule changes ε's decay and nothing else
        assert vars(config) == {**vars(study.study_parts("uav", "short")[part]),
                                "eps_decay_steps": study.UAV_SCHEDULES["long"]}
    assert study.UAV_SCHEDULES["long"] > study.UAV_SCHEDULES["short"]
    with pytest.raises(ValueError, match="study must be one of"):
        study.study_parts("nope")
    with pytest.raises(ValueError, match="schedule must be one of"):
        study.study_parts("uav", "medium")
    with pytest.raises(ValueError, match="has no schedules"):
        study.study_parts("lunar", "long")


def test_a_study_with_schedules_writes_into_a_folder_per_schedule(tmp_path, monkeypatch):
    tiny = {"a": lambda: Config(seeds=(0,), episodes=3, learning_starts=20, hidden=(8,))}
    monkeypatch.setitem(study.STUDIES, "tiny", tiny)
    monkeypatch.setitem(study.SCHEDULES, "tiny", {"fast": {"eps_decay_steps": 10}, "slow": {"eps_decay_steps": 99}})
    study.run_study("tiny", tmp_path, progress=False, eval_episodes=0)
    study.run_study("tiny", tmp_path, progress=False, eval_episodes=0, schedule="slow")
    import json
    decay = {s: json.loads((tmp_path / s / "a" / "config.json").read_text())["config"]["eps_decay_steps"]
             for s in ("fast", "slow")}
    assert decay == {"fast": 10, "slow": 99}


def test_uav_terminal_gain_is_msr_measured_factor():
    gain, n = study.terminal_gain("uav", 2.0, num_envs=32, steps=2000, seed=1)  # a fresh sample
    assert n > 1000 and abs(gain - study.UAV_TERMINAL_GAIN) < 0.01
    assert study.terminal_gain("maze", 2.0, num_envs=8, steps=300)[0] > 1  # a goal or wall: magnified


def test_terminal_gain_is_pinned():
    """One seed, a short run: (1.5464368573734608, 762) at commit 0fb18bd; eq. 14's target term
    (a detected target changes the step reward before arriving) moved it to this value."""
    assert study.terminal_gain("uav", 2.0, num_envs=16, steps=500) == (1.54625266195045, 762)


def test_evaluate_models_reproduces_its_pinned_table():
    """tests/data/eval_uav.csv.gz: `write_eval(path, evaluate_models([the two models in
    tests/data/uav_models], 10))`, made when eq. 14 got its target term (before it, the same models
    gave tests/data/v1_eval_uav.csv.gz at commit 0fb18bd: same columns, other returns)."""
    from pathlib import Path

    data = Path(__file__).parent / "data"
    models = [data / "uav_models" / "dqn_msr2_s0.pt", data / "uav_models" / "dqn_s0.pt"]
    table, truth = evaluate_models(models, 10), read_eval(data / "eval_uav.csv.gz")
    assert list(table.columns) == list(truth.columns) == list(read_eval(data / "v1_eval_uav.csv.gz").columns)
    for c in truth:
        mine, theirs = np.asarray(table[c]), np.asarray(truth[c])
        assert mine.dtype == theirs.dtype and np.array_equal(mine, theirs, equal_nan=mine.dtype.kind == "f"), c


def test_lunar_study_is_fig_8_and_9():
    parts = study.study_parts("lunar")
    main, sweep = parts["dqn"], parts["eta_sweep"]
    assert main.env == sweep.env == "lunar" and main.episodes == sweep.episodes == 5000  # the paper's length
    assert main.seeds == tuple(range(10)) and main.baseline and main.eta == (5.0, 1.0)
    assert sweep.seeds == tuple(range(5)) and not sweep.baseline and sweep.eta == (2.0, 10.0)
    paper = (main.batch_size, main.gamma, main.lr, main.buffer_size, main.eps_end)
    assert paper == (32, 0.99, 1e-4, 250_000, 0.01)
    assert (main.eval_every, main.eval_episodes, main.checkpoint_every) == (50_000, 20, 250_000)
    assert {**vars(sweep), "seeds": main.seeds, "eta": main.eta, "baseline": True} == vars(main)


def test_confirm_study_is_the_exploratory_settings_on_fresh_seeds():
    parts, uav, lunar = study.study_parts("confirm"), study.study_parts("uav", "long"), study.study_parts("lunar")
    assert list(parts) == ["lunar", "dueling", "double", "dqn"]  # longest first
    for algo in ("dqn", "double", "dueling"):
        assert parts[algo].seeds == tuple(range(10, 30)) and not set(parts[algo].seeds) & set(uav[algo].seeds)
        assert {**vars(parts[algo]), "seeds": uav[algo].seeds} == vars(uav[algo])  # only the seeds differ
    main = lunar["dqn"]
    assert parts["lunar"].seeds == tuple(range(10, 20)) and parts["lunar"].eta == (5.0,) and parts["lunar"].baseline
    assert {**vars(parts["lunar"]), "seeds": main.seeds, "eta": main.eta, "episodes": 5000} == vars(main)


def test_mechanism_and_uav_eta_studies_are_the_short_uav_study_on_fresh_seeds():
    short = study.study_parts("uav", "short")["dqn"]
    mechanism, sweep = study.study_parts("mechanism"), study.study_parts("uav_eta")
    plain = {**vars(short), "seeds": tuple(range(30, 40)), "episodes": 2000, "msr": False, "baseline": False}
    assert {**vars(mechanism["adam_msr"]), "msr": False, "baseline": False} == plain
    assert vars(mechanism["adam_scaled"]) == {**plain, "reward_scale": 1.55}
    assert vars(mechanism["adam_terminal"]) == {**plain, "terminal_scale": 1.55}
    assert vars(mechanism["adam_lr155_scaled"]) == {**plain, "reward_scale": 1.55, "lr": 1.55e-4}
    assert vars(mechanism["sgd_lr_0.01"]) == {**plain, "optimizer": "sgd", "lr": 0.01}
    assert ("sgd_msr" in mechanism) == (study.MECHANISM_SGD_LR is not None)  # the SGD arms wait for the rule
    assert vars(sweep["dqn_steps_only"]) == {**plain, "msr": True, "eta": (2.0,), "msr_on": "steps"}
    assert sweep["dqn_eta"].eta == (0.5, 1.0, 5.0, 10.0) and not sweep["dqn_eta"].baseline  # 2 and 0: adam_msr's
    assert sweep["dueling_eta"].baseline and sweep["dueling_eta"].algo == "dueling"
    no_overlap = set(mechanism["adam_msr"].seeds) & (set(range(10)) | set(study.CONFIRM_UAV_SEEDS))
    assert not no_overlap


def test_study_overrides_seeds_and_episodes_of_every_part(tmp_path, monkeypatch):
    tiny = {"a": lambda: Config(seeds=(0, 1, 2), episodes=50, learning_starts=20, hidden=(8,)),
            "b": lambda: Config(seeds=(4,), episodes=50, learning_starts=20, hidden=(8,))}
    monkeypatch.setitem(study.STUDIES, "tiny", tiny)
    tables = study.run_study("tiny", tmp_path, progress=False, eval_episodes=0, seeds=(7,), episodes=2)
    assert {p: t["agent"].tolist() for p, t in tables.items()} == {"a": ["dqn_s7"] * 2, "b": ["dqn_s7"] * 2}


def _files(folder):
    import gzip

    return {name: gzip.decompress((folder / name).read_bytes())
            for name in ("records.csv.gz", "evals.csv.gz", "greedy_eval.csv.gz")}


def test_chunks_of_seeds_merge_into_the_part_run_in_one_batch(tmp_path, monkeypatch):
    part = Config(env="uav", seeds=(0, 1, 2), msr=True, baseline=True, episodes=6, learning_starts=20, hidden=(8,),
                  eval_every=40, eval_episodes=2)
    monkeypatch.setitem(study.STUDIES, "tiny", {"a": lambda: part})
    study.run_study("tiny", tmp_path / "whole", progress=False, eval_episodes=3)
    study.run_study("tiny", tmp_path / "c1", progress=False, eval_episodes=3, seeds=(2, 0))
    study.run_study("tiny", tmp_path / "c2", progress=False, eval_episodes=3, seeds=(1,))
    chunks = [tmp_path / "c2" / "a", tmp_path / "c1" / "a"]
    with pytest.raises(ValueError, match="the part needs"):
        study.merge_chunks(chunks[:1], tmp_path / "merged", part)
    with pytest.raises(ValueError, match="another config"):
        study.merge_chunks(chunks, tmp_path / "merged", Config(**{**vars(part), "gamma": 0.5}))
    merged = study.merge_chunks(chunks, tmp_path / "merged", part, command="merged")
    whole = tmp_path / "whole" / "a"
    assert _files(merged) == _files(whole)  # the same bytes as the part run in one batch
    assert sorted(p.name for p in (merged / "models").iterdir()) == sorted(p.name for p in (whole / "models").iterdir())
    for path in (whole / "models").iterdir():
        (q1, spec1, c1), (q2, spec2, c2) = load_model(path), load_model(merged / "models" / path.name)
        assert (spec1["agent"], spec1["seed"]) == (spec2["agent"], spec2["seed"]) and c1 == c2 == part
        assert all(np.array_equal(a, b) for a, b in zip(q1.q_network.agent_params(0), q2.q_network.agent_params(0)))
    again = study.run_study("tiny", tmp_path / "merged_study", progress=False, eval_episodes=3)  # a fresh part
    import shutil

    shutil.copytree(merged, tmp_path / "m2" / "a")
    read_back = study.run_study("tiny", tmp_path / "m2", progress=False, eval_episodes=3)  # complete: kept
    assert read_back["a"].equals(again["a"])
    unfinished = tmp_path / "c1" / "a" / "config.json"
    unfinished.write_text(unfinished.read_text().replace('"complete": true', '"complete": false'))
    with pytest.raises(ValueError, match="unfinished run"):
        study.merge_chunks(chunks, tmp_path / "merged", part)


def test_study_evaluates_each_agent_greedily_once(tmp_path, monkeypatch):
    tiny = {"a": lambda: Config(env="uav", seeds=(0, 1), episodes=3, learning_starts=20, hidden=(8,))}
    monkeypatch.setitem(study.STUDIES, "tiny", tiny)
    study.run_study("tiny", tmp_path, progress=False, eval_episodes=7)
    table = read_eval(tmp_path / "a" / "greedy_eval.csv.gz")
    assert table["agent"].tolist() == ["dqn_s0"] * 7 + ["dqn_s1"] * 7
    assert table["env_seed"].tolist() == list(range(EVAL_SEED, EVAL_SEED + 7)) * 2  # the same episodes for all
    again = evaluate_models([tmp_path / "a" / "models" / "dqn_s1.pt"], episodes=7)
    assert np.array_equal(again["raw_return"], table["raw_return"][7:])  # greedy and seeded: repeatable
    summary = eval_summary(table, solved=0.0)
    assert summary.loc["dqn_s0", "episodes"] == 7 and 0 <= summary.loc["dqn_s0", "solved_share"] <= 1
    assert summary.loc["dqn_s0", "mean_return"] == pytest.approx(table["raw_return"][:7].mean())
    study.run_study("tiny", tmp_path, progress=False, eval_episodes=3)  # another count: evaluated again
    assert read_eval(tmp_path / "a" / "greedy_eval.csv.gz")["eval_episode"].max() == 3


def test_lunar_success_is_solved(tmp_path, monkeypatch):
    tiny = {"a": lambda: Config.for_env("lunar", seeds=(0,), episodes=1, learning_starts=20, hidden=(8,))}
    monkeypatch.setitem(study.STUDIES, "tiny_lunar", tiny)
    study.run_study("tiny_lunar", tmp_path, progress=False, eval_episodes=2)
    table = read_eval(tmp_path / "a" / "greedy_eval.csv.gz")
    assert np.array_equal(table["success"], table["raw_return"] >= 200)


def test_evaluate_rejects_bad_input(tmp_path):
    with pytest.raises(FileNotFoundError, match="no model file"):
        evaluate_models([tmp_path / "missing.pt"])
    with pytest.raises(ValueError, match="episodes must be an integer >= 1"):
        evaluate_models([tmp_path / "missing.pt"], episodes=0)
    with pytest.raises(ValueError, match="at least one model"):
        evaluate_models([])
    with pytest.raises(ValueError, match="seed must be an integer in"):
        evaluate_models([tmp_path / "missing.pt"], seed=-1)
    with pytest.raises(ValueError, match="eval_episodes must be an integer >= 0"):
        study.run_study("uav", tmp_path, eval_episodes=-1)
    with pytest.raises(FileNotFoundError, match="no evaluation table"):
        read_eval(tmp_path / "none.csv.gz")


def test_read_eval_rejects_another_table(tmp_path):
    from msr_tutorial.records import write_table
    write_table(tmp_path / "t.csv", {"a": np.arange(2)}, ["a"])
    with pytest.raises(ValueError, match="is not the expected evaluation table"):
        read_eval(tmp_path / "t.csv")


def test_epsilon_greedy_policy_is_greedy_at_zero_and_per_env_seeded():
    from msr_tutorial.evaluate import epsilon_greedy
    from msr_tutorial.rollouts import greedy_rollouts, rollout

    dqn, _, _ = load_model("data/models/maze_dqn_msr/dqn_msr2_s0.pt")
    (greedy,) = rollout("maze", epsilon_greedy(dqn, 0.0, [0]), seeds=[0])
    (reference,) = greedy_rollouts(dqn, [0], "maze", seed=0)
    np.testing.assert_array_equal(greedy.actions, reference.actions)
    several = rollout("maze", epsilon_greedy(dqn, 0.3, range(5)), seeds=range(5))
    (alone,) = rollout("maze", epsilon_greedy(dqn, 0.3, [3]), seeds=[3])  # env 3 on its own
    np.testing.assert_array_equal(several[3].actions, alone.actions)
    with pytest.raises(ValueError, match="epsilon must be a finite number in"):
        epsilon_greedy(dqn, 1.5, [0])


def test_the_sgd_rate_is_the_one_the_rule_chose_on_the_committed_calibration():
    from msr_tutorial.analysis import sgd_lr_choice

    table, chosen = sgd_lr_choice("data/mechanism")
    assert chosen == study.MECHANISM_SGD_LR and (table["status"] == "complete").all()
    parts = study.study_parts("mechanism")
    assert parts["sgd_msr"].optimizer == "sgd" and parts["sgd_msr"].lr == chosen
