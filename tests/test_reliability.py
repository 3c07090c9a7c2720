"""Nothing lost, nothing silent: bad input, interrupted training, determinism (issue #5).

- A run killed with SIGKILL and resumed (``sirl train --checkpoint-every N --resume``) ends with the same
  ``episodes.csv`` and the same network parameters as an uninterrupted run with the same seed.
- Same seed, same numbers.
- Every documented bad input gives a ``ValueError`` naming the key or argument and the bad value, and on the
  command line exit code 2 with one line on stderr (no traceback); a failed run exits 1 with one line.
- Fuzzing the env (random configs, random and extreme actions): only the documented errors, metrics in range.

``pytest -m slow tests/test_reliability.py`` runs the bigger versions whose figures are in RELIABILITY.md.
"""

from __future__ import annotations

import filecmp
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sirl.cli import main
from sirl.common import checkpoint
from sirl.envs import METRIC_KEYS, NAMED_ROUTES
from sirl.envs.config import TRAFFIC, WEATHERS
from sirl.errors import InputError
from sirl.training import load
from tests.helpers import Crash, train

ROOT = Path(__file__).resolve().parents[1]
ENV = {"time_limit_s": 8.0}  # 80 steps per episode at most: several episodes per run
STEPS, EVERY = 400, 100  # env steps per run, checkpoint interval (learning starts at step 100)


def train_args(out, method: str, seed: int = 0, steps: int = STEPS, *extra: str) -> list[str]:
    """``sirl train`` arguments of a small run (light traffic, short episodes, 32x32 networks)."""
    return ["train", "--method", method, "--route", "route03", "--steps", str(steps), "--seed", str(seed),
            "--out", str(out), "--traffic", "light", "--env-config", json.dumps(ENV), "--net-arch", "32,32",
            "--no-progress", *(["--n-agents", "2"] if method == "sirl" else []), *extra]  # fmt: skip


def train_kwargs(method: str) -> dict:
    """The same run as :func:`train_args`, for :func:`sirl.training.train`."""
    kw = {"traffic": "light", "env_config": dict(ENV), "net_arch": [32, 32]}
    return {**kw, "n_agents": 2} if method == "sirl" else kw


def assert_same_run(a: Path, b: Path) -> None:
    """Byte-equal ``episodes.csv`` and exactly equal network parameters (every tensor of the policy)."""
    assert filecmp.cmp(a / "episodes.csv", b / "episodes.csv", shallow=False), "episodes.csv differ"
    sa, sb = load(a)[0].policy.state_dict(), load(b)[0].policy.state_dict()
    assert sa.keys() == sb.keys()
    for k in sa:
        assert torch.equal(sa[k], sb[k]), f"policy parameter {k} differs"


# -- kill and resume -------------------------------------------------------------------------------
def _max_step(out: Path) -> int:
    done = checkpoint.latest(out)
    return -1 if done is None else int(done.name.split("_")[1])


