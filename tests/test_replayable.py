"""Resumable runs on any Gymnasium env: explicit per-episode reset seeds and action replay."""

import os
import signal
import subprocess
import sys
import time

import gymnasium as gym
import numpy as np
import pytest

from msr_tutorial import Config, read_records, train
from msr_tutorial.envs import make_env
from msr_tutorial.envs.replayable import ReplayableVectorEnv, episode_seed
from msr_tutorial.records import COLUMNS

LUNAR = ["--env", "lunar", "--seeds", "0-1", "--msr", "--eta", "5", "--baseline", "--episodes", "12",
         "--learning-starts", "200", "--eps-decay-steps", "600", "--hidden", "16", "--buffer-size", "3000",
         "--no-progress"]


def lunar_config(**kw):
    return Config.for_env("lunar", seeds=(0, 1), msr=True, eta=(5.0,), baseline=True, episodes=12, learning_starts=200,
                          eps_decay_steps=600, hidden=(16,), buffer_size=3000, **kw)


def assert_tables_equal(a, b):
    for col in COLUMNS:
        np.testing.assert_array_equal(np.asarray(a[col]), np.asarray(b[col]), err_msg=col)


def test_episodes_restart_from_seeds_derived_from_the_first():
    vec = make_env("lunar", 2)
    assert isinstance(vec, ReplayableVectorEnv)
    first, _ = vec.reset(seed=[5, 9])
    vec.step([0, 0])
    again, _ = vec.reset(options={"reset_mask": np.array([True, False])})  # env 0's episode 1
    fresh = gym.make("LunarLander-v3")
    np.testing.assert_array_equal(again[0], fresh.reset(seed=episode_seed(5, 1))[0])
    np.testing.assert_array_equal(first[1], fresh.reset(seed=9)[0])
    assert episode_seed(5, 1) != episode_seed(6, 1) and episode_seed(5, 1) != episode_seed(5, 2)
    assert 0 <= episode_seed(2**62, 10**6) < 2**63
    vec.close()


def test_set_state_replays_the_running_episodes():
    vec, other = make_env("lunar", 2), make_env("lunar", 2)
    vec.reset(seed=[0, 1])
    rng = np.random.default_rng(0)
    for _ in range(30):
        _, _, term, trunc, _ = vec.step(rng.integers(0, 4, 2).tolist())
        if (term | trunc).any():
            vec.reset(options={"reset_mask": term | trunc})
    other.set_state(vec.get_state())
    actions = rng.integers(0, 4, 2).tolist()
    a, b = vec.step(actions), other.step(actions)
    for x, y in zip(a[:4], b[:4]):
        np.testing.assert_array_equal(x, y)
    vec.close(), other.close()


@pytest.mark.slow
def test_a_lunar_run_killed_after_a_checkpoint_resumes_to_the_same_table(tmp_path):
    full = train(lunar_config(), progress=False)
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "msr_tutorial", "train", *LUNAR, "--checkpoint-every", "300", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.time() + 300
    while not (out / "checkpoint.pt").exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    if proc.poll() is not None:
        pytest.fail(f"the run ended before its first checkpoint: {proc.stderr.read().decode()[-500:]}")
    os.kill(proc.pid, signal.SIGKILL)  # just after the first checkpoint, mid-episode
    proc.wait()
    assert not (out / "config.json").read_text().count('"complete": true')
    resumed = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr
    assert_tables_equal(read_records(out / "records.csv"), full)


class Jittery(gym.Env):
    """An env that ignores its reset seed: not replayable."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t, self.x = 0, np.random.default_rng().random(2, dtype=np.float32) / 2
        return self.x, {}

    def step(self, action):
        self.t += 1
        return self.x + np.float32(self.t / 100), 0.0, False, self.t >= 40, {}


def test_a_non_deterministic_env_refuses_to_resume_with_a_clear_error(tmp_path):
    gym.register("msr_tutorial_test/Jittery-v0", entry_point=Jittery)
    config = Config(env="msr_tutorial_test/Jittery-v0", seeds=(0,), episodes=6, learning_starts=20, hidden=(8,),
                    checkpoint_every=50)

    def interrupt(trainer, rows):
        if trainer.global_step > 60:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(config, tmp_path, callbacks=[interrupt], progress=False)
    vec = make_env("msr_tutorial_test/Jittery-v0", 1)
    vec.reset(seed=[0])
    vec.step([0])
    state = vec.get_state()
    with pytest.raises(ValueError, match="the env is not deterministic: env 0, reset with seed 0"):
        make_env("msr_tutorial_test/Jittery-v0", 1).set_state(state)
    with pytest.raises(ValueError, match="not deterministic"):
        train(config, tmp_path, resume=True, progress=False)
