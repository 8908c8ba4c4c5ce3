"""rerun recordings read back with rerun.chunk.RrdReader and checked against the truth."""

import io

import numpy as np
import pytest
from helpers import cli, one_line_error

from msr_tutorial import Config, msr_reward, select
from msr_tutorial.__main__ import main
from msr_tutorial.checkpoints import save_models
from msr_tutorial.envs.maze import GridMaze
from msr_tutorial.envs.uav import DEFAULT_OBSTACLES, UAVSearch
from msr_tutorial.record import Recorder, make_blueprint, read_recording, record_model, rollouts_from_recording
from msr_tutorial.scenes import FRAME_DOWNSCALE, check_scene_env, scene_for
from msr_tutorial.train import Trainer

pytestmark = pytest.mark.slow  # ../conftest.py: the tiers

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


def test_the_viewer_starts_at_the_shown_agents_first_greedy_episode(run):
    """`start_frame`: the first frame of the agent in the blueprint's Q(s, ·) view (the recorder
    shows the MSR agent, whose rollouts come after the baseline's on the frame timeline)."""
    from msr_tutorial.record import start_frame

    _, _, entities, recorder = run
    shown_frames, _ = column(entities["/rollouts/dqn_msr2_s0/q_values"], "BarChart:values", "frame")
    other_frames, _ = column(entities["/rollouts/dqn_s0/q_values"], "BarChart:values", "frame")
    first = start_frame(recorder.path)
    assert first == shown_frames.min() > other_frames.min() == 0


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
    trainer, _, _, recorder = run
    back = rollouts_from_recording(recorder.path, "dqn_msr2_s0")
    assert [r.stage for r in back] == [20, 40, 60]
    (fresh,) = scene_for("maze").rollouts(trainer.dqn, [2], ["dqn_msr2_s0"], [2.0], stage=60)
    np.testing.assert_array_equal(back[-1].positions, fresh.positions)
    np.testing.assert_allclose(back[-1].raw_rewards, fresh.raw_rewards)
    np.testing.assert_array_equal(back[-1].saltation, fresh.saltation)


def test_replay_draws_the_stages_it_is_asked_for(run, capsys):
    import matplotlib.pyplot as plt

    from msr_tutorial.plots import replay

    recorder = run[3]
    first, last = replay(recorder.path, "dqn_msr2_s0")  # the first and the last stage
    assert (first.stage, last.stage) == (20, 60) and first.env == "maze" and first.agent == "dqn_msr2_s0"
    axes = plt.gcf().axes
    assert len(axes) == 4 and np.array_equal(axes[3].lines[0].get_ydata(), last.raw_rewards)
    assert np.array_equal(axes[2].lines[0].get_xydata(), last.positions[:, ::-1] + 0.5)
    picks = [("DQN", "dqn_s0", -1), ("DQN + MSR", "dqn_msr2_s0", 1)]
    assert [e.stage for e in replay(recorder.path, picks)] == [60, 40]
    assert [ax.get_title().split(":")[0] for ax in plt.gcf().axes[::2]] == ["DQN", "DQN + MSR"]
    with pytest.raises(ValueError, match="no rollouts of agent 'nobody'"):
        replay(recorder.path, "nobody")
    plt.close("all")


def test_greedy_rollout_length_and_end(run):
    trainer = run[0]
    (r,) = scene_for("maze").rollouts(trainer.dqn, [2], ["dqn_msr2_s0"], [2.0], stage=60)
    assert 1 <= r.steps <= 100 and len(r.positions) == r.steps + 1 and r.values.shape == (r.steps, 4)
    assert r.success == (tuple(r.positions[-1]) == (7, 7))


def test_record_a_saved_model(run, tmp_path):
    trainer = run[0]
    (model,) = [p for p in save_models(trainer, tmp_path / "models") if p.stem == "dqn_msr2_s1"]
    assert model.stat().st_size < 100_000
    out = record_model(model, tmp_path / "model.rrd", episodes=3)
    entities = read_recording(out)
    stages = column(entities["/rollouts/dqn_msr2_s1/reward/raw"], "Scalars:scalars", "episode")[0]
    assert sorted(set(stages.tolist())) == [0, 1, 2]


