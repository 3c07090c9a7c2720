"""The ablation and safe-SIRL tables and verdicts on hand-made episodes, against values derived by hand."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sirl.experiments import ablation_table, paired_episodes, penalised_split_table, safe_sirl_table, safe_sirl_verdicts
from sirl.experiments.stats import penalised_steps, total_reward_of
from sirl.experiments.studies.safe_sirl import mechanism_effects, safety_ci_verdicts

SAFETY = ("collisions_vehicle", "collisions_pedestrian", "collisions_static")


def episode(method, seed, tr, variant=None, route="route00", i=0, **m):
    """Evaluation episode ``i`` of training seed ``seed``; every metric the tables read, 0 unless given."""
    row = {"method": method, "variant": variant, "train_seed": seed, "seed": 10000 + 100 * seed + i,
           "train_route": route, "eval_route": route,
           "total_reward": tr, "driving_score": 50.0, "collisions": 0.0, "red_lights": 0.0,
           "outside_route_lanes": 0.0, "route_completion": 100.0, "steps": 2000,
           **dict.fromkeys(SAFETY, 0.0)}  # fmt: skip
    row.update(m)
    row["collisions"] = sum(row[k] for k in SAFETY)
    return row


@pytest.fixture
def evals():
    """The sparse expert scores 10 (episodes 9 and 11) and 12 on seeds 0 and 1; SIRL scores 12 on both."""
    rows = [episode("sparse-expert", 0, 9.0), episode("sparse-expert", 0, 11.0, i=1),
            episode("sparse-expert", 1, 12.0), episode("sparse-expert", 1, 12.0, i=1, collisions_vehicle=2.0),
            episode("sirl", 0, 12.0, "v", collisions_pedestrian=1.0), episode("sirl", 0, 12.0, "v", i=1),
            episode("sirl", 1, 12.0, "v", driving_score=40.0),
            episode("sirl", 1, 12.0, "v", i=1, driving_score=40.0)]  # fmt: skip
    return pd.DataFrame(rows)


@pytest.fixture
def train():
    """SIRL's training episodes: seed 0 two (3 collisions, 1 red light), seed 1 one (1 collision)."""
    rows = [{"method": "sirl", "variant": "v", "train_seed": 0, "train_route": "route00", "w": 0.2, "sigma_pi": 1.0,
             "collisions": 1.0, "red_lights": 1.0},
            {"method": "sirl", "variant": "v", "train_seed": 0, "train_route": "route00", "w": 0.4, "sigma_pi": 2.0,
             "collisions": 2.0, "red_lights": 0.0},
            {"method": "sirl", "variant": "v", "train_seed": 1, "train_route": "route00", "w": 0.6, "sigma_pi": 3.0,
             "collisions": 1.0, "red_lights": 0.0}]  # fmt: skip
    return pd.DataFrame(rows)


def test_the_ablation_table_pairs_the_gain_by_seed(evals, train):
    t = ablation_table(evals, train, reps=200).set_index("config")
    v, e = t.loc["v"], t.loc["sparse-expert"]
    assert v["n_seeds"] == 2 and v["eval_episodes"] == 2 and v["tr_mean"] == pytest.approx(12.0)
    # gains (12 - 10) / 11 and (12 - 12) / 11 in percent, against the expert's mean 11 over the paired seeds
    assert v["tr_gain_pct"] == pytest.approx(100 / 11)
    half = 12.7062 * np.std([200 / 11, 0.0], ddof=1) / np.sqrt(2)  # Student-t, 1 degree of freedom
    assert v["tr_gain_ci_high"] - v["tr_gain_pct"] == pytest.approx(half, rel=1e-4)
    assert v["prob_improvement"] == pytest.approx(0.75)  # P(12 > 10) = 1, P(12 > 12) = 0.5, over 2 x 2 pairs
    assert v["collisions_pedestrian"] == pytest.approx(0.25) and v["driving_score"] == pytest.approx(45.0)
    assert v["w"] == pytest.approx(0.4) and v["sigma_pi"] == pytest.approx(2.0)  # means over training episodes
    assert np.isnan(e["tr_gain_pct"]) and np.isnan(e["prob_improvement"]) and e["collisions"] == pytest.approx(0.5)


def test_a_policy_on_fewer_episodes_is_paired_with_the_expert_on_those(evals):
    """An rl-only deployment drives the first episode of each seed only: the expert's side is 9 and 12 there."""
    rl_only = evals[(evals["method"] == "sirl") & (evals["seed"] % 100 == 0)].assign(variant="v [rl-only]")
    t = ablation_table(pd.concat([evals, rl_only]), reps=200).set_index("config")
    assert t.loc["v [rl-only]", "eval_episodes"] == 1
    assert t.loc["v [rl-only]", "tr_gain_pct"] == pytest.approx(100 * (3 / 10.5 + 0) / 2)  # (12-9)/10.5, (12-12)
    assert t.loc["v", "tr_gain_pct"] == pytest.approx(100 / 11), "the full deployment: the expert's means 10, 12"


