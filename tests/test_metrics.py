"""Paper metrics (§3.1, §4.2) and across-seed summaries."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from msr_tutorial.evaluate import EVALS_COLUMNS
from msr_tutorial.metrics import (
    average_reward,
    average_reward_by_group,
    bootstrap_band,
    bootstrap_ci,
    convergence_by_group,
    convergence_episode,
    convergence_steps_by_group,
    greedy_convergence,
    hit_rate,
    holm,
    iqm,
    paired_ci,
    paired_comparison,
    prob_improves,
    sign_flip_p,
    summarize,
)
from msr_tutorial.records import frame, read_records

DATA = Path(__file__).resolve().parent.parent / "data"
V1_UAV = pd.read_csv(Path(__file__).parent / "data" / "v1_uav_study_metrics.csv")
"""Per-seed E_c and R_a of the first UAV study (before eq. 14's target term and the two-stream
dueling network), from its committed record tables: algo, setting, seed, E_c, R_a."""


def tiny(n: int, agents: dict, **columns) -> pd.DataFrame:
    """A record table of `n` episodes per agent; `agents`: {agent: (seed, msr, eta)}."""
    specs = list(agents.values())
    return pd.DataFrame({"agent": np.repeat(list(agents), n), "seed": np.repeat([s for s, _, _ in specs], n),
                         "algo": "dqn", "msr": np.repeat([m for _, m, _ in specs], n),
                         "eta": np.repeat([e for _, _, e in specs], n), **columns})


def test_hit_rate_counts_the_last_100_episodes_over_100():
    success = np.zeros(300, bool)
    success[100:] = True
    h = hit_rate(success)
    assert h[0] == 0 and h[149] == 0.5 and h[199] == 1.0
    assert hit_rate([True])[0] == 0.01  # a window not yet full counts missing episodes as failures
    with pytest.raises(ValueError, match="window must be an integer >= 1"):
        hit_rate(success, window=0)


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
    assert np.isnan(iqm([]))
    low, high = bootstrap_ci(np.arange(10.0))
    assert low < 4.5 < high and high - low < 6
    assert bootstrap_ci([3.0]) == (3.0, 3.0) and np.isnan(bootstrap_ci([])).all()
    s = summarize([300, 400, None, 500])
    assert s["n"] == 3 and s["n_censored"] == 1 and s["mean"] == 400
    assert summarize(pd.Series([300.0, np.nan, 500.0]))["n_censored"] == 1
    assert np.isnan(summarize([None])["mean"])
    with pytest.raises(ValueError, match="level must be a finite number in"):
        bootstrap_ci([1.0, 2.0], level=1.0)


def test_a_band_is_each_points_bootstrap_ci():
    """`bootstrap_band` (the plots' bands) gives each column `bootstrap_ci`'s CI: the same resamples, so
    equal to rounding, not to resampling noise, over sizes that draw in one batch and in several (a
    wide curve), at another level; a NaN column is NaN, one seed or an infinity is bootstrap_ci's own."""
    rng = np.random.default_rng(3)
    for shape, n_boot, level in [((10, 5000), 2000, 0.95), ((2, 7), 500, 0.9), ((7, 40), 1000, 0.95)]:
        v = rng.normal(size=shape)
        v[1, 3] = np.nan
        (low, high), (b_low, b_high) = bootstrap_ci(v, n_boot, level), bootstrap_band(v, n_boot, level)
        assert np.isnan(b_low[3]) and np.isnan(b_high[3]) and np.isnan(low[3])
        assert np.allclose(b_low, low, rtol=0, atol=1e-12, equal_nan=True), np.nanmax(np.abs(b_low - low))
        assert np.allclose(b_high, high, rtol=0, atol=1e-12, equal_nan=True)
        assert np.nanmax(high - low) > 0.1  # a band, not the mean
    one, inf = rng.normal(size=(1, 9)), np.array([[1.0, np.inf], [2.0, 3.0], [0.0, 1.0]])
    for v in (one, inf):
        with np.errstate(invalid="ignore"):  # scipy's bootstrap of an infinity computes inf − inf
            band, ci = bootstrap_band(v, 300), bootstrap_ci(v, 300)
            assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(band, ci))


