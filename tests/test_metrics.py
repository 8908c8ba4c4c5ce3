"""Paper metrics (§3.1, §4.2) and across-seed summaries."""

import numpy as np
import pytest

from msr_tutorial.metrics import average_reward, bootstrap_ci, convergence_episode, hit_rate, iqm, summarize


def test_hit_rate_counts_the_last_100_episodes_over_100():
    success = np.zeros(300, bool)
    success[100:] = True
    h = hit_rate(success)
    assert h[0] == 0 and h[149] == 0.5 and h[199] == 1.0
    assert hit_rate([True])[0] == 0.01  # a window not yet full counts missing episodes as failures


def test_convergence_episode_is_first_to_reach_80_percent():
    success = np.r_[np.zeros(50, bool), np.ones(200, bool)]
    assert convergence_episode(hit_rate(success)) == 130  # episodes 51..130: 80 of the last 100
    assert convergence_episode(hit_rate(np.zeros(500, bool))) is None


def test_average_reward_window():
    a = np.arange(1, 5001, dtype=float)
    assert average_reward(a) == pytest.approx(np.mean(np.arange(4001, 5001)))
    with pytest.raises(ValueError, match="window"):
        average_reward(a[:3000])


def test_summaries():
    assert iqm([1, 2, 3, 4, 100, -100, 2.5, 3.5]) == pytest.approx(np.mean([2, 2.5, 3, 3.5]))
    low, high = bootstrap_ci(np.arange(10.0))
    assert low < 4.5 < high and high - low < 6
    s = summarize([300, 400, None, 500])
    assert s["n"] == 3 and s["n_censored"] == 1 and s["mean"] == 400
    assert np.isnan(summarize([None])["mean"])


def test_convergence_by_group_on_a_tiny_table():
    from msr_tutorial.metrics import convergence_by_group

    n = 150
    table = {"agent": np.repeat(["dqn_s0", "dqn_msr2_s0"], n), "algo": np.repeat(["dqn"], 2 * n),
             "msr": np.repeat([False, True], n), "eta": np.repeat([np.nan, 2.0], n), "seed": np.zeros(2 * n, int),
             "hit_rate": np.r_[np.linspace(0, 1, n), np.zeros(n)]}
    assert convergence_by_group(table) == {"DQN": {0: 121}, "DQN + MSR (η=2)": {0: None}}  # 120/149 ≥ 0.8


def test_prob_improves_pairs_by_seed_and_ranks_censored_last():
    from msr_tutorial.metrics import prob_improves
    base = {0: 100, 1: 200, 2: None, 3: 50, 4: None}
    treated = {0: 90, 1: 250, 2: 300, 3: 50, 4: None, 9: 1}  # seed 9 has no partner
    p, n = prob_improves(base, treated)
    assert n == 5 and p == pytest.approx((1 + 0 + 1 + 0.5 + 0.5) / 5)
    assert prob_improves({0: None}, {0: 10}) == (1.0, 1) and prob_improves({0: 10}, {0: None}) == (0.0, 1)
    assert np.isnan(prob_improves({0: 1}, {1: 1})[0])


def test_average_reward_by_group_uses_the_window():
    from msr_tutorial.metrics import average_reward_by_group
    n = 10
    table = {"agent": np.array(["dqn_s0"] * n), "seed": np.zeros(n, int), "algo": np.array(["dqn"] * n),
             "msr": np.zeros(n, bool), "eta": np.full(n, np.nan), "avg_raw_reward": np.arange(n, dtype=float)}
    assert average_reward_by_group(table, 5, 10) == {"DQN": {0: np.mean([5, 6, 7, 8, 9])}}