def test_one_seed_gives_a_gain_but_no_probability_of_improvement(evals):
    t = ablation_table(evals[evals["train_seed"] == 0], reps=200).set_index("config")
    assert t.loc["v", "tr_gain_pct"] == pytest.approx(20.0) and np.isnan(t.loc["v", "tr_gain_ci_low"])
    assert np.isnan(t.loc["v", "prob_improvement"]), "0 or 1 from one seed a side is not a probability"


def test_the_safe_sirl_table_sums_training_infractions_per_run(evals, train):
    t = safe_sirl_table(evals, train, "route00", reps=200).set_index("policy")
    v = t.loc["v"]
    assert v["train_episodes"] == pytest.approx(1.5) and v["train_collisions"] == pytest.approx(2.0)
    assert v["train_red_lights"] == pytest.approx(0.5)
    # the expert: 0.5 collisions per evaluation episode (mean over seeds of 0 and 1), times 1.5 episodes
    assert v["expert_train_collisions"] == pytest.approx(0.75) and v["expert_train_red_lights"] == 0


def test_each_table_gives_the_gain_over_the_policys_own_prior_beside(evals, train):
    """SIRL's prior drives as "prior + option", which scores 11 on every episode: SIRL's 12 is +10% over it on seeds 0
    and 1 (100 x (12 - 11) / 11 each: a zero-width CI), beside +9.1% over the sparse expert (10 and 12 there). A
    policy with no own prior named has the sparse expert's gain twice; the experts' rows have none; the pooled table
    over one route reads the same."""
    from sirl.experiments import safe_sirl_pooled

    alone = evals[evals["method"] == "sparse-expert"].assign(variant="prior + option", total_reward=11.0)
    both = pd.concat([evals, alone], ignore_index=True)
    t = safe_sirl_table(both, train, "route00", reps=200, own_priors={"v": "prior + option"}).set_index("policy")
    v = t.loc["v"]
    assert v["own_prior"] == "prior + option" and v["own_prior_n_seeds"] == 2
    assert v[["own_prior_gain_pct", "own_prior_gain_ci_low", "own_prior_gain_ci_high"]].tolist() == pytest.approx(
        [100 / 11] * 3
    )
    assert v["tr_gain_pct"] == pytest.approx(100 * (12 - 11) / 11), "the sparse expert's level is 11 too, by chance"
    plain = safe_sirl_table(both, train, "route00", reps=200).set_index("policy").loc["v"]
    assert plain["own_prior"] == "sparse-expert" and plain["own_prior_gain_pct"] == pytest.approx(plain["tr_gain_pct"])
    assert t.loc["sparse-expert", ["own_prior", "own_prior_gain_pct"]].isna().all()
    pooled = safe_sirl_pooled(both, ["v"], ["route00"], own_priors={"v": "prior + option"}).iloc[0]
    assert pooled["own_prior_n_seeds"] == 2 and pooled["own_prior_gain_pct"] == pytest.approx(100 / 11)


def test_an_expert_run_with_a_variant_is_a_policy_of_its_own_and_not_the_baseline(evals, train):
    """The sparse expert driven with options of its own (a variant tag): a row of its own, paired with the plain
    sparse expert on the same episodes; the baseline's rows, the learners' gains and the pooled reading unchanged."""
    from sirl.experiments import safe_sirl_pooled
    from sirl.experiments.studies import policy_names

    alone = evals[evals["method"] == "sparse-expert"].assign(variant="prior + option", total_reward=11.0)
    both = pd.concat([evals, alone], ignore_index=True)
    assert list(policy_names(both)) == ["sparse-expert"] * 4 + ["v"] * 4 + ["prior + option"] * 4
    t, plain = (safe_sirl_table(x, train, "route00", reps=200).set_index("policy") for x in (both, evals))
    assert t.loc["prior + option", "tr_mean"] == pytest.approx(11.0)
    # against the expert's 10 and 12 on seeds 0 and 1, over its mean 11: gains +1/11 and -1/11
    assert t.loc["prior + option", "tr_gain_pct"] == pytest.approx(0.0, abs=1e-9)
    assert t.loc["prior + option", "tr_gain_ci_high"] == pytest.approx(
        12.7062 * np.std([100 / 11, -100 / 11], ddof=1) / np.sqrt(2), rel=1e-4
    )
    pd.testing.assert_series_equal(t.loc["v"], plain.loc["v"])
    pd.testing.assert_series_equal(t.loc["sparse-expert"], plain.loc["sparse-expert"])
    pooled = (safe_sirl_pooled(x, ["v"], ["route00"], train_episodes=train) for x in (both, evals))
    pd.testing.assert_frame_equal(*pooled)
    verdicts = safe_sirl_verdicts(t.reset_index()).set_index("policy")
    assert verdicts.loc["v", "worse_while_learning_on"] == "collisions, red_lights", "the learner's, as before"
    assert np.isnan(verdicts.loc["prior + option", "worse_while_learning_on"]), "it does not learn: no verdict"