def test_iqm_is_the_interquartile_mean_it_always_was():
    """scipy's trim_mean(v, 0.25) cuts floor(n/4) values at each end, as the sorted-slice definition
    v[floor(n/4):ceil(3n/4)] did: the same (to float rounding: the sums run in another order) on
    every size and on the committed UAV studies' E_c and R_a."""
    def by_hand(v):
        v = np.sort(np.asarray(v, dtype=float))
        return v[int(np.floor(0.25 * v.size)):int(np.ceil(0.75 * v.size))].mean()

    rng = np.random.default_rng(0)
    for n in range(1, 40):
        v = rng.normal(size=n)
        assert iqm(v) == pytest.approx(by_hand(v), rel=1e-12, abs=1e-15)
    for _, block in V1_UAV.groupby(["algo", "setting"]):
        for metric in ("E_c", "R_a"):
            assert iqm(block[metric]) == pytest.approx(by_hand(block[metric].to_numpy()), rel=1e-12)


def test_bootstrap_cis_match_the_hand_written_bootstrap_within_resampling_noise():
    """The scipy CIs (`scipy.stats.bootstrap`, percentile, 10,000 resamples, seed 0) of E_c and R_a
    of the first UAV study (version 1: its per-seed values are kept in tests/data/v1_uav_study_metrics.csv),
    against the numbers the hand-written bootstrap (`bootstrap_ci` at commit 0fb18bd: resample seeds with
    `default_rng(0).integers`, `np.quantile`) printed for the same tables.

    Tolerance: 3 % of the CI's width. Rerunning with 30 seeds showed each endpoint's resampling
    noise to be 0.6-0.8 % of the width (sd), so 3 % is about 4 sd. With scipy 1.17.1 the numbers
    are in fact identical: scipy draws the same indices from the same generator.
    """
    v1 = {"dqn": {"E_c": [(1246.6, 1293.8), (1277.8975, 1361.3)],
                  "R_a": [(0.15815334682959722, 0.22640970217419604), (0.14745387171425847, 0.22882532865306568)]},
          "double": {"E_c": [(1244.7, 1302.4025), (1283.7, 1350.1)],
                     "R_a": [(0.1958458724239267, 0.2379677128963069), (0.1399400596794163, 0.22442690666513743)]},
          "dueling": {"E_c": [(1289.6, 1359.3), (1293.3975, 1393.3025)],
                      "R_a": [(0.19491584900601816, 0.2299022750734951), (0.15932482918338017, 0.23846982673683093)]}}
    for algo, expected in v1.items():
        rows = V1_UAV[V1_UAV["algo"] == algo].set_index(["setting", "seed"])
        for name in ("E_c", "R_a"):
            summary = summarize(rows[name])
            for (low, high), (_, got) in zip(expected[name], summary.iterrows()):
                tol = 0.03 * (high - low)
                assert got["ci_low"] == pytest.approx(low, abs=tol) and got["ci_high"] == pytest.approx(high, abs=tol)


def test_paired_ci_resamples_seeds_in_pairs():
    """The paired CI of the maze E_c difference equals the plain bootstrap of the per-seed
    differences (notebook 01's numbers: [-58.8, +0.8] episodes over the 9 seeds both converged on)."""
    ec = convergence_by_group(read_records(DATA / "maze_eta_sweep" / "records.csv"))
    base, msr = ec["DQN"], ec["DQN + MSR (η=2)"]
    both = base.notna() & msr.notna()
    assert both.sum() == 9
    low, high = paired_ci(msr, base)  # mean(base − msr)
    assert (low, high) == pytest.approx(bootstrap_ci((base - msr)[both]))
    assert (low, high) == pytest.approx((-58.78, 0.78), abs=0.01)
    assert paired_ci({0: 1.0, 1: 3.0}, {1: 5.0, 2: 7.0}) == (2.0, 2.0)  # one shared seed


def test_convergence_by_group_on_a_tiny_table():
    n = 150
    table = tiny(n, {"dqn_s0": (0, False, np.nan), "dqn_msr2_s0": (0, True, 2.0)},
                 hit_rate=np.r_[np.linspace(0, 1, n), np.zeros(n)])
    ec = convergence_by_group(table)
    assert ec.name == "E_c" and ec.index.names == ["setting", "seed"]
    assert ec[("DQN", 0)] == 121 and np.isnan(ec[("DQN + MSR (η=2)", 0)])  # 120/149 ≥ 0.8; never: censored
    summary = summarize(ec)
    assert summary.index.tolist() == ["DQN", "DQN + MSR (η=2)"]
    assert summary.loc["DQN", "mean"] == 121 and summary.loc["DQN + MSR (η=2)", "n_censored"] == 1
    with pytest.raises(ValueError, match="two agents share a setting and seed"):
        convergence_by_group(tiny(3, {"a": (0, False, np.nan), "b": (0, False, np.nan)}, hit_rate=np.zeros(6)))