def test_show_puts_the_file_in_the_viewers_first_state_and_prints_nothing(run, monkeypatch, capsys):
    """The notebook viewer gets the file's bytes as they are (its blueprint included) and its size in
    the state it is opened with, and nothing is sent after that: a loaded JupyterLab sometimes lost
    the changes and messages that followed a widget's opening (the viewer came up at its minimum size
    on rerun's welcome page, with no file). The front end hands each view the bytes when it is ready
    (the browser test checks that part). No recording stream of its own (an empty second source);
    the cell prints nothing."""
    import IPython.display
    import ipywidgets.widgets.widget as widget_module

    from msr_tutorial.record import show

    opened, sent = [], []
    real_create = widget_module.comm.create_comm

    def create_comm(**args):
        opened.append(args)
        comm = real_create(**args)
        comm.send = lambda data=None, metadata=None, buffers=None: sent.append(data)
        return comm

    monkeypatch.setattr(widget_module.comm, "create_comm", create_comm)
    shown = []
    monkeypatch.setattr(IPython.display, "display", shown.append)
    viewer = show(run[3].path, height=500)
    import rerun_notebook  # after show: its first import announces the asset server

    assert isinstance(viewer, rerun_notebook.Viewer) and shown == [viewer]
    (args,) = [a for a in opened if a["data"]["state"].get("_model_name") == "AnyModel"]
    state, paths = args["data"]["state"], args["data"]["buffer_paths"]
    assert (state["_width"], state["_height"], state["_url"]) == ("auto", 500, None)
    assert [bytes(b) for p, b in zip(paths, args["buffers"]) if p == ["_rrd"]] == [run[3].path.read_bytes()]
    assert str(rerun_notebook.ESM_MOD) in state["_esm"] and 'msg === "ready"' in state["_esm"]
    assert sent == []  # no change after opening, no file as a message
    assert capsys.readouterr().out == ""


def test_the_viewers_wasm_is_gzipped_once_per_environment(tmp_path, monkeypatch):
    """`viewer_wasm_gz` compresses a wasm once and keeps it; a damaged kept file is made again, one for
    another wasm replaces it, an environment where nothing can be kept still gets the bytes. While
    `show` first imports rerun_notebook (`_wasm_gz_from_cache`), the asset server's gzip of the wasm is
    the kept file, any other data is compressed as asked, and gzip is itself again after it."""
    import gzip

    from msr_tutorial import record

    calls = []
    real = record._gzip_compress
    monkeypatch.setattr(record, "_gzip_compress",
                        lambda data, *a, **kw: calls.append(len(data)) or real(data, *a, **kw))
    monkeypatch.setattr(record, "WASM_CACHE", tmp_path / "cache")
    wasm = b"\0asm" + bytes(range(256)) * (1 << 16) + b"end"  # 16 MB and a little, like a wasm module
    gz = record.viewer_wasm_gz(wasm)
    assert gzip.decompress(gz) == wasm and len(calls) == 1
    (kept,) = (tmp_path / "cache").iterdir()
    assert kept.read_bytes() == gz
    assert record.viewer_wasm_gz(wasm) == gz and len(calls) == 1  # the kept file, not compressed again
    kept.write_bytes(gz[:-100])  # cut short (a full disk before atomic writes, an editor)
    assert gzip.decompress(record.viewer_wasm_gz(wasm)) == wasm and len(calls) == 2
    other = wasm[:-3] + b"new"  # another rerun_notebook's wasm
    assert gzip.decompress(record.viewer_wasm_gz(other)) == other and len(calls) == 3
    assert [p.name for p in (tmp_path / "cache").iterdir()] != [kept.name] and not kept.exists()  # replaced

    with record._wasm_gz_from_cache():
        assert gzip.compress(other) == record.viewer_wasm_gz(other) and len(calls) == 3
        assert gzip.decompress(gzip.compress(b"\0asm small")) == b"\0asm small" and len(calls) == 4
    assert gzip.compress is real

    (tmp_path / "file").write_text("")
    monkeypatch.setattr(record, "WASM_CACHE", tmp_path / "file" / "cache")  # cannot be made
    assert gzip.decompress(record.viewer_wasm_gz(wasm)) == wasm and len(calls) == 5


