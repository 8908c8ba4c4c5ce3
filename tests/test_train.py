"""The lockstep trainer: record table, determinism, resume, raw-reward metrics, errors, learning."""

import json

import numpy as np
import pytest

from msr_tutorial import Config, read_records, select, train
from msr_tutorial.metrics import convergence_episode, hit_rate
from msr_tutorial.records import COLUMNS

QUICK = dict(episodes=30, learning_starts=100, buffer_size=2000, eps_decay_steps=500, hidden=(16,))


def assert_tables_equal(a, b):
    assert list(a) == list(b) == list(COLUMNS)
    for col in COLUMNS:
        np.testing.assert_array_equal(np.asarray(a[col]), np.asarray(b[col]), err_msg=col)


def interrupt_after(config, out_dir, step):
    """Train `config` into `out_dir` and stop it (as Ctrl-C would) once past global step `step`."""
    def interrupt(trainer, rows):
        if trainer.global_step > step:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(config, out_dir, callbacks=[interrupt], progress=False)


@pytest.fixture(scope="module")
def table():
    return train(Config(seeds=(0, 1), msr=True, baseline=True, **QUICK), progress=False)


def test_table_has_a_row_per_agent_per_episode(table):
    agents = ["dqn_s0", "dqn_s1", "dqn_msr2_s0", "dqn_msr2_s1"]
    assert list(dict.fromkeys(table["agent"])) == agents
    for a in agents:
        rows = select(table, agent=a)
        assert rows["episode"].tolist() == list(range(1, 31))
        np.testing.assert_allclose(rows["avg_raw_reward"], rows["raw_return"] / rows["steps"])
        np.testing.assert_allclose(rows["hit_rate"], hit_rate(rows["success"]))
    assert not table["msr"][:60].any() and table["msr"][60:].all()
    assert np.isnan(table["eta"][:60]).all() and (table["eta"][60:] == 2.0).all()


def test_msr_changes_stored_not_raw_rewards(table):
    """Seeds share their random numbers, so before learning starts an agent with MSR and one
    without take the same actions: their raw returns agree while MSR modified transitions."""
    base, msr = select(table, agent="dqn_s0"), select(table, agent="dqn_msr2_s0")
    early = base["global_step"] < 100
    assert early.sum() >= 3
    np.testing.assert_array_equal(base["raw_return"][early], msr["raw_return"][early])
    assert base["msr_modified"].sum() == 0 and msr["msr_modified"].sum() > 0


def test_same_seed_same_table(table):
    assert_tables_equal(table, train(Config(seeds=(0, 1), msr=True, baseline=True, **QUICK), progress=False))


def test_agent_depends_on_its_seed_not_on_its_batch(table):
    alone = train(Config(seeds=(1,), msr=True, **QUICK), progress=False)
    assert_tables_equal(alone, select(table, agent="dqn_msr2_s1"))


@pytest.mark.slow
def test_thread_count_does_not_change_the_table(table):
    two = train(Config(seeds=(0, 1), msr=True, baseline=True, threads=2, **QUICK), progress=False)
    assert_tables_equal(two, table)


def test_dueling_agent_depends_on_its_seed_not_on_its_batch():
    """QUICK's 30 episodes (1,005 steps, ~900 updates) are enough: with the dueling head's V computed
    by a width-1 matmul of its own (the bug this test was written for), the tables differ here
    (their td_loss from the first update on), as they do after 80 episodes."""
    config = dict(algo="dueling", **QUICK)
    batch = train(Config(seeds=(0, 1, 2, 3), **config), progress=False)
    alone = train(Config(seeds=(3,), **config), progress=False)
    assert_tables_equal(alone, select(batch, agent="dueling_s3"))


@pytest.mark.parametrize("optimizer", ["adam", "sgd"])
def test_interrupted_run_resumes_to_the_same_table(tmp_path, optimizer):
    config = Config(seeds=(0, 1), msr=True, checkpoint_every=100, optimizer=optimizer, **QUICK)
    full = train(config, progress=False)
    half = full["global_step"].max() // 2
    assert half > 100

    interrupt_after(config, tmp_path, half)
    assert (tmp_path / "checkpoint.pt").exists()
    partial = read_records(tmp_path / "records.csv")
    assert 0 < len(partial["agent"]) < len(full["agent"])
    with pytest.raises(ValueError, match="already holds a run"):
        train(config, tmp_path, progress=False)
    resumed = train(config, tmp_path, resume=True, progress=False)
    assert_tables_equal(resumed, full)
    assert_tables_equal(read_records(tmp_path / "records.csv"), full)
    assert not (tmp_path / "checkpoint.pt").exists()
    meta = json.loads((tmp_path / "config.json").read_text())
    assert meta["complete"] and meta["config"]["seeds"] == [0, 1]
    with pytest.raises(ValueError, match="another config"):
        train(Config(seeds=(0, 1), msr=True, checkpoint_every=100, optimizer=optimizer, **{**QUICK, "episodes": 31}),
              tmp_path, resume=True, progress=False)


