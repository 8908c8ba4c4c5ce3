"""Tests of the Fig. 2 maze (§3.1): Gymnasium conformance, hand-checked dynamics, the batched
form (a Gymnasium VectorEnv) against the reference env, value iteration on the exact tabular MDP,
and `make_env` (our vector envs, LunarLander's sync vector env)."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode, VectorEnv

from msr_tutorial.envs import ENV_IDS, make_env, success_of
from msr_tutorial.envs.maze import DEFAULT_LAYOUT, BatchedGridMaze, GridMaze
from msr_tutorial.envs.replayable import ReplayableVectorEnv, episode_seed

UP, DOWN, LEFT, RIGHT = range(4)


def rollout(env: GridMaze, seed: int, n_steps: int = 300) -> list:
    """Random-action rollout with resets; actions from the seeded action space."""
    env.action_space.seed(seed)
    out = [env.reset(seed=seed)]
    for _ in range(n_steps):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        out.append((obs.tolist(), reward, terminated, truncated, info))
        if terminated or truncated:
            out.append(env.reset())
    return out


def test_check_env_passes_without_warnings():
    for kwargs in ({}, {"random_start": True}, {"render_mode": "rgb_array"}, {"render_mode": "ansi"}):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            # made from a spec, so check_env also tries the other render modes and close()
            spec = EnvSpec("GridMazeTest-v0", entry_point=GridMaze, kwargs=kwargs)
            check_env(gym.make(spec).unwrapped, skip_render_check=False)
        assert not caught, [str(w.message) for w in caught]


@pytest.mark.parametrize("random_start", [False, True])
def test_same_seed_rollouts_are_identical(random_start):
    a = rollout(GridMaze(random_start=random_start, max_steps=20), seed=3)
    b = rollout(GridMaze(random_start=random_start, max_steps=20), seed=3)
    assert repr(a) == repr(b)


def test_random_start_draws_free_non_goal_cells():
    env = GridMaze(random_start=True)
    starts = {env.reset(seed=s)[1]["position"] for s in range(200)}
    assert len(starts) > 20
    assert all(DEFAULT_LAYOUT[r][c] in "S." for r, c in starts)


@pytest.mark.parametrize("random_start", [False, True])
def test_batched_matches_reference_envs_step_for_step(random_start):
    n, kwargs = 6, {"random_start": random_start, "max_steps": 15}
    refs = [GridMaze(**kwargs) for _ in range(n)]
    batched = BatchedGridMaze(n, **kwargs)
    obs, _ = batched.reset(seed=list(range(n)))
    np.testing.assert_array_equal(obs, np.stack([env.reset(seed=i)[0] for i, env in enumerate(refs)]))
    actions_rng, n_ends = np.random.default_rng(0), 0
    for t in range(400):
        if t == 200:  # a full unseeded reset continues every env's generator
            obs, _ = batched.reset()
            np.testing.assert_array_equal(obs, np.stack([env.reset()[0] for env in refs]))
        actions = actions_rng.integers(0, 4, n)
        obs, reward, terminated, truncated, info = batched.step(actions)
        ref = [env.step(int(a)) for env, a in zip(refs, actions)]
        np.testing.assert_array_equal(obs, np.stack([r[0] for r in ref]))
        np.testing.assert_array_equal(reward, [r[1] for r in ref])
        np.testing.assert_array_equal(terminated, [r[2] for r in ref])
        np.testing.assert_array_equal(truncated, [r[3] for r in ref])
        np.testing.assert_array_equal(info["success"], [r[4]["success"] for r in ref])
        assert info["_success"].all()
        done = terminated | truncated
        n_ends += done.sum()
        if done.any():
            obs, _ = batched.reset(options={"reset_mask": done})
        for i in np.flatnonzero(done):
            np.testing.assert_array_equal(obs[i], refs[i].reset()[0])
    assert n_ends > 100 and obs.dtype == np.float32 and reward.dtype == np.float64


def test_batched_is_picklable_and_resumes_identically():
    env = gym.make_vec("msr_tutorial/GridMaze-v0", num_envs=3, random_start=True)
    env.reset(seed=[1, 2, 3])
    clone = pickle.loads(pickle.dumps(env))
    actions = np.array([RIGHT, DOWN, LEFT])
    for _ in range(30):
        a, b = env.step(actions), clone.step(actions)
        for x, y in zip(a[:4], b[:4]):
            np.testing.assert_array_equal(x, y)
        done = a[2] | a[3]
        if done.any():
            np.testing.assert_array_equal(env.reset(options={"reset_mask": done})[0],
                                          clone.reset(options={"reset_mask": done})[0])


def test_outer_wall_keeps_position_and_reward():
    env = GridMaze()
    env.reset(seed=0)
    _, r_right, *_ = env.step(RIGHT)  # (0, 0) → (0, 1)
    obs, r_wall, terminated, truncated, info = env.step(UP)  # bump the top wall
    assert info["position"] == (0, 1) and r_wall == r_right
    assert not terminated and not truncated and not info["success"]
    np.testing.assert_allclose(obs, [0.0, 1 / 7])
    np.testing.assert_allclose(r_wall, -0.1 * 13 / 14)


def test_obstacle_terminates_with_obstacle_reward():
    env = GridMaze(obstacle_reward=-2.5)
    env.reset(seed=0)
    env.step(DOWN)  # (1, 0)
    _, reward, terminated, truncated, info = env.step(RIGHT)  # (1, 1) is '#'
    assert (reward, terminated, truncated, info["success"]) == (-2.5, True, False, False)
    assert info["position"] == (1, 1)


def test_goal_terminates_with_goal_reward_and_success():
    env = GridMaze(layout=["S.", ".G"], goal_reward=3.0)
    env.reset(seed=0)
    _, reward, terminated, truncated, info = env.step(RIGHT)
    assert reward == pytest.approx(-0.1 * 1 / 2) and not terminated
    obs, reward, terminated, truncated, info = env.step(DOWN)
    assert (reward, terminated, truncated, info["success"]) == (3.0, True, False, True)
    np.testing.assert_array_equal(obs, [1.0, 1.0])


def test_truncation_at_max_steps():
    env = GridMaze(max_steps=5)
    env.reset(seed=0)
    flags = [env.step(UP)[2:4] for _ in range(5)]  # bump the wall 5 times
    assert flags == [(False, False)] * 4 + [(False, True)]


def test_reward_strictly_larger_nearer_goal():
    env = GridMaze(layout=["S...", "....", "....", "...G"])
    env.reset(seed=0)
    rewards = [env.step(a)[1] for a in (RIGHT, RIGHT, RIGHT, DOWN, DOWN)]  # d = 5, 4, 3, 2, 1
    assert all(-0.1 <= r < 0 for r in rewards) and np.all(np.diff(rewards) > 0)
    np.testing.assert_allclose(rewards, -0.1 * np.arange(5, 0, -1) / 6)
    assert env.step(LEFT)[1] < rewards[-1]  # moving away lowers it


def test_tabular_mdp_matches_env_step():
    env = GridMaze(random_start=True)
    next_state, reward, terminal = env.tabular_mdp()
    assert next_state.shape == reward.shape == terminal.shape == (64, 4)
    assert (next_state.dtype, reward.dtype, terminal.dtype) == (np.int64, np.float64, bool)
    env.action_space.seed(0)
    n_checked = 0
    for seed in range(30):
        (_, info), terminated = env.reset(seed=seed), False
        while not terminated and n_checked < 500:
            s, a = info["position"][0] * 8 + info["position"][1], env.action_space.sample()
            _, r, terminated, _, info = env.step(a)
            assert (info["position"][0] * 8 + info["position"][1], r, terminated) == \
                (next_state[s, a], reward[s, a], terminal[s, a])
            n_checked += 1
    assert n_checked > 100
    for s in (9, 63):  # an obstacle and the goal are absorbing
        assert (next_state[s] == s).all() and (reward[s] == 0).all() and terminal[s].all()


def test_value_iteration_policy_reaches_goal_from_every_cell():
    env, gamma = GridMaze(), 0.9
    next_state, reward, terminal = env.tabular_mdp()
    v = np.zeros(64)
    for _ in range(500):
        v = (reward + gamma * ~terminal * v[next_state]).max(axis=1)
    policy = (reward + gamma * ~terminal * v[next_state]).argmax(axis=1)
    goal = 63
    for start in range(64):
        if DEFAULT_LAYOUT[start // 8][start % 8] in "#G":
            continue
        s, visited = start, set()
        while s != goal:
            assert s not in visited, f"greedy policy loops from cell {divmod(start, 8)}"
            assert DEFAULT_LAYOUT[s // 8][s % 8] != "#", f"greedy policy dies from {divmod(start, 8)}"
            visited.add(s)
            s = next_state[s, policy[s]]


@pytest.mark.parametrize("kwargs, name", [
    ({"max_steps": 0}, "max_steps"),
    ({"max_steps": 2.5}, "max_steps"),
    ({"layout": ["S..", "..."]}, "layout"),
    ({"layout": ["SG", "G."]}, "layout"),
    ({"layout": ["S.", "x G"]}, "layout"),
    ({"layout": ["S#.", "#.G"]}, "layout"),  # a free cell cut off from G
    ({"layout": "S.G"}, "layout"),
    ({"goal_reward": float("nan")}, "goal_reward"),
    ({"obstacle_reward": float("inf")}, "obstacle_reward"),
    ({"distance_scale": float("nan")}, "distance_scale"),
    ({"distance_scale": 0.0}, "distance_scale"),
    ({"random_start": "yes"}, "random_start"),
    ({"render_mode": "human"}, "render_mode"),
])
def test_bad_kwargs_raise_naming_parameter(kwargs, name):
    with pytest.raises(ValueError, match=name):
        GridMaze(**kwargs)


def test_bad_actions_raise():
    env = GridMaze()
    env.reset(seed=0)
    for action in (4, -1, 1.5):
        with pytest.raises(ValueError, match="action"):
            env.step(action)
    batched = BatchedGridMaze(2)
    batched.reset(seed=[0, 1])
    for actions in ([0, 4], [0], [[0, 1]], [0.0, 1.0]):
        with pytest.raises(ValueError, match="actions"):
            batched.step(np.array(actions))
    with pytest.raises(ValueError, match="num_envs"):
        BatchedGridMaze(0)


def test_render_rgb_and_ansi():
    env = GridMaze(render_mode="rgb_array")
    env.reset(seed=0)
    env.step(RIGHT)  # agent at (0, 1)
    img = env.render()
    assert img.shape == (256, 256, 3) and img.dtype == np.uint8
    r, g, b = img[16, 48].astype(int)
    assert r > 200 and g < 50 and b < 50
    assert (img[32 + 16, 32 + 16] == 0).all()  # obstacle (1, 1) is black
    assert img[7 * 32 + 16, 7 * 32 + 16, 1] > 100 and img[7 * 32 + 16, 7 * 32 + 16, 0] < 50  # goal
    text = GridMaze(render_mode="ansi")
    text.reset(seed=0)
    grid = text.render().splitlines()
    assert grid[0][0] == "A" and grid[7][7] == "G" and grid[1][1] == "#" and len(grid) == 8


def test_make_vec_gives_the_batched_vector_env():
    for mode in ("vector_entry_point", None):  # our ids default to their vector entry point
        env = gym.make_vec("msr_tutorial/GridMaze-v0", num_envs=5, vectorization_mode=mode, max_steps=7,
                           random_start=True)
        assert type(env) is BatchedGridMaze and isinstance(env, VectorEnv)
        assert env.num_envs == 5 and env.maze.max_steps == 7 and env.maze.random_start
        assert env.metadata["autoreset_mode"] is AutoresetMode.DISABLED
        assert env.single_observation_space == gym.spaces.Box(0.0, 1.0, shape=(2,), dtype=np.float32)
        assert env.single_action_space == gym.spaces.Discrete(4)
        assert env.observation_space.shape == (5, 2) and env.action_space == gym.spaces.MultiDiscrete([4] * 5)
    assert type(make_env("maze", 3, {"layout": ("S.", ".G")})) is BatchedGridMaze


def test_reset_seeds_like_gymnasium():
    env, refs = BatchedGridMaze(3, random_start=True), [GridMaze(random_start=True) for _ in range(3)]
    obs, info = env.reset(seed=10)  # an int seeds env i with 10 + i
    np.testing.assert_array_equal(obs, [r.reset(seed=10 + i)[0] for i, r in enumerate(refs)])
    assert info == {}
    obs, _ = env.reset(seed=[None, 4, None])  # None keeps that env's generator
    np.testing.assert_array_equal(obs, [refs[0].reset()[0], refs[1].reset(seed=4)[0], refs[2].reset()[0]])
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=-1)


def test_reset_mask_restarts_only_the_masked_envs():
    env, refs = BatchedGridMaze(4, random_start=True), [GridMaze(random_start=True) for _ in range(4)]
    env.reset(seed=[0, 1, 2, 3])
    for i, r in enumerate(refs):
        r.reset(seed=i)
    actions = np.array([RIGHT, DOWN, RIGHT, DOWN])
    obs = env.step(actions)[0]
    for r, a in zip(refs, actions):
        r.step(int(a))
    mask = np.array([True, False, True, False])
    new, _ = env.reset(options={"reset_mask": mask})
    np.testing.assert_array_equal(new[~mask], obs[~mask])  # the others keep their state
    for i in np.flatnonzero(mask):  # the masked ones start again, continuing their generators
        np.testing.assert_array_equal(new[i], refs[i].reset()[0])
    assert (env._elapsed == [0, 1, 0, 1]).all()
    for bad in (np.zeros(4, bool), np.array([1, 0, 1, 0]), np.ones(3, bool), [True] * 4):
        with pytest.raises(ValueError, match="reset_mask"):
            env.reset(options={"reset_mask": bad})
    with pytest.raises(ValueError, match="options"):
        env.reset(options={"position": (0, 0)})


def test_make_env_gives_a_sync_vector_env_without_autoreset_for_other_envs():
    env = make_env("lunar", 3)
    assert isinstance(env.unwrapped, gym.vector.SyncVectorEnv)
    assert env.metadata["autoreset_mode"] is AutoresetMode.DISABLED
    assert isinstance(env, ReplayableVectorEnv)  # restarts from explicit seeds, so a checkpoint can replay it
    refs = [gym.make(ENV_IDS["lunar"]) for _ in range(3)]  # N separate Gymnasium envs
    obs, _ = env.reset(seed=[7, 8, 9])
    np.testing.assert_array_equal(obs, [r.reset(seed=7 + i)[0] for i, r in enumerate(refs)])
    rng, n_ends, episodes = np.random.default_rng(0), 0, [0, 0, 0]
    for _ in range(300):
        actions = rng.integers(0, 4, 3)
        obs, reward, terminated, truncated, info = env.step(actions)
        ref = [r.step(int(a)) for r, a in zip(refs, actions)]
        assert obs.dtype == np.float32 and reward.dtype == np.float64
        np.testing.assert_array_equal(obs, [x[0] for x in ref])
        np.testing.assert_array_equal(reward, [x[1] for x in ref])
        np.testing.assert_array_equal(terminated, [x[2] for x in ref])
        np.testing.assert_array_equal(truncated, [x[3] for x in ref])
        assert not success_of(info, 3).any()  # LunarLander reports no success
        done = terminated | truncated
        n_ends += done.sum()
        if done.any():
            obs, _ = env.reset(options={"reset_mask": done})
            for i in np.flatnonzero(done):  # env i's k-th episode starts from episode_seed(its seed, k)
                episodes[i] += 1
                np.testing.assert_array_equal(obs[i], refs[i].reset(seed=episode_seed(7 + i, episodes[i]))[0])
    assert n_ends > 3
    env.close()


def test_success_of_reads_the_mask():
    assert success_of({}, 2).tolist() == [False, False]
    info = {"success": np.array([True, True, False]), "_success": np.array([True, False, True])}
    assert success_of(info, 3).tolist() == [True, False, False]


@pytest.mark.parametrize("args, match", [
    (("nope", 2), "env must be one of"),
    (("maze", 0), "num_envs must be an integer >= 1"),
    (("maze", 2, {"colour": 1}), "env_kwargs .* do not fit env 'maze'"),
    (("maze", 2, {"max_steps": 0}), "max_steps must be an integer >= 1"),
    (("lunar", 1, {"colour": 1}), "env_kwargs .* do not fit env 'lunar'"),
    (("CarRacing-v3", 1), "must have a Discrete action space"),
])
def test_make_env_errors_are_one_line(args, match):
    with pytest.raises(ValueError, match=match) as e:
        make_env(*args)
    assert "\n" not in str(e.value)