def test_bad_paths_and_models_give_clear_errors(run, tmp_path, capsys):
    with pytest.raises(ValueError, match="must end in .rrd"):
        Recorder(tmp_path / "x.txt")
    with pytest.raises(ValueError, match="folder is missing"):
        Recorder(tmp_path / "nope" / "x.rrd")
    with pytest.raises(FileNotFoundError, match="no model file"):
        record_model(tmp_path / "missing.pt", tmp_path / "x.rrd")
    (tmp_path / "junk.pt").write_bytes(b"not a model")
    with pytest.raises(ValueError, match="not a model saved by msr_tutorial"):
        record_model(tmp_path / "junk.pt", tmp_path / "x.rrd")
    with pytest.raises(ValueError, match=r"env must be one of \('maze', .*'uav', .*'lunar', .*CartPole"):
        check_scene_env("CartPole-v1")
    # the command line, in this process (`helpers.cli`)
    code, out, err = cli(["train", "--env", "CartPole-v1", "--episodes", "1", "--checkpoint-every", "0",
                          "--record", tmp_path / "c.rrd", "--out", tmp_path / "c"], capsys)
    one_line_error(code, err, "to record rollouts", "'lunar'")
    assert not list(tmp_path.glob("*c.rrd*")) and not (tmp_path / "c").exists()
    code, out, err = cli(["replay", tmp_path / "none.rrd"], capsys)
    one_line_error(code, err, "no recording at")


UAV_CONFIG = Config.for_env("uav", seeds=(0,), msr=True, baseline=True, episodes=3, hidden=(8,), learning_starts=20,
                            buffer_size=2000)
LUNAR_CONFIG = Config.for_env("lunar", seeds=(0,), msr=True, eta=5.0, baseline=True, episodes=2, hidden=(8,),
                              learning_starts=20, buffer_size=2000)


def recorded(config, path, every):
    trainer = Trainer(config)
    recorder = Recorder(path, every=every)
    table = trainer.run(callbacks=[recorder], progress=False)
    recorder.close(table)
    return trainer, read_recording(path)


@pytest.fixture(scope="module")
def uav_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("uav") / "uav.rrd"
    return (*recorded(UAV_CONFIG, path, every=2), path)


@pytest.fixture(scope="module")
def lunar_run(tmp_path_factory):
    path = tmp_path_factory.mktemp("lunar") / "lunar.rrd"
    return (*recorded(LUNAR_CONFIG, path, every=2), path)


def assert_saltation_marks(back: dict, eta: float):
    prev = np.r_[np.nan, back.raw_rewards[:-1]]
    msr, changed = msr_reward(back.raw_rewards, prev, eta, return_mask=True)
    np.testing.assert_allclose(back.msr_rewards, msr, rtol=1e-6)
    assert np.array_equal(back.saltation, changed)


def test_uav_recording_has_its_scene(uav_run):
    """The blueprint's views all have data, and the static arena holds the obstacle circles."""
    _, entities, _ = uav_run
    agents = ["dqn_s0", "dqn_msr2_s0"]
    for origin in blueprint_origins(make_blueprint("dqn_msr2_s0", agents, env="uav")):
        assert any(e.startswith("/" + origin.strip("/")) for e in entities), origin
    for agent in agents:
        base = f"/rollouts/{agent}"
        for leaf in ("arena", "obstacles", "target", "uav", "heading", "path", "beams"):
            assert f"{base}/scene/{leaf}" in entities, leaf
        circles = np.array(DEFAULT_OBSTACLES)
        obstacles = entities[f"{base}/scene/obstacles"]
        np.testing.assert_allclose(column(obstacles, "Points2D:positions")[0], np.c_[circles[:, 0], 10 - circles[:, 1]])
        np.testing.assert_allclose(column(obstacles, "Points2D:radii")[0], circles[:, 2], rtol=1e-6)
        _, beams = column(entities[f"{base}/scene/beams"], "LineStrips2D:strips", "episode")
        assert all(len(b) == 9 for b in beams)  # one segment per radar beam, every frame


