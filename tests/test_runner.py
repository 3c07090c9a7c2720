"""The experiment runner: cache keys, skipping finished runs, resuming an interrupted grid, the Ray backend giving
the local backend's numbers."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest

from sirl.runner import RunSpec, eval_episodes, run_grid, spec, training_episodes

SHORT = {"time_limit_s": 6.0}  # 60-step episodes
SMALL = {"learning_starts": 40, "net_arch": [32, 32]}  # a learner's hyper-parameters in these tests


def tiny(method: str, seed: int = 0, route: str = "route00", **kw) -> RunSpec:
    steps = 0 if method.endswith("expert") else 130
    hyper = {} if method.endswith("expert") else {**SMALL, **({"n_agents": 2} if method == "sirl" else {})}
    kw = {"eval_episodes": 1, **kw}
    return spec(method, route, seed, steps, env_config=SHORT, hyper=hyper, traffic="light", **kw)


# ------------------------------------------------------------------------------------------------- specs, keys


def test_key_names_the_config_and_ignores_tags():
    a, b = tiny("sac"), tiny("sac", tags={"table": "1"})
    assert a.key() == b.key() and a == b
    assert tiny("sac", seed=1).key() != a.key()
    assert spec("sirl", "route00", 0, 10, sigma_psi=0.1).key() != spec("sirl", "route00", 0, 10).key()
    assert spec("sirl", "route00", 0, 10, sigma_psi=0.01) == spec("sirl", "route00", 0, 10), "the default, resolved"
    assert a.name().startswith("sac_route00_s0_") and a.key() in a.name()


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"method": "ppo", "route": "route00", "seed": 0, "steps": 10}, "method"),
        ({"method": "sac", "route": "route00", "seed": -1, "steps": 10}, "seed"),
        ({"method": "sac", "route": "route00", "seed": 0, "steps": 0}, "steps"),
        ({"method": "dense-expert", "route": "route00", "seed": 0, "steps": -5}, "steps"),
        ({"method": "sirl", "route": "route00", "seed": 0, "steps": 10, "sigma_psi": 0.0}, "sigma_psi"),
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
    assert [r["config"]["agent"]["method"] for r in first] == ["sparse-expert", "dense-expert"]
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
    assert re.fullmatch(r"[0-9a-f]{12}(\+changes)?", result["commit"]) and result["precision"] == "fp32", result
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


GRID_SCRIPT = f"""
import sys
from sirl.runner import run_grid, spec
specs = [spec("sac", "route00", s, 130, env_config={SHORT!r}, hyper={SMALL!r}, eval_episodes=1, traffic="light")
         for s in range(4)]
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
    specs = [spec("sac", "route00", s, 130, env_config=SHORT, hyper=SMALL, eval_episodes=1, traffic="light")
             for s in range(4)]  # fmt: skip
    run_grid(specs, tmp_path / "whole", workers=1, progress=False)  # in this process: no imports to pay again
    for a, b in zip(_numbers(specs, root), _numbers(specs, tmp_path / "whole"), strict=True):
        pd.testing.assert_frame_equal(a, b)


POOL_SCRIPT = """
import os, time
from sirl.runner import worker_pool

if __name__ == "__main__":
    pool = worker_pool(1, watch_every_s=0.1)
    print(pool.submit(os.getpid).result(), flush=True)
    pool.submit(time.sleep, 120)  # a run still training when the grid is killed
    time.sleep(120)
"""


def _running(pid: int) -> bool:
    """Whether process ``pid`` still runs (on Linux a zombie, dead but not reaped yet, does not)."""
    if os.path.isdir("/proc"):
        try:
            with open(f"/proc/{pid}/stat") as f:
                return f.read().rsplit(")", 1)[1].split()[0] != "Z"
        except FileNotFoundError:
            return False
    try:  # no /proc: ask the process
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_a_grid_killed_by_a_signal_leaves_no_worker_running(tmp_path):
    script = tmp_path / "grid.py"  # a file: spawned workers import the main script
    script.write_text(POOL_SCRIPT)
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    worker = int(proc.stdout.readline())
    try:
        assert _running(worker)
        proc.kill()  # SIGKILL to the grid alone, as `pkill -f grid.py` sends SIGTERM to it alone: no clean-up there
        proc.wait()
        deadline = time.time() + 30
        while time.time() < deadline and _running(worker):
            time.sleep(0.1)
        assert not _running(worker), "the worker went on training after its grid was killed"
    finally:
        if _running(worker):
            os.kill(worker, signal.SIGKILL)


