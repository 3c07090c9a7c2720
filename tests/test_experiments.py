"""The experiments: configs/ loaded and validated, the studies' runs, the statistics, the tables, the claims and
the README's generated blocks."""

from __future__ import annotations

import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from sirl import experiments as X
from sirl import registry
from sirl.errors import InputError
from sirl.experiments.claims import claims
from sirl.experiments.stats import markdown_table
from sirl.registry import CONFIGS, learners


def _default_sigma(method: str) -> float:
    d = registry.get(method).sigma_psi_default()
    return np.nan if d is None else d


# ------------------------------------------------------------------------------------------------------ configs


def test_every_study_loads_under_every_profile():
    for path in sorted((CONFIGS / "studies").glob("*.yaml")):
        for profile in X.profiles():
            s = X.load_study(path.stem, profile)
            assert s.profile.name == profile and X.study_specs(s), path.stem


def test_the_studies_share_runs():
    def specs(name):
        return X.study_specs(X.load_study(name, "quick"))

    t1, t2 = specs("table1"), specs("table2")
    assert len(t1) == 6 * 4 * 3 and len(set(t1)) == len(t1)
    assert len(set(t2) - set(t1)) == 8 * 3, "sigma_psi = 0.01 is Table 1's SIRL, and 0.1 is in both readings"
    assert set(specs("table3")) <= set(t1) and set(specs("table4")) <= set(t1) and set(specs("fig5")) == set(t1)
    assert set(specs("fig6")) == set(specs("table3"))
    assert all("test" in s.routes for s in specs("table4"))
    assert len(X.profile("paper").seeds) >= 5 and len(X.profile("quick").seeds) >= 3
    sparse = {s for s in specs("beyond_target_entropy") if s.method == "sparse-expert"}
    assert sparse <= set(t1), "with the profile's evaluation episodes the expert runs are Table 1's"
    assert specs("quickstart") == [s for s in t1 if s.method == "sirl" and s.route == "route00" and s.seed == 0]


def test_variants_merge_hyper_and_evaluate_the_expert_on_the_same_episodes():
    s = X.load_study("beyond_fusion_space", "quick")
    p, specs = s.profile, X.study_specs(s)
    sirl = [x for x in specs if x.method == "sirl"]
    assert len(sirl) == 4 * 3 and {x.steps for x in sirl} == {p.long_steps} and {x.eval_episodes for x in specs} == {20}
    wide = [x for x in sirl if dict(x.tags)["variant"] == "same, sigma_psi 0.05"]
    assert {x.sigma_psi for x in wide} == {0.05} and wide[0].config.agent.hyper["fusion_space"] == "action"
    paper = [x for x in sirl if dict(x.tags)["variant"] == "sirl (paper: pre-tanh fusion)"]
    assert {x.sigma_psi for x in paper} == {0.01} and "fusion_space" not in paper[0].config.agent.hyper
    experts = [x for x in specs if x.method == "sparse-expert"]
    assert [x.eval_seed() for x in experts] == [x.eval_seed() for x in paper], "the same evaluation episodes"
    ablation = set(X.study_specs(X.load_study("ablation_route00", "quick")))
    shared = {dict(x.tags)["variant"] for x in sirl if x in ablation}
    assert shared == {"sirl (paper: pre-tanh fusion)", "same, sigma_psi 0.1"}, "the ablation's runs, computed once"
    smoke = X.load_study("beyond_fusion_space", "smoke")
    assert smoke.param("eval_episodes") == 1 and smoke.profile.long_steps == 120, "the study's smoke overrides"
    te_study = X.load_study("beyond_target_entropy", "smoke")
    te = X.study_specs(te_study)
    assert sorted({x.config.agent.hyper["target_entropy"] for x in te if x.method == "sirl"}) == [-10.0, -6.0, -2.0]
    assert te_study.profile.steps == 60 < X.profile("smoke").steps, "the study's own smoke budget"
    assert {x.steps for x in te if x.method == "sirl"} == {2 * te_study.profile.steps}, "twice the profile's steps"
    assert {dict(x.tags)["target_entropy"] for x in te if x.method == "sirl"} == {-2.0, -6.0, -10.0}


def _copy_configs(tmp_path: Path) -> Path:
    shutil.copytree(CONFIGS, tmp_path / "configs")
    return tmp_path / "configs"


