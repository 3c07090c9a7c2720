"""The experiment runner and the experiments' statistics: cache keys, skipping finished runs, resuming an
interrupted grid, the Ray backend giving the local backend's numbers, and the tables' maths."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sirl import experiments as X
from sirl.runner import RunSpec, eval_episodes, run_grid, spec, training_episodes

SHORT = {"time_limit_s": 6.0}  # 60-step episodes


def tiny(method: str, seed: int = 0, route: str = "route00", **kw) -> RunSpec:
    steps = 0 if method.endswith("expert") else 130
    hyper = (
        {} if method.endswith("expert") else {"learning_starts": 40, **({"n_agents": 2} if method == "sirl" else {})}
    )
    return spec(method, route, seed, steps, env_config=SHORT, hyper=hyper, eval_episodes=1, traffic="light", **kw)


# ------------------------------------------------------------------------------------------------- specs, keys


def test_key_names_the_config_and_ignores_tags():
    a, b = tiny("sac"), tiny("sac", tags={"table": "1"})
    assert a.key() == b.key() and a == b
    assert tiny("sac", seed=1).key() != a.key()
    assert spec("sirl", "route00", 0, 10, sigma_prior=0.1).key() != spec("sirl", "route00", 0, 10).key()
    assert a.name().startswith("sac_route00_s0_") and a.key() in a.name()


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"method": "ppo", "route": "route00", "seed": 0, "steps": 10}, "method"),
        ({"method": "sac", "route": "route00", "seed": -1, "steps": 10}, "seed"),
        ({"method": "sac", "route": "route00", "seed": 0, "steps": 0}, "steps"),
        ({"method": "dense-expert", "route": "route00", "seed": 0, "steps": -5}, "steps"),
        ({"method": "sirl", "route": "route00", "seed": 0, "steps": 10, "sigma_prior": 0.0}, "sigma_prior"),
        ({"method": "sirl", "route": "route00", "seed": 0, "steps": 10, "eval_episodes": -1}, "eval_episodes"),
        (
            {"method": "sac", "route": "route00", "seed": 0, "steps": 10, "env_config": {"traffic": "none"}},
            "env_config",
        ),
    ],
)
def test_bad_specs_name_the_field(kwargs, name):
    with pytest.raises(ValueError, match=name):
        spec(**kwargs)


def test_bad_backend_and_workers(tmp_path):
    with pytest.raises(ValueError, match=r"backend.*'local', 'ray'"):
        run_grid([], tmp_path, backend="slurm")
    with pytest.raises(ValueError, match="workers"):
        run_grid([], tmp_path, workers=0)


# ------------------------------------------------------------------------------------------------ running grids


def test_a_finished_run_is_skipped_and_results_come_in_spec_order(tmp_path):
    specs = [tiny("sparse-expert"), tiny("dense-expert")]
    first = run_grid(specs, tmp_path, workers=1, progress=False)
    assert [r["spec"]["method"] for r in first] == ["sparse-expert", "dense-expert"]
    stamp = {r["name"]: (tmp_path / r["name"] / "result.json").stat().st_mtime_ns for r in first}
    again = run_grid([*specs, specs[0]], tmp_path, workers=1, progress=False)
    assert len(again) == 2  # the duplicate ran once
    assert {r["name"]: (tmp_path / r["name"] / "result.json").stat().st_mtime_ns for r in again} == stamp
    ev = eval_episodes(specs, tmp_path)
    assert list(ev["method"]) == ["sparse-expert", "dense-expert"]
    assert set(ev["eval_route"]) == {"route00"} and (ev["seed"] == specs[0].eval_seed()).all()


def test_a_learning_run_writes_its_files(tmp_path):
    s = tiny("residual", eval_routes=("route00", "test"))
    (result,) = run_grid([s], tmp_path, workers=1, progress=False)
    run = tmp_path / s.name()
    assert result["training_episodes"] == 2 and result["eval_episodes"] == 2
    for f in ("episodes.csv", "eval.csv", "model.zip", "first_episode_actions.csv", "run.json"):
        assert (run / f).stat().st_size > 0, f
    acts = pd.read_csv(run / "first_episode_actions.csv")
    assert len(acts) == 60 and list(acts["step"]) == list(range(60))
    assert acts["prior_fresh"].iloc[0] == 1, "the prior is fresh at reset"
    assert acts["throttle"].between(0, 1).all() and acts["steer"].between(-1, 1).all()
    t = training_episodes([s], tmp_path)
    assert list(t["episode"]) == [0, 1] and (t["train_route"] == "route00").all()
    assert sorted(eval_episodes([s], tmp_path)["eval_route"]) == ["route00", "test"]


def _numbers(specs, root):
    ev = eval_episodes(specs, root).drop(columns=["run"])
    tr = training_episodes(specs, root).drop(columns=["run"])
    return ev, tr


def test_ray_backend_gives_the_local_backends_numbers(tmp_path):
    pytest.importorskip("ray")
    specs = [tiny("sirl"), tiny("sac", seed=1), tiny("sparse-expert")]
    run_grid(specs, tmp_path / "local", backend="local", workers=2, progress=False)
    run_grid(specs, tmp_path / "ray", backend="ray", workers=2, progress=False)
    (ev_l, tr_l), (ev_r, tr_r) = _numbers(specs, tmp_path / "local"), _numbers(specs, tmp_path / "ray")
    assert len(ev_l) == 3 and len(tr_l) == 4
    pd.testing.assert_frame_equal(ev_l, ev_r)
    pd.testing.assert_frame_equal(tr_l, tr_r)


GRID_SCRIPT = """
import sys
from sirl.runner import run_grid, spec
SHORT = {"time_limit_s": 6.0}
specs = [spec("sac", "route00", s, 130, env_config=SHORT, hyper={"learning_starts": 40}, eval_episodes=1,
              traffic="light") for s in range(4)]
