"""MSR (eq. 8–13, Algorithm 1): hand-computed cases, edge cases, properties, bad input."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from msr_tutorial.msr import MAX_GAIN, MSRTransform, magnify, msr_reward

SIGMA = 1e-8
rewards = st.floats(-1e4, 1e4, allow_nan=False)


@pytest.mark.parametrize("r_prev, r_t, expected", [
    (1.0, 10.0, 14.44),     # positive saltation: magnified
    (10.0, 1.0, 0.556),     # negative saltation: shrunk
    (0.5, -100.0, -156.45),  # crash after a small reward
])
def test_hand_computed_cases(r_prev, r_t, expected):
    assert msr_reward(r_t, r_prev, eta=2) == pytest.approx(expected, abs=5e-3)


def test_small_change_passes_unchanged():
    r, modified = msr_reward(0.3, 0.5, eta=2, return_mask=True)
    assert r == 0.3 and modified is False


def test_magnify_is_eq_11():
    assert magnify(2.0, 2.0) == pytest.approx(math.atan(math.pi / 2))
    assert magnify(0.0, 1.0) == 0.0
    np.testing.assert_allclose(magnify(np.array([-4.0, 4.0]), 4.0), [-math.atan(math.pi / 2), math.atan(math.pi / 2)])


def test_first_step_nan_prev_unchanged():
    assert msr_reward(100.0, float("nan"), eta=2) == 100.0


def test_vectorized_matches_scalar():
    r_t = np.array([10.0, 1.0, -100.0, 0.3, 7.0])
    r_prev = np.array([1.0, 10.0, 0.5, 0.5, np.nan])
    out = msr_reward(r_t, r_prev, eta=2)
    assert out.shape == (5,)
    np.testing.assert_allclose(out, [msr_reward(a, b, 2) for a, b in zip(r_t, r_prev)])


def test_per_element_eta():
    out = msr_reward(np.array([10.0, 10.0]), np.array([1.0, 1.0]), eta=np.array([2.0, 20.0]))
    assert out[0] == pytest.approx(14.44, abs=5e-3) and out[1] == 10.0  # x = 10 is below η = 20


@pytest.mark.parametrize("r_t, r_prev", [(-SIGMA, 1.0), (1.0, -SIGMA), (-SIGMA, -SIGMA), (0.0, 0.0), (5.0, -SIGMA)])
def test_zero_shifted_reward_stays_finite(r_t, r_prev):
    assert math.isfinite(msr_reward(r_t, r_prev, eta=2))


@given(rewards, rewards, st.floats(0.01, 100))
def test_properties(r_t, r_prev, eta):
    r_star, modified = msr_reward(r_t, r_prev, eta, return_mask=True)
    assert math.isfinite(r_star)
    shifted = r_t + SIGMA
    if not modified:
        assert r_star == r_t
        return
    assert abs(r_star - shifted) <= MAX_GAIN * abs(shifted) * (1 + 1e-12)  # the bound of arctan's range
    if r_t > r_prev:  # a positive saltation never lowers the reward
        assert r_star >= r_t
    else:  # a negative one never raises it (above the σ-shifted reward of eq. 9)
        assert r_star <= shifted


@given(rewards, rewards)
def test_larger_eta_modifies_less(r_t, r_prev):
    _, small = msr_reward(r_t, r_prev, 0.5, return_mask=True)
    _, large = msr_reward(r_t, r_prev, 5.0, return_mask=True)
    assert small or not large


@pytest.mark.parametrize("eta", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_eta(eta):
    with pytest.raises(ValueError, match="eta must be finite and > 0"):
        msr_reward(1.0, 0.5, eta)
    with pytest.raises(ValueError, match="eta"):
        magnify(1.0, eta)


@pytest.mark.parametrize("sigma", [0.0, -1e-8, float("nan")])
def test_bad_sigma(sigma):
    with pytest.raises(ValueError, match="sigma must be finite and > 0"):
        msr_reward(1.0, 0.5, 2.0, sigma)


def test_nonfinite_rewards_rejected():
    with pytest.raises(ValueError, match="r_t must be finite"):
        msr_reward(float("nan"), 0.5, 2.0)
    with pytest.raises(ValueError, match="r_t must be finite"):
        msr_reward(np.array([1.0, np.inf]), 0.5, 2.0)
    with pytest.raises(ValueError, match="r_prev must be finite"):
        msr_reward(1.0, float("-inf"), 2.0)


def test_transform_tracks_prev_per_agent_and_resets():
    t = MSRTransform(enabled=[True, False], eta=2.0)
    stored, mod = t(np.array([1.0, 1.0]), done=np.array([False, False]))  # first step: unchanged
    assert stored.tolist() == [1.0, 1.0] and not mod.any()
    stored, mod = t(np.array([10.0, 10.0]), done=np.array([True, True]))  # saltation; agent 1 has MSR off
    assert stored[0] == pytest.approx(14.44, abs=5e-3) and stored[1] == 10.0 and mod.tolist() == [True, False]
    stored, mod = t(np.array([1.0, 1.0]), done=np.array([False, False]))  # new episode: no previous reward
    assert stored.tolist() == [1.0, 1.0] and not mod.any()
    with pytest.raises(ValueError, match="raw_reward must be finite"):
        t(np.array([np.nan, 1.0]), np.array([False, False]))


def test_eta_and_sigma_are_numbers_not_bools():
    for kwargs in ({"eta": True}, {"eta": 2.0, "sigma": True}):
        with pytest.raises(ValueError, match="must be finite and > 0"):
            msr_reward(10.0, 1.0, **kwargs)


def test_ablate_is_the_identity_by_default_and_each_ablation_changes_only_its_part():
    from msr_tutorial.msr import ablate

    raw = np.array([0.1, -0.2, 10.0, -10.0])
    stored = np.array([0.15, -0.1, 15.5, -6.4])  # as if MSR rewrote every one
    modified = np.ones(4, bool)
    terminated = np.array([False, False, True, True])
    s, m = ablate(raw, stored, modified, terminated)
    assert s is stored and m is modified  # off: nothing touched, nothing copied
    s, m = ablate(raw, stored, modified, terminated, msr_on="steps")
    assert s.tolist() == [0.15, -0.1, 10.0, -10.0] and m.tolist() == [True, True, False, False]
    s, m = ablate(raw, stored, modified, terminated, msr_on="terminal")
    assert s.tolist() == [0.1, -0.2, 15.5, -6.4] and m.tolist() == [False, False, True, True]
    s, _ = ablate(raw, raw, ~modified, terminated, terminal_scale=1.5)
    assert s.tolist() == [0.1, -0.2, 15.0, -15.0]
    s, _ = ablate(raw, raw, ~modified, terminated, reward_scale=2.0)
    assert s.tolist() == (raw * 2).tolist()


def test_saltation_x_is_rho_plus_lambda_and_msr_rewrites_exactly_where_it_exceeds_eta():
    from msr_tutorial.msr import msr_episode, saltation_x

    rng = np.random.default_rng(4)
    r_t, r_prev = rng.normal(0, 1, 200) * 10.0 ** rng.integers(-2, 3, 200), rng.normal(0, 1, 200)
    rp_t, rp_prev = r_t + 1e-8, r_prev + 1e-8
    by_hand = (rp_t - rp_prev) / np.minimum(np.abs(rp_t), np.abs(rp_prev)) + np.sign(r_t - r_prev)
    x = saltation_x(r_t, r_prev)
    assert np.allclose(x, by_hand, rtol=1e-12)
    _, modified = msr_reward(r_t, r_prev, 2.0, return_mask=True)
    assert (modified == (np.abs(x) > 2.0)).all()
    assert saltation_x(-1.0, -0.064) == pytest.approx(-15.625, rel=1e-6)  # the maze crash of notebook 00
    assert np.isnan(saltation_x(1.0, np.nan))  # an episode's first step: nothing to compare with
    with pytest.raises(ValueError, match="sigma"):
        saltation_x(1.0, 0.5, sigma=0)
    episode = np.array([0.1, 0.1, 10.0, -0.2])
    assert np.array_equal(msr_episode(episode, 2.0), msr_reward(episode, np.r_[np.nan, episode[:-1]], 2.0))
    assert msr_episode(episode, 2.0)[0] == 0.1  # the first step passes