def test_penalised_steps_are_recovered_from_tr_and_completion():
    # completed: 20 - 0.01 x 794 = 12.06; not completed (no bonus): -0.01 x 405 = -4.05
    assert penalised_steps(12.06, 100.0) == pytest.approx(794)
    assert penalised_steps(-4.05, 95.2) == pytest.approx(405)
    got = penalised_steps(np.array([20.0, 0.0, 15.0]), np.array([100.0, 100.0, 99.99]))
    np.testing.assert_allclose(got, [0.0, 2000.0, -1500.0])  # the last is no env episode: RC < 100, TR > 0
    assert penalised_steps(10.0, 100.0, completion_bonus=30.0, deviation_penalty=0.1) == pytest.approx(200)
    with pytest.raises(ValueError, match="deviation_penalty: bad value 0"):
        penalised_steps(10.0, 100.0, deviation_penalty=0)


def test_total_reward_of_is_the_inverse_of_penalised_steps():
    assert total_reward_of(794, 100.0) == pytest.approx(12.06)
    assert total_reward_of(405, 95.2) == pytest.approx(-4.05)
    tr, rc = np.array([12.06, -4.05, 20.0]), np.array([100.0, 95.2, 100.0])
    np.testing.assert_allclose(total_reward_of(penalised_steps(tr, rc), rc), tr)
    assert total_reward_of(200, 100.0, completion_bonus=30.0, deviation_penalty=0.1) == pytest.approx(10.0)
    with pytest.raises(ValueError, match="deviation_penalty: bad value -1"):
        total_reward_of(1, 100.0, deviation_penalty=-1)


def test_a_mechanisms_effect_is_paired_by_seed_on_the_episodes_both_drive():
    """a (with) and b (without) at seeds 0 and 1; b also drives an episode a does not, which is left out."""
    rows = [episode("sparse-expert", 0, 9.0), episode("sparse-expert", 0, 11.0, i=1),
            episode("sparse-expert", 1, 12.0), episode("sparse-expert", 1, 12.0, i=1),
            episode("sirl", 0, 12.0, "a", collisions_pedestrian=1.0), episode("sirl", 0, 12.0, "a", i=1),
            episode("sirl", 1, 13.0, "a", driving_score=40.0), episode("sirl", 1, 13.0, "a", i=1, driving_score=40.0),
            episode("sirl", 0, 10.0, "b"), episode("sirl", 0, 11.0, "b", i=1),
            episode("sirl", 1, 12.0, "b"), episode("sirl", 1, 12.0, "b", i=1),
            episode("sirl", 1, 0.0, "b", i=2)]  # fmt: skip
    train = pd.DataFrame([{"method": "sirl", "variant": v, "train_seed": s, "train_route": "route00",
                           "collisions": c, "red_lights": r}
                          for v, s, c, r in [("a", 0, 1.0, 0.0), ("a", 0, 2.0, 1.0), ("a", 1, 1.0, 0.0),
                                             ("b", 0, 5.0, 1.0), ("b", 1, 4.0, 1.0)]])  # fmt: skip
    contrasts = [["m", "a", "b"], ["not run", "a", "c"], ["against the expert", "a", "sparse-expert"]]
    t = mechanism_effects(pd.DataFrame(rows), contrasts, train).set_index("mechanism")
    m = t.loc["m"]
    assert m["with"] == "a" and m["without"] == "b" and m["n_seeds"] == 2 and m["eval_episodes"] == 2
    # TR: seed 0 12 - 10.5, seed 1 13 - 12 (b's third episode at seed 1 is not a pair)
    assert m["total_reward_diff"] == pytest.approx(1.25)
    assert m["total_reward_ci95"] == pytest.approx(12.7062 * np.std([1.5, 1.0], ddof=1) / np.sqrt(2), rel=1e-4)
    assert m["tr_gain_pts"] == pytest.approx(100 * 1.25 / 11)  # the expert's mean TR: (10 + 12) / 2
    assert m["tr_gain_pts_ci_high"] - m["tr_gain_pts"] == pytest.approx(100 * m["total_reward_ci95"] / 11)
    assert (m["seeds_better"], m["seeds_worse"]) == (2, 0)
    assert m["collisions_pedestrian_diff"] == pytest.approx(0.25) and m["driving_score_diff"] == pytest.approx(-5.0)
    assert m["collisions_diff"] == pytest.approx(0.25) and m["red_lights_diff"] == 0
    # training sums: a 3 and 1 collisions, b 5 and 4; red lights a 1 and 0, b 1 and 1
    assert m["train_collisions_diff"] == pytest.approx(-2.5) and m["train_red_lights_diff"] == pytest.approx(-0.5)
    assert t.loc["not run", "n_seeds"] == 0 and np.isnan(t.loc["not run", "total_reward_diff"])
    expert = t.loc["against the expert"]
    assert expert["total_reward_diff"] == pytest.approx(1.5)  # seed 0: 12 - 10; seed 1: 13 - 12
    assert np.isnan(expert["train_collisions_diff"]), "the expert has no training episodes"
    with pytest.raises(ValueError, match="unknown policy 'c'; allowed: \\['a', 'b'\\]"):
        mechanism_effects(pd.DataFrame(rows), contrasts[:2], policies={"a", "b"})
    with pytest.raises(ValueError, match="bad value \\['m', 'a', 'a'\\]"):
        mechanism_effects(pd.DataFrame(rows), [["m", "a", "a"]])


