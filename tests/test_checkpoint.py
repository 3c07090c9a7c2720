"""Checkpoints and resuming (``sirl train --checkpoint-every N --resume``, :mod:`sirl.common.checkpoint`).

- A run killed with SIGKILL (or interrupted in-process, once while it saves a checkpoint) and resumed ends with the
  same ``episodes.csv`` and the same network parameters as an uninterrupted run with the same seed; partial
  checkpoints are ignored, the last two complete ones kept.
- A checkpoint's files carry their SHA-256 sums: one changed is refused naming it (exit 2).
- ``--resume`` of a finished run, of an empty directory and of an interrupted run; of a run with the default value
  of a flag given.

``pytest -m slow tests/test_checkpoint.py`` runs the bigger kill-and-resume trials whose figures are in RELIABILITY.md.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sirl.cli import main
from sirl.common import checkpoint
from tests.helpers import (
    STEPS,
    Crash,
    assert_same_run,
    copy_run,
    one_line,
    quick_args,
    quick_run,
    train,
    train_args,
    train_kwargs,
)

ROOT = Path(__file__).resolve().parents[1]
EVERY = 100  # checkpoint interval of the kill-and-resume runs (learning starts at step 100)


# -- killed or interrupted, resumed ------------------------------------------------------------------------------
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


# -- resume of finished, empty and interrupted runs -----------------------------------------------------------------
def test_resume_of_finished_empty_and_interrupted_runs(runs, tmp_path, capsys):
    done = copy_run(runs, "sac", tmp_path / "done")
    before = (done / "model.zip").read_bytes()
    assert main(quick_args("--out", str(done), resume=True)) == 0
    assert "already complete" in capsys.readouterr().out
    assert (done / "model.zip").read_bytes() == before, "a finished run is not trained again"
    assert main(quick_args("--out", str(tmp_path / "new"), resume=True)) == 0  # nothing to resume: from scratch
    assert "starting from scratch" in capsys.readouterr().err
    crashed = copy_run(runs, "crashed", tmp_path / "crashed")
    assert main(quick_args("--out", str(crashed), resume=True)) == 0
    assert_same_run(done, crashed)


def test_resume_with_the_default_sigma_prior_given_is_the_same_run(runs, tmp_path, capsys):
    run = copy_run(runs, "sirl", tmp_path / "sirl")
    assert main(quick_run(run, "sirl", "--n-agents", "2", "--sigma-prior", "0.01", "--resume")) == 0
    assert "already complete" in capsys.readouterr().out
    assert main(quick_run(run, "sirl", "--n-agents", "2", "--sigma-prior", "0.02", "--resume")) == 2
    err = one_line(capsys)
    assert "sigma_psi" in err and "0.02" in err and "0.01" in err, err


# -- checksums --------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["env.pkl", "state.npz", "model.zip"])
def test_four_overwritten_bytes_in_a_checkpoint_are_refused_naming_the_file(name, runs, tmp_path, capsys):
    run = copy_run(runs, "crashed", tmp_path / "crashed")
    path = checkpoint.latest(run) / name
    data = bytearray(path.read_bytes())
    mid = len(data) // 2
    data[mid : mid + 4] = bytes(255 - b for b in data[mid : mid + 4])
    path.write_bytes(bytes(data))
    assert main(quick_run(run, "sac", "--checkpoint-every", "10", "--resume")) == 2
    err = one_line(capsys)
    assert name in err and "sha256" in err and "step_000000020" in err, err
    assert not (run / "model.zip").exists()


def test_checkpoints_carry_their_sums_and_a_clean_one_resumes(runs, tmp_path):
    run = copy_run(runs, "crashed", tmp_path / "crashed")
    sums = (checkpoint.latest(run) / "SHA256SUMS").read_text()
    assert all(name in sums for name in checkpoint.FILES), sums
    assert main(quick_run(run, "sac", "--checkpoint-every", "10", "--resume")) == 0
    assert (run / "model.zip").exists()
