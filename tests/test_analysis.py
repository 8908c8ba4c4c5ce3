"""Table 1 from a study's files: per-seed metrics, per-setting summaries, paired tests with Holm."""

import numpy as np
import pandas as pd
import pytest

from msr_tutorial import Config, train
from msr_tutorial.analysis import (
    METRICS,
    episode_at_epsilon,
    lunar_per_seed,
    moving_mean,
    paired,
    per_seed,
    read_part,
    settings,
    success_at_epsilon,
    timeout_rate_by_group,
)
from msr_tutorial.records import frame


def rows(agent, seed, msr, steps, success):
    eta = 2.0 if msr else float("nan")
    return [dict(agent=agent, seed=seed, algo="dqn", msr=msr, eta=eta, episode=k + 1, raw_return=0.0, steps=s,
                 success=ok, avg_raw_reward=0.0, hit_rate=0.0, msr_modified=0, epsilon=0.05, td_loss=0.0,
                 global_step=0) for k, (s, ok) in enumerate(zip(steps, success))]


def test_timeout_rate_counts_step_limit_episodes_without_success_in_the_window():
    table = frame(rows("dqn_s0", 0, False, [200, 200, 10, 200, 200], [False, False, True, True, False])
                  + rows("dqn_msr2_s0", 0, True, [5, 200, 200, 200, 3], [False, False, False, False, False]))
    rate = timeout_rate_by_group(table, max_steps=200, start=1, end=5)  # episodes 2-5
    assert rate[("DQN", 0)] == 2 / 4  # episode 2 and 5; 4 reached the limit but succeeded
    assert rate[("DQN + MSR (η=2)", 0)] == 3 / 4
    with pytest.raises(ValueError, match="no episodes in"):
        timeout_rate_by_group(table, max_steps=200, start=10, end=20)


def test_lunar_metrics_by_hand():
    """Returns rising by 1/20 an episode (DQN) and a constant 230 (MSR η = 2), 5000 episodes."""
    n = 5000
    episodes = np.arange(1, n + 1)
    dqn = rows("dqn_s0", 0, False, np.where((episodes > 4000) & (episodes % 2 == 0), 1000, 300), [False] * n)
    msr = rows("dqn_msr2_s0", 0, True, [300] * n, [False] * n)
    for k, r in enumerate(dqn):
        r["raw_return"] = episodes[k] / 20
    for r in msr:
        r["raw_return"] = 230.0
    table = frame(dqn + msr)
    m = lunar_per_seed(table)
    d, t = m.loc[("DQN", 0)], m.loc[("DQN + MSR (η=2)", 0)]
    assert d["R_post"] == pytest.approx(4500.5 / 20) and d["last100"] == pytest.approx(4950.5 / 20)
    assert d["at_3000"] == pytest.approx(2950.5 / 20) and d["at_4000"] == pytest.approx(3950.5 / 20)
    assert d["E_solved"] == 4050  # (e - 49.5) / 20 >= 200 first at e = 4050
    assert d["timeout_rate"] == 0.5 and t["timeout_rate"] == 0
    assert t["E_solved"] == 100 and t["R_post"] == 230  # the first full window
    assert np.isnan(moving_mean(table).iloc[98]) and moving_mean(table).iloc[99] == pytest.approx(50.5 / 20)
    with pytest.raises(ValueError, match="ends at episode 5000"):
        lunar_per_seed(table, end=6000)


def per_seed_table(base, treated):
    index = pd.MultiIndex.from_tuples([("A", s) for s in range(len(base))] + [("A + MSR", s) for s in range(len(base))],
                                      names=["setting", "seed"])
    return pd.DataFrame({"E_c": np.r_[base, treated]}, index=index)


def test_paired_differences_by_seed_with_holm_across_algorithms():
    base = np.arange(10.0) * 100
    tables = {"one": per_seed_table(base, base + 5),  # later on every seed: p = 2 / 2^10
              "two": per_seed_table(base, base[::-1]),  # differences cancel: p = 1
              "three": per_seed_table(base, base + np.r_[1.0, -1.0].repeat(5))}  # ±1: p = 1
    out = paired(tables)
    one = out.loc[("one", "E_c")]
    assert one["n"] == 10 and one["mean_diff"] == 5 and one["ci_low"] == one["ci_high"] == 5
    assert one["p"] == pytest.approx(2 / 1024)
    assert one["p_holm"] == pytest.approx(3 * 2 / 1024)  # the smallest of three, times 3
    assert out.loc[("two", "E_c"), "p"] == pytest.approx(1.0) and out.loc[("two", "E_c"), "p_holm"] == 1.0
    assert out.loc[("three", "E_c"), "mean_diff"] == 0