def test_a_mechanisms_effect_on_another_route_than_it_was_trained_on():
    """Trained on route00 and driven on test: the pairs are the test episodes, not route00's."""
    rows = [episode("sparse-expert", 0, 10.0), episode("sirl", 0, 12.0, "a")]
    rows += [{**r, "eval_route": "test", "total_reward": r["total_reward"] - 5.0} for r in rows]
    t = mechanism_effects(pd.DataFrame(rows), [["on test", "a", "sparse-expert"]], eval_route="test")
    assert t["n_seeds"].tolist() == [1] and t["total_reward_diff"].tolist() == [2.0]
    assert t["tr_gain_pts"].tolist() == [pytest.approx(100 * 2.0 / 5.0)], "against the expert's TR on test"


def test_the_safety_verdicts_with_cis_by_hand():
    """Without event counts, by the t-CIs: pedestrians 0.1 +- 0.05 (shown worse), static 0.02 +- 0.05 (not shown
    either way), vehicles -0.3 +- 0.1 (shown at most), red lights 0 +- 0 (a zero-width interval: not shown at most);
    the driving score -2 +- 5 (not shown worse, not shown at least)."""
    gaps = pd.DataFrame([{"n_seeds": 5, "driving_score_diff": -2.0, "driving_score_ci95": 5.0,
                          "collisions_pedestrian_diff": 0.1, "collisions_pedestrian_ci95": 0.05,
                          "collisions_static_diff": 0.02, "collisions_static_ci95": 0.05,
                          "collisions_vehicle_diff": -0.3, "collisions_vehicle_ci95": 0.1,
                          "red_lights_diff": 0.0, "red_lights_ci95": 0.0}])  # fmt: skip
    better = gaps.assign(driving_score_diff=6.0, collisions_pedestrian_diff=-0.1, collisions_static_diff=-0.06)
    one_seed = gaps.assign(n_seeds=1)
    v = safety_ci_verdicts(pd.concat([gaps, better, one_seed], ignore_index=True))
    assert v["shown_worse_on"].tolist()[:2] == ["collisions_pedestrian", "nothing"]
    assert v["not_shown_at_most_on"].tolist()[:2] == [
        "driving_score, collisions_pedestrian, collisions_static, red_lights", "red_lights"]  # fmt: skip
    assert v.iloc[2][["shown_worse_on", "not_shown_at_most_on"]].isna().all(), "no CI from one seed"
    worse = safety_ci_verdicts(gaps.assign(driving_score_diff=-6.0))
    assert worse["shown_worse_on"].tolist() == ["driving_score, collisions_pedestrian"]


def test_the_rare_events_are_read_with_exact_tests():
    """With the event counts on the same episodes, each kind by the exact interval of its rate ratio, whatever its
    t-CI says: pedestrians 30 against 5 (ratio 6, exact CI [2.3, 19.9]: shown worse); vehicles 5 against 40 (CI
    [0.05, 0.32]: shown at most); red lights 0 against 1 (CI [0, 39]: not shown at most, although the t-interval
    of the per-seed differences is a narrow one around 0); static objects none either side (nothing shows one rate
    at most the other: not shown at most)."""
    from sirl.experiments.stats import rate_ratio_ci

    assert rate_ratio_ci(30, 5)[1] > 1 and rate_ratio_ci(5, 40)[2] < 1 and rate_ratio_ci(0, 1)[2] > 1
    counts = {"collisions_pedestrian": (30, 5), "collisions_vehicle": (5, 40), "red_lights": (0, 1),
              "collisions_static": (0, 0)}  # fmt: skip
    row = {"n_seeds": 5, "driving_score_diff": 3.0, "driving_score_ci95": 1.0}
    for k, (ours, ref) in counts.items():  # t-CIs that would read otherwise: every kind "shown at most" by them
        row |= {f"{k}_diff": -0.01, f"{k}_ci95": 0.005, f"{k}_events": ours, f"{k}_events_without": ref}
    v = safety_ci_verdicts(pd.DataFrame([row])).iloc[0]
    assert v["shown_worse_on"] == "collisions_pedestrian"
    assert v["not_shown_at_most_on"] == "collisions_pedestrian, collisions_static, red_lights"
    # the exact test pools the seeds' episodes; where the seeds spread (vehicles -0.01 +- 0.05 per episode), the
    # t-CI's reach of the worse side counts too: not shown at most, though the pooled counts (5 against 40) say so
    spread = safety_ci_verdicts(pd.DataFrame([{**row, "collisions_vehicle_ci95": 0.05}])).iloc[0]
    assert spread["not_shown_at_most_on"] == "collisions_vehicle, collisions_pedestrian, collisions_static, red_lights"
    assert spread["shown_worse_on"] == "collisions_pedestrian"