def test_a_failed_run_is_named_and_the_others_finish(tmp_path, capsys):
    from sirl.runner import GridError

    good = tiny("dense-expert")
    broken = spec("sparse-expert", "route00", 0, env_config={**SHORT, "weather": "snow"}, eval_episodes=1)
    with pytest.raises(GridError, match=r"1 of 2 runs failed.*sparse-expert_route00_s0.*weather"):
        run_grid([broken, good], tmp_path, workers=1, progress=False)
    err = capsys.readouterr().err  # said when it failed, not only at the grid's end
    assert f"run failed, the grid goes on: {broken.name()}" in err and "weather" in err
    assert (tmp_path / good.name() / "result.json").exists()
    assert not (tmp_path / broken.name() / "result.json").exists()


def test_expert_runs_take_no_learning_parameters():
    with pytest.raises(ValueError, match="sigma_psi"):
        spec("dense-expert", "route00", 0, sigma_psi=0.1)
    with pytest.raises(ValueError, match=r"sigma_psi.*sac"):
        spec("sac", "route00", 0, 10, sigma_psi=0.1)
    with pytest.raises(ValueError, match=r"hyper: unknown keys \['lerning_rate'\]"):
        spec("sac", "route00", 0, 10, hyper={"lerning_rate": 1e-3})
    with pytest.raises(ValueError, match="hyper"):
        spec("sparse-expert", "route00", 0, hyper={"learning_starts": 5})
    with pytest.raises(ValueError, match="steps"):
        spec("sparse-expert", "route00", 0, 100)


def test_a_run_that_evaluates_more_takes_the_training_of_a_finished_run(tmp_path, monkeypatch):
    from stable_baselines3.common.base_class import BaseAlgorithm

    from sirl.runner import trained_elsewhere

    a = tiny("sirl")
    (ra,) = run_grid([a], tmp_path, workers=1, progress=False)
    assert "trained_in" not in ra
    b = tiny("sirl", eval_routes=("route00", "test"), eval_episodes=2)
    assert b.name() != a.name() and b.train_spec() == a.train_spec()

    def no_training(*args, **kwargs):
        raise AssertionError("trained again")

    monkeypatch.setattr(BaseAlgorithm, "learn", no_training)
    (rb,) = run_grid([b], tmp_path, workers=1, progress=False)
    run_a, run_b = tmp_path / a.name(), tmp_path / b.name()
    assert rb["trained_in"] == a.name() and rb["training_episodes"] == ra["training_episodes"]
    for f in ("model.zip", "episodes.csv", "first_episode_actions.csv", "run.json"):
        assert (run_b / f).read_bytes() == (run_a / f).read_bytes(), f
    ev_a, ev_b = pd.read_csv(run_a / "eval.csv"), pd.read_csv(run_b / "eval.csv")
    assert sorted(ev_b["eval_route"].unique()) == ["route00", "test"] and len(ev_b) == 4
    first = ev_b[(ev_b["eval_route"] == "route00") & (ev_b["episode"] == 0)].reset_index(drop=True)
    pd.testing.assert_frame_equal(first, ev_a, check_dtype=False)  # the same model on the same episode

    other_seed = tiny("sirl", seed=1, eval_routes=("test",))
    assert trained_elsewhere(other_seed, tmp_path) is None, "another seed is another training"
    c = tiny("sirl", eval_routes=("test",))
    assert trained_elsewhere(c, tmp_path) in (run_a, run_b)
    for run in (run_a, run_b):  # made with another code version: its key is not this code's key of its spec
        done = json.loads((run / "result.json").read_text())
        (run / "result.json").write_text(json.dumps({**done, "key": "0" * 12}))
    assert trained_elsewhere(c, tmp_path) is None
    (run_a / "result.json").write_text(json.dumps(ra))
    (run_a / "model.zip").unlink()
    assert trained_elsewhere(c, tmp_path) is None, "a run without its model has no training to give"