def test_censored_pairs_are_left_out_and_counted():
    base = np.arange(10.0) + 1000
    treated = base + 50
    treated[[2, 7]] = np.nan  # never converged
    out = paired({"x": per_seed_table(base, treated)})
    assert out.loc[("x", "E_c"), "n"] == 8 and out.loc[("x", "E_c"), "n_censored"] == 2
    summary = settings(per_seed_table(base, treated))
    assert summary.loc[("A + MSR", "E_c"), "n_censored"] == 2 and summary.loc[("A + MSR", "E_c"), "n"] == 8
    assert summary.loc[("A", "E_c"), "mean"] == pytest.approx(base.mean())


def test_per_seed_on_a_real_run_has_every_metric(tmp_path):
    config = Config.for_env("uav", seeds=(0, 1), msr=True, baseline=True, episodes=40, learning_starts=100,
                            hidden=(8,), eval_every=300, eval_episodes=3)
    train(config, tmp_path, progress=False, records_file="records.csv.gz")
    part = read_part(tmp_path)
    assert part["greedy_eval"] is None and part["evals"] is not None
    table = per_seed(part["records"], part["evals"], start=20, end=40)
    assert list(table.columns) == [m for m in METRICS if m != "greedy_success"]
    assert list(table.index) == [("DQN", 0), ("DQN", 1), ("DQN + MSR (η=2)", 0), ("DQN + MSR (η=2)", 1)]
    assert table["timeout_rate"].between(0, 1).all() and np.isfinite(table["R_a"]).all()
    with pytest.raises(ValueError, match="must lie within the 40 episodes"):
        per_seed(part["records"])  # the paper's window 4001-5000 needs 5000 episodes


def test_episode_at_epsilon_is_the_first_episode_at_or_below_it():
    table = frame(rows("dqn_s0", 0, False, [5, 5, 5, 5], [False] * 4))
    table["epsilon"] = [1.0, 0.5, 0.2, 0.1]
    assert episode_at_epsilon(table, 0.2)[("DQN", 0)] == 3
    assert np.isnan(episode_at_epsilon(table, 0.05)[("DQN", 0)])


def test_success_at_epsilon_at_zero_is_the_greedy_evaluation():
    from pathlib import Path

    from msr_tutorial.evaluate import evaluate_models

    models = sorted((Path(__file__).parent / "data" / "uav_models").glob("*.pt"))
    table = success_at_epsilon(models, [0.0, 1.0], episodes=10)
    assert list(table.columns) == ["agent", "seed", "msr", "epsilon", "success_rate"] and len(table) == 4
    greedy = evaluate_models(models, 10).groupby("agent", sort=False)["success"].mean()
    np.testing.assert_array_equal(table[table["epsilon"] == 0]["success_rate"], greedy.to_numpy())
    assert (table[table["epsilon"] == 1]["success_rate"] < greedy.to_numpy()).all()  # random flying rarely arrives


def test_epsilon_bound_runs_each_schedules_baseline_agents(tmp_path):
    """The table notebook 04a reads (or recomputes live): one row per agent and ε, per schedule."""
    import shutil
    from pathlib import Path

    from msr_tutorial.analysis import EPSILON_BOUND_COLUMNS, epsilon_bound, read_epsilon_bound, write_epsilon_bound

    model = Path(__file__).parent / "data" / "uav_models" / "dqn_s0.pt"
    for schedule in ("short", "long"):
        (tmp_path / schedule / "dqn" / "models").mkdir(parents=True)
        shutil.copy(model, tmp_path / schedule / "dqn" / "models" / "dqn_s0.pt")
    table = epsilon_bound(tmp_path, algos=("dqn",), seeds=(0,), epsilons=(0.0, 1.0), episodes=10)
    assert list(table.columns) == list(EPSILON_BOUND_COLUMNS) and len(table) == 4
    assert list(table["schedule"]) == ["short", "short", "long", "long"] and (table["episodes"] == 10).all()
    assert table["success_rate"].iloc[0] == success_at_epsilon([model], [0.0], 10)["success_rate"].iloc[0]
    write_epsilon_bound(tmp_path / "eb.csv", table)
    pd.testing.assert_frame_equal(read_epsilon_bound(tmp_path / "eb.csv"), table)
    with pytest.raises(FileNotFoundError, match="no model .*dueling_s0.pt"):
        epsilon_bound(tmp_path, algos=("dueling",), seeds=(0,), episodes=1)
    with pytest.raises(ValueError, match="seeds must name at least one seed"):
        epsilon_bound(tmp_path, seeds=(), episodes=1)


