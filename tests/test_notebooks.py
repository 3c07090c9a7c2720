"""Every notebook, executed with papermill in the ``smoke`` profile, and the files it writes.

The notebooks share one runs folder (the grids share runs; a lock per run makes two notebooks that ask for the
same run at once compute it once), so the suite trains each smoke run once.
"""

from __future__ import annotations

from pathlib import Path

import nbformat
import numpy as np
import pandas as pd
import pytest

# one xdist worker runs them all, in this order (``make test`` distributes with ``--dist loadgroup``): the later
# notebooks find the earlier ones' runs cached instead of waiting on their locks, and the other worker has the rest
pytestmark = pytest.mark.xdist_group("notebooks")

NOTEBOOKS = Path(__file__).parents[1] / "notebooks"
METRICS_0_100 = ("route_completion", "outside_route_lanes", "driving_score")


@pytest.fixture(scope="session")
def shared(tmp_path_factory, worker_id):
    """Folders shared by every xdist worker: the runs cache, the tables and the figures."""
    base = tmp_path_factory.getbasetemp()
    root = (base.parent if worker_id != "master" else base) / "notebooks-smoke"
    for d in ("runs", "data", "figures", "executed"):
        (root / d).mkdir(parents=True, exist_ok=True)
    return root


def execute(name: str, shared: Path, **params) -> Path:
    """Runs ``notebooks/{name}.py`` in the smoke profile; its runs in the kernel itself (``workers`` 1: no worker
    processes to start, while the other xdist worker has the rest of the suite; the runner's tests cover
    several workers)."""
    from sirl.experiments.execute import execute as run

    parameters = {"profile": "smoke", "runs_dir": str(shared / "runs"), "data_dir": str(shared / "data"),
                  "figures_dir": str(shared / "figures"), "workers": 1, **params}  # fmt: skip
    out = run(NOTEBOOKS / f"{name}.py", shared / "executed" / f"{name}.ipynb", parameters, cwd=NOTEBOOKS.parent)
    printed = "".join(o.get("text", "") for c in nbformat.read(out, 4).cells for o in c.get("outputs", []))
    assert "it tests code paths only" in printed, f"{name} says that the smoke profile's numbers mean nothing"
    assert "without encryption" not in printed
    return shared / "data" / "smoke"


def _figure(shared: Path, name: str) -> None:
    path = shared / "figures" / "smoke" / name
    assert path.stat().st_size > 5_000, f"{name} is drawn"


def _in_range(df: pd.DataFrame, column: str, lo: float, hi: float) -> None:
    x = df[column].dropna()
    assert len(x) and x.between(lo, hi).all(), f"{column} in [{lo}, {hi}]"


def test_table1_driving_performance(shared):
    data = execute("table1_driving_performance", shared)
    t1 = pd.read_csv(data / "table1_driving_performance.csv")
    assert list(t1.columns) == ["method", "route", "metric", "mean", "ci95", "n", "paper"]
    assert set(t1["method"]) == {"sirl", "sparse-expert", "sac", "residual", "kl", "dense-expert"}
    assert set(t1["route"]) == {"route00", "route01"} and (t1["n"] == 2).all()
    _in_range(t1[t1["metric"] == "route_completion"], "mean", 0, 100)
    assert t1.loc[(t1["method"] == "sirl") & (t1["metric"] == "total_reward"), "paper"].tolist() == [12.30, 15.52]
    gain = pd.read_csv(data / "table1_tr_gain_over_sparse.csv")
    assert gain["train_route"].tolist() == ["route00", "route01", "mean over routes"]
    episodes = pd.read_csv(data / "table1_eval_episodes.csv")
    assert len(episodes) == 6 * 2 * 2 + 6 * 2  # 6 methods x 2 routes x 2 seeds, and route00's runs also on test
    assert (episodes["collisions"] >= 0).all() and set(episodes["eval_route"]) == {"route00", "route01", "test"}
    curves = pd.read_csv(data / "fig5_training_curves.csv")
    assert {"sirl", "sac", "residual", "kl"} == set(curves["method"]) and (curves["timesteps"] > 0).all()
    _figure(shared, "fig5_training_curves.png")