def kill_and_resume(out: Path, method: str, seed: int, delays_s: list, steps: int = STEPS) -> list[dict]:
    """``sirl train --checkpoint-every`` in a subprocess, SIGKILLed ``delays_s[i]`` seconds after it wrote a
    checkpoint newer than the one it started from (``None``: as soon as it is seen saving the next one), once
    per delay; then ``--resume`` to the end.

    Returns what each kill hit: the complete checkpoints, episodes.csv's rows, whether a save was under way.
    """
    args = [sys.executable, "-m", "sirl", *train_args(out, method, seed, steps, "--checkpoint-every", str(EVERY))]
    env = {**os.environ, "SIRL_TORCH_THREADS": "1"}
    hits = []
    for i, delay in enumerate(delays_s):
        run = args + (["--resume"] if i else [])
        start = _max_step(out)
        with (out.parent / f"{out.name}.{i}.log").open("w") as log:
            p = subprocess.Popen(run, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT, env=env)
            deadline = time.monotonic() + 120
            while _max_step(out) <= start or (delay is None and not any((out / "checkpoints").glob(".tmp-*"))):
                assert p.poll() is None, f"run {i} ended (rc {p.returncode}) before it could be killed"
                assert time.monotonic() < deadline, "no checkpoint after 120 s"
                time.sleep(0.005 if delay is not None else 0.0002)
            time.sleep(delay or 0.0)
            p.send_signal(signal.SIGKILL)
            assert p.wait() == -signal.SIGKILL, "the run finished before the kill: use a shorter delay"
        csv_rows = len((out / "episodes.csv").read_text().splitlines()) - 1 if (out / "episodes.csv").exists() else 0
        saving = any((out / "checkpoints").glob(".tmp-*"))
        hits.append({"checkpoints": [p.name for p in checkpoint.complete(out)], "rows": csv_rows, "saving": saving})
    done = subprocess.run([*args, "--resume"], cwd=ROOT, capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert not (out / "checkpoints").exists(), "checkpoints are removed once model.zip is written"
    return hits


@pytest.mark.parametrize("method", ["sirl", "sac"])
def test_killed_and_resumed_run_ends_where_an_uninterrupted_one_does(method, tmp_path):
    train(method, "route03", STEPS, 0, tmp_path / "ref", **train_kwargs(method))
    (hit,) = kill_and_resume(tmp_path / "run", method, 0, [0.1])
    assert hit["checkpoints"], "killed after a complete checkpoint"
    assert_same_run(tmp_path / "ref", tmp_path / "run")


class _NoRename:
    """``os`` for :mod:`sirl.common.checkpoint` whose rename fails: a run that dies while saving a checkpoint."""

    def __getattr__(self, name):
        return getattr(os, name)

    @staticmethod
    def replace(src, dst):
        raise OSError("killed while saving")


@pytest.mark.parametrize("method", ["kl", "residual"])
def test_resuming_twice_past_partial_checkpoints_ends_where_an_uninterrupted_run_does(method, tmp_path, monkeypatch):
    kw = train_kwargs(method)
    train(method, "route03", STEPS, 0, tmp_path / "ref", **kw)
    out = tmp_path / "run"
    with pytest.raises(RuntimeError, match="crash"):
        train(method, "route03", STEPS, 0, out, checkpoint_every=EVERY, callbacks=[Crash(150)], **kw)
    assert [p.name for p in checkpoint.complete(out)] == ["step_000000100"]
    (out / "checkpoints" / "step_000000900").mkdir()  # no COMPLETE: a partial checkpoint, ignored
    with monkeypatch.context() as m:  # resumed, then dies while saving the checkpoint of step 200
        m.setattr(checkpoint, "os", _NoRename())
        with pytest.raises(OSError, match="saving"):
            train(method, "route03", STEPS, 0, out, checkpoint_every=EVERY, resume=True, **kw)
    assert (out / "checkpoints" / ".tmp-200" / "COMPLETE").exists()  # fully written but never renamed: ignored
    assert checkpoint.latest(out).name == "step_000000100"
    with pytest.raises(RuntimeError, match="crash"):
        train(method, "route03", STEPS, 0, out, checkpoint_every=EVERY, resume=True, callbacks=[Crash(330)], **kw)
    assert [p.name for p in checkpoint.complete(out)] == ["step_000000200", "step_000000300"]  # the last 2 kept
    assert not (out / "checkpoints" / ".tmp-200").exists(), "the next save removes a partial one"
    train(method, "route03", STEPS, 0, out, checkpoint_every=EVERY, resume=True, **kw)
    assert_same_run(tmp_path / "ref", out)


@pytest.mark.slow
@pytest.mark.parametrize("trial", range(16))
def test_many_kill_points(trial, tmp_path):
    """16 runs (SIRL, SAC, KL-SAC, Residual), killed 1-2 times at different points, some while saving a
    checkpoint (``None``); ``-s`` prints the hits."""
    method = ["sirl", "sac", "kl", "residual"][trial % 4]
    delays = [[0.0], [0.25, 0.6], [0.9], [0.05, 0.45], [0.7], [0.15, 1.0], [None], [None, None]][trial % 8]
    seed, steps = trial, 600
    train(method, "route03", steps, seed, tmp_path / "ref", **train_kwargs(method))
    hits = kill_and_resume(tmp_path / "run", method, seed, delays, steps)
    assert_same_run(tmp_path / "ref", tmp_path / "run")
    print(f"kill-resume trial {trial} {method} seed {seed} delays {delays}: survived; hits {hits}")


# -- same seed, same numbers -----------------------------------------------------------------------
@pytest.mark.parametrize("method", ["sirl", "sac"])
def test_same_seed_same_episodes_and_parameters(method, tmp_path):
    for name, seed in (("a", 5), ("b", 5), ("c", 6)):
        train(method, "route03", 200, seed, tmp_path / name, **train_kwargs(method))
    assert_same_run(tmp_path / "a", tmp_path / "b")
    assert (tmp_path / "a" / "episodes.csv").read_bytes() != (tmp_path / "c" / "episodes.csv").read_bytes()


# -- bad input -------------------------------------------------------------------------------------
QUICK = ["--method", "sac", "--route", "route03", "--steps", "30", "--seed", "1", "--traffic", "none", "--out", "{dir}",
         "--env-config", '{"time_limit_s": 2}', "--net-arch", "16,16", "--no-progress"]  # fmt: skip


def quick(*changes: str, resume: bool = False) -> list[str]:
    """``train`` with :data:`QUICK` arguments, ``changes`` (option, value, ...) replacing or adding options."""
    args = list(QUICK)
    for opt, value in zip(changes[::2], changes[1::2], strict=True):
        if opt in args:
            args[args.index(opt) + 1] = value
        else:
            args += [opt, value]
    return ["train", *args, *(["--resume"] if resume else [])]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A finished quick run and one interrupted after its checkpoint of step 10 (copy them to change them)."""
    root = tmp_path_factory.mktemp("runs")
    assert main([*quick("--out", str(root / "done"))]) == 0
    kw = {"traffic": "none", "env_config": {"time_limit_s": 2}, "net_arch": [16, 16]}
    with pytest.raises(RuntimeError):
        train("sac", "route03", 30, 1, root / "crashed", checkpoint_every=10, callbacks=[Crash(25)], **kw)
    return root


def _copy(runs: Path, name: str, to: Path) -> Path:
    shutil.copytree(runs / name, to)
    return to


def _corrupt(path: Path, how: str) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2] if how == "truncate" else b"not what it should be")


SETUPS = {  # name -> how to make the run directory "{dir}" from the fixture runs
    "empty": lambda runs, to: to.mkdir(),
    "file": lambda runs, to: to.write_text("a file, not a directory"),
    "done": lambda runs, to: _copy(runs, "done", to),
    "no-checkpoint": lambda runs, to: (_copy(runs, "done", to) / "model.zip").unlink(),
    "bad-zip": lambda runs, to: _corrupt(_copy(runs, "done", to) / "model.zip", "garbage"),
    "half-zip": lambda runs, to: _corrupt(_copy(runs, "done", to) / "model.zip", "truncate"),
    "bad-run-json": lambda runs, to: _corrupt(_copy(runs, "done", to) / "run.json", "garbage"),
    "bad-state": lambda runs, to: _corrupt(checkpoint.latest(_copy(runs, "crashed", to)) / "env.pkl", "truncate"),
    "bad-ckpt-zip": lambda runs, to: _corrupt(checkpoint.latest(_copy(runs, "crashed", to)) / "model.zip", "garbage"),
}

# (setup, arguments with "{dir}" for the run directory, what the message must name)
BAD_CLI = [
    # env config
    (None, quick("--env-config", '{"fog": 1}'), ["fog", "allowed keys"]),
    (None, quick("--env-config", '{"weather": "snow"}'), ["weather", "snow", "clear"]),
    (None, quick("--env-config", '{"time_limit_s": -1}'), ["time_limit_s", "-1"]),
    (None, quick("--env-config", '{"pedestrians": -2}'), ["pedestrians", "-2"]),
    (None, quick("--env-config", '{"obstacles": 1.5}'), ["obstacles", "1.5"]),
    (None, quick("--env-config", '{"terminate_on_collision": "yes"}'), ["terminate_on_collision", "yes"]),
    (None, quick("--env-config", '{"policy_frequency": 3}'), ["simulation_frequency", "policy_frequency"]),
    (None, quick("--traffic", "jam"), ["--traffic", "jam", "dense"]),
    (None, ["drive", "--weather", "snow"], ["--weather", "snow", "fog"]),
    # --env-config itself
    (None, quick("--env-config", '{"time_limit_s": 2'), ["--env-config", "JSON"]),
    (None, quick("--env-config", "[1, 2]"), ["--env-config", "[1, 2]", "JSON object"]),
    (None, quick("--env-config", '{"traffic": "none"}'), ["--env-config", "traffic", "--traffic"]),
    # expert config
    (None, ["drive", "--interval-m", "-3"], ["--interval-m", "-3", "> 0"]),
    (None, ["drive", "--interval-m", "nan"], ["--interval-m", "nan"]),
    (None, ["drive", "--n-samples", "0"], ["--n-samples", "0", ">= 1"]),
    (None, ["drive", "--mode", "sometimes"], ["--mode", "sometimes", "hold"]),
    # agent config
    (None, quick("--sigma-psi", "0"), ["--sigma-psi", "0", "> 0"]),
    (None, quick("--sigma-prior", "-0.1"), ["--sigma-psi", "-0.1"]),
    (None, quick("--sigma-psi", "inf"), ["--sigma-psi", "inf"]),
    (None, quick("--method", "sirl", "--n-agents", "0"), ["--n-agents", "0", ">= 1"]),
    (None, quick("--steps", "0"), ["--steps", "0", ">= 1"]),
    (None, quick("--steps", "-5"), ["--steps", "-5"]),
    (None, quick("--steps", "1.5"), ["--steps", "1.5"]),
    (None, quick("--checkpoint-every", "0"), ["--checkpoint-every", "0", ">= 1"]),
    (None, quick("--net-arch", "0,64"), ["--net-arch", "0,64", ">= 1"]),
    (None, quick("--net-arch", "wide"), ["--net-arch", "wide"]),
    (None, quick("--seed", "-1"), ["--seed", "-1", ">= 0"]),
    # routes and methods
    (None, quick("--route", "route99"), ["--route", "route99", "route00"]),
    (None, quick("--route", "A1,ZZ9"), ["ZZ9", "A1"]),
    (None, quick("--method", "ppo"), ["--method", "ppo", "sirl"]),
    ("done", ["evaluate", "{dir}", "--route", "route99"], ["--route", "route99"]),
    ("done", ["evaluate", "{dir}", "--mode", "blended"], ["--mode", "blended", "fused"]),
    # run directories and checkpoints
    (None, ["evaluate", "/nonexistent/run"], ["/nonexistent/run", "model.zip"]),
    ("empty", ["evaluate", "{dir}"], ["{dir}", "run.json"]),
    ("bad-zip", ["evaluate", "{dir}"], ["{dir}", "model.zip", "zip-file"]),
    ("half-zip", ["evaluate", "{dir}"], ["{dir}", "model.zip"]),
    ("bad-run-json", ["evaluate", "{dir}"], ["{dir}", "run.json"]),
    ("file", quick("--out", "{dir}"), ["--out", "{dir}", "directory"]),
    ("bad-state", quick("--out", "{dir}", resume=True), ["checkpoint", "step_000000020", "unreadable"]),
    ("bad-ckpt-zip", quick("--out", "{dir}", resume=True), ["checkpoint", "step_000000020", "unreadable"]),
    # --resume that does not match the run in the directory
    ("done", quick("--out", "{dir}", "--seed", "2", resume=True), ["seed", "2", "1", "run.json"]),
    ("done", quick("--out", "{dir}", "--steps", "40", resume=True), ["steps", "40", "30"]),
    ("done", quick("--out", "{dir}", "--method", "kl", resume=True), ["method", "'kl'", "'sac'"]),
    ("done", quick("--out", "{dir}", "--env-config", '{"time_limit_s": 3}', resume=True), ["env.options"]),
    ("done", quick("--out", "{dir}", "--net-arch", "8,8", resume=True), ["net_arch", "[8, 8]", "[16, 16]"]),
    ("done", quick("--out", "{dir}", "--traffic", "light", resume=True), ["traffic", "light", "none"]),
    ("bad-run-json", quick("--out", "{dir}", resume=True), ["run.json", "unreadable"]),
    ("no-checkpoint", quick("--out", "{dir}", resume=True), ["episodes.csv", "checkpoint", "--resume"]),
]


@pytest.mark.parametrize(("setup", "args", "names"), BAD_CLI, ids=[f"{s or ''}:{n[0]}" for s, _, n in BAD_CLI])
def test_bad_input_exits_2_with_one_line_naming_it(setup, args, names, runs, tmp_path, capsys):
    run_dir = tmp_path / "dir"
    if setup:
        SETUPS[setup](runs, run_dir)
    args = [a.replace("{dir}", str(run_dir)) for a in args]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    for name in names:
        assert name.replace("{dir}", str(run_dir)) in err, f"{name!r} not in {err!r}"


def test_resume_of_finished_empty_and_interrupted_runs(runs, tmp_path, capsys):
    done = _copy(runs, "done", tmp_path / "done")
    before = (done / "model.zip").read_bytes()
    assert main(quick("--out", str(done), resume=True)) == 0
    assert "already complete" in capsys.readouterr().out
    assert (done / "model.zip").read_bytes() == before, "a finished run is not trained again"
    assert main(quick("--out", str(tmp_path / "new"), resume=True)) == 0  # nothing to resume: from scratch
    assert "starting from scratch" in capsys.readouterr().err
    crashed = _copy(runs, "crashed", tmp_path / "crashed")
    assert main(quick("--out", str(crashed), resume=True)) == 0
    assert_same_run(done, crashed)


def test_a_failed_run_exits_1_with_one_line(monkeypatch, tmp_path, capsys):
    import sirl.training

    def broken(*args, **kwargs):
        raise RuntimeError("the disk went away")

    monkeypatch.setattr(sirl.training, "train", broken)
    assert main(quick("--out", str(tmp_path / "run"))) == 1
    err = capsys.readouterr().err.strip()
    assert err == "sirl: run failed: RuntimeError: the disk went away"
    monkeypatch.setenv("SIRL_DEBUG", "1")
    with pytest.raises(RuntimeError, match="disk"):
        main(quick("--out", str(tmp_path / "run")))


def _town(**config):
    import sirl  # noqa: F401

    return gym.make("sirl/Town-v0", config=config)


def _sparse(**kw):
    from sirl.experts import SparseExpert

    return SparseExpert(_town(traffic="none"), **kw)


def _agent(name, **kw):
    from sirl.agents import SIRL
    from sirl.agents.kl import KLSAC
    from sirl.training import make_env

    return {"sirl": SIRL, "kl": KLSAC}[name]("MlpPolicy", make_env("route03", "none"), **kw)


def _train(tmp, **kw):
    return train(**{"method": "sac", "route": "route03", "steps": 10, "seed": 0, "out": tmp / "run", **kw})


def _step(action):
    env = _town(traffic="none")
    env.reset(seed=0)
    env.step(action)


# (call, what the message must name): each raises ValueError before doing any work
BAD_API = [
    (lambda tmp: _town(fog=1), ["fog", "allowed keys"]),
    (lambda tmp: _town(traffic="jam"), ["traffic", "'jam'", "dense"]),
    (lambda tmp: _town(weather="snow"), ["weather", "'snow'"]),
    (lambda tmp: _town(route="route99"), ["route", "'route99'"]),
    (lambda tmp: _town(route=["A1"]), ["route", "['A1']"]),
    (lambda tmp: _town(pedestrians=-1), ["pedestrians", "-1"]),
    (lambda tmp: _town(red_light_runners="some"), ["red_light_runners", "'some'"]),
    (lambda tmp: _town(terminate_on_collision=1), ["terminate_on_collision", "1"]),
    (lambda tmp: _town(time_limit_s=0), ["time_limit_s", "0"]),
    (lambda tmp: _town(time_limit_s=math.nan), ["time_limit_s", "nan"]),
    (lambda tmp: _step([math.nan, 0.5]), ["action", "finite", "nan"]),
    (lambda tmp: _step([0.0, math.inf]), ["action", "finite", "inf"]),
    (lambda tmp: _step([0.0, 0.5, 1.0]), ["action", "shape"]),
    (lambda tmp: _sparse(interval_m=0), ["interval_m", "0"]),
    (lambda tmp: _sparse(interval_m=-5.0), ["interval_m", "-5.0"]),
    (lambda tmp: _sparse(interval_m=math.nan), ["interval_m", "nan"]),
    (lambda tmp: _sparse(interval_m=True), ["interval_m", "True"]),
    (lambda tmp: _sparse(n_samples=0), ["n_samples", "0"]),
    (lambda tmp: _sparse(n_samples=2.5), ["n_samples", "2.5"]),
    (lambda tmp: _sparse(n_samples=True), ["n_samples", "True"]),
    (lambda tmp: _sparse(mode="sometimes"), ["mode", "'sometimes'", "hold"]),
    (lambda tmp: _sparse(sigma=0.0), ["sigma", "0.0"]),
    (lambda tmp: _agent("sirl", sigma_psi=0.0), ["sigma_psi", "0.0"]),
    (lambda tmp: _agent("sirl", sigma_psi=-1.0), ["sigma_psi", "-1.0"]),
    (lambda tmp: _agent("sirl", sigma_psi=math.nan), ["sigma_psi", "nan"]),
    (lambda tmp: _agent("sirl", sigma_psi="0.1"), ["sigma_psi", "'0.1'"]),
    (lambda tmp: _agent("sirl", n_agents=0), ["n_agents", "0"]),
    (lambda tmp: _agent("sirl", n_agents=2.5), ["n_agents", "2.5"]),
    (lambda tmp: _agent("sirl", n_agents=True), ["n_agents", "True"]),
    (lambda tmp: _agent("kl", sigma_psi=0.0), ["sigma_psi", "0.0"]),
    (lambda tmp: _agent("kl", sigma_psi=math.inf), ["sigma_psi", "inf"]),
    (lambda tmp: _agent("kl", target_kl=0.0), ["target_kl", "0.0"]),
    (lambda tmp: _agent("kl", ent_coef=-1.0), ["ent_coef", "-1.0"]),
    (lambda tmp: _train(tmp, method="ppo"), ["method", "'ppo'", "sirl"]),
    (lambda tmp: _train(tmp, steps=0), ["steps", "0"]),
    (lambda tmp: _train(tmp, steps=-5), ["steps", "-5"]),
    (lambda tmp: _train(tmp, steps=2.5), ["steps", "2.5"]),
    (lambda tmp: _train(tmp, steps=True), ["steps", "True"]),
    (lambda tmp: _train(tmp, checkpoint_every=0), ["checkpoint_every", "0"]),
    (lambda tmp: _train(tmp, checkpoint_every=1.5), ["checkpoint_every", "1.5"]),
    (lambda tmp: load("/nonexistent/run"), ["/nonexistent/run"]),
]


@pytest.mark.parametrize(("call", "names"), BAD_API, ids=[" ".join(n[:2]) for _, n in BAD_API])
def test_bad_values_raise_value_error_naming_them(call, names, tmp_path):
    with pytest.raises(ValueError) as e:
        call(tmp_path)
    for name in names:
        assert name in str(e.value), f"{name!r} not in {str(e.value)!r}"


# -- fuzzing the env -------------------------------------------------------------------------------
configs = st.fixed_dictionaries(
    {
        "route": st.sampled_from([*NAMED_ROUTES, "random"]),
        "traffic": st.sampled_from(list(TRAFFIC)),
        "weather": st.sampled_from([*WEATHERS, "random"]),
        "pedestrians": st.one_of(st.booleans(), st.integers(0, 4)),
        "obstacles": st.one_of(st.booleans(), st.integers(0, 4)),
        "red_light_runners": st.one_of(st.booleans(), st.integers(0, 4)),
        "terminate_on_collision": st.booleans(),
        "policy_frequency": st.sampled_from([5, 10]),
    }
)
ACTION_KINDS = ("uniform", "bounds", "beyond", "zero", "nonfinite")
COUNTS = {"examples": 0, "episodes": 0, "steps": 0, "rejected": 0}


def _actions(rng: np.random.Generator, kind: str, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """One action of ``kind``: within the bounds, on them, far beyond them, zero, or NaN/inf (30 %)."""
    if kind == "uniform":
        return rng.uniform(low, high)
    if kind == "bounds":
        return np.where(rng.random(2) < 0.5, low, high)
    if kind == "beyond":
        return rng.choice([-1e9, -5.0, 5.0, 1e9], size=2)
    if kind == "zero":
        return np.zeros(2)
    a = rng.uniform(low, high)
    if rng.random() < 0.3:
        a[rng.integers(2)] = rng.choice([np.nan, np.inf, -np.inf])
    return a


def check_metrics(m: dict, steps: int) -> None:
    """Every documented metric present and in range."""
    assert set(METRIC_KEYS) <= set(m)
    for k in ("route_completion", "outside_route_lanes", "driving_score"):
        assert 0.0 <= m[k] <= 100.0, (k, m[k])
    for k in ("collisions", "collisions_vehicle", "collisions_pedestrian", "collisions_static", "red_lights"):
        assert isinstance(m[k], int | np.integer) and m[k] >= 0, (k, m[k])
    assert m["collisions"] == m["collisions_vehicle"] + m["collisions_pedestrian"] + m["collisions_static"]
    assert m["distance_m"] >= 0.0 and math.isfinite(m["distance_m"]) and math.isfinite(m["total_reward"])
    assert m["steps"] == steps


def fuzz_episodes(config: dict, seed: int, kind: str, time_limit_s: float, episodes: int, expert: dict) -> None:
    """``episodes`` episodes of the town with the sparse expert's prior (``expert``: its arguments), driven by
    ``kind`` actions."""
    from sirl.training import make_env

    env = make_env(seed=seed, time_limit_s=time_limit_s, **expert, **config)
    low, high = env.action_space.low, env.action_space.high
    rng = np.random.default_rng(seed)
    COUNTS["examples"] += 1
    for ep in range(episodes):
        obs, info = env.reset(seed=seed + ep)
        steps, done = 0, False
        while not done:
            a = _actions(rng, kind, low, high)
            if not np.all(np.isfinite(a)):
                with pytest.raises(ValueError, match="action: must be finite"):
                    env.step(a)
                COUNTS["rejected"] += 1
                continue  # the rejected action changed nothing: the episode goes on
            obs, reward, term, trunc, info = env.step(a)
            steps += 1
            done = term or trunc
            assert env.observation_space.contains(obs) and math.isfinite(reward)
            prior = info["prior"]
            assert np.all(np.isfinite(prior["mean"])) and np.all(prior["std"] >= 0)
            assert np.all(prior["mean"] >= low - 1e-6) and np.all(prior["mean"] <= high + 1e-6)
            check_metrics(info["metrics"], steps)
        COUNTS["episodes"] += 1
        COUNTS["steps"] += steps
    env.close()


def _fuzz_test(max_examples: int, max_time_s: float, episodes: int, derandomize: bool):
    @settings(max_examples=max_examples, deadline=None, derandomize=derandomize, database=None,
              suppress_health_check=[HealthCheck.too_slow])  # fmt: skip
    @given(
        config=configs,
        seed=st.integers(0, 2**20),
        kind=st.sampled_from(ACTION_KINDS),
        time_limit_s=st.floats(0.5, max_time_s),
        expert=st.fixed_dictionaries(
            {"n_samples": st.integers(1, 3), "mode": st.sampled_from(["hold", "gap"]), "interval_m": st.floats(0.5, 20)}
        ),
    )
    def run(config, seed, kind, time_limit_s, expert):
        fuzz_episodes(config, seed, kind, time_limit_s, episodes, expert)

    return run


def test_fuzz_env_only_documented_errors_and_metrics_in_range():
    _fuzz_test(max_examples=100, max_time_s=4.0, episodes=2, derandomize=True)()
    print(f"fuzz: {COUNTS}")


@pytest.mark.slow
def test_fuzz_env_many_episodes():
    """The bigger fuzz run of RELIABILITY.md (``-s`` prints the counts)."""
    before = dict(COUNTS)
    _fuzz_test(max_examples=500, max_time_s=20.0, episodes=3, derandomize=False)()
    print(f"fuzz (slow): { {k: COUNTS[k] - before[k] for k in COUNTS} }")


# -- bad input where a value enters beyond the command line: the grids' entry point, the env's step --------------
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


@pytest.mark.parametrize(
    "action",
    [np.array([0.1 + 1j, 0.2]), np.array([True, False]), np.zeros((2, 1)), "go", [0.1], [[0.1, 0.2]]],
    ids=["complex", "bool", "(2, 1)", "text", "one number", "(1, 2)"],
)
def test_the_env_refuses_an_action_that_is_not_two_real_numbers(action):
    env = gym.make("sirl/Town-v0", config={"route": "route00", "traffic": "none"})
    env.reset(seed=0)
    with pytest.raises(InputError, match=r"action: bad value .*allowed: 2 real numbers, shape \(2,\)"):
        env.unwrapped.step(action)
    obs, *_ = env.unwrapped.step(np.array([0.0, 0.5], dtype=np.float32))  # float32, as a policy gives it
    assert obs.shape == env.observation_space.shape
    env.close()