def test_the_committed_epsilon_bound_is_what_recomputing_it_gives():
    """data/uav_study/epsilon_bound.csv (what 04a shows) against a slice flown again here: the
    same rates bit for bit where this machine computes with the kernels that made it."""
    import json

    from msr_tutorial import data_path, kernels
    from msr_tutorial.analysis import epsilon_bound, read_epsilon_bound

    saved = read_epsilon_bound(data_path("uav_study", "epsilon_bound.csv"))
    assert len(saved) == 2 * 2 * 10 * 6 and (saved["episodes"] == 100).all() and not saved["msr"].any()
    made_with = json.loads(data_path("uav_study", "epsilon_bound.json").read_text())["kernels"]
    if not kernels.same_results(made_with, kernels.in_force()):
        pytest.skip(f"made with other kernels ({kernels.describe(made_with)}): the digits can differ here")
    again = epsilon_bound(data_path("uav_study"), ("long",), ("dueling",), seeds=(3,), epsilons=(0.0, 0.15))
    mine = saved.query("schedule == 'long' and algo == 'dueling' and seed == 3 and epsilon in (0.0, 0.15)")
    np.testing.assert_array_equal(again["success_rate"], mine["success_rate"])


def test_paired_names_the_settings_per_algorithm():
    base = np.arange(10.0)
    table = pd.concat([per_seed_table(base, base + 1),
                       per_seed_table(base, base + 3).rename(index={"A + MSR": "A, ablation"}).loc[["A, ablation"]]])
    out = paired({"x": table}, base={"x": "A"}, treated={"x": "A, ablation"})
    assert out.loc[("x", "E_c"), "mean_diff"] == 3
    assert paired({"x": table}).loc[("x", "E_c"), "mean_diff"] == 1  # the first two settings
    with pytest.raises(ValueError, match="cannot pair 'A' with 'B'"):
        paired({"x": table}, treated="B")


def test_the_kept_test_counts_a_censored_seed_as_later_than_every_observed_one():
    from msr_tutorial.analysis import censor_value
    from msr_tutorial.metrics import censored_comparison

    base = np.arange(10.0) + 1000
    treated = base + 50
    treated[[2, 7]] = np.nan  # never converged within the 5000 episodes
    out = paired({"x": per_seed_table(base, treated)}, budget=5000).loc[("x", "E_c")]
    assert out["n"] == 8 and out["n_kept"] == 10
    kept = np.where(np.isnan(treated), 5001.0, treated) - base  # censored at budget + 1
    assert out["mean_diff_kept"] == pytest.approx(kept.mean()) and out["p_kept"] == pytest.approx(2 / 1024)
    assert out["p_holm_kept"] == out["p_kept"]  # one algorithm: nothing to adjust
    # both censored: a tie; no budget: one past the latest value observed
    assert censored_comparison(pd.Series([np.nan, 1.0]), pd.Series([np.nan, 3.0]), 4.0)["mean_diff"] == 1.0
    assert censor_value("E_c", [10.0, np.nan, 30.0]) == 31.0 and censor_value("E_c", [10.0], budget=5000) == 5001.0
    assert censor_value("greedy_E_c_steps", [2500.0, 7500.0], eval_every=2500) == 10000.0
    assert np.isnan(censor_value("R_a", [0.1, 0.2]))
    with pytest.raises(ValueError, match="censor_at must be later than every observed value"):
        censored_comparison(pd.Series([1.0, 5.0]), pd.Series([np.nan, 2.0]), 4.0)


def test_the_kept_test_on_lunarlander_is_the_audit_number():
    """The audit's example: η = 1's 'reached 200 later' (+561, p = 0.031) drops DQN's seed 7, which
    never did; counted as censored at 5001 it is +188, p = 0.70."""
    main = read_part("data/lunar_study/dqn")
    table = lunar_per_seed(main["records"])[["E_solved"]]
    one = table.loc[["DQN", "DQN + MSR (η=1)"]]
    out = paired({"η = 1": one}, base="DQN", treated="DQN + MSR (η=1)", budget=5000).loc[("η = 1", "E_solved")]
    assert (out["n"], out["n_censored"], out["n_kept"]) == (9, 1, 10)
    assert out["mean_diff"] == pytest.approx(560.667, abs=1e-3) and out["p"] == pytest.approx(0.031, abs=1e-3)
    assert out["mean_diff_kept"] == pytest.approx(188.3) and out["p_kept"] == pytest.approx(0.703, abs=1e-3)