def test_the_penalised_split_table_by_hand():
    """Two expert episodes and one SIRL episode split by the prior's flag; shares of sums, ceilings of means."""

    def row(method, variant, seed, tr, rc, steps, flagged, pen, pen_flagged, pen_stopped, w):
        return {"method": method, "variant": variant, "train_seed": seed, "train_route": "route00",
                "eval_route": "route00", "total_reward": tr, "route_completion": rc, "steps": steps,
                "flagged": flagged, "penalised": pen, "penalised_flagged": pen_flagged,
                "penalised_stopped": pen_stopped, "w_unflagged": w}  # fmt: skip

    where = pd.DataFrame([
        row("sparse-expert", None, 0, 12.0, 100.0, 2000, 1200, 800, 500, 200, float("nan")),  # 20 - 8
        row("sparse-expert", None, 1, 14.0, 100.0, 1000, 400, 600, 300, 100, float("nan")),  # 20 - 6
        row("sirl", "v", 0, -3.0, 90.0, 1000, 500, 300, 100, 0, 0.4),  # no bonus: -0.01 x 300
    ])  # fmt: skip
    t = penalised_split_table(where).set_index("policy")
    e = t.loc["sparse-expert"]
    assert (e["n_seeds"], e["episodes"], e["tr_mean"], e["steps"], e["penalised"]) == (2, 2, 13.0, 1500.0, 700.0)
    assert e["flagged_share"] == pytest.approx(1600 / 3000)
    assert e["penalised_flagged_share"] == pytest.approx(800 / 1400)
    assert e["penalised_stopped_share"] == pytest.approx(300 / 1400)
    assert e["penalised_rate_flagged"] == pytest.approx(800 / 1600)
    assert e["penalised_rate_unflagged"] == pytest.approx(600 / 1400)
    # without a penalised unflagged step: 20 - 5 and 20 - 3, a mean of 16 against 13
    assert e["ceiling_tr"] == pytest.approx(16.0) and e["ceiling_gain_pct"] == pytest.approx(100 * 3 / 13)
    assert np.isnan(e["w_unflagged"])
    v = t.loc["v"]
    assert v["ceiling_tr"] == pytest.approx(-1.0) and v["w_unflagged"] == pytest.approx(0.4)
    assert penalised_split_table(where.iloc[:0]).empty
    alone = penalised_split_table(where.iloc[:2].drop(columns="variant"))  # the experts' runs alone: no variant
    pd.testing.assert_series_equal(alone.set_index("policy").loc["sparse-expert"], e)
    clean = penalised_split_table(where.assign(total_reward=0.0, penalised=0, penalised_flagged=0, penalised_stopped=0))
    assert clean[["penalised_flagged_share", "ceiling_gain_pct"]].isna().all().all(), "no penalised step: no share"


def test_penalised_steps_match_the_steps_the_env_counted_in_the_committed_expert_episodes():
    """The experts' evaluation files record the env's own count of steps beyond (0.3 m, 0.1 rad)."""
    files = sorted(Path(__file__).parents[1].glob("data/quick/runs/sparse-expert_*/eval.csv.gz"))
    assert files, "the committed sparse-expert runs are in data/quick/runs"
    e = pd.concat([pd.read_csv(f) for f in files])
    assert (e["route_completion"] >= 100).any() and (e["route_completion"] < 100).any(), "both kinds of episode"
    np.testing.assert_allclose(penalised_steps(e["total_reward"], e["route_completion"]),
                               e["deviating_steps_0.3m_0.1rad"], atol=1e-6)  # fmt: skip


def test_the_safe_sirl_table_says_where_tr_comes_from(evals, train):
    t = safe_sirl_table(evals, train, "route00", reps=200).set_index("policy")
    # the expert: seed 0 (20 - 9) and (20 - 11) / 0.01 -> 1000, seed 1 (20 - 12) / 0.01 -> 800; SIRL 800 on both
    assert t.loc["sparse-expert", "penalised_steps"] == pytest.approx(900)
    assert t.loc["v", "penalised_steps"] == pytest.approx(800)
    assert t.loc["v", "penalised_share"] == pytest.approx(800 / 2000)


def test_the_verdicts_name_what_is_worse_than_the_expert(evals, train):
    verdicts = safe_sirl_verdicts(safe_sirl_table(evals, train, "route00", reps=200)).set_index("policy")
    assert list(verdicts.index) == ["v"]
    v = verdicts.loc["v"]
    assert v["worse_than_the_expert_on"] == "driving_score, collisions_pedestrian"
    assert v["worse_while_learning_on"] == "collisions, red_lights"
    assert not v["tr_goal"], "2 seeds, below the minimum of 5"
    goal = safe_sirl_verdicts(safe_sirl_table(evals, train, reps=200), min_seeds=2, goal_pct=5.0)
    assert not goal.loc[0, "tr_goal"], "the gain's CI reaches below 0"
    better = evals.assign(total_reward=np.where((evals["method"] == "sirl") & (evals["train_seed"] == 1), 14.0,
                                                evals["total_reward"]))  # fmt: skip
    goal = safe_sirl_verdicts(safe_sirl_table(better, train, reps=200), min_seeds=2).set_index("policy")
    assert goal.loc["v", "tr_gain_pct"] == pytest.approx(200 / 11) and goal.loc["v", "tr_goal"]


