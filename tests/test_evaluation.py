"""sirl.evaluation: collision explanations, one episode's record, the per-episode cache, the summary."""

from __future__ import annotations

import json

import pytest

from sirl import evaluation as ev


def test_explain_collision():
    base = {"kind": "vehicle", "where": "front", "ego_speed": 5.0, "other_speed": 0.0, "runner": False}
    assert ev.explain_collision(base) == "ego drove into an NPC car (front, the other at 0.0 m/s)"
    runner = {**base, "other_speed": 8.0, "ego_speed": 0.0, "runner": True, "where": "side"}
    assert ev.explain_collision(runner) == "a red-light runner drove into the ego (side, ego at 0.0 m/s)"
    assert ev.explain_collision({**base, "where": "rear"}) == "an NPC car drove into the ego from behind"
    assert "broken-down" in ev.explain_collision({"kind": "static", "blocking": True})
    assert "occluded" in ev.explain_collision({"kind": "pedestrian", "scenario": "occluded"})


SHORT = {"traffic": "light", "time_limit_s": 8.0}


@pytest.mark.parametrize("driver", ["dense-expert", "sparse-expert"])
def test_expert_episode_record(driver):
    spec = ev.EpisodeSpec(driver, "route01", 0, SHORT, {"n_samples": 2} if driver == "sparse-expert" else {})
    r = ev.expert_episode(spec)
    assert r["truncated"] and r["steps"] == 80
    assert sum(r["lat_hist"]) == sum(r["head_hist"]) == 80
    assert sum(r["speed_limited_by"].values()) == 80
    if driver == "sparse-expert":
        assert r["distance_queries"] >= 1


def test_cache_is_used_and_keys_differ(tmp_path, monkeypatch):
    spec = ev.EpisodeSpec("dense-expert", "route01", 0, SHORT)
    first = ev._cached(spec, tmp_path)
    monkeypatch.setattr(ev, "expert_episode", lambda s: (_ for _ in ()).throw(AssertionError("not cached")))
    assert ev._cached(spec, tmp_path) == json.loads(json.dumps(first))
    assert spec.key() != ev.EpisodeSpec("dense-expert", "route01", 1, SHORT).key()
    assert not list(tmp_path.glob(".*.tmp")), "no temp files left behind"


def test_summary_and_table():
    rows = [
        {"driver": "dense-expert", "route": "route00", "total_reward": t, "route_completion": 100.0, "collisions": 0,
         "red_lights": 0, "outside_route_lanes": 0.0, "driving_score": 100.0, "steps": 10}
        for t in (15.0, 17.0)
    ]  # fmt: skip
    _, summary = ev.summarise(rows)
    assert summary.loc[0, "total_reward_mean"] == 16.0 and summary.loc[0, "episodes"] == 2
    from sirl.experiments.report import experts_table

    assert "| route00 | dense-expert | 2 | 16.00 ± 1.41 |" in experts_table(summary)


SPARSE_TABLE_OPTIONS = {"interval_m": 5.0, "mode": "hold", "n_samples": 8}  # as expert_specs drives it
TABLE_CONFIG = {"traffic": "dense", "pedestrians": True, "obstacles": True, "red_light_runners": True}


@pytest.mark.parametrize("reseeded", [True, False])
def test_the_prior_of_an_evaluation_env_replays_the_sparse_expert_on_each_seed(reseeded, monkeypatch):
    """A SIRL whose fusion weight is ~0 acts as its prior's mean. On one env from ``make_env`` (seeded 0), driven
    seed after seed as :func:`sirl.evaluation.evaluation_rows` drives it, the prior's mean gives each episode the
    sparse expert's own metrics on that seed (the experts table's path: a SparseExpert per episode): the wrapper
    reseeds the expert's perception noise at every ``reset(seed=...)``. The control (``reseeded=False``: the
    expert's stream goes on across resets) shows the comparison would see it."""
    from sirl.episode import PriorDriver, run_episode
    from sirl.experts import SparseExpert
    from sirl.training import make_env

    if not reseeded:
        monkeypatch.setattr(SparseExpert, "reset", lambda self, seed=None: self._clear())
    config = {**TABLE_CONFIG, "time_limit_s": 20.0}
    env = make_env(route="route00", seed=0, **config)
    same = []
    for seed in (3, 4):
        got = run_episode(env, PriorDriver(), seed).metrics
        want = ev.expert_episode(ev.EpisodeSpec("sparse-expert", "route00", seed, config, SPARSE_TABLE_OPTIONS))
        same.append({k: want[k] for k in got} == got)
    assert same == [reseeded] * 2