@pytest.mark.slow
def test_the_preregistered_analysis_runs_on_the_exploratory_studies(tmp_path):
    """A dry run of `confirmatory` on the studies the hypotheses came from (seeds 0-9): the
    pipeline, not the confirmation. Its numbers are `paired`'s (nothing was censored there)."""
    from pathlib import Path

    from msr_tutorial.analysis import confirmatory

    for part, source in [("dqn", "uav_study/long/dqn"), ("double", "uav_study/long/double"),
                         ("dueling", "uav_study/long/dueling"), ("lunar", "lunar_study/dqn")]:
        (tmp_path / part).symlink_to(Path("data", source).resolve())
    out = confirmatory(tmp_path)
    assert list(out.index) == ["H1", "H2", "H3", "H4"]
    assert list(out["mean_diff"].round(0)[:3]) == [27250, 32500, 14250] and out.loc["H4", "n"] == 10
    assert list(out["p_holm"].round(3)) == [0.047, 0.023, 0.047, 0.002]
    assert (out["verdict"] == "replicated").all()
    assert (out["mean_diff_complete"][:3] == out["mean_diff"][:3]).all()  # nothing censored there
    (tmp_path / "lunar").unlink()
    (tmp_path / "lunar").symlink_to(Path("data/lunar_study/eta_sweep").resolve())
    with pytest.raises(ValueError, match="must hold the settings 'DQN' and 'DQN \\+ MSR \\(η=5\\)'"):
        confirmatory(tmp_path)
    (tmp_path / "lunar").unlink()  # not run yet: H1-H3 stand, H4 waits
    pending = confirmatory(tmp_path)
    assert pending.loc["H4", "verdict"].startswith("pending") and (pending["verdict"][:3] == "replicated").all()


def test_the_sgd_rate_is_chosen_by_the_plans_rule(tmp_path, monkeypatch):
    import json

    from msr_tutorial import analysis, study

    def evals(first_good):  # 3 agents; agent k's success reaches 0.8 at evaluation first_good[k] (None: never)
        rows = []
        for k, good in enumerate(first_good):
            for e in range(6):
                ok = good is not None and e >= good
                rows.append(dict(agent=f"dqn_s{k}", seed=k, algo="dqn", msr=False, eta=float("nan"),
                                 global_step=(e + 1) * 100, episode=(e + 1) * 10, success_rate=0.9 if ok else 0.1))
        return pd.DataFrame(rows)

    parts = {0.001: evals([4, 4, None]), 0.003: evals([2, 3, None]), 0.01: evals([2, 2, 1]), 0.03: "diverged"}
    monkeypatch.setattr(study, "MECHANISM_SGD_LRS", (0.001, 0.003, 0.01, 0.03, 0.1))
    for lr, e in parts.items():
        (tmp_path / f"sgd_lr_{lr:g}").mkdir()
        meta = {"complete": False, "diverged": "agent dqn_s0 diverged"} if isinstance(e, str) else {"complete": True}
        (tmp_path / f"sgd_lr_{lr:g}" / "config.json").write_text(json.dumps(meta))
    monkeypatch.setattr(analysis, "read_part", lambda part: {"evals": parts[float(part.name.split("_")[-1])]})
    table, chosen = analysis.sgd_lr_choice(tmp_path)
    assert list(table["status"]) == ["complete", "complete", "complete", "diverged", "not run"]
    assert list(table["median_greedy_E_c_steps"][:3]) == [500.0, 400.0, 300.0] and chosen == 0.01
    parts[0.01] = evals([3, 3, None])  # a tie with 0.003's median: the smaller rate
    assert analysis.sgd_lr_choice(tmp_path)[1] == 0.003
    parts.update({0.001: evals([None, None, 1]), 0.003: evals([None, None, None]), 0.01: evals([None, 1, None])})
    assert analysis.sgd_lr_choice(tmp_path)[1] is None  # no finite median: SGD does not learn it