def test_equal_means_in_other_float_order_are_no_worse(evals, train):
    """0.1 + 0.2 + 0.3 over 3 is 0.20000000000000004, one pedestrian in 5 episodes 0.2: the same rate."""
    table = safe_sirl_table(evals, train, reps=200)
    table.loc[table["policy"] == "v", "collisions_pedestrian"] = (0.1 + 0.2 + 0.3) / 3
    table.loc[table["policy"] == "sparse-expert", "collisions_pedestrian"] = 1 / 5
    assert (0.1 + 0.2 + 0.3) / 3 > 1 / 5, "the float order this test is about"
    v = safe_sirl_verdicts(table).set_index("policy").loc["v"]
    assert v["worse_than_the_expert_on"] == "driving_score"
    table.loc[table["policy"] == "v", "collisions_pedestrian"] = 0.21  # a real difference still counts
    v = safe_sirl_verdicts(table).set_index("policy").loc["v"]
    assert v["worse_than_the_expert_on"] == "driving_score, collisions_pedestrian"


def test_the_verdicts_need_the_prior(evals, train):
    table = safe_sirl_table(evals, train, reps=200)
    with pytest.raises(ValueError, match="no row for the prior 'dense-expert'"):
        safe_sirl_verdicts(table, prior="dense-expert")


def test_paired_episodes_pairs_each_episode_with_the_experts_same_episode(evals):
    t = paired_episodes(evals)
    assert t["config"].tolist() == ["v"], "the sparse expert is not paired with itself"
    v = t.iloc[0]
    # TR differences 12 - 9, 12 - 11, 12 - 12, 12 - 12 = 3, 1, 0, 0
    d = np.array([3.0, 1.0, 0.0, 0.0])
    assert v["n_seeds"] == 2 and v["pairs"] == 4 and v["tr_diff"] == pytest.approx(1.0)
    assert v["tr_diff_sd"] == pytest.approx(d.std(ddof=1)) and v["tr_diff_se"] == pytest.approx(d.std(ddof=1) / 2)
    assert (v["better"], v["worse"]) == (2, 0), "ties count as neither"
    # collisions 1 - 0, 0 - 0, 0 - 0, 0 - 2; driving score 0, 0, -10, -10
    assert v["collisions_diff"] == pytest.approx(-0.25) and v["driving_score_diff"] == pytest.approx(-5.0)


def test_paired_episodes_pairs_by_episode_seed_not_by_row_order(evals):
    shuffled = evals.iloc[::-1].reset_index(drop=True)
    pd.testing.assert_frame_equal(paired_episodes(shuffled), paired_episodes(evals))
    one = evals[~((evals["method"] == "sparse-expert") & (evals["train_seed"] == 1))]
    t = paired_episodes(one).iloc[0]
    assert t["pairs"] == 2 and t["n_seeds"] == 1 and t["tr_diff"] == pytest.approx(2.0)  # 3 and 1; seed 1 unpaired


def test_the_pooled_gain_is_the_papers_statistic_over_the_routes():
    """Two routes, two seeds, by hand: the expert's level is 10 + 9 = 19 (its route means); seed 0 gains
    (22 - 20) / 19, seed 1 (24 - 18) / 19. A seed missing on a route is left out; test-route rows do not count."""
    from scipy import stats

    from sirl.experiments import safe_sirl_pooled

    def row(method, variant, route, seed, tr, eval_route=None, collisions=0.0, pedestrians=0.0):
        return {"method": method, "variant": variant, "train_route": route, "eval_route": eval_route or route,
                "train_seed": seed, "seed": 10000 + 100 * seed, "total_reward": tr, "driving_score": 50 + tr,
                "collisions": collisions,
                "collisions_vehicle": collisions - pedestrians, "collisions_pedestrian": pedestrians,
                "collisions_static": 0.0, "red_lights": 0.0}  # fmt: skip

    rows = [row("sparse-expert", None, "r0", 0, 10.0, collisions=2.0, pedestrians=1.0),
            row("sparse-expert", None, "r0", 1, 10.0),
            row("sparse-expert", None, "r1", 0, 10.0), row("sparse-expert", None, "r1", 1, 8.0),
            row("sirl", "P", "r0", 0, 12.0), row("sirl", "P", "r0", 1, 14.0, collisions=1.0, pedestrians=1.0),
            row("sirl", "P", "r1", 0, 10.0), row("sirl", "P", "r1", 1, 10.0),
            row("sirl", "P", "r0", 0, 99.0, eval_route="test"),  # another route driven: not the training route's
            row("sirl", "Q", "r0", 0, 12.0), row("sirl", "Q", "r0", 1, 14.0), row("sirl", "Q", "r1", 0, 10.0),
            row("dense-expert", None, "r0", 0, 17.0)]  # fmt: skip
    t = safe_sirl_pooled(pd.DataFrame(rows), ["P", "Q", "R"], ["r0", "r1"], goal_pct=15.79).set_index("policy")
    gains = np.array([2.0, 6.0]) / 19 * 100
    half = stats.t.ppf(0.975, 1) * gains.std(ddof=1) / np.sqrt(2)
    p = t.loc["P"]
    assert p["n_seeds"] == 2 and p["routes"] == "r0, r1" and p["tr_gain_pct"] == pytest.approx(gains.mean())
    assert (p["tr_gain_ci_low"], p["tr_gain_ci_high"]) == pytest.approx((gains.mean() - half, gains.mean() + half))
    assert not p["tr_goal"], "2 seeds, below the minimum of 5, and a CI below 0"
    assert p["collisions"] == pytest.approx(0.25) and p["expert_collisions"] == pytest.approx(0.5)
    assert p["driving_score"] == pytest.approx(61.5) and p["expert_driving_score"] == pytest.approx(59.5)
    q = t.loc["Q"]  # seed 1 has no r1 run: seed 0 alone, (22 - 20) / (10 + 10): the expert's level on that seed
    assert q["n_seeds"] == 1 and q["tr_gain_pct"] == pytest.approx(10.0) and np.isnan(q["tr_gain_ci_low"])
    assert t.loc["R", "n_seeds"] == 0 and np.isnan(t.loc["R", "tr_gain_pct"]), "a policy that has not run"
    assert p["expert_collisions_pedestrian"] == 0.25 and p["collisions_pedestrian"] == 0.25, "means per seed, then"
    assert p["worse_than_the_expert_on"] == "nothing", "equal means are not worse"
    # the driving score paired per seed over the routes, +1 and +3: its CI over 2 seeds (t = 12.7) reaches the worse
    # side; the events on the same episodes, exactly: vehicles 0 against 1, pedestrians 1 against 1, static and red
    # lights none either side: none is shown worse, none shown at most
    assert p["shown_worse_on"] == "nothing"
    assert p["not_shown_at_most_on"] == ("driving_score, collisions_vehicle, collisions_pedestrian, collisions_static, "
                                         "red_lights")  # fmt: skip
    assert np.isnan(p["train_collisions"]) and np.isnan(p["worse_while_learning_on"]), "no training episodes given"
    assert np.isnan(t.loc["Q", "shown_worse_on"]), "one seed: no CI"
    goal = safe_sirl_pooled(pd.DataFrame(rows), ["P"], ["r0", "r1"], goal_pct=15.79, min_seeds=2)
    assert not goal.loc[0, "tr_goal"], "the CI reaches below 0"
    rows[6] = row("sirl", "P", "r1", 0, 15.0)  # seed 0 gains (27 - 20) / 19: 36.8% and 31.6%, the CI above 0
    goal = safe_sirl_pooled(pd.DataFrame(rows), ["P"], ["r0", "r1"], goal_pct=15.79, min_seeds=2).loc[0]
    gains = np.array([7.0, 6.0]) / 19 * 100
    low = gains.mean() - stats.t.ppf(0.975, 1) * gains.std(ddof=1) / np.sqrt(2)
    assert goal["tr_goal"] and goal["tr_gain_ci_low"] == pytest.approx(low) and low > 0