def test_uav_rollouts_replay_in_the_reference_env(uav_run, tmp_path):
    """Each stage's rollout, read back, is what a fresh UAVSearch reset with seed = stage gives
    for the logged actions: start, target, every position and raw reward, and the episode end;
    an MSR agent and its baseline start alike; saltation marks sit where msr_reward changes the
    reward."""
    trainer, _, path = uav_run
    starts = {}
    for agent, eta in (("dqn_s0", 2.0), ("dqn_msr2_s0", 2.0)):
        back = rollouts_from_recording(path, agent)
        assert [r.stage for r in back] == [2, 3]
        for r in back:
            env = UAVSearch()
            env.reset(seed=r.stage)
            assert r.positions.dtype == np.float64 and r.positions.shape == (len(r.raw_rewards) + 1, 2)
            np.testing.assert_allclose(r.positions[0], env.position, atol=1e-5)
            np.testing.assert_allclose(r.state["target"], env.target, atol=1e-5)
            starts.setdefault(r.stage, []).append(r.positions[0])
            for k, action in enumerate(r.actions):
                _, reward, terminated, truncated, _ = env.step(int(action))
                assert reward == pytest.approx(r.raw_rewards[k], abs=1e-12)
                np.testing.assert_allclose(r.positions[k + 1], env.position, atol=1e-4)
                assert (terminated or truncated) == (k == len(r.actions) - 1)
            assert_saltation_marks(r, eta)
    for first in starts.values():
        np.testing.assert_array_equal(first[0], first[1])
    (model,) = [p for p in save_models(trainer, tmp_path / "models") if p.stem == "dqn_msr2_s0"]
    assert main(["record", "--model", str(model), "--episodes", "2", "--out", str(tmp_path / "model.rrd")]) == 0
    back = rollouts_from_recording(tmp_path / "model.rrd", "dqn_msr2_s0")  # the CLI takes the model's env
    assert [r.stage for r in back] == [0, 1] and not np.allclose(back[0].state["target"], back[1].state["target"])