def test_the_mechanism_analysis_pairs_each_arm_with_its_own_optimizers_baseline():
    from msr_tutorial.analysis import mechanism

    out = mechanism("data/mechanism")
    adam = out.loc["adam"]
    assert list(adam.index) == ["MSR η = 2", "terminal ×1.55", "all rewards ×1.55"] and (adam["n"] == 10).all()
    # MSR − baseline on the same seeds, recomputed from the evaluations by hand
    from msr_tutorial.metrics import greedy_convergence

    ec = greedy_convergence(read_part("data/mechanism/adam_msr")["evals"])["greedy_ec_step"]
    by_hand = (ec.loc["DQN + MSR (η=2)"] - ec.loc["DQN"]).mean()
    assert adam.loc["MSR η = 2", "mean_diff"] == pytest.approx(by_hand)
    assert adam["p_holm"].max() <= 1 and (adam["p_holm"] >= adam["p"]).all()


def test_what_one_run_can_show_and_how_many_seeds_a_claim_needs():
    from msr_tutorial.analysis import PAPER_REWARD_GAINS, PAPER_SPEEDUPS, seeds_needed, single_run_chance

    base = pd.Series([1000.0, 1000.0, 1000.0, np.nan, 1000.0], index=range(5))
    treated = pd.Series([700.0, 850.0, np.nan, 900.0, 1100.0], index=range(5))
    # faster by >= 20 %: seed 0 (30 %); seed 3's baseline never converged, MSR did: faster; seed 2: MSR censored
    assert single_run_chance(base, treated, 0.2) == (0.4, 5)
    assert single_run_chance(base, treated, 0.1)[0] == pytest.approx(0.6)
    # a reward: better is higher; seed 4 (+10 %) is the only one up by >= 5 % (seed 3's baseline is NaN: counted better)
    assert single_run_chance(base, treated, 0.05, better="higher") == (0.4, 5)
    with pytest.raises(ValueError, match="better must be 'lower'"):
        single_run_chance(base, treated, 0.1, better="faster")
    assert PAPER_REWARD_GAINS["dueling"] == pytest.approx(0.4921 / 0.4468 - 1, abs=1e-4)
    assert PAPER_SPEEDUPS["dqn"] == pytest.approx(1 - 3288 / 4085, abs=1e-4)
    d = np.array([1.0, -1.0] * 5)  # SD 1.054
    assert seeds_needed(d, 1.0) == int(np.ceil((2.8016 * d.std(ddof=1)) ** 2))  # (z_.975 + z_.8) · sd / effect
    assert seeds_needed(d, 0.5) > seeds_needed(d, 1.0)
    with pytest.raises(ValueError, match="effect must be nonzero"):
        seeds_needed(d, 0)


def test_the_eta_sweep_pairs_every_arm_with_the_same_seed_baseline(tmp_path, monkeypatch):
    from msr_tutorial import analysis

    def evals(algo, eta, first_good):  # agent k's success reaches 0.8 at evaluation first_good[k] (None: never)
        rows = []
        for k, good in enumerate(first_good):
            for e in range(8):
                rows.append(dict(agent=f"{algo}_{eta}_s{k}", seed=k, algo=algo, msr=eta is not None,
                                 eta=float("nan") if eta is None else eta, global_step=(e + 1) * 100,
                                 episode=(e + 1) * 10, success_rate=0.9 if good is not None and e >= good else 0.1))
        return pd.DataFrame(rows)

    base, later = [1, 1, 2], [3, 2, None]  # MSR arms: 2, 1 evaluations later, and one never (censored)
    parts = {"adam_msr": pd.concat([evals("dqn", None, base), evals("dqn", 2.0, later)]),
             "dqn_eta": pd.concat([evals("dqn", eta, later) for eta in (10.0, 0.5, 1.0, 5.0)]),
             "dqn_steps_only": evals("dqn", 2.0, base), "dqn_terminal_only": evals("dqn", 2.0, later)}
    for name in parts:
        (tmp_path / name).mkdir()
        (tmp_path / name / "records.csv.gz").write_bytes(b"")
    monkeypatch.setattr(analysis, "read_part", lambda part: {"evals": parts[part.name]})
    out = analysis.eta_sweep(tmp_path, tmp_path, eval_every=100)
    assert list(out.index.unique("algorithm")) == ["DQN"]  # no Dueling parts: left out
    arms = ["η = 0.5", "η = 1", "η = 2", "η = 5", "η = 10", "η = 2, steps only", "η = 2, terminal only"]
    assert list(out.loc["DQN"].index) == arms
    dqn = out.loc["DQN"]
    assert dqn.loc["η = 2, steps only", "mean_diff"] == 0 and dqn.loc["η = 2", "mean_diff"] == 150.0  # (200 + 100) / 2
    assert (dqn.drop("η = 2, steps only")["n"] == 2).all() and (dqn["n_kept"] == 3).all()
    assert dqn.loc["η = 2", "mean_diff_kept"] > dqn.loc["η = 2", "mean_diff"]  # the censored seed counts as later
    assert (dqn["p_holm"] >= dqn["p"]).all()
    with pytest.raises(ValueError, match="study uav_eta"):
        analysis.eta_sweep(tmp_path / "nothing", tmp_path)