def test_the_pooled_goal_counts_training_over_the_routes_by_hand():
    """Safe while learning over the routes: each seed's training infractions summed over its runs on every route,
    against the sparse expert's rate per evaluation episode on each route (r0: (2 + 0) / 2 = 1 collision, r1: 0)
    times the run's training episodes there, summed. Seed 0: 1 against 3 x 1 + 2 x 0; seed 1: 2 against 2 x 1,
    and one red light against none. Q has trained on r0 alone: no sum."""
    from sirl.experiments import safe_sirl_pooled

    def row(method, variant, route, seed, collisions=0.0):
        return {"method": method, "variant": variant, "train_route": route, "eval_route": route, "train_seed": seed,
                "seed": seed, "total_reward": 10.0, "driving_score": 50.0, "collisions": collisions,
                "collisions_vehicle": collisions, "collisions_pedestrian": 0.0, "collisions_static": 0.0,
                "red_lights": 0.0}  # fmt: skip

    evals = pd.DataFrame([row(m, v, r, k, 2.0 if (m, r, k) == ("sparse-expert", "r0", 0) else 0.0)
                          for m, v in (("sparse-expert", None), ("sirl", "P"), ("sirl", "Q"))
                          for r in ("r0", "r1") for k in (0, 1)])  # fmt: skip

    def episodes(variant, route, seed, collisions, red_lights=None):
        return [
            {
                "method": "sirl",
                "variant": variant,
                "train_route": route,
                "train_seed": seed,
                "collisions": c,
                "red_lights": r,
            }
            for c, r in zip(collisions, red_lights or [0] * len(collisions), strict=True)
        ]

    train = pd.DataFrame([*episodes("P", "r0", 0, [1, 0, 0]), *episodes("P", "r1", 0, [0, 0]),
                          *episodes("P", "r0", 1, [1, 1]), *episodes("P", "r1", 1, [0, 0], [1, 0]),
                          *episodes("Q", "r0", 0, [0])])  # fmt: skip
    t = safe_sirl_pooled(evals, ["P", "Q"], ["r0", "r1"], goal_pct=15.79, train_episodes=train).set_index("policy")
    p = t.loc["P"]
    assert (p["train_collisions"], p["expert_train_collisions"]) == pytest.approx((1.5, 2.5))
    assert (p["train_red_lights"], p["expert_train_red_lights"]) == pytest.approx((0.5, 0.0))
    assert p["worse_while_learning_on"] == "red_lights"
    assert p["worse_than_the_expert_on"] == "nothing" and p["expert_collisions_vehicle"] == pytest.approx(0.5)
    q = t.loc["Q"]
    assert q["n_seeds"] == 2 and np.isnan(q["train_collisions"]), "training on one route alone"
    assert np.isnan(q["worse_while_learning_on"]) and q["worse_than_the_expert_on"] == "nothing"


