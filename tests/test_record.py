"""rerun recordings read back with rerun.chunk.RrdReader and checked against the truth."""

import subprocess
import sys

import numpy as np
import pytest

from msr_tutorial import Config, msr_reward, select
from msr_tutorial.envs.maze import GridMaze
from msr_tutorial.record import Recorder, greedy_rollouts, make_blueprint, read_recording, record_model
from msr_tutorial.train import Trainer, save_models

CONFIG = Config(seeds=(0, 1), msr=True, baseline=True, episodes=60, learning_starts=100, buffer_size=2000,
                eps_decay_steps=500, hidden=(16,))


def column(batches, name, timeline=None):
    """Concatenated values of one component column (and a timeline) over the record batches."""
    vals, times = [], []
    for b in batches:
        if name in b.schema.names:
            vals += [v[0] if isinstance(v, list) and len(v) == 1 else v for v in b.column(name).to_pylist()]
            if timeline:
                times += b.column(timeline).to_pylist()
    return (np.array(times), vals) if timeline else vals


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "run.rrd"
    trainer = Trainer(CONFIG)
    recorder = Recorder(path, every=20)
    table = trainer.run(callbacks=[recorder], progress=False)
    recorder.close(table)
    return trainer, table, read_recording(path), recorder


def blueprint_origins(item) -> list[str]:
    """The `origin` of every view in a blueprint (containers walked recursively)."""
    if hasattr(item, "root_container"):
        item = item.root_container
    if hasattr(item, "origin"):
        return [str(item.origin)]
    return [o for child in item.contents for o in blueprint_origins(child)]


def test_blueprint_entities_exist(run):
    _, _, entities, recorder = run
    bp = make_blueprint("dqn_msr2_s0", ["dqn_s0", "dqn_s1", "dqn_msr2_s0", "dqn_msr2_s1"])
    origins = blueprint_origins(bp)
    assert len(origins) == 5
    for origin in origins:
        assert any(e.startswith("/" + origin.strip("/")) for e in entities), origin
    contents = [c for view in bp.root_container.contents[1].contents for c in view.contents]
    assert len(contents) == 8 and all(c in entities for c in contents)  # explicit paths: no wildcards
    assert [recorder.trainer.specs[i]["agent"] for i in recorder.agents] == ["dqn_s0", "dqn_msr2_s0"]
    for agent in ("dqn_s0", "dqn_msr2_s0"):
        for leaf in ("scene/cells", "scene/goal", "scene/agent", "scene/path", "reward/raw", "reward/msr", "q_values"):
            assert f"/rollouts/{agent}/{leaf}" in entities, leaf
    for agent in ("dqn_s0", "dqn_s1", "dqn_msr2_s0", "dqn_msr2_s1"):
        for leaf in ("charts/episodic_return", "charts/hit_rate", "charts/epsilon", "losses/td_loss",
                     "msr/modified_share"):
            assert f"/agents/{agent}/{leaf}" in entities, leaf


def test_logged_returns_equal_the_record_table(run):
    _, table, entities, _ = run
    for agent in ("dqn_s1", "dqn_msr2_s0"):
        rows = select(table, agent=agent)
        episodes, returns = column(entities[f"/agents/{agent}/charts/episodic_return"], "Scalars:scalars", "episode")
        np.testing.assert_array_equal(episodes, rows["episode"])
        np.testing.assert_allclose(returns, rows["raw_return"])
        _, share = column(entities[f"/agents/{agent}/msr/modified_share"], "Scalars:scalars", "episode")
        np.testing.assert_allclose(share, rows["msr_modified"] / rows["steps"])