def test_a_studys_seeds_and_budget_are_one_yaml_edit(tmp_path):
    configs = _copy_configs(tmp_path)
    path = configs / "studies" / "table2.yaml"
    raw = yaml.safe_load(path.read_text())
    raw["profiles"]["quick"] = {"seeds": [0, 1, 2, 3, 4], "steps": 7200}
    path.write_text(yaml.safe_dump(raw))
    s = X.load_study("table2", "quick", configs)
    specs = X.study_specs(s, configs)
    assert {x.seed for x in specs} == {0, 1, 2, 3, 4} and {x.steps for x in specs} == {7200}
    assert len(specs) == 9 * 5  # 5 values read as std and as variance, sqrt(0.01) = 0.1 once
    assert {x.seed for x in X.study_specs(X.load_study("table2", "quick"))} == {0, 1, 2}, "the real file unchanged"


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda r: r["runs"][0].update(methods=["ppo"]), r"method: bad value 'ppo'; allowed: \['sirl'"),
        (lambda r: r["runs"][0].update(routs="first"), r"runs\[0\]: bad value \['routs'\]"),
        (lambda r: r["runs"][0].update(budget="3*stepz"), "budget: bad value '3\\*stepz'"),
        (lambda r: r["runs"][0].update(sigma_psi={"param": "sigmaz"}), "parameter 'sigmaz' is not defined"),
        (lambda r: r.update(profiles={"quick": {"seeds": [0]}}), "seeds: bad value \\[0\\]"),
        (lambda r: r.update(profiles={"quick": {"stepz": 5}}), r"unknown keys \['stepz'\]"),
        (lambda r: r.update(extra=1), r"table2.yaml: unknown keys \['extra'\]"),
    ],
)
def test_bad_study_files_are_named(tmp_path, edit, message):
    configs = _copy_configs(tmp_path)
    path = configs / "studies" / "table2.yaml"
    raw = yaml.safe_load(path.read_text())
    edit(raw)
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(ValueError, match=message):
        X.study_specs(X.load_study("table2", "quick", configs), configs)


def test_unknown_study_and_profile_are_named():
    with pytest.raises(ValueError, match=r"study: bad value 'table9'; allowed: \[.*'table1'"):
        X.load_study("table9", "quick")
    with pytest.raises(ValueError, match=r"profile.*'smoke', 'quick', 'paper'"):
        X.profile("huge")


def test_the_paper_numbers_load():
    p = X.paper()
    assert p["table1"]["sirl"]["route00"] == [12.30, 100] and p["table2"][0.01] == [100, 15.19]
    assert p["tr_gain_over_sparse_pct"] == 15.79


# --------------------------------------------------------------------------------------------------- statistics


def test_mean_ci_against_hand_values():
    mean, half, n = X.mean_ci([1.0, 2.0, 3.0])
    # s = 1, t_{0.975, 2} = 4.302653
    assert (mean, n) == (2.0, 3) and half == pytest.approx(4.302653 / np.sqrt(3), rel=1e-6)
    assert X.mean_ci([5.0, 5.0])[1] == 0.0
    m1, h1, n1 = X.mean_ci([4.0, np.nan])
    assert (m1, n1) == (4.0, 1) and np.isnan(h1)
    assert X.mean_ci([])[2] == 0
    with pytest.raises(ValueError, match="confidence"):
        X.mean_ci([1, 2], confidence=1.5)


def test_mean_ci_narrows_with_confidence_and_samples():
    rng = np.random.default_rng(0)
    x = rng.normal(size=20)
    assert X.mean_ci(x, 0.9)[1] < X.mean_ci(x, 0.95)[1] < X.mean_ci(x, 0.99)[1]
    assert X.mean_ci(np.tile(x, 4))[1] < X.mean_ci(x)[1]


def test_verdict_needs_the_whole_interval_on_one_side():
    assert X.verdict(5.0, 1.0, 0.0) == "agrees"
    assert X.verdict(-5.0, 1.0, 0.0) == "disagrees"
    assert X.verdict(0.5, 1.0, 0.0) == "inconclusive"
    assert X.verdict(0.5, float("nan"), 0.0) == "inconclusive"
    assert X.verdict(-5.0, 1.0, 0.0, higher=False) == "agrees"