def two_settings(e_c, r_a) -> pd.DataFrame:
    """A per-seed table: DQN and DQN + MSR (η=2) over seeds 0.. (the first half of each list DQN's)."""
    n = len(e_c) // 2
    index = pd.MultiIndex.from_tuples([(s, k) for s in ("DQN", "DQN + MSR (η=2)") for k in range(n)],
                                      names=["setting", "seed"])
    return pd.DataFrame({"E_c": e_c, "R_a": r_a}, index=index, dtype=float)


def test_table1_writes_each_setting_s_mean_and_ci_with_the_paper_s_run_beside():
    from msr_tutorial.analysis import table1

    table = two_settings([100, 200, 300, 310, 320, np.nan], [0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    t = table1(table, paper="dqn")
    assert list(t.columns) == ["paper E_c", "E_c", "paper R_a", "R_a", "censored"]
    assert t["paper E_c"].tolist() == ["4085", "3288"] and t["paper R_a"].tolist() == ["0.4700", "0.4977"]
    s = settings(table)
    base = s.loc[("DQN", "E_c")]
    assert t.loc["DQN", "E_c"] == f"200 [{base['ci_low']:.0f}, {base['ci_high']:.0f}]"
    assert t.loc["DQN + MSR (η=2)", "R_a"].startswith("0.5000 [")  # R_a with four decimals
    assert t["censored"].tolist() == ["0", "1"]  # MSR's seed 2 never converged
    assert list(table1(table, metrics=["R_a"]).columns) == ["R_a"]  # nothing censorable, no paper
    assert table1(table.iloc[:5], metrics=["R_a"], seeds=True)["seeds"].tolist() == [3, 2]


def test_paired_table_shows_the_complete_case_or_every_seed_kept():
    from msr_tutorial.analysis import paired_table

    table = two_settings([100, 200, 300, 110, 220, np.nan], [0.1, 0.2, 0.3, 0.2, 0.3, 0.4])
    stats = paired({"DQN": table}, budget=400)
    t = paired_table(stats)
    assert list(t.columns) == ["n", "censored", "MSR − base [95 % CI]", "p", "Holm"]
    row = t.loc[("DQN", METRICS["E_c"])]
    assert (row["n"], row["censored"]) == (2, 1) and row["MSR − base [95 % CI]"].startswith("+15 [")
    assert t.loc[("DQN", METRICS["R_a"]), "MSR − base [95 % CI]"].startswith("+0.1000 [")
    kept = paired_table(stats, ["E_c"], kept=True)
    assert len(kept) == 1 and kept.iloc[0]["n"] == 3  # the censored seed counted at episode 401
    assert kept.iloc[0]["MSR − base [95 % CI]"].startswith(f"+{(10 + 20 + 101) / 3:.0f} [")


def test_against_base_pairs_each_setting_with_the_baseline_on_its_own_seeds():
    from msr_tutorial.analysis import against_base

    index = pd.MultiIndex.from_tuples([("DQN", 0), ("DQN", 1), ("DQN", 2), ("η = 1", 0), ("η = 5", 1), ("η = 5", 2)],
                                      names=["setting", "seed"])
    table = pd.DataFrame({"E_c": [1.0, 2, 3, 4, 5, 6]}, index=index)
    tables, treated = against_base(table, "DQN", {"a": "η = 1", "b": "η = 5"})
    assert treated == {"a": "η = 1", "b": "η = 5"}
    assert tables["a"].index.tolist() == [("DQN", 0), ("η = 1", 0)]
    assert tables["b"].index.tolist() == [("DQN", 1), ("DQN", 2), ("η = 5", 1), ("η = 5", 2)]