def test_table2_sigma_study(shared):
    data = execute("table2_sigma_study", shared)
    t2 = pd.read_csv(data / "table2_sigma_study.csv")
    assert sorted(set(t2["sigma_psi"])) == [0.01, 0.1]
    assert {"route_completion", "total_reward", "w", "sigma_pi"} <= set(t2["metric"])
    _in_range(t2[t2["metric"] == "w"], "mean", 0, 1)
    _in_range(t2[t2["metric"] == "route_completion"], "mean", 0, 100)
    assert t2.loc[(t2["sigma_psi"] == 0.1) & (t2["metric"] == "total_reward"), "paper"].item() == 13.63
    assert (t2.loc[t2["metric"].isin(["route_completion", "total_reward"]), "n"] == 2).all()
    t2v = pd.read_csv(data / "table2_sigma_study_variance_reading.csv")
    assert sorted(set(t2v["paper_sigma_psi_sq"])) == [0.01, 0.1], "the paper's values, read as variances"
    assert sorted(set(t2v["sigma_psi"].round(4))) == [0.1, 0.3162], "run at their square roots"
    assert t2v.loc[(t2v["paper_sigma_psi_sq"] == 0.1) & (t2v["metric"] == "total_reward"), "paper"].item() == 13.63


def test_table3_first_episode_and_figure6(shared):
    data = execute("table3_first_episode", shared)
    t3 = pd.read_csv(data / "table3_first_episode.csv")
    assert set(t3["method"]) == {"sirl", "sac", "residual", "kl"}
    assert set(t3["metric"]) == {"route_completion", "outside_route_lanes", "collisions", "red_lights"}
    _in_range(t3[t3["metric"].isin(["route_completion", "outside_route_lanes"])], "mean", 0, 100)
    assert (t3.loc[t3["metric"].isin(["collisions", "red_lights"]), "mean"] >= 0).all()
    actions = pd.read_csv(data / "fig6_first_episode_actions.csv")
    _in_range(actions, "steer", -1, 1)
    _in_range(actions, "throttle", 0, 1)
    assert actions.groupby(["method", "train_seed"]).size().min() > 0
    _figure(shared, "fig6_first_episode_actions.png")


def test_table4_generalisation(shared):
    data = execute("table4_generalisation", shared)
    t4 = pd.read_csv(data / "table4_generalisation.csv")
    assert set(t4["route"]) == {"test"} and len(set(t4["method"])) == 6
    _in_range(t4[t4["metric"] == "route_completion"], "mean", 0, 100)
    assert t4.loc[(t4["method"] == "dense-expert") & (t4["metric"] == "total_reward"), "paper"].item() == 17.58


def test_quickstart(shared):
    data = execute("quickstart", shared)
    experts = pd.read_csv(data / "quickstart_experts.csv")
    assert set(experts["driver"]) == {"dense-expert", "sparse-expert"}
    for m in METRICS_0_100:
        _in_range(experts, m, 0, 100)
    train = pd.read_csv(data / "quickstart_sirl_training.csv")
    assert len(train) >= 1 and np.isfinite(train["w"]).all()
    _figure(shared, "town_routes.png")
    _figure(shared, "quickstart_route00_dense_expert.gif")


def test_beyond_target_entropy(shared):
    data = execute("beyond_target_entropy", shared)
    t = pd.read_csv(data / "beyond_target_entropy.csv")
    policies = {"sirl, target entropy -2", "sirl, target entropy -6", "sirl, target entropy -10", "sparse-expert"}
    assert set(t["policy"]) == policies
    gain = t[t["metric"] == "tr_gain_over_sparse_pct"]
    assert set(gain["policy"]) == policies - {"sparse-expert"} and (gain["n"] == 2).all()
    _in_range(t[t["metric"] == "route_completion"], "mean", 0, 100)
    _in_range(t[t["metric"] == "w"], "mean", 0, 1)