@pytest.mark.parametrize("kwargs, name", [
    ({"env": "nope-v9"}, "env"), ({"algo": "ppo"}, "algo"), ({"episodes": 0}, "episodes"),
    ({"eta": (0.0,)}, "eta"), ({"eta": (float("nan"),)}, "eta"), ({"gamma": 1.5}, "gamma"),
    ({"seeds": ()}, "seeds"), ({"lr": -1.0}, "lr"), ({"sigma": 0.0}, "sigma"),
    ({"batch_size": 64, "buffer_size": 32}, "batch_size"), ({"buffer_size": 2.5}, "buffer_size"),
    ({"eta": "25"}, "eta"), ({"threads": 0}, "threads"), ({"env_kwargs": [1]}, "env_kwargs"),
    ({"terminal_scale": 0.0}, "terminal_scale"), ({"optimizer": "rmsprop"}, "optimizer"),
])
def test_bad_config_names_the_parameter(kwargs, name):
    with pytest.raises(ValueError, match=f"^{name} must be"):
        Config(**kwargs)


def test_unwritable_out_dir(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(ValueError, match="is not a writable folder"):
        train(Config(**QUICK), blocker / "sub", progress=False)


@pytest.mark.slow
def test_dqn_learns_the_maze():
    """DQN reaches an 80 % hit rate on the default maze within its budget, for fixed seeds."""
    table = train(Config(seeds=(0, 1, 2), episodes=600), progress=False)
    for agent in dict.fromkeys(table["agent"]):
        rows = select(table, agent=agent)
        assert convergence_episode(rows["hit_rate"]) is not None, agent


def test_truncation_bootstraps_and_ends_the_msr_episode():
    """With max_steps=1 every episode is truncated, never terminated: replay stores
    terminated=0 (the target bootstraps), and each step is an episode's first (MSR leaves it)."""
    from msr_tutorial.train import Trainer

    trainer = Trainer(Config(seeds=(0, 1), msr=True, env_kwargs={"max_steps": 1}, **QUICK))
    for _ in range(50):
        trainer.step()
    assert trainer.buffer.size == 50 and not trainer.buffer.terminated.any()
    table = trainer.table()
    assert (table["steps"] == 1).all() and (table["msr_modified"] == 0).all()


def test_resume_accepts_a_config_saved_before_a_field_existed(tmp_path):
    config = Config(seeds=(0,), episodes=2, learning_starts=20, hidden=(8,))
    train(config, tmp_path, progress=False)
    meta = json.loads((tmp_path / "config.json").read_text())
    del meta["config"]["terminal_scale"]  # as written by an older version
    (tmp_path / "config.json").write_text(json.dumps(meta))
    assert len(train(config, tmp_path, resume=True, progress=False)["agent"]) == 2
    with pytest.raises(ValueError, match="another config"):
        train(Config(seeds=(0,), episodes=2, learning_starts=20, hidden=(8,), terminal_scale=2.0), tmp_path,
              resume=True, progress=False)
    meta["config"]["from_the_future"] = 1
    (tmp_path / "config.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"another version of msr_tutorial: unknown config fields \['from_the_f"):
        train(config, tmp_path, resume=True, progress=False)


def test_resume_from_a_checkpoint_saved_before_a_field_existed(tmp_path):
    from msr_tutorial.checkpoints import read_checked, write_checked
    config = Config(seeds=(0,), checkpoint_every=100, **QUICK)
    full = train(config, progress=False)

    interrupt_after(config, tmp_path, full["global_step"].max() // 2)
    state = read_checked(tmp_path / "checkpoint.pt", "checkpoint", "")
    del state["config"]["terminal_scale"]  # as written by an older version
    write_checked(tmp_path / "checkpoint.pt", state)
    meta = json.loads((tmp_path / "config.json").read_text())
    del meta["config"]["terminal_scale"]
    (tmp_path / "config.json").write_text(json.dumps(meta))
    assert_tables_equal(train(config, tmp_path, resume=True, progress=False), full)


def test_autograd_run_resumes_to_the_same_table(tmp_path):
    config = Config(seeds=(0,), msr=True, checkpoint_every=100, update="autograd", max_grad_norm=1.0, **QUICK)
    full = train(config, progress=False)

    interrupt_after(config, tmp_path, full["global_step"].max() // 2)
    assert_tables_equal(train(config, tmp_path, resume=True, progress=False), full)


def test_checkpoint_of_another_version_or_damaged_is_a_clear_error(tmp_path):
    import torch
    config = Config(seeds=(0,), checkpoint_every=100, **QUICK)

    interrupt_after(config, tmp_path, 300)
    ckpt = tmp_path / "checkpoint.pt"
    state = torch.load(ckpt, weights_only=False)
    del state["format"]  # as the unmarked checkpoints of commit 0fb18bd
    torch.save(state, ckpt)
    with pytest.raises(ValueError, match="written by another version of msr_tutorial"):
        train(config, tmp_path, resume=True, progress=False)
    ckpt.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="is not a file saved by torch.*delete it to start the run afresh"):
        train(config, tmp_path, resume=True, progress=False)


def test_an_env_with_a_vector_env_of_its_own_trains_through_the_sync_vector_env():
    """CartPole registers its own vector env (which autoresets); ours go through Gymnasium's sync one."""
    import gymnasium as gym

    from msr_tutorial.envs import make_env

    vec = make_env("CartPole-v1", 2)
    assert isinstance(vec.unwrapped, gym.vector.SyncVectorEnv) and vec.metadata["autoreset_mode"].name == "DISABLED"
    vec.close()
    table = train(Config(env="CartPole-v1", seeds=(0, 1), episodes=3, learning_starts=50, hidden=(8,)),
                  progress=False)
    assert table.groupby("agent")["episode"].apply(list).tolist() == [[1, 2, 3], [1, 2, 3]]
    assert (table["raw_return"] == table["steps"]).all()  # CartPole pays +1 a step: no step lost or doubled
    # every agent steps at every batch step, its next episode starting at once: its episodes end
    # at the global steps its own step counts add up to
    assert (table["global_step"] == table.groupby("agent")["steps"].cumsum()).all()


def test_greedy_evaluation_during_training_leaves_the_record_table_unchanged(table, tmp_path):
    config = Config(seeds=(0, 1), msr=True, baseline=True, eval_every=200, eval_episodes=5, **QUICK)
    assert_tables_equal(train(config, tmp_path, progress=False), table)
    from msr_tutorial.evaluate import EVALS_COLUMNS, read_evals

    evals = read_evals(tmp_path / "evals.csv.gz")
    assert list(evals.columns) == list(EVALS_COLUMNS)
    assert (evals["global_step"] % 200 == 0).all() and evals["success_rate"].between(0, 1).all()
    assert evals["agent"].unique().tolist() == table["agent"].unique().tolist()
    for _, rows in evals.groupby("agent"):
        assert rows["episode"].is_monotonic_increasing and rows["global_step"].is_monotonic_increasing
        assert (rows["episode"] < config.episodes).all()  # agents are evaluated while they train
    first = evals[evals["global_step"] == 200]
    assert len(first) == 4 and first["mean_steps"].gt(0).all()


def test_greedy_evaluation_is_resumed_and_counts_timeouts(tmp_path):
    config = Config(seeds=(0,), checkpoint_every=100, eval_every=50, eval_episodes=3,
                    env_kwargs={"max_steps": 1}, **{**QUICK, "episodes": 300})  # one step an episode
    full = train(config, tmp_path / "full", progress=False)

    interrupt_after(config, tmp_path / "cut", full["global_step"].max() // 2)
    train(config, tmp_path / "cut", resume=True, progress=False)
    from msr_tutorial.evaluate import read_evals

    whole, resumed = read_evals(tmp_path / "full" / "evals.csv.gz"), read_evals(tmp_path / "cut" / "evals.csv.gz")
    assert whole.equals(resumed) and len(whole) > 0
    assert (whole["mean_steps"] == 1.0).all() and whole["timeout_rate"].mean() > 0.5  # max_steps 1: timeouts


@pytest.mark.parametrize("env, every", [("uav", 5), ("lunar", 40)])
def test_greedy_evaluation_on_the_uav_task_and_lunar_lander(env, every):
    from msr_tutorial.train import Trainer

    trainer = Trainer(Config.for_env(env, seeds=(0, 1), msr=True, episodes=3, eval_every=every, eval_episodes=2,
                                     learning_starts=20, hidden=(8,), buffer_size=500, checkpoint_every=0))
    trainer.run(progress=False)
    evals = trainer.evals()
    assert len(evals) >= 2 and set(evals["agent"]) <= {"dqn_msr2_s0", "dqn_msr2_s1", "dqn_msr5_s0", "dqn_msr5_s1"}
    assert evals["mean_steps"].gt(0).all() and evals["success_rate"].isin([0.0, 0.5, 1.0]).all()


def test_evaluations_during_training_run_in_one_env(monkeypatch):
    """The envs of the evaluations are made once, not at every evaluation (LunarLander's, made
    anew every time, were freed only by the cyclic garbage collector and the heap grew with them),
    and again only when an agent has finished (fewer envs)."""
    import importlib

    from msr_tutorial import rollouts
    from msr_tutorial.train import Trainer

    train_module = importlib.import_module("msr_tutorial.train")  # the module, not `train`

    made = []

    def counting(make):
        return lambda env, num_envs, *a, **k: made.append(num_envs) or make(env, num_envs, *a, **k)

    monkeypatch.setattr(train_module, "make_env", counting(train_module.make_env))
    monkeypatch.setattr(rollouts, "make_env", counting(rollouts.make_env))
    trainer = Trainer(Config(seeds=(0, 1), eval_every=20, eval_episodes=3, **{**QUICK, "episodes": 40}))
    trainer.run(progress=False)
    evals = trainer.evals()
    assert evals["global_step"].nunique() > 3 and evals["agent"].nunique() == 2
    assert evals.groupby("agent").size().nunique() == 2  # one agent finished first, the other went on
    assert made == [2, 6, 3]  # the training envs, the evaluations' of both agents, then of one


@pytest.mark.parametrize("env", ["lunar", "uav"])
def test_an_evaluation_in_a_reused_env_equals_one_in_new_envs(env):
    from msr_tutorial.envs import make_env
    from msr_tutorial.evaluate import evaluate_agents
    from msr_tutorial.train import Trainer

    trainer = Trainer(Config.for_env(env, seeds=(0, 1), episodes=3, hidden=(8,), buffer_size=500, checkpoint_every=0))
    fresh = evaluate_agents(trainer, [0, 1], 2)
    vec = make_env(env, 4)
    try:
        vec.reset(seed=7)
        vec.step([1, 2, 0, 1])  # the envs mid-episode, not as new
        assert evaluate_agents(trainer, [0, 1], 2, env=vec) == fresh
        assert evaluate_agents(trainer, [0, 1], 2, env=vec) == fresh
    finally:
        vec.close()


def test_uav_run_resumes_to_the_same_table(tmp_path):
    """The UAV env's state (positions, headings, targets, radar, generators) survives a checkpoint."""
    config = Config.for_env("uav", seeds=(0, 1), msr=True, baseline=True, episodes=40, learning_starts=100,
                            eps_decay_steps=1000, hidden=(16,), buffer_size=2000, checkpoint_every=150)
    full = train(config, progress=False)

    interrupt_after(config, tmp_path, full["global_step"].max() // 2)
    assert_tables_equal(train(config, tmp_path, resume=True, progress=False), full)


class _Payload:
    def __reduce__(self):
        import os
        return os.system, (f"touch {_Payload.marker}",)


def test_a_crafted_checkpoint_runs_no_code(tmp_path):
    """Checkpoints are read weights-only: a pickle that would run a command is refused, unrun."""
    import torch
    config = Config(seeds=(0,), checkpoint_every=100, **QUICK)

    interrupt_after(config, tmp_path, 300)
    state = torch.load(tmp_path / "checkpoint.pt", weights_only=True)
    _Payload.marker = tmp_path / "ran"
    state["evil"] = _Payload()
    torch.save(state, tmp_path / "checkpoint.pt")
    with pytest.raises(ValueError, match="cannot be read"):
        train(config, tmp_path, resume=True, progress=False)
    assert not (tmp_path / "ran").exists()