def _evals(tr: dict[tuple[str, int], float], route="route00", eval_route=None):
    rows = []
    for (m, seed), v in tr.items():
        for ep, dv in enumerate((-0.5, 0.5)):  # two episodes per run, averaging to v
            rows.append({"method": m, "train_route": route, "eval_route": eval_route or route, "train_seed": seed,
                         "episode": ep, "seed": 10_000 + 100 * seed + ep, "total_reward": v + dv,
                         "route_completion": 100.0, "sigma_psi": _default_sigma(m), "collisions_vehicle": 0.0,
                         "collisions_pedestrian": 0.0, "collisions_static": 0.0, "red_lights": 0.0,
                         "driving_score": 100.0})  # fmt: skip
    return pd.DataFrame(rows)


def test_tr_gain_is_paired_by_seed_against_the_sparse_level():
    ev = _evals({("sirl", 0): 12.0, ("sirl", 1): 11.0, ("sparse-expert", 0): 10.0, ("sparse-expert", 1): 10.0})
    gain = X.tr_gain_over_sparse(ev)
    row = gain[gain["train_route"] == "route00"].iloc[0]
    assert row["mean"] == pytest.approx(15.0) and row["n"] == 2  # (20 % + 10 %) / 2
    assert row["ci95"] == pytest.approx(12.706205 * np.sqrt(50) / np.sqrt(2), rel=1e-6)  # s = sqrt(50), t_{.975,1}


def test_variant_table_pairs_each_variant_with_the_sparse_expert():
    ev = _evals({("sirl", 0): 11.0, ("sirl", 1): 12.0, ("sparse-expert", 0): 10.0, ("sparse-expert", 1): 12.0})
    ev["variant"] = np.where(ev["method"] == "sirl", "sirl, target entropy -6", None)
    ev["collisions"], ev["red_lights"] = 0, 0
    t = X.variant_table(ev)
    assert set(t["policy"]) == {"sirl, target entropy -6", "sparse-expert"}
    gain = t[t["metric"] == "tr_gain_over_sparse_pct"].iloc[0]
    # seed 0: 100 (11 - 10) / 11, seed 1: 0; the sparse level is the mean over seeds, 11
    assert gain["mean"] == pytest.approx(100 / 22) and gain["n"] == 2


def test_table1_averages_episodes_then_seeds_and_carries_the_paper():
    ev = _evals({("sirl", 0): 12.0, ("sirl", 1): 14.0, ("sac", 0): -1.0, ("sac", 1): -3.0})
    t1 = X.table1(ev, ("route00",))
    tr = t1[(t1["method"] == "sirl") & (t1["metric"] == "total_reward")].iloc[0]
    assert (tr["mean"], tr["n"], tr["paper"]) == (13.0, 2, 12.30)
    assert list(dict.fromkeys(t1["method"])) == ["sirl", "sac"], "the paper's row order"
    wide = X.wide(t1)
    assert wide.loc["SIRL (ours)", "route00 TR paper"] == "12.3" and wide.loc["SAC", "route00 TR paper"] == "-"


def test_table3_names_a_run_that_finished_no_first_episode():
    rows = [{"method": m, "train_route": "route00", "sigma_psi": _default_sigma(m), "train_seed": s, "episode": 0,
             "route_completion": 100.0, "outside_route_lanes": 0.0, "collisions": 0, "red_lights": 0}
            for m in learners() for s in (0, 1, 2) if (m, s) != ("sirl", 0)]  # fmt: skip
    first = pd.DataFrame(rows)
    with pytest.raises(ValueError, match=r"no first training episode on route00 for sirl seed 0: .*time limit"):
        X.table3(first, seeds=(0, 1, 2))
    t3 = X.table3(first, seeds=(1, 2))
    assert set(t3["n"]) == {2, 3} and t3.loc[t3["method"] == "sirl", "n"].eq(2).all()
    assert X.table3(first)["n"].min() == 2, "without seeds it averages what it has"
    from sirl.envs import TownEnv

    env = TownEnv(config={"route": "route00"})
    env.reset(seed=0)
    q = X.profile("quick")
    assert q.steps >= env.time_limit * env.config["policy_frequency"], "quick covers route00's time limit"
    assert q.long_steps == 30_000
    with pytest.raises(ValueError, match="long_steps: bad value 0"):
        q.replaced("test", long_steps=0)