def test_beyond_fusion_space(shared):
    data = execute("beyond_fusion_space", shared)  # the study's smoke overrides: 120 steps, 1 evaluation episode
    t = pd.read_csv(data / "beyond_fusion_space.csv")
    variants = {"sirl (paper: pre-tanh fusion)", "sirl, action-space fusion + TD3+BC, target entropy -6",
                "same, sigma_psi 0.05", "same, sigma_psi 0.1"}  # fmt: skip
    assert set(t["policy"]) == variants | {"sparse-expert"}
    gain = t[t["metric"] == "tr_gain_over_sparse_pct"]
    assert set(gain["policy"]) == variants and (gain["n"] == 2).all()
    _in_range(t[t["metric"] == "w"], "mean", 0, 1)
    curve = pd.read_csv(data / "beyond_fusion_space_curve.csv")
    assert set(curve["variant"]) == variants and curve["timesteps"].between(1, 120).all()
    spread = pd.read_csv(data / "beyond_fusion_space_spread.csv")
    assert set(spread["variant"]) == variants and len(spread) == 8
    _figure(shared, "beyond_fusion_space_curve.png")
    deploy = pd.read_csv(data / "beyond_fusion_space_deployments.csv")
    assert set(deploy["policy"]) == variants | {v + " [rl-only]" for v in variants} | {"sparse-expert"}
    paired = pd.read_csv(data / "beyond_fusion_space_paired.csv")
    assert set(paired["config"]) == variants and (paired["pairs"] == 2).all()  # 1 episode x 2 seeds each


def test_ablation_route00(shared):
    """One of the study's variants (the notebook's ``variants`` subset, as a screen would), the experts beside: the
    four-change reference, whose runs the fusion-space study has made (the studies share them)."""
    from sirl.experiments.studies.ablation import ABLATION_COLUMNS

    picked = ["four changes (reference)"]
    data = execute("ablation_route00", shared, variants=picked)
    t = pd.read_csv(data / "ablation_route00.csv")
    assert list(t.columns[: len(ABLATION_COLUMNS)]) == list(ABLATION_COLUMNS)
    assert set(t["config"]) == {*picked, *(f"{v} [rl-only]" for v in picked), "sparse-expert", "dense-expert"}
    assert (t["n_seeds"] == 2).all() and (t["eval_episodes"] == 1).all()
    sirl = t[t["config"].isin(picked)]
    assert sirl["w"].between(0, 1).all() and sirl["tr_gain_pct"].notna().all()
    assert sirl["prob_improvement"].between(0, 1).all()
    assert (t["tr_iqm_ci_low"] <= t["tr_iqm"] + 1e-9).all() and (t["tr_iqm"] <= t["tr_iqm_ci_high"] + 1e-9).all()
    assert t.loc[t["config"] == "sparse-expert", "tr_gain_pct"].isna().all()  # no gain over itself
    paired = pd.read_csv(data / "ablation_route00_paired.csv").set_index("config")
    assert set(paired.index) == {*picked, *(f"{v} [rl-only]" for v in picked), "dense-expert"}
    assert (paired["pairs"] == 2).all() and (paired["better"] + paired["worse"] <= paired["pairs"]).all()


