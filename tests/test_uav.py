"""Tests of the UAV search (§4.1, eq. 14): Gymnasium conformance, hand-checked geometry and
rewards, the batched form against the reference env, and that the task is solvable."""

from __future__ import annotations

import math
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

from msr_tutorial.envs import make_env
from msr_tutorial.envs.uav import DEFAULT_OBSTACLES, BatchedUAVSearch, UAVSearch, UAVSpec, radar

KEEP, CW, CCW = range(3)
EMPTY = np.zeros((0, 3))


def rollout(env: UAVSearch, seed: int, n_steps: int = 300) -> list:
    """Random-action rollout with resets; actions from the seeded action space."""
    env.action_space.seed(seed)
    out = [env.reset(seed=seed)]
    for _ in range(n_steps):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        out.append((obs.tolist(), reward, terminated, truncated, info))
        if terminated or truncated:
            out.append(env.reset())
    return out


def seek(obs: np.ndarray, uav: UAVSpec, avoid: bool = False) -> int:
    """Turn toward the target (bearing from the body-frame obs); with `avoid`, first turn away
    from an obstacle the front beams see within 0.35·radar_range."""
    nb = uav.n_beams
    if avoid and obs[2:nb - 2].min() < 0.35:
        return CCW if obs[:nb // 2].min() < obs[nb // 2 + 1:nb].min() else CW
    bearing = math.atan2(obs[nb + 1], obs[nb])
    return KEEP if abs(bearing) < uav.turn_rad / 2 else (CCW if bearing > 0 else CW)


def test_check_env_passes_without_warnings():
    for kwargs in ({}, {"render_mode": "rgb_array"}, {"n_beams": 1, "radar_arc": 0.0}):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            spec = EnvSpec("UAVSearchTest-v0", entry_point=UAVSearch, kwargs=kwargs)
            check_env(gym.make(spec).unwrapped, skip_render_check=False)
        assert not caught, [str(w.message) for w in caught]


def test_same_seed_rollouts_are_identical():
    a = rollout(UAVSearch(max_steps=30), seed=3)
    b = rollout(UAVSearch(max_steps=30), seed=3)
    assert repr(a) == repr(b)
    assert repr(a) != repr(rollout(UAVSearch(max_steps=30), seed=4))


def test_batched_matches_reference_envs_step_for_step():
    n, kwargs = 8, {"max_steps": 25}
    refs = [UAVSearch(**kwargs) for _ in range(n)]
    batched = BatchedUAVSearch(n, **kwargs)
    obs, _ = batched.reset(seed=list(range(n)))
    np.testing.assert_array_equal(obs, np.stack([env.reset(seed=i)[0] for i, env in enumerate(refs)]))
    actions_rng, n_ends, n_success = np.random.default_rng(0), 0, 0
    for t in range(400):
        if t == 200:  # a full unseeded reset continues every env's generator
            obs, _ = batched.reset()
            np.testing.assert_array_equal(obs, np.stack([env.reset()[0] for env in refs]))
        # mostly seek the target, so that episodes end in captures as well as crashes
        actions = np.array([seek(o, batched.uav) if actions_rng.random() < 0.7 else actions_rng.integers(3)
                            for o in obs])
        obs, reward, terminated, truncated, info = batched.step(actions)
        ref = [env.step(int(a)) for env, a in zip(refs, actions)]
        np.testing.assert_array_equal(obs, np.stack([r[0] for r in ref]))  # bit for bit: evaluation relies on it
        np.testing.assert_array_equal(reward, [r[1] for r in ref])
        np.testing.assert_array_equal(terminated, [r[2] for r in ref])
        np.testing.assert_array_equal(truncated, [r[3] for r in ref])
        np.testing.assert_array_equal(info["success"], [r[4]["success"] for r in ref])
        np.testing.assert_array_equal(batched.positions, [env.position for env in refs])
        np.testing.assert_array_equal(batched.headings, [env.heading for env in refs])
        done = terminated | truncated
        n_ends, n_success = n_ends + done.sum(), n_success + info["success"].sum()
        if done.any():
            obs, _ = batched.reset(options={"reset_mask": done})
        for i in np.flatnonzero(done):
            np.testing.assert_array_equal(obs[i], refs[i].reset()[0])
        np.testing.assert_array_equal(batched.targets, [env.target for env in refs])
    assert n_ends > 100 and n_success > 10
    assert obs.dtype == np.float32 and reward.dtype == np.float64 and obs.shape == (n, 13)


def test_batched_is_picklable_and_resumes_identically():
    env = gym.make_vec("msr_tutorial/UAVSearch-v0", num_envs=3)
    env.reset(seed=[1, 2, 3])
    clone = pickle.loads(pickle.dumps(env))
    actions = np.array([KEEP, CW, CCW])
    for _ in range(40):
        a, b = env.step(actions), clone.step(actions)
        for x, y in zip(a[:4], b[:4]):
            np.testing.assert_array_equal(x, y)
        done = a[2] | a[3]
        if done.any():
            np.testing.assert_array_equal(env.reset(options={"reset_mask": done})[0],
                                          clone.reset(options={"reset_mask": done})[0])


def test_radar_beam_reads_known_distances():
    uav = UAVSpec(obstacles=[(5.0, 5.0, 1.0)])  # 9 beams over 180°: beam 0 right, 4 ahead, 8 left
    beams = radar(uav, np.array([[2.0, 5.0], [2.0, 1.0], [5.0, 5.5]]), np.zeros(3))
    np.testing.assert_allclose(beams[0, 4], 2.0 / 3.0)  # the circle's edge at x = 4
    np.testing.assert_allclose(beams[0, [0, 8]], 1.0)  # walls 5 away, out of range
    np.testing.assert_allclose(beams[1, 0], 1.0 / 3.0)  # the bottom wall 1 below
    np.testing.assert_allclose(beams[1, 2], math.sqrt(2) / 3.0)  # 45° right: the bottom wall, √2 away
    assert (beams[2] == 0).all()  # inside the circle
    tangent = radar(uav, np.array([[2.0, 6.0]]), np.zeros(1))  # grazes the circle's top at (5, 6)
    np.testing.assert_allclose(tangent[0, 4], 1.0)
    env = UAVSearch(obstacles=[(5.0, 5.0, 1.0)])
    obs, info = env.reset(seed=0, options={"position": (2.0, 5.0), "heading": 0.0, "target": (9.0, 9.0)})
    np.testing.assert_allclose(obs[:9], beams[0], atol=1e-6)
    np.testing.assert_allclose(obs[9:], [0.7, 0.4, 1.0, 0.0], atol=1e-6)  # target 7 ahead, 4 left
    assert not info["detected"] and not info["success"]


def test_flying_into_the_wall_terminates_with_collision_reward():
    env = UAVSearch(obstacles=EMPTY, reward_collision=-7.0)
    env.reset(seed=0, options={"position": (9.0, 5.0), "heading": 0.0, "target": (1.0, 5.0)})
    steps = [env.step(KEEP) for _ in range(5)]  # x = 9.25 … 10.0 inside, 10.25 outside
    assert [s[2] for s in steps] == [False] * 4 + [True]
    rewards = [s[1] for s in steps]
    assert rewards[-1] == -7.0 and not steps[-1][4]["success"]
    # moving away (−0.25) at ψ = π (−0.05) with the wall nearer each step: strictly falling
    np.testing.assert_allclose(rewards[0], -0.25 - 0.05 - 0.05 * (1 - 0.75 / 3))
    assert np.all(np.diff(rewards[:4]) < 0)
    _, reward, terminated, *_ = env.step(KEEP)  # absorbing afterwards
    assert reward == 0.0 and terminated


def test_obstacle_terminates_with_collision_reward():
    env = UAVSearch(obstacles=[(5.0, 5.0, 1.0)])
    env.reset(seed=0, options={"position": (3.6, 5.0), "heading": 0.0, "target": (9.0, 5.0)})
    _, reward, terminated, *_ = env.step(KEEP)  # 3.85: outside
    assert not terminated and 0 < reward < 0.25
    _, reward, terminated, _, info = env.step(KEEP)  # 4.1: inside
    assert (reward, terminated, info["success"]) == (-10.0, True, False)


def test_reaching_the_target_gives_target_reward_and_success():
    env = UAVSearch(obstacles=EMPTY, reward_target=3.0)
    _, info = env.reset(seed=0, options={"position": (5.0, 5.0), "heading": 0.0, "target": (5.6, 5.0)})
    assert info["detected"]
    obs, reward, terminated, truncated, info = env.step(KEEP)  # 0.35 from the target
    assert (reward, terminated, truncated, info["success"], info["detected"]) == (3.0, True, False, True, True)
    np.testing.assert_allclose(obs[9:11], [0.035, 0.0], atol=1e-6)


def test_detected_target_pays_through_eq14_d_d_term():
    """Eq. 14's d_d covers the target too: a detected target close by pays (μ3 < 0 times a
    negative proximity), one behind the UAV (outside the radar arc) or out of range does not."""
    env = UAVSearch(obstacles=EMPTY)
    env.reset(seed=0, options={"position": (5.0, 5.0), "heading": 0.0, "target": (7.0, 5.0)})
    _, reward, _, _, info = env.step(KEEP)  # 1.75 ahead after the move; walls ≥ 4.75 away
    assert info["detected"]
    np.testing.assert_allclose(reward, 0.25 + 0.05 * (1 - 1.75 / 3))
    env.reset(seed=0, options={"position": (5.0, 5.0), "heading": math.pi, "target": (7.0, 5.0)})
    _, reward, _, _, info = env.step(KEEP)  # flying away: 2.25 behind, outside the 180° arc
    assert not info["detected"]
    np.testing.assert_allclose(reward, -0.25 - 0.05)
    env.reset(seed=0, options={"position": (3.0, 5.0), "heading": 0.0, "target": (7.0, 5.0)})
    _, reward, _, _, info = env.step(KEEP)  # 3.75 ahead: out of range
    assert not info["detected"]
    np.testing.assert_allclose(reward, 0.25)


def test_truncation_at_max_steps():
    env = UAVSearch(obstacles=EMPTY, max_steps=5)
    env.reset(seed=0, options={"position": (5.0, 5.0), "heading": 0.0, "target": (9.0, 9.0)})
    flags = [env.step(CCW)[2:4] for _ in range(5)]  # circling (radius ≈ 0.96) in the open
    assert flags == [(False, False)] * 4 + [(False, True)]
    np.testing.assert_allclose(env.heading, math.radians(75))


def test_turns_then_moves():
    env = UAVSearch(obstacles=EMPTY, turn=90.0)
    env.reset(seed=0, options={"position": (5.0, 5.0), "heading": 0.0, "target": (9.0, 9.0)})
    env.step(CW)
    np.testing.assert_allclose([*env.position, env.heading], [5.0, 4.75, -math.pi / 2], atol=1e-12)
    env.step(CCW)
    env.step(CCW)
    np.testing.assert_allclose([*env.position, env.heading], [5.25, 5.0, math.pi / 2], atol=1e-12)


def test_starts_are_in_free_space_and_far_from_the_target():
    env, obstacles = UAVSearch(), np.array(DEFAULT_OBSTACLES)
    starts, targets, headings = [], [], []
    for seed in range(300):
        obs, info = env.reset(seed=seed)
        assert env.observation_space.contains(obs) and not info["success"]
        starts.append(env.position)
        targets.append(env.target)
        headings.append(env.heading)
    for points in (np.array(starts), np.array(targets)):
        assert ((points >= 0.5) & (points <= 9.5)).all()
        gap = np.linalg.norm(points[:, None] - obstacles[:, :2], axis=-1) - obstacles[:, 2]
        assert (gap >= 0.5).all()
    assert (np.linalg.norm(np.array(starts) - np.array(targets), axis=1) >= 4.0).all()
    assert np.array(starts)[:, 0].std() > 2 and np.std(headings) > 1.5  # spread out (uniform: π/√3)


def test_random_policy_step_rewards_are_small_and_nonzero():
    env = UAVSearch()
    env.action_space.seed(0)
    env.reset(seed=0)
    step_rewards, n_terminal = [], 0
    for _ in range(3000):
        _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated:
            n_terminal += 1
        else:
            step_rewards.append(reward)
        if terminated or truncated:
            env.reset()
    step_rewards = np.array(step_rewards)
    assert n_terminal > 50 and (step_rewards != 0).all()
    assert np.abs(step_rewards).max() < 10.0 / 10 and np.abs(step_rewards).max() <= 0.35


@pytest.mark.parametrize("avoid, share", [(False, 0.08), (True, 0.75)])
def test_heuristic_policies_reach_the_target(avoid, share):
    """Pure pursuit (no avoidance) often crashes while turning round at the start; a two-rule
    avoid-then-seek policy reaches the target in most episodes: the task is solvable."""
    env, n_success = UAVSearch(), 0
    for seed in range(100):
        obs, _ = env.reset(seed=seed)
        while True:
            obs, _, terminated, truncated, info = env.step(seek(obs, env.uav, avoid))
            if terminated or truncated:
                n_success += info["success"]
                break
    assert n_success >= share * 100


@pytest.mark.parametrize("kwargs, name", [
    ({"size": 0.0}, "size"),
    ({"size": float("inf")}, "size"),
    ({"obstacles": [(1.0, 2.0)]}, "obstacles"),
    ({"obstacles": [(1.0, 2.0, -1.0)]}, "obstacles"),
    ({"obstacles": "abc"}, "obstacles"),
    ({"obstacles": [(5.0, 5.0, 20.0)]}, "no room"),
    ({"clearance": -0.1}, "clearance"),
    ({"clearance": 5.0}, "clearance"),
    ({"min_distance": 20.0}, "no room"),
    ({"min_distance": float("nan")}, "min_distance"),
    ({"speed": 0.0}, "speed"),
    ({"turn": 0.0}, "turn"),
    ({"turn": 200.0}, "turn"),
    ({"n_beams": 0}, "n_beams"),
    ({"n_beams": 2.5}, "n_beams"),
    ({"radar_arc": 400.0}, "radar_arc"),
    ({"radar_range": -1.0}, "radar_range"),
    ({"capture_radius": 0.0}, "capture_radius"),
    ({"reward_target": float("nan")}, "reward_target"),
    ({"reward_collision": float("inf")}, "reward_collision"),
    ({"mu1": "1"}, "mu1"),
    ({"mu2": float("nan")}, "mu2"),
    ({"mu3": True}, "mu3"),
    ({"max_steps": 0}, "max_steps"),
    ({"render_mode": "human"}, "render_mode"),
])
def test_bad_kwargs_raise_naming_parameter(kwargs, name):
    with pytest.raises(ValueError, match=name):
        UAVSearch(**kwargs)


def test_bad_actions_and_options_raise():
    env = UAVSearch()
    env.reset(seed=0)
    for action in (3, -1, 1.5):
        with pytest.raises(ValueError, match="action"):
            env.step(action)
    for options in ({"speed": 1}, {"position": (1.0,)}, {"heading": "north"}):
        with pytest.raises(ValueError, match="options"):
            env.reset(options=options)
    batched = BatchedUAVSearch(2)
    batched.reset(seed=[0, 1])
    for actions in ([0, 3], [0], [[0, 1]], [0.0, 1.0]):
        with pytest.raises(ValueError, match="actions"):
            batched.step(np.array(actions))
    with pytest.raises(ValueError, match="num_envs"):
        BatchedUAVSearch(0)
    with pytest.raises(ValueError, match="reset_mask"):
        batched.reset(options={"reset_mask": np.array([1, 0])})


def test_render_rgb_array():
    env = UAVSearch(render_mode="rgb_array")
    env.reset(seed=0, options={"position": (8.0, 5.0), "heading": math.pi / 2, "target": (1.0, 9.0)})
    for _ in range(3):
        env.step(CCW)
    img = env.render()
    assert img.shape == (400, 400, 3) and img.dtype == np.uint8
    assert (img[220, 140] == 110).all()  # obstacle centre (3.5, 4.5): row (10 − 4.5)·40, col 3.5·40
    r, g, b = img[40, 40].astype(int)  # target (1, 9)
    assert g > 150 and r < 50
    x, y = env.position
    r, g, b = img[int((10 - y) * 40), int(x * 40)].astype(int)  # the UAV
    assert r > 200 and g < 50
    assert (img == (40, 90, 220)).all(-1).sum() > 10  # the trail
    assert (img == (255, 170, 60)).all(-1).sum() > 100  # the radar beams


def test_make_vec_gives_the_batched_vector_env():
    env = gym.make_vec("msr_tutorial/UAVSearch-v0", num_envs=8, vectorization_mode="vector_entry_point",
                       n_beams=5, max_steps=40)
    assert type(env) is BatchedUAVSearch and env.metadata["autoreset_mode"] is AutoresetMode.DISABLED
    assert env.num_envs == 8 and env.uav.n_beams == 5 and env.uav.max_steps == 40
    assert env.single_observation_space == UAVSpec(n_beams=5).observation_space()
    assert env.single_action_space == gym.spaces.Discrete(3) and env.observation_space.shape == (8, 9)
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs.shape == (8, 9)
    _, reward, _, _, info = env.step(np.zeros(8, np.int64))
    assert reward.dtype == np.float64 and info["success"].shape == (8,) and info["_success"].all()
    assert type(make_env("uav", 2, {"speed": 0.5})) is BatchedUAVSearch


def test_reset_mask_restarts_only_the_masked_envs():
    env, refs = BatchedUAVSearch(3), [UAVSearch() for _ in range(3)]
    env.reset(seed=5)  # env i gets seed 5 + i
    for i, r in enumerate(refs):
        r.reset(seed=5 + i)
    before = env.step(np.array([KEEP, CW, CCW]))[0]
    for r, a in zip(refs, (KEEP, CW, CCW)):
        r.step(a)
    mask = np.array([False, True, False])
    obs, _ = env.reset(options={"reset_mask": mask})
    np.testing.assert_array_equal(obs[~mask], before[~mask])
    np.testing.assert_array_equal(obs[1], refs[1].reset()[0])  # its generator continues
    np.testing.assert_array_equal(env.targets[1], refs[1].target)