run_grid(specs, sys.argv[1], workers=1, progress=False, checkpoint_every=50)
"""


def test_a_killed_grid_resumes_with_only_the_missing_runs(tmp_path):
    root = tmp_path / "grid"
    cmd = [sys.executable, "-c", GRID_SCRIPT, str(root)]
    proc = subprocess.Popen(cmd, start_new_session=True)
    deadline = time.time() + 120
    while time.time() < deadline and len(list(root.glob("*/result.json"))) < 1:
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)  # the grid and its worker, mid-way
    proc.wait()
    done = {p.parent.name: p.stat().st_mtime_ns for p in root.glob("*/result.json")}
    assert 1 <= len(done) < 4, "killed mid-way"
    subprocess.run(cmd, check=True, timeout=300)
    after = {p.parent.name: p.stat().st_mtime_ns for p in root.glob("*/result.json")}
    assert len(after) == 4
    assert {k: after[k] for k in done} == done, "finished runs were not run again"
    results = [json.loads((root / k / "result.json").read_text()) for k in after]
    assert all(r["training_episodes"] == 2 for r in results)
    # the same numbers as a grid that was never interrupted (the run cut mid-way went on from its checkpoint)
    specs = [spec("sac", "route00", s, 130, env_config=SHORT, hyper={"learning_starts": 40}, eval_episodes=1,
                  traffic="light") for s in range(4)]  # fmt: skip
    run_grid(specs, tmp_path / "whole", workers=2, progress=False)
    for a, b in zip(_numbers(specs, root), _numbers(specs, tmp_path / "whole"), strict=True):
        pd.testing.assert_frame_equal(a, b)


# ----------------------------------------------------------------------------------------------------- statistics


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
                         "episode": ep, "total_reward": v + dv, "route_completion": 100.0,
                         "sigma_prior": np.nan})  # fmt: skip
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
    with pytest.raises(ValueError, match="targets: bad value"):
        X.target_entropy_specs(X.profile("smoke"), [])
    specs = X.target_entropy_specs(X.profile("smoke"), [-2, -6.5])
    assert [dict(s.hyper)["target_entropy"] for s in specs if s.method == "sirl"] == [-2.0, -2.0, -6.5, -6.5]
    assert {s.steps for s in specs if s.method == "sirl"} == {2 * X.profile("smoke").steps}
    labels = {dict(s.tags)["variant"] for s in specs if s.method == "sirl"}
    assert labels == {"sirl, target entropy -2", "sirl, target entropy -6.5"}


def test_variant_specs_merge_hyper_and_evaluate_the_expert_on_the_same_episodes():
    p = X.profile("smoke")
    specs = X.variant_specs(p, {"a": {"fusion_space": "action", "sigma_prior": 0.05}, "b": {}}, steps=300,
                            eval_episodes=4)  # fmt: skip
    sirl = [s for s in specs if s.method == "sirl"]
    assert [dict(s.tags)["variant"] for s in sirl] == ["a", "a", "b", "b"]
    assert dict(sirl[0].hyper) == {**p.hyper, "fusion_space": "action"} and dict(sirl[2].hyper) == p.hyper
    assert [s.sigma_prior for s in sirl] == [0.05, 0.05, None, None]
    experts = [s for s in specs if s.method == "sparse-expert"]
    assert [s.seed for s in experts] == list(p.seeds)
    assert {s.eval_episodes for s in specs} == {4} and {s.steps for s in sirl} == {300}
    assert all(s.eval_seed() == e.eval_seed() for s, e in zip(sirl[:2], experts, strict=True))
    assert [s.key() for s in X.variant_specs(p, {"x": {}}) if s.method == "sparse-expert"] == [
        s.key() for s in X.table1_specs(p) if s.method == "sparse-expert" and s.route == "route00"
    ], "with the profile's evaluation episodes the expert runs are Table 1's"
    with pytest.raises(ValueError, match="variants: bad value"):
        X.variant_specs(p, {})
    with pytest.raises(ValueError, match="episodes: bad value 0"):
        X.rl_only_evals(specs, "runs", 0)


def test_table1_averages_episodes_then_seeds_and_carries_the_paper():
    ev = _evals({("sirl", 0): 12.0, ("sirl", 1): 14.0, ("sac", 0): -1.0, ("sac", 1): -3.0})
    t1 = X.table1(ev, ("route00",))
    tr = t1[(t1["method"] == "sirl") & (t1["metric"] == "total_reward")].iloc[0]
    assert (tr["mean"], tr["n"], tr["paper"]) == (13.0, 2, 12.30)
    assert list(dict.fromkeys(t1["method"])) == ["sirl", "sac"], "the paper's row order"
    wide = X.wide(t1)
    assert wide.loc["SIRL (ours)", "route00 TR paper"] == "12.3" and wide.loc["SAC", "route00 TR paper"] == "-"


def test_profiles_and_their_grids_share_runs():
    p = X.profile("quick")
    t1, t2 = X.table1_specs(p), X.table2_specs(p)
    assert len(t1) == 6 * 4 * 3 and len(set(t1)) == len(t1)
    assert len(set(t2) - set(t1)) == 4 * 3, "sigma_psi = 0.01 is Table 1's SIRL"
    assert set(X.table3_specs(p)) <= set(t1) and set(X.table4_specs(p)) <= set(t1)
    assert all("test" in s.routes for s in X.table4_specs(p))
    assert len(X.profile("paper").seeds) >= 5 and len(p.seeds) >= 3
    with pytest.raises(ValueError, match=r"profile.*'smoke', 'quick', 'paper'"):
        X.profile("huge")
    with pytest.raises(ValueError, match="seeds"):
        X.profile("quick", seeds=[0])
    assert X.profile("quick", seeds=[3, 4], steps=None).seeds == (3, 4)


def test_table3_names_a_run_that_finished_no_first_episode():
    rows = [{"method": m, "train_route": "route00", "sigma_prior": np.nan, "train_seed": s, "episode": 0,
             "route_completion": 100.0, "outside_route_lanes": 0.0, "collisions": 0, "red_lights": 0}
            for m in X.LEARNERS for s in (0, 1, 2) if (m, s) != ("sirl", 0)]  # fmt: skip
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
        X.profile("quick", long_steps=0)


def test_setup_puts_each_profile_in_its_own_folders(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _, runs, data, figures = X.setup("smoke")
    assert (runs, data, figures) == (tmp_path / "runs/smoke", tmp_path / "data/smoke", tmp_path / "figures/smoke")
    (tmp_path / "notebooks").mkdir()
    monkeypatch.chdir(tmp_path / "notebooks")
    assert X.setup("smoke")[2] == Path(tmp_path / "data/smoke")
    p, _, data, _ = X.setup("smoke", seeds=[3, 4], steps=50)
    assert data.name == p.name == "smoke+seeds=3,4+steps=50" and p.seeds == (3, 4) and p.steps == 50


def _write_tables(d: Path, sirl_tr: float, sirl_rc: float, sigma_tr: dict[float, float]) -> None:
    ev = _evals({("sirl", 0): sirl_tr, ("sirl", 1): sirl_tr + 0.2, ("sparse-expert", 0): 10.0,
                 ("sparse-expert", 1): 10.2, ("sac", 0): -1.0, ("sac", 1): -1.0})  # fmt: skip
    ev.loc[ev["method"] == "sirl", "route_completion"] = sirl_rc
    ev.loc[ev["method"] == "sac", "route_completion"] = 3.0
    X.write_table(X.table1(ev, ("route00",)), d / "table1_driving_performance.csv")
    X.write_table(X.tr_gain_over_sparse(ev), d / "table1_tr_gain_over_sparse.csv")
    test = ev.assign(eval_route="test")
    X.write_table(X.table4(test), d / "table4_generalisation.csv")
    X.write_table(X.tr_gain_over_sparse(test, eval_route="test"), d / "table4_tr_gain_over_sparse.csv")
    first = pd.DataFrame([{"method": "sirl", "train_route": "route00", "sigma_prior": np.nan, "train_seed": s,
                           "episode": 0, "route_completion": sirl_rc,
                           "outside_route_lanes": 0.0, "collisions": 1, "red_lights": 0} for s in (0, 1)])  # fmt: skip
    X.write_table(X.table3(first), d / "table3_first_episode.csv")
    rows = [{"method": "sirl", "train_route": "route00", "eval_route": "route00", "train_seed": s,
             "sigma_prior": x, "total_reward": v + 0.01 * s, "route_completion": 100.0}
            for x, v in sigma_tr.items() for s in (0, 1)]  # fmt: skip
    X.write_table(X.table2(pd.DataFrame(rows), tuple(sigma_tr)), d / "table2_sigma_study.csv")


def test_claims_verdicts_follow_the_numbers(tmp_path):
    _write_tables(tmp_path, 12.0, 100.0, {0.1: 10.0, 0.01: 12.0, 0.001: 11.0})
    v = {c["claim"].split(" (")[0]: c["verdict"] for c in X.claims(tmp_path)}
    assert v == {"SIRL's TR beats the sparse expert's": "agrees", "SIRL completes every route": "agrees",
                 "SAC, Residual RL and KL-SAC fail at the same budget": "agrees",
                 "A safe first training episode": "agrees", "An interior optimum of sigma_psi": "agrees",
                 "Generalisation to the unseen test route": "agrees"}  # fmt: skip
    _write_tables(tmp_path, 8.0, 50.0, {0.1: 12.0, 0.01: 10.0, 0.001: 10.0})
    v = {c["claim"].split(" (")[0]: c["verdict"] for c in X.claims(tmp_path)}
    assert v["SIRL's TR beats the sparse expert's"] == "disagrees"
    assert v["SIRL completes every route"] == v["A safe first training episode"] == "disagrees"
    assert v["An interior optimum of sigma_psi"] == "disagrees"
    assert "|" in X.markdown_table(X.claims(tmp_path)).splitlines()[2]


def test_the_mean_over_routes_is_the_papers_pooled_gain():
    sirl = {"route00": 12.30, "route01": 15.52, "route02": 12.00, "route03": 13.21}  # the paper's Table 1
    sparse = {"route00": 8.73, "route01": 14.41, "route02": 10.39, "route03": 12.27}
    ev = pd.concat([_evals({("sirl", s): sirl[r], ("sparse-expert", s): sparse[r]}, route=r) for r in sirl
                    for s in (0, 1)])  # fmt: skip
    sigma_study = _evals({("sirl", 0): 99.0}).assign(sigma_prior=0.1)  # not Table 1's SIRL: left out
    gain = X.tr_gain_over_sparse(pd.concat([ev, sigma_study])).set_index("train_route")
    assert gain.loc["mean over routes", "mean"] == pytest.approx(15.79, abs=0.005)  # the paper's 15.79%
    assert gain.loc["route00", "mean"] == pytest.approx(100 * (12.30 - 8.73) / 8.73)
    assert gain.loc["mean over routes", "n"] == 2


def test_a_failed_run_is_named_and_the_others_finish(tmp_path):
    from sirl.runner import GridError

    good = tiny("dense-expert")
    broken = spec("sparse-expert", "route00", 0, env_config={**SHORT, "weather": "snow"}, eval_episodes=1)
    with pytest.raises(GridError, match=r"1 of 2 runs failed.*sparse-expert_route00_s0.*weather"):
        run_grid([broken, good], tmp_path, workers=1, progress=False)
    assert (tmp_path / good.name() / "result.json").exists()
    assert not (tmp_path / broken.name() / "result.json").exists()


def test_expert_runs_take_no_learning_parameters():
    with pytest.raises(ValueError, match="sigma_prior"):
        spec("dense-expert", "route00", 0, sigma_prior=0.1)
    with pytest.raises(ValueError, match="hyper"):
        spec("sparse-expert", "route00", 0, hyper={"learning_starts": 5})
    with pytest.raises(ValueError, match="steps"):
        spec("sparse-expert", "route00", 0, 100)