def test_rollouts_replay_in_the_reference_env(run):
    """Each logged rollout has one reward per step and one agent box per cell visited; the
    rewards are what GridMaze gives for those moves; saltation marks sit exactly where
    msr_reward changes the reward."""
    _, _, entities, _ = run
    base = "/rollouts/dqn_msr2_s0"
    stages, raw = column(entities[f"{base}/reward/raw"], "Scalars:scalars", "episode")
    steps, _ = column(entities[f"{base}/reward/raw"], "Scalars:scalars", "rollout_step")
    _, msr = column(entities[f"{base}/reward/msr"], "Scalars:scalars", "episode")
    mark_stages, _ = column(entities[f"{base}/reward/saltation"], "Scalars:scalars", "episode")
    mark_steps, _ = column(entities[f"{base}/reward/saltation"], "Scalars:scalars", "rollout_step")
    box_stages, boxes = column(entities[f"{base}/scene/agent"], "Boxes2D:centers", "episode")
    assert sorted(set(stages.tolist())) == [20, 40, 60]
    for stage in sorted(set(stages.tolist())):
        r = np.array(raw)[stages == stage]
        assert np.array_equal(steps[stages == stage], np.arange(1, len(r) + 1))
        np.testing.assert_allclose(np.array(msr)[stages == stage], msr_reward(r, np.r_[np.nan, r[:-1]], 2.0), rtol=1e-6)
        _, changed = msr_reward(r, np.r_[np.nan, r[:-1]], 2.0, return_mask=True)
        assert np.array_equal(mark_steps[mark_stages == stage], np.flatnonzero(changed) + 1)
        cells = np.array([b for b, s in zip(boxes, box_stages) if s == stage]) - 0.5  # (x, y) = (col, row)
        assert len(cells) == len(r) + 1
        q_stages, q_bars = column(entities[f"{base}/q_values"], "BarChart:values", "episode")
        bars = [b["buffer"] for b, s in zip(q_bars, q_stages) if s == stage]
        clear_stages, _ = column(entities[f"{base}/q_values"], "Clear:is_recursive", "episode")
        assert len(bars) == len(r) and all(len(b) == 4 for b in bars)  # Q(s_t) for every state before the end
        assert (clear_stages == stage).sum() == 1  # the end state has no Q bars
        env = GridMaze()
        env.reset(seed=0)
        moves = {(-1, 0): 0, (1, 0): 1, (0, -1): 2, (0, 1): 3}
        for k in range(len(r)):
            (c0, r0), (c1, r1) = cells[k], cells[k + 1]
            action = moves.get((int(r1 - r0), int(c1 - c0)))
            if action is None:  # a bump into the outer wall: the cell stays, the reward tells
                continue
            _, reward, *_ = env.step(action)
            assert reward == pytest.approx(r[k])


def test_rollouts_read_back_match_a_fresh_rollout(run, tmp_path):
    """The last recorded rollout is the greedy rollout of the final network (deterministic)."""
    from msr_tutorial.record import rollouts_from_recording

    trainer, _, _, recorder = run
    back = rollouts_from_recording(recorder.path, "dqn_msr2_s0")
    assert [r["episode"] for r in back] == [20, 40, 60]
    (fresh,) = greedy_rollouts(trainer.dqn, [2], ["dqn_msr2_s0"], [2.0], episode=60)
    np.testing.assert_array_equal(back[-1]["positions"], fresh.positions)
    np.testing.assert_allclose(back[-1]["raw"], fresh.raw_rewards)
    np.testing.assert_array_equal(back[-1]["saltation"], fresh.saltation)


def test_greedy_rollout_length_and_end(run):
    trainer = run[0]
    (r,) = greedy_rollouts(trainer.dqn, [2], ["dqn_msr2_s0"], [2.0], episode=60)
    assert 1 <= r.steps <= 100 and len(r.positions) == r.steps + 1 and r.q_values.shape == (r.steps, 4)
    assert r.success == (tuple(r.positions[-1]) == (7, 7))


def test_record_a_saved_model(run, tmp_path):
    trainer = run[0]
    (model,) = [p for p in save_models(trainer, tmp_path / "models") if p.stem == "dqn_msr2_s1"]
    assert model.stat().st_size < 100_000
    out = record_model(model, tmp_path / "model.rrd", episodes=3)
    entities = read_recording(out)
    stages = column(entities["/rollouts/dqn_msr2_s1/reward/raw"], "Scalars:scalars", "episode")[0]
    assert sorted(set(stages.tolist())) == [0, 1, 2]


def test_bad_paths_and_models_give_clear_errors(run, tmp_path):
    with pytest.raises(ValueError, match="must end in .rrd"):
        Recorder(tmp_path / "x.txt")
    with pytest.raises(ValueError, match="folder is missing"):
        Recorder(tmp_path / "nope" / "x.rrd")
    with pytest.raises(FileNotFoundError, match="no model file"):
        record_model(tmp_path / "missing.pt", tmp_path / "x.rrd")
    (tmp_path / "junk.pt").write_bytes(b"not a model")
    with pytest.raises(ValueError, match="not a model saved by msr_tutorial"):
        record_model(tmp_path / "junk.pt", tmp_path / "x.rrd")
    proc = subprocess.run([sys.executable, "-m", "msr_tutorial", "train", "--env", "lunar", "--episodes", "1",
                           "--checkpoint-every", "0", "--record", str(tmp_path / "l.rrd"),
                           "--out", str(tmp_path / "l")],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "to record rollouts" in proc.stderr and not list(tmp_path.glob("*l.rrd*"))
    proc = subprocess.run([sys.executable, "-m", "msr_tutorial", "replay", str(tmp_path / "none.rrd")],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "no recording at" in proc.stderr
