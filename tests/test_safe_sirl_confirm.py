"""The confirmation's table (sirl.experiments.studies.safe_sirl_confirm) on episodes whose answer is known."""

import numpy as np
import pandas as pd
import pytest

from sirl.experiments.studies.safe_sirl_confirm import confirm_table


def _evals(design_tr=(12.0, 13.0), ref_tr=10.0, design_static=0, ref_static=20, seeds=(5, 6)):
    """Two training routes' runs per seed, each driving 10 episodes of its own route and of test; the design, the
    sparse expert and its own prior on the same episodes."""
    rows = []
    for policy, method in (("safe sirl (final)", "sirl"), ("sparse-expert", "sparse-expert"),
                           ("own prior", "sparse-expert")):  # fmt: skip
        for k, seed in enumerate(seeds):
            for route in ("route00", "route01"):
                for eval_route in (route, "test"):
                    for i in range(10):
                        tr = design_tr[k] if policy == "safe sirl (final)" else ref_tr
                        static = (design_static if policy == "safe sirl (final)" else ref_static) if i == 0 else 0
                        rows.append({"method": method, "variant": policy, "train_route": route, "train_seed": seed,
                                     "eval_route": eval_route, "seed": 1_000_000 + 100 * seed + i,
                                     "total_reward": tr, "driving_score": 50.0, "collisions_vehicle": 0,
                                     "collisions_pedestrian": 0, "collisions_static": static,
                                     "red_lights": 0})  # fmt: skip
    return pd.DataFrame(rows)


def test_the_gain_is_student_t_over_seeds_and_the_safety_counts_are_exact():
    t = confirm_table(_evals(), "safe sirl (final)", ["sparse-expert", "own prior"],
                      routes=("route00", "all", "test"))  # fmt: skip
    assert list(t["reference"]) == ["sparse-expert"] * 3 + ["own prior"] * 3
    r = t[(t["reference"] == "sparse-expert") & (t["route"] == "all")].iloc[0]
    assert r["n_seeds"] == 2 and r["min_seed"] == 5 and r["eval_episodes"] == 40
    assert r["tr_gain_pct"] == pytest.approx(25.0)  # seeds: +20% and +30%
    half = 12.706204736 * np.std([20.0, 30.0], ddof=1) / np.sqrt(2)  # t(0.975, 1)
    assert r["tr_gain_ci_low"] == pytest.approx(25.0 - half) and r["tr_verdict"] == "not confirmed"
    assert r["collisions_static_verdict"] == "safer" and r["collisions_static"] == 0 and r["red_lights"] == 0
    assert r["red_lights_verdict"] == "no event" and r["red_lights_upper"] == pytest.approx(-np.log(0.025) / 40)
    assert r["eval_seed_min"] == 1_000_500 and r["eval_seed_max"] == 1_000_609
    assert t.loc[t["route"] == "test", "eval_episodes"].eq(40).all(), "each training route's models on test"
    assert set(t["headline"]) == {"", "not confirmed"}


def test_a_gain_with_a_tight_interval_is_confirmed_unless_a_count_is_worse():
    seeds = (5, 6, 7)
    good = confirm_table(_evals((12.0, 12.1, 11.9), seeds=seeds), "safe sirl (final)", ["sparse-expert"],
                         routes=("all",))  # fmt: skip
    assert good["tr_verdict"].iloc[0] == "confirmed" and good["headline"].iloc[0] == "confirmed"
    worse = confirm_table(_evals((12.0, 12.1, 11.9), design_static=30, ref_static=0, seeds=seeds),
                          "safe sirl (final)", ["sparse-expert"], routes=("all",))  # fmt: skip
    assert worse["collisions_static_verdict"].iloc[0] == "worse" and worse["headline"].iloc[0] == "not confirmed"