def test_a_study_puts_each_profile_in_its_own_folders(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    s = X.study("table1", "smoke")
    assert (s.runs, s.data, s.figures) == (tmp_path / "runs/smoke", tmp_path / "data/smoke", tmp_path / "figures/smoke")
    (tmp_path / "notebooks").mkdir()
    monkeypatch.chdir(tmp_path / "notebooks")
    assert X.study("table2", "smoke").data == tmp_path / "data/smoke"


def _write_tables(d: Path, sirl_tr: float, sirl_rc: float, sigma_tr: dict[float, float], sirl_ped: float = 0) -> None:
    ev = _evals({("sirl", 0): sirl_tr, ("sirl", 1): sirl_tr + 0.2, ("sparse-expert", 0): 10.0,
                 ("sparse-expert", 1): 10.2, ("sac", 0): -1.0, ("sac", 1): -1.0})  # fmt: skip
    ev.loc[ev["method"] == "sirl", "route_completion"] = sirl_rc
    if sirl_ped:  # per seed: 2.0 and 2.1 pedestrians per episode against the sparse expert's none
        ev.loc[ev["method"] == "sirl", "collisions_pedestrian"] = sirl_ped + 0.1 * ev["train_seed"]
    ev.loc[ev["method"] == "sac", "route_completion"] = 3.0
    X.write_table(X.table1(ev, ("route00",)), d / "table1_driving_performance.csv")
    X.write_table(X.tr_gain_over_sparse(ev), d / "table1_tr_gain_over_sparse.csv")
    test = ev.assign(eval_route="test")
    X.write_table(pd.concat([ev, test], ignore_index=True), d / "table1_eval_episodes.csv")
    X.write_table(X.table4(test), d / "table4_generalisation.csv")
    X.write_table(X.tr_gain_over_sparse(test, eval_route="test"), d / "table4_tr_gain_over_sparse.csv")
    first = pd.DataFrame([{"method": "sirl", "train_route": "route00", "sigma_psi": 0.01, "train_seed": s,
                           "episode": 0, "route_completion": sirl_rc,
                           "outside_route_lanes": 0.0, "collisions": 1, "red_lights": 0} for s in (0, 1)])  # fmt: skip
    X.write_table(X.table3(first), d / "table3_first_episode.csv")
    rows = [{"method": "sirl", "train_route": "route00", "eval_route": "route00", "train_seed": s,
             "sigma_psi": x, "total_reward": v + 0.01 * s, "route_completion": 100.0}
            for x, v in sigma_tr.items() for s in (0, 1)]  # fmt: skip
    X.write_table(X.table2(pd.DataFrame(rows), tuple(sigma_tr)), d / "table2_sigma_study.csv")
    curves = [{"method": "sirl", "train_route": "route00", "train_seed": s, "episode": e, "timesteps": 100 * (e + 1),
               "total_reward": 0.0 if e == 0 else sirl_tr + 0.2 * s, "route_completion": sirl_rc}
              for s in (0, 1) for e in range(3)]  # fmt: skip
    X.write_table(pd.DataFrame(curves), d / "fig5_training_curves.csv")


FIG5 = "SIRL at the sparse expert's level by its 2nd training episode, above it after"


def test_claims_verdicts_follow_the_numbers(tmp_path):
    _write_tables(tmp_path, 12.0, 100.0, {0.1: 10.0, 0.01: 12.0, 0.001: 11.0})
    v = {c["claim"].split(" (")[0]: c["verdict"] for c in claims(tmp_path)}
    assert v == {"SIRL's TR beats the sparse expert's": "agrees", "SIRL completes every route": "agrees",
                 "SAC, Residual RL and KL-SAC fail at the same budget": "agrees",
                 "A safe first training episode": "agrees", "An interior optimum of sigma_psi": "agrees",
                 "Generalisation to the unseen test route": "agrees",
                 FIG5: "agrees"}  # fmt: skip
    _write_tables(tmp_path, 8.0, 50.0, {0.1: 12.0, 0.01: 10.0, 0.001: 10.0})
    v = {c["claim"].split(" (")[0]: c["verdict"] for c in claims(tmp_path)}
    assert v["SIRL's TR beats the sparse expert's"] == "disagrees"
    assert v["SIRL completes every route"] == v["A safe first training episode"] == "disagrees"
    assert v["An interior optimum of sigma_psi"] == "disagrees"
    assert v[FIG5] == "disagrees"
    assert "|" in markdown_table(claims(tmp_path)).splitlines()[2]


def test_a_tr_gain_paid_with_collisions_is_not_agrees(tmp_path):
    _write_tables(tmp_path, 12.0, 100.0, {0.1: 10.0, 0.01: 12.0, 0.001: 11.0}, sirl_ped=2.0)
    rows = {c["claim"].split(" (")[0]: c for c in claims(tmp_path)}
    for claim in ("SIRL's TR beats the sparse expert's", "Generalisation to the unseen test route"):
        assert rows[claim]["verdict"] == "agrees on TR, less safe than the sparse expert", claim
        assert rows[claim]["safety"].startswith("less safe (SIRL/sparse expert per episode:")
        assert "pedestrians 2.05/0.00" in rows[claim]["safety"]
    assert rows["SIRL completes every route"]["safety"] == "-"


def test_the_mean_over_routes_is_the_papers_pooled_gain():
    sirl = {"route00": 12.30, "route01": 15.52, "route02": 12.00, "route03": 13.21}  # the paper's Table 1
    sparse = {"route00": 8.73, "route01": 14.41, "route02": 10.39, "route03": 12.27}
    ev = pd.concat([_evals({("sirl", s): sirl[r], ("sparse-expert", s): sparse[r]}, route=r) for r in sirl
                    for s in (0, 1)])  # fmt: skip
    sigma_study = _evals({("sirl", 0): 99.0}).assign(sigma_psi=0.1)  # not Table 1's SIRL: left out
    gain = X.tr_gain_over_sparse(pd.concat([ev, sigma_study])).set_index("train_route")
    assert gain.loc["mean over routes", "mean"] == pytest.approx(15.79, abs=0.005)  # the paper's 15.79%
    assert gain.loc["route00", "mean"] == pytest.approx(100 * (12.30 - 8.73) / 8.73)
    assert gain.loc["mean over routes", "n"] == 2


# ------------------------------------------------------------------------------------------------------ the README


def test_the_readmes_generated_blocks_match_data(tmp_path):
    """The README's results, claims and experts tables are the ones data/ makes (`make readme` rewrites them)."""
    from sirl.experiments import report

    root = Path(__file__).parents[1]
    readme = (root / "README.md").read_text()
    made = report.blocks(root / "data/quick", root / "data/experts")
    assert {m.group(2) for m in report.BLOCK.finditer(readme)} == {"results", "claims", "experts"}
    assert report.stale(readme, made) == [], "run `make readme`"
    changed = report.render(readme.replace("| SIRL (ours) |", "| SIRL (old) |", 1), made)
    assert changed == readme, "render puts the blocks back from data/"
    assert report.stale(readme.replace("| SIRL (ours) |", "| SIRL (old) |", 1), made) == ["results"]


DOCS_WITH_BLOCKS = {
    "docs/results.md": {"ablation"},
    "docs/beyond/safe-sirl.md": {
        "safe_sirl",
        "safe_sirl_heldout",
        "safe_sirl_fresh",
        "safe_sirl_routes",
        "safe_sirl_pooled",
        "safe_sirl_penalised",
        "safe_sirl_mechanisms",
        "safe_sirl_gaps",
    },
}


@pytest.mark.parametrize("page", sorted(DOCS_WITH_BLOCKS))
def test_the_docs_generated_tables_match_data(page):
    """The study pages' tables are the ones data/ makes (`make readme` rewrites them too)."""
    from sirl.experiments import report

    root = Path(__file__).parents[1]
    text = (root / page).read_text()
    made = report.blocks(root / "data/quick", root / "data/experts")
    assert {m.group(2) for m in report.BLOCK.finditer(text)} == DOCS_WITH_BLOCKS[page]
    assert report.stale(text, made) == [], "run `make readme`"


def test_the_study_tables_format_by_hand(tmp_path, capsys):
    from sirl.experiments import report

    assert [report._num(x) for x in (1.234, float("nan"), None, 1.4e-4, 0.0)] == ["1.23", "-", "-", "1.4e-04", "0.00"]
    assert report._num(7.58, 1, signed=True) == "+7.6"
    row = {"tr_gain_pct": 7.58, "tr_gain_ci_low": 1.77, "tr_gain_ci_high": 13.39}
    assert report._gain(row) == "+7.6 [1.8, 13.4]"
    assert report._gain({**row, "tr_gain_ci_low": float("nan")}) == "+7.6", "one seed: no interval"
    assert "is not made yet" in report.safe_sirl_block(tmp_path, "safe_sirl_heldout")
    assert "is not made yet" in report.penalised_block(tmp_path)
    assert "is not made yet" in report.mechanisms_block(tmp_path)
    assert "is not made yet" in report.pooled_block(tmp_path)
    assert "is not made yet" in report.gaps_block(tmp_path)
    pd.DataFrame([{"policy": "P", "routes": "route00, route01", "n_seeds": 5, "tr_gain_pct": 13.04,
                   "tr_gain_ci_low": 9.53, "tr_gain_ci_high": 16.54, "goal_pct": 15.79, "tr_goal": False,
                   "driving_score": 65.04, "expert_driving_score": 50.1, "collisions": 1.04,
                   "expert_collisions": 1.77, "collisions_pedestrian": 0.22, "expert_collisions_pedestrian": 0.25,
                   "collisions_static": 0.2, "expert_collisions_static": 0.16, "red_lights": 0.0,
                   "expert_red_lights": 0.0025, "train_collisions": 60.25, "expert_train_collisions": 80.5,
                   "worse_than_the_expert_on": "collisions_static", "shown_worse_on": "nothing",
                   "worse_while_learning_on": float("nan"), "own_prior": "O", "own_prior_gain_pct": 4.06,
                   "own_prior_gain_ci_low": -1.0, "own_prior_gain_ci_high": 9.12}]).to_csv(
                       tmp_path / "safe_sirl_pooled.csv", index=False)  # fmt: skip
    pooled = report.pooled_block(tmp_path).splitlines()
    assert pooled[2] == ("| P | 5 | +13.0 [9.5, 16.5] | +4.1 [-1.0, 9.1] | no | 65.0 (50.1) | 1.04 (1.77) "
                         "| 0.220 (0.250) | 0.200 (0.160) | 0.000 (0.003) | 60.2 (80.5) | static | nothing "
                         "| - |")  # fmt: skip
    pd.DataFrame([{"policy": "sparse-expert", "train_route": "route00", "n_seeds": 5, "episodes": 15, "tr_mean": 13.917,
                   "steps": 2431.5, "penalised": 608.3, "flagged_share": 0.6104, "penalised_flagged_share": 0.534,
                   "penalised_stopped_share": 0.2183, "penalised_rate_flagged": 0.2191,
                   "penalised_rate_unflagged": 0.2991, "w_unflagged": float("nan"), "ceiling_tr": 16.754,
                   "ceiling_gain_pct": 20.382}]).to_csv(tmp_path / "safe_sirl_penalised.csv", index=False)  # fmt: skip
    row = report.penalised_block(tmp_path).splitlines()[-1]
    assert row == ("| Sparse expert | route00 | 5 x 3 | 13.92 | 2432 | 608 | 61.0% | 53.4% | 21.8% | 0.219 | 0.299 | - "
                   "| 16.75 (+20.4%) |")  # fmt: skip
    effect = {
        "mechanism": "m",
        "with": "a",
        "without": "sparse-expert",
        "n_seeds": 5,
        "eval_episodes": 20,
        "tr_gain_pts": 4.04,
        "tr_gain_pts_ci_low": -1.26,
        "tr_gain_pts_ci_high": 9.34,
        "seeds_better": 4,
        "seeds_worse": 1,
        "driving_score_diff": -2.51,
        "driving_score_ci95": 3.0,
        "collisions_diff": 0.25,
        "collisions_ci95": float("nan"),
        "red_lights_diff": 0.004,
        "red_lights_ci95": 0.05,
        "train_collisions_diff": -2.5,
        "train_collisions_ci95": 1.0,
    }
    from sirl.experiments.studies.safe_sirl import MECHANISM_COLUMNS

    effect = pd.DataFrame([effect]).reindex(columns=list(MECHANISM_COLUMNS))  # the rest missing, as a NaN
    effect.to_csv(tmp_path / "safe_sirl_mechanisms.csv", index=False)
    row = report.mechanisms_block(tmp_path).splitlines()[-1]
    assert row == (
        "| m | a | Sparse expert | 5 | +4.0 [-1.3, 9.3] | 4 / 1 | -2.5 [-5.5, 0.5] | +0.25 | - | - | - "
        "| +0.00 [-0.05, 0.05] | -2.5 [-3.5, -1.5] | - |"
    ), "a difference without an interval (one seed) is the mean alone"
    gap = {"policy": "P", "train_route": "route00", "eval_route": "test", "n_seeds": 5, "driving_score_diff": 14.6,
           "driving_score_ci95": 11.0, "collisions_vehicle_diff": -0.56, "collisions_vehicle_ci95": 0.2,
           "collisions_pedestrian_diff": -0.23, "collisions_pedestrian_ci95": 0.094, "collisions_static_diff": 0.09,
           "collisions_static_ci95": 0.127, "red_lights_diff": 0.0, "red_lights_ci95": 0.0,
           "shown_worse_on": "nothing", "not_shown_at_most_on": "collisions_static, red_lights"}  # fmt: skip
    pd.DataFrame([gap]).to_csv(tmp_path / "safe_sirl_gaps.csv", index=False)
    assert report.gaps_block(tmp_path).splitlines()[-1] == (
        "| P | route00, test | 5 | +14.6 [3.6, 25.6] | -0.56 [-0.76, -0.36] | -0.23 [-0.32, -0.14] "
        "| +0.09 [-0.04, 0.22] | +0.00 [0.00, 0.00] | nothing | static, red lights |"
    )
    page = tmp_path / "page.md"
    page.write_text("<!-- BEGIN generated: tables -->\n<!-- END generated: tables -->\n")
    assert report.main([str(page), "--data", "data/quick"]) == 1, "an unknown block"
    assert "generated blocks ['tables']; allowed:" in capsys.readouterr().err


def test_table2_reads_the_papers_values_as_variances_too():
    s = X.load_study("table2", "quick")
    sigmas = sorted({x.sigma_psi for x in X.study_specs(s)})
    assert [round(x, 4) for x in sigmas] == [0.001, 0.005, 0.01, 0.0316, 0.05, 0.0707, 0.1, 0.2236, 0.3162]
    rows = [{"method": "sirl", "train_route": "route00", "eval_route": "route00", "train_seed": seed,
             "sigma_psi": x, "total_reward": 10 + x, "route_completion": 100.0}
            for x in (0.1, 0.1**0.5, 0.01) for seed in (0, 1)]  # fmt: skip
    t = X.table2_variance(pd.DataFrame(rows), (0.1, 0.01))
    tr = t[t["metric"] == "total_reward"].set_index("paper_sigma_psi_sq")
    assert tr.loc[0.1, "sigma_psi"] == pytest.approx(0.1**0.5) and tr.loc[0.1, "paper"] == 13.63
    assert tr.loc[0.01, "sigma_psi"] == pytest.approx(0.1) and tr.loc[0.01, "mean"] == pytest.approx(10.1)
    with pytest.raises(ValueError, match="read_as: bad value 'cube'"):
        X.grids._value(s, {"param": "sigmas", "read_as": "cube"})


def test_a_placebo_phi_is_never_agrees(tmp_path):
    """With w below 1% at the winning sigma_psi, phi is the prior: a TR difference is not the RL policy's."""
    _write_tables(tmp_path, 12.0, 100.0, {0.1: 10.0, 0.01: 12.0, 0.001: 11.0})
    t2 = pd.read_csv(tmp_path / "table2_sigma_study.csv")
    w = pd.DataFrame([{"sigma_psi": s, "metric": "w", "mean": 1e-4 * s / 0.01, "ci95": 0.0, "n": 2, "paper": None}
                      for s in (0.1, 0.01, 0.001)])  # fmt: skip
    X.write_table(pd.concat([t2, w], ignore_index=True), tmp_path / "table2_sigma_study.csv")
    rows = {c["claim"].split(" (")[0]: c for c in claims(tmp_path)}
    for claim in ("SIRL's TR beats the sparse expert's", "An interior optimum of sigma_psi",
                  "Generalisation to the unseen test route"):  # fmt: skip
        assert rows[claim]["verdict"] == "inconclusive" and "placebo" in rows[claim]["ours"], claim
    assert rows["SIRL completes every route"]["verdict"] == "agrees"


def test_a_study_screens_a_subset_of_its_variants(tmp_path):
    run = X.study("ablation_route00", "smoke", str(tmp_path / "r"), str(tmp_path / "d"), str(tmp_path / "f"))
    n_experts = sum(1 for s in run.specs if "variant" not in dict(s.tags))
    assert n_experts == 4  # sparse and dense expert, 2 seeds
    run.only(["paper", "(f) TD3+BC term"])
    assert {dict(s.tags).get("variant") for s in run.specs} == {"paper", "(f) TD3+BC term", None}
    assert len(run.specs) == 2 * 2 + n_experts
    with pytest.raises(ValueError, match=r"variants: bad value \['\(z\) nothing'\]"):
        run.only(["(z) nothing"])
    assert len(run.only(None).specs) == 8  # None keeps what there is


def test_a_variant_can_set_env_config_and_a_bad_one_is_named(tmp_path):
    specs = X.study_specs(X.load_study("ablation_route00", "smoke"))
    gap = [s for s in specs if dict(s.tags).get("variant") == "(c) sparse prior in gap mode"]
    paper = [s for s in specs if dict(s.tags).get("variant") == "paper"]
    pairs = zip(gap, paper[: len(gap)], strict=True)  # a screen: the gap mode at the first seed alone
    assert gap and all(s.config.prior == replace(p.config.prior, mode="gap") for s, p in pairs)
    assert all(s.config.prior.mode == "hold" for s in specs if s not in gap), "only the gap variant"
    assert gap[0].train_spec().env_args()["mode"] == "gap", "make_env's mode, not a hyper-parameter"
    configs = _copy_configs(tmp_path)
    path = configs / "studies" / "ablation_route00.yaml"
    raw = yaml.safe_load(path.read_text())
    [group] = [g for g in raw["runs"] if "(c) sparse prior in gap mode" in (g.get("variants") or {})]
    group["variants"]["(c) sparse prior in gap mode"] = {"env_config": "gap"}
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(InputError, match=r"env_config: bad value 'gap'; allowed: a mapping"):
        X.study_specs(X.load_study("ablation_route00", "smoke", configs), configs)


def test_a_partial_grid_is_tabulated_from_the_cached_runs_alone(tmp_path):
    run = X.study("safe_sirl", "smoke", str(tmp_path / "r"), str(tmp_path / "d"), str(tmp_path / "f"))
    assert len(run.specs) > 2
    done = run.specs[1]
    (run.runs / done.name()).mkdir(parents=True)
    (run.runs / done.name() / "result.json").write_text("{}")
    (run.runs / run.specs[0].name()).mkdir(parents=True)  # started, not finished: no result.json
    assert run.cached().specs == [done]


def test_the_grids_of_studies_run_once_each_and_seed_major(tmp_path, capsys, monkeypatch):
    from sirl.experiments.__main__ import main
    from sirl.experiments.grids import seed_major

    monkeypatch.chdir(tmp_path)  # the relative folders (the figures') there: nothing written into the repository
    dirs = [str(tmp_path / d) for d in ("runs", "data", "figures")]
    a, s = (X.study(n, "smoke", *dirs) for n in ("ablation_route00", "safe_sirl"))
    union = list(dict.fromkeys([*a.specs, *s.specs]))
    assert len(union) < len(a.specs) + len(s.specs), "the studies share runs (the experts, the paper's SIRL)"
    ordered = seed_major(union)
    seeds = [x.seed for x in ordered]
    assert seeds == sorted(seeds) and sorted(ordered, key=union.index) == union, "stable: by seed alone"
    for x in union:  # all cached: nothing is computed
        (a.runs / x.name()).mkdir(parents=True, exist_ok=True)
        (a.runs / x.name() / "result.json").write_text("{}")
    assert main(["ablation_route00", "safe_sirl", "--profile", "smoke", "--runs-dir", dirs[0]]) == 0
    assert capsys.readouterr().out.startswith(f"{len(union)} runs of ablation_route00, safe_sirl (smoke)")


# -- the grids' entry point on bad input ------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("argv", "names"),
    [
        (["no_such_study"], ["study", "no_such_study", "allowed"]),
        (["table1", "--profile", "nope"], ["profile", "nope", "allowed"]),
        (["table1", "--workers", "0"], ["--workers", "0", "allowed"]),
    ],
)
def test_the_grids_entry_point_names_a_bad_study_profile_or_worker_count(argv, names, capsys):
    from sirl.experiments.__main__ import main as grids

    try:
        rc = grids(argv)
    except SystemExit as e:  # argparse's own exit for a bad --workers
        rc = e.code
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and "Traceback" not in "\n".join(err)
    assert all(n in err[-1] for n in names), err