def test_prob_improves_pairs_by_seed_and_ranks_censored_last():
    base = {0: 100, 1: 200, 2: None, 3: 50, 4: None}
    treated = {0: 90, 1: 250, 2: 300, 3: 50, 4: None, 9: 1}  # seed 9 has no partner
    p, n = prob_improves(base, treated)
    assert n == 5 and p == pytest.approx((1 + 0 + 1 + 0.5 + 0.5) / 5)
    assert prob_improves(pd.Series(base, dtype=float), pd.Series(treated, dtype=float)) == (p, n)
    assert prob_improves({0: None}, {0: 10}) == (1.0, 1) and prob_improves({0: 10}, {0: None}) == (0.0, 1)
    assert np.isnan(prob_improves({0: 1}, {1: 1})[0])


def test_prob_improves_on_the_first_uav_study():
    """The values the retired notebook 04 printed for the version-1 study (a historical fixture):
    P(MSR converges earlier), 10 seeds."""
    for algo, expected in (("dqn", 0.2), ("double", 0.4)):
        ec = V1_UAV[V1_UAV["algo"] == algo].set_index(["setting", "seed"])["E_c"]
        base, msr = ec.index.get_level_values("setting").unique()
        assert prob_improves(ec[base], ec[msr]) == (expected, 10)


def test_average_reward_by_group_uses_the_window():
    n = 10
    table = tiny(n, {"dqn_s0": (0, False, np.nan), "dqn_s1": (1, False, np.nan)},
                 avg_raw_reward=np.r_[np.arange(n), np.arange(n) + 10.0])
    ra = average_reward_by_group(table, 5, 10)
    assert ra.name == "R_a" and ra["DQN"].to_dict() == {0: np.mean([5, 6, 7, 8, 9]), 1: np.mean([15, 16, 17, 18, 19])}


def test_sign_flip_p_is_exact():
    import itertools

    assert sign_flip_p([1.0] * 10) == 2 / 1024  # only all + and all − reach |mean| = 1
    assert sign_flip_p([1.0, -1.0]) == 1.0
    d = np.random.default_rng(3).normal(0.5, 1, 8)
    means = [abs(np.mean(np.array(s) * d)) for s in itertools.product((1, -1), repeat=8)]
    assert sign_flip_p(d) == pytest.approx(np.mean(np.array(means) >= abs(d.mean()) - 1e-12))
    assert np.isnan(sign_flip_p([np.nan]))


def test_holm_adjusts_step_down():
    np.testing.assert_allclose(holm([0.01, 0.04, 0.03]), [0.03, 0.06, 0.06])
    np.testing.assert_allclose(holm([0.5, 0.9]), [1.0, 1.0])


def test_paired_comparison_pairs_by_seed_and_drops_censored_pairs():
    base = pd.Series({0: 1.0, 1: 2.0, 2: 3.0, 3: np.nan})
    treated = pd.Series({3: 9.0, 2: 5.0, 1: 3.0, 0: 2.0})
    result = paired_comparison(base, treated)
    assert result["n"] == 3 and result["mean_diff"] == pytest.approx(4 / 3)
    assert result["p"] == 0.25 and result["ci_low"] <= 4 / 3 <= result["ci_high"]


def test_greedy_convergence_needs_two_consecutive_evaluations():
    def rows(agent, seed, msr, rates):
        return [{"agent": agent, "seed": seed, "algo": "dqn", "msr": msr, "eta": 2.0 if msr else float("nan"),
                 "global_step": 100 * (k + 1), "episode": 10 * (k + 1), "success_rate": r, "mean_return": 0.0,
                 "mean_steps": 5.0, "timeout_rate": 0.0} for k, r in enumerate(rates)]

    evals = frame(rows("dqn_s0", 0, False, [0.2, 0.9, 0.5, 0.8, 0.85]) + rows("dqn_msr2_s0", 0, True, [0.9, 0.1, 0.3]),
                  EVALS_COLUMNS)
    ec = greedy_convergence(evals)
    assert ec.loc[("DQN", 0)].tolist() == [400.0, 40.0]  # 0.9 alone does not count
    assert ec.loc[("DQN + MSR (η=2)", 0)].isna().all()  # censored


def test_training_convergence_in_steps_is_the_global_step_of_the_ec_episode():
    table = read_records(DATA / "uav_study" / "short" / "dqn" / "records.csv.gz")
    episodes, steps = convergence_by_group(table), convergence_steps_by_group(table)
    assert steps.index.equals(episodes.index)
    row = table[(table["agent"] == "dqn_s0") & (table["episode"] == episodes[("DQN", 0)])]
    assert steps[("DQN", 0)] == row["global_step"].item()
    assert (steps.dropna().diff().abs() > 0).any() and steps.notna().equals(episodes.notna())
