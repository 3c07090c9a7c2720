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


def test_expert_episodes_are_driven_once_then_read_from_the_cache(tmp_path, monkeypatch):
    """Two expert episodes into a fresh cache (one JSON file each, named by the spec's key), then again: the second
    call drives nothing (a drive would fail) and returns the same records."""
    specs = [ev.EpisodeSpec("dense-expert", "route01", seed, SHORT) for seed in (0, 1)]
    first = ev.expert_episodes(specs, tmp_path, workers=1, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"{s.key()}.json" for s in specs)
    assert [r["seed"] for r in first] == [0, 1] and first[0] == json.loads(json.dumps(ev.expert_episode(specs[0])))
    monkeypatch.setattr(ev, "expert_episode", lambda s: (_ for _ in ()).throw(AssertionError("not cached")))
    assert ev.expert_episodes(specs, tmp_path, progress=False) == first
    assert specs[0].key() != specs[1].key()
    assert not list(tmp_path.glob(".*")), "no temp files left behind"


def _count(log, value):
    """A job for the cache (module level, so it pickles): appends a line to ``log`` (its calls, in any process) and
    returns ``value`` (a row list for a CSV, a dict for a JSON file), or raises where ``value`` is an exception."""
    with open(log, "a") as f:
        f.write("call\n")
    if isinstance(value, Exception):
        raise value
    return value


def _calls(log) -> int:
    return len(log.read_text().splitlines()) if log.exists() else 0


@pytest.mark.parametrize("workers", [1, 2])
def test_cached_computes_a_job_once_then_reads_its_file(tmp_path, workers):
    from functools import partial

    log = tmp_path / "calls"
    rows, record = [{"seed": 0, "total_reward": 1.5}, {"seed": 1, "total_reward": 2.0}], {"a": [1, 2], "b": "x"}
    jobs = [(tmp_path / "c" / "rows.csv", partial(_count, log, rows)), (tmp_path / "c" / "one.json",
                                                                       partial(_count, log, record))]  # fmt: skip
    assert ev.cached(jobs, workers) == [path for path, _ in jobs]
    assert _calls(log) == 2
    assert (tmp_path / "c" / "rows.csv").read_text().splitlines() == ["seed,total_reward", "0,1.5", "1,2.0"]
    assert json.loads((tmp_path / "c" / "one.json").read_text()) == record
    before = {path: path.read_bytes() for path, _ in jobs}
    assert ev.cached(jobs, workers) == [path for path, _ in jobs]
    assert _calls(log) == 2, "the second call reads both files and computes nothing"
    assert {path: path.read_bytes() for path, _ in jobs} == before


@pytest.mark.parametrize("workers", [1, 2])
def test_cached_raises_a_failed_job_once_the_others_are_written(tmp_path, workers):
    from functools import partial

    log = tmp_path / "calls"
    jobs = [(tmp_path / "a.json", partial(_count, log, {"a": 1})),
            (tmp_path / "b.json", partial(_count, log, RuntimeError("no episode for b"))),
            (tmp_path / "c.json", partial(_count, log, RuntimeError("no episode for c"))),
            (tmp_path / "d.csv", partial(_count, log, [{"d": 4}]))]  # fmt: skip
    with pytest.raises(RuntimeError, match="no episode for b"):  # the first failure in the jobs' order
        ev.cached(jobs, workers)
    assert _calls(log) == 4, "every job ran"
    assert [p.name for p in sorted(tmp_path.glob("[a-d].*"))] == ["a.json", "d.csv"], "the finished jobs are kept"
    assert not list(tmp_path.glob(".*")), "no temp files left behind"


def test_cached_refuses_a_bad_worker_count_or_file_type(tmp_path):
    from functools import partial

    from sirl.errors import InputError

    jobs = [(tmp_path / "a.json", partial(_count, tmp_path / "calls", {"a": 1}))]
    for workers in (0, -1, True, 2.0, "2"):
        with pytest.raises(
            InputError, match=rf"^workers: bad value {workers!r}; allowed: None \(one per core\) or an "
        ):
            ev.cached(jobs, workers)
        with pytest.raises(InputError, match=rf"^workers: bad value {workers!r}; "):
            ev.expert_episodes([], tmp_path, workers=workers, progress=False)
    with pytest.raises(InputError, match=r"^cache file: bad value '.*a\.txt'; allowed: a name ending in \.json or "):
        ev.cached([(tmp_path / "a.txt", jobs[0][1])])
    assert _calls(tmp_path / "calls") == 0 and not list(tmp_path.iterdir()), "nothing computed or written"


def test_expert_episodes_in_worker_processes_are_those_of_one(tmp_path):
    """The same episodes, driven in two spawned processes or in this one: the same files, byte for byte."""
    specs = [ev.EpisodeSpec(driver, "route01", 0, SHORT, {"n_samples": 2} if driver == "sparse-expert" else {})
             for driver in ("dense-expert", "sparse-expert")]  # fmt: skip
    one = ev.expert_episodes(specs, tmp_path / "one", workers=1, progress=False)
    two = ev.expert_episodes(specs, tmp_path / "two", workers=2, progress=False)
    assert two == one
    for s in specs:
        assert (tmp_path / "two" / f"{s.key()}.json").read_bytes() == (
            tmp_path / "one" / f"{s.key()}.json"
        ).read_bytes()


def test_the_experts_command_refuses_a_bad_worker_count_in_one_line(tmp_path, capsys):
    argv = ["experts", "--seeds", "1", "--random-routes", "0", "--out", str(tmp_path / "out")]
    assert ev.main([*argv, "--workers", "0", "--figure", str(tmp_path / "out" / "f.png")]) == 2
    err = capsys.readouterr().err
    assert (
        err
        == "python -m sirl.evaluation: error: workers: bad value 0; allowed: None (one per core) or an integer >= 1\n"
    )
    assert not (tmp_path / "out").exists(), "nothing driven or written"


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