def test_safe_sirl(shared):
    """The final design alone (a screen), on both smoke routes and the test route, the experts beside, and its prior
    alone (the sparse expert with the design's three options): an expert run with options of its own, a policy
    beside the baseline."""
    from sirl.experiments.studies.safe_sirl import SAFE_SIRL_COLUMNS

    final, alone = "safe sirl (final)", "sparse expert + flagged queries + light re-query + stop-line hold"
    contrasts = [["all three, on the base", final, "base (four changes)"], ["on its prior", final, "sparse-expert"],
                 ["the option alone", alone, "sparse-expert"]]  # fmt: skip
    data = execute("safe_sirl", shared, variants=[final, alone], gif_seconds=2, heldout_seeds=[1], contrasts=contrasts,
                   fresh_policies=[final], fresh_episodes=1)  # fmt: skip
    t = pd.read_csv(data / "safe_sirl.csv")
    assert list(t.columns[: len(SAFE_SIRL_COLUMNS)]) == list(SAFE_SIRL_COLUMNS)
    assert set(t["policy"]) == {final, alone, "sparse-expert", "dense-expert"} and (t["n_seeds"] == 2).all()
    assert np.isnan(t.set_index("policy").loc[alone, "train_collisions"]), "the option alone does not learn"
    row = t.set_index("policy").loc[final]
    assert row["train_episodes"] >= 2 and row["train_collisions"] >= 0 and np.isfinite(row["tr_gain_pct"])
    assert row["expert_train_collisions"] >= 0 and np.isfinite(row["expert_train_red_lights"])
    effects = pd.read_csv(data / "safe_sirl_mechanisms.csv").set_index("mechanism")
    assert effects.loc["all three, on the base", "n_seeds"] == 0, "the base is not run in this screen"
    assert effects.loc["the option alone", "n_seeds"] == 2, "paired with the baseline on the same episodes"
    gain = t.set_index("policy").loc[alone, "tr_gain_pct"]
    assert effects.loc["the option alone", "tr_gain_pts"] == pytest.approx(gain), "the table's gain, paired"
    on_prior = effects.loc["on its prior"]  # the paired gain over the prior is the table's gain, by definition
    assert on_prior["n_seeds"] == 2 and on_prior["tr_gain_pts"] == pytest.approx(row["tr_gain_pct"])
    assert on_prior["driving_score_diff"] == pytest.approx(
        row["driving_score"] - t.set_index("policy").loc["sparse-expert", "driving_score"]
    )
    held = pd.read_csv(data / "safe_sirl_heldout.csv").set_index("policy")  # seed 1 alone
    from sirl.experiments import study

    e = study("safe_sirl", "smoke", shared / "runs", shared / "data", shared / "figures").cached().evals()
    ours = e[(e["variant"] == final) & (e["train_seed"] == 1) & (e["eval_route"] == "route00")]
    assert (held["n_seeds"] == 1).all() and held.loc[final, "tr_mean"] == pytest.approx(ours["total_reward"].mean())
    fresh = pd.read_csv(data / "safe_sirl_fresh.csv").set_index("policy")  # other episodes than the evaluation's
    assert set(fresh.index) == {final, "sparse-expert"} and (fresh["n_seeds"] == 2).all()
    assert (fresh["eval_episodes"] == 1).all() and np.isfinite(fresh.loc[final, "tr_gain_pct"])
    assert fresh.loc[final, "train_episodes"] == row["train_episodes"], "the same runs' training"
    pooled = pd.read_csv(data / "safe_sirl_pooled.csv").set_index("policy")  # both smoke routes, 2 seeds
    assert pooled.loc[final, "n_seeds"] == 2 and pooled.loc[final, "routes"] == "route00, route01"
    assert np.isfinite(pooled.loc[final, "tr_gain_pct"]) and not pooled.loc[final, "tr_goal"]
    gaps = pd.read_csv(data / "safe_sirl_gaps.csv")  # the safety verdicts with CIs, every route the final ran
    assert set(gaps["policy"]) == {final, alone} and (gaps["n_seeds"] == 2).all()
    assert set(zip(gaps["train_route"], gaps["eval_route"], strict=True)) == {("route00", "route00"), ("route01",
           "route01"), ("route00", "test")}  # fmt: skip
    gaps = gaps[gaps["policy"] == final]
    gap, expert = gaps.set_index("eval_route").loc["route00"], t.set_index("policy").loc["sparse-expert"]
    for k in ("collisions_pedestrian", "collisions_static", "driving_score"):
        assert gap[f"{k}_diff"] == pytest.approx(row[k] - expert[k]), f"{k}: the table's difference, paired"
    assert gaps["shown_worse_on"].map(type).eq(str).all() and gaps["not_shown_at_most_on"].map(type).eq(str).all()
    routes = pd.read_csv(data / "safe_sirl_routes.csv")
    assert set(zip(routes["train_route"], routes["eval_route"], strict=True)) == {("route01", "route01"),
                                                                               ("route00", "test")}  # fmt: skip
    assert set(routes["policy"]) == {final, alone, "sparse-expert", "dense-expert"}
    own = pd.concat([t, routes]).query("policy == @final and train_route == eval_route")  # route00 and route01
    assert pooled.loc[alone, "n_seeds"] == 2 and np.isnan(pooled.loc[alone, "train_collisions"])
    for k in ("train_collisions", "expert_train_collisions"):  # the same 2 seeds: the sum of the means per route
        assert pooled.loc[final, k] == pytest.approx(own[k].sum()), f"{k}: summed over the routes"
    assert pooled.loc[final, "worse_while_learning_on"] in ("nothing", "collisions", "red_lights",
                                                            "collisions, red_lights")  # fmt: skip
    split = pd.read_csv(data / "safe_sirl_penalised.csv").set_index(["policy", "train_route"])
    # the final design runs on route02-03 too (the study names them), beside the profile's two; the experts on its two
    own_routes = {(final, r) for r in ("route00", "route01", "route02", "route03")}
    assert set(split.index) == own_routes | {("sparse-expert", r) for r in ("route00", "route01")}
    from sirl.runner import EVAL_SEED

    first = e[(e["seed"] == EVAL_SEED + 100 * e["train_seed"]) & (e["eval_route"] == e["train_route"])]
    first = first.assign(policy=first["variant"].fillna(first["method"])).groupby(["policy", "train_route"])
    tr = first["total_reward"].mean()  # the probe drives each run's first evaluation episode (smoke: its only one)
    assert split["tr_mean"].to_dict() == pytest.approx(tr.reindex(split.index).to_dict())
    for column in ("flagged_share", "penalised_flagged_share", "penalised_rate_unflagged"):
        _in_range(split.reset_index(), column, 0.0, 1.0)
    _figure(shared, "safe_sirl_route00.gif")