def test_lunar_recording_has_jpeg_frames_every_kth_step(lunar_run):
    _, entities, path = lunar_run
    agents = ["dqn_s0", "dqn_msr5_s0"]
    for origin in blueprint_origins(make_blueprint("dqn_msr5_s0", agents, env="lunar")):
        assert any(e.startswith("/" + origin.strip("/")) for e in entities), origin
    from PIL import Image

    for agent in agents:
        base = f"/rollouts/{agent}"
        media = column(entities[f"{base}/scene/frame"], "EncodedImage:media_type")
        assert set(media) == {"image/jpeg"}
        for r in rollouts_from_recording(path, agent, frames=True):
            T = len(r.raw_rewards)
            assert r.state["states"].shape == (T + 1, 8) and r.env == "lunar" and r.agent == agent
            assert sorted(r.frames) == sorted({*range(0, T + 1, 4), T})  # every 4th, first and last
            assert {f.shape for f in r.frames.values()} == {(400 // FRAME_DOWNSCALE, 600 // FRAME_DOWNSCALE, 3)}
        blobs = column(entities[f"{base}/scene/frame"], "EncodedImage:blob")
        assert all(len(b) < 15_000 for b in blobs)
        assert Image.open(io.BytesIO(bytes(blobs[0]))).format == "JPEG"


def test_lunar_rewards_replay_and_saltations(lunar_run):
    """Raw rewards read back are a fresh LunarLander-v3's (seed = stage) for the logged actions,
    sum to that episode's return, and end where it ends; saltation marks sit where msr_reward
    (η = 5) changes the reward."""
    import gymnasium as gym

    _, _, path = lunar_run
    for agent in ("dqn_s0", "dqn_msr5_s0"):
        back = rollouts_from_recording(path, agent)
        assert [r.stage for r in back] == [2]
        for r in back:
            env = gym.make("LunarLander-v3")
            obs, _ = env.reset(seed=r.stage)
            np.testing.assert_allclose(r.state["states"][0], obs, atol=1e-6)
            rewards, ended = [], False
            for action in r.actions:
                assert not ended
                obs, reward, terminated, truncated, _ = env.step(int(action))
                rewards.append(reward)
                ended = terminated or truncated
            assert ended
            np.testing.assert_allclose(r.raw_rewards, rewards, atol=1e-9)
            assert r.raw_rewards.sum() == pytest.approx(sum(rewards))
            np.testing.assert_allclose(r.state["states"][-1], obs, atol=1e-6)
            assert_saltation_marks(r, 5.0)


# rollouts.rollout: the one episode loop behind evaluation, recordings and studies


def test_rollout_runs_each_env_for_one_episode_like_separate_envs():
    """Sync vector env (LunarLander): episodes of different lengths, each equal to a plain env's."""
    import gymnasium as gym

    from msr_tutorial.rollouts import rollout

    rng = np.random.default_rng(3)
    episodes = rollout("lunar", lambda obs, active: rng.integers(0, 4, len(obs)), [10, 11, 12],
                       frame_every=5, frame_downscale=FRAME_DOWNSCALE, render_mode="rgb_array")
    assert len({e.steps for e in episodes}) > 1  # finished envs were stepped on, their outputs ignored
    replay = np.random.default_rng(3)
    actions = [replay.integers(0, 4, 3) for _ in range(max(e.steps for e in episodes))]
    for i, e in enumerate(episodes):
        env = gym.make("LunarLander-v3")
        obs = [env.reset(seed=10 + i)[0]]
        rewards = []
        for t in range(e.steps):
            o, r, terminated, truncated, _ = env.step(int(actions[t][i]))
            obs.append(o)
            rewards.append(r)
        assert terminated or truncated
        assert (e.env_index, e.env_seed, e.terminated, e.truncated) == (i, 10 + i, terminated, truncated)
        np.testing.assert_array_equal(e.obs, obs)
        np.testing.assert_array_equal(e.raw_rewards, rewards)
        np.testing.assert_array_equal(e.actions, [a[i] for a in actions[: e.steps]])
        assert e.raw_return == sum(rewards, 0.0) and not e.success and e.values is None
        assert sorted(e.frames) == sorted({0, e.steps} | set(range(0, e.steps, 5)))
        assert e.frames[0].shape == (200, 300, 3) and e.frames[0].dtype == np.uint8


def test_rollout_for_a_number_of_steps_restarts_finished_envs():
    from msr_tutorial.envs import make_env
    from msr_tutorial.rollouts import rollout

    env = make_env("maze", 2, {"random_start": True, "max_steps": 6})
    rng = np.random.default_rng(0)
    episodes = rollout(env, lambda obs, active: (rng.integers(0, 4, 2), obs.copy()), [4, 5], steps=40,
                       observe=lambda e, obs: {"positions": e.positions})
    refs, replay = [GridMaze(random_start=True, max_steps=6) for _ in range(2)], np.random.default_rng(0)
    actions = [replay.integers(0, 4, 2) for _ in range(40)]
    for i, ref in enumerate(refs):
        mine = [e for e in episodes if e.env_index == i]
        assert sum(e.steps for e in mine) == 40 and [e.env_seed for e in mine] == [4 + i] + [None] * (len(mine) - 1)
        t, obs = 0, ref.reset(seed=4 + i)[0]
        for e in mine:
            np.testing.assert_array_equal(e.obs[0], obs)
            np.testing.assert_array_equal(e.state["positions"][0], ref.unwrapped._pos)
            np.testing.assert_array_equal(e.values, e.obs[:-1])  # what the policy returned beside its actions
            for k in range(e.steps):
                obs, r, terminated, truncated, info = ref.step(int(actions[t][i]))
                t += 1
                assert e.raw_rewards[k] == r and (e.obs[k + 1] == obs).all()
                np.testing.assert_array_equal(e.state["positions"][k + 1], ref.unwrapped._pos)
            ended = terminated or truncated
            assert (e.terminated, e.truncated, e.success) == ((terminated, truncated, info["success"]) if ended
                                                              else (False, False, False))
            if ended:
                obs = ref.reset()[0]
    env.close()


def test_rollout_rejects_bad_arguments():
    from msr_tutorial.envs import make_env
    from msr_tutorial.rollouts import rollout

    def policy(obs, active):
        return np.zeros(len(obs), np.int64)

    with pytest.raises(ValueError, match="frame_every needs envs made with render_mode"):
        rollout("maze", policy, [0], frame_every=2)
    with pytest.raises(ValueError, match="seeds must have one entry per env"):
        rollout(make_env("maze", 2), policy, [0])
    with pytest.raises(ValueError, match="steps must be an integer"):
        rollout("maze", policy, [0], steps=0)


def test_log_training_takes_a_dataframe_or_a_dict_of_columns(run, tmp_path):
    import rerun as rr

    from msr_tutorial.record import log_training

    _, table, entities, _ = run
    rec = rr.RecordingStream("msr_tutorial_test")
    rec.save(tmp_path / "dict.rrd")
    log_training(rec, {c: np.asarray(table[c]) for c in table})
    rec.disconnect()
    again = read_recording(tmp_path / "dict.rrd")
    for entity in ("/agents/dqn_s1/charts/episodic_return", "/agents/dqn_msr2_s0/msr/modified_share"):
        (episodes, values), (truth_episodes, truth) = (column(e[entity], "Scalars:scalars", "episode")
                                                       for e in (again, entities))
        np.testing.assert_array_equal(episodes, truth_episodes)
        assert values == truth