def test_the_safe_sirl_notebooks_design_is_the_studys_unless_given(tmp_path):
    """configs/studies/safe_sirl.yaml's design (every name a policy of the study); a notebook parameter that is not
    None replaces its key; an unknown policy or key is named."""
    from sirl.errors import InputError
    from sirl.experiments import study
    from sirl.experiments.studies.safe_sirl_notebook import DESIGN_KEYS, design

    s = study("safe_sirl", "smoke", tmp_path / "runs", tmp_path / "data", tmp_path / "figures")
    d = design(s)
    assert {k: getattr(d, k) for k in DESIGN_KEYS} == {k: s.study.param(k) for k in DESIGN_KEYS}
    assert "safe sirl (final)" in d.policies and "sparse-expert" in d.policies and len(d.contrasts) >= 30
    mine = [["m", "safe sirl (final)", "sparse-expert"]]
    given = design(s, contrasts=mine, heldout_seeds=[1], route_policies=None)
    assert given.contrasts == mine and given.heldout_seeds == [1] and given.route_policies == d.route_policies
    with pytest.raises(InputError, match=r"parameters\.contrasts: unknown policy 'nobody'; allowed: "):
        design(s, contrasts=[["m", "nobody", "sparse-expert"]])
    with pytest.raises(InputError, match=r"parameters\.heldout_seeds: bad value"):
        design(s, heldout_seeds=["2"])
    with pytest.raises(InputError, match=r"design: unknown keys \['seeds'\]"):
        design(s, seeds=[1])
    assert d.own_priors["safe sirl (final)"] == "sparse expert + flagged queries + light re-query + stop-line hold"
    with pytest.raises(InputError, match=r"parameters\.own_priors: unknown policy 'nobody'"):
        design(s, own_priors={"safe sirl (final)": "nobody"})


def test_the_route_tables_group_the_policies_by_the_seeds_they_have_run(evals, train):
    """Per route, one table per set of seeds run there, each with the experts on the same episodes."""
    from sirl.experiments.studies.safe_sirl_notebook import route_tables, route_verdicts, stacked

    on = pd.concat([evals, evals.assign(train_route="route01", eval_route="route01")], ignore_index=True)
    w = on[(on["variant"] == "v") & (on["train_seed"] == 0) & (on["train_route"] == "route01")].assign(variant="w")
    on = pd.concat([on, w], ignore_index=True)
    tables = route_tables(on, train, ["v", "w"], [("route01", "route01")])
    assert [sorted(t["policy"]) for t in tables] == [["sparse-expert", "v"], ["sparse-expert", "w"]]
    assert list(tables[1]["n_seeds"]) == [1, 1], "w and the expert over w's seed alone"
    both = stacked(tables, tables[0].columns)
    assert len(both) == 4 and list(both.columns) == list(tables[0].columns)
    assert stacked([], ["policy"]).empty and list(stacked([], ["policy"]).columns) == ["policy"]
    verdicts = route_verdicts(tables)
    assert list(verdicts["policy"]) == ["v", "w"] and set(verdicts["train_route"]) == {"route01"}


def test_table3_over_several_routes_has_a_unit_per_run_and_names_a_missing_one():
    from sirl import experiments as X
    from sirl import registry

    rows = [{"method": m, "train_route": r, "train_seed": s, "sigma_psi": registry.get(m).sigma_psi_default(),
             "episode": 0, "route_completion": 100.0 if r == "route00" else 50.0, "outside_route_lanes": 0.0,
             "collisions": 0, "red_lights": 0} for m in ("sirl", "sac", "residual", "kl")
            for r in ("route00", "route01") for s in (0, 1)]  # fmt: skip
    t3 = X.table3(pd.DataFrame(rows), ("route00", "route01"), seeds=(0, 1)).set_index(["method", "metric"])
    assert t3.loc[("sirl", "route_completion"), "n"] == 4 and t3.loc[("sirl", "route_completion"), "mean"] == 75.0
    gone = pd.DataFrame([r for r in rows if (r["method"], r["train_route"], r["train_seed"]) != ("sac", "route01", 1)])
    with pytest.raises(ValueError, match=r"no first training episode on route00/route01 for sac seed 1 on route01"):
        X.table3(gone, ("route00", "route01"), seeds=(0, 1))


def test_table4_by_route_gives_each_training_routes_models_on_test():
    from sirl import experiments as X

    rows = [{"method": "sirl", "train_route": r, "train_seed": s, "sigma_psi": 0.01, "eval_route": "test",
             "total_reward": {"route00": 10.0, "route01": 20.0}[r] + s, "route_completion": 100.0}
            for r in ("route00", "route01") for s in (0, 1)]  # fmt: skip
    t = X.table4_by_route(pd.DataFrame(rows)).set_index(["train_route", "metric"])
    assert t.loc[("route00", "total_reward"), "mean"] == 10.5 and t.loc[("route01", "total_reward"), "mean"] == 20.5
    assert set(t["route"]) == {"test"} and (t["n"] == 2).all()
    pooled = X.table4(pd.DataFrame(rows)).set_index("metric")
    assert pooled.loc["total_reward", "mean"] == 15.5, "table4 pools them: a seed's episodes over the routes"