def test_safe_sirl_confirm(shared):
    """The confirmation in the smoke profile (seeds 5-6, one episode per run and route): a row per reference and
    route with its episodes (a route's 2, the four routes' 8, test's 8 from the four routes' models, random's 2 from
    route00's), on the registered range, and the headline on the pooled row against the sparse expert alone. A
    6-second smoke episode often scores TR 0, where no gain is defined: ``n_seeds`` counts the seeds that have one."""
    data = execute("safe_sirl_confirm", shared)
    t = pd.read_csv(data / "safe_sirl_confirm.csv")
    routes = ["route00", "route01", "route02", "route03", "all", "test", "random"]
    assert list(zip(t["reference"], t["route"], strict=True)) == [(r, x) for r in ("sparse-expert", "own prior")
                                                                  for x in routes]  # fmt: skip
    assert t["eval_episodes"].tolist() == [2, 2, 2, 2, 8, 8, 2] * 2
    assert t["n_seeds"].between(0, 2).all() and t.loc[t["n_seeds"] > 0, "min_seed"].isin([5, 6]).all()
    assert (t["eval_seed_min"] >= 1_000_000).all() and (t["eval_seed_max"] < 1_000_000 + 100 * 7).all()
    heads = t[t["headline"].notna()]
    assert list(zip(heads["reference"], heads["route"], strict=True)) == [("sparse-expert", "all")]
    assert heads["headline"].iloc[0] in ("confirmed", "not confirmed")
