"""The trust boundary: opening a run directory never unpickles what it holds (RELIABILITY.md, "Trust boundary").

Each crafted file below holds a pickle whose loading would create a marker file (``exec`` of one ``open``): a
``model.zip`` with it in a pickled entry of its ``data`` (read by ``sirl evaluate``, ``sirl render --run``,
``sirl export`` and ``sirl.training.load``), and a checkpoint with it in one of its files and its
``SHA256SUMS`` recomputed (read by ``sirl train --resume``). None may create the marker.
"""

from __future__ import annotations

import base64
import hashlib
import io
import json
import pickle
import shutil
import zipfile
from pathlib import Path

import cloudpickle
import numpy as np
import pytest
import torch

from sirl.cli import main
from sirl.common import checkpoint
from sirl.training import load
from tests.helpers import Crash, train

QUICK = ["--method", "sac", "--route", "route03", "--steps", "30", "--seed", "1", "--traffic", "none",
         "--env-config", '{"time_limit_s": 2}', "--net-arch", "16,16", "--no-progress"]  # fmt: skip
KW = {"traffic": "none", "env_config": {"time_limit_s": 2}, "net_arch": [16, 16]}


class Payload:
    """Unpickling this runs ``exec``, which creates the file ``marker``."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return exec, (f"open({str(self.marker)!r}, 'w').write('ran')",)


def one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) <= 1 and "Traceback" not in err, err
    return err


def rewrite_zip(path: Path, change) -> None:
    """``path`` rewritten with ``change(name, bytes) -> bytes`` applied to each entry."""
    with zipfile.ZipFile(path) as z:
        entries = [(i.filename, z.read(i.filename)) for i in z.infolist()]
    with zipfile.ZipFile(path, "w") as z:
        for name, data in entries:
            z.writestr(name, change(name, data))


def plant_in_data(path: Path, key: str, marker: Path) -> None:
    """The pickled entry ``key`` of the zip's ``data`` (added if absent) set to the payload."""

    def change(name, data):
        if name != "data":
            return data
        d = json.loads(data)
        blob = base64.b64encode(cloudpickle.dumps(Payload(marker))).decode()
        d[key] = {":type:": "<class 'function'>", ":serialized:": blob}
        return json.dumps(d).encode()

    rewrite_zip(path, change)


# -- model.zip ----------------------------------------------------------------------------------------
# fmt: off
COMMANDS = {  # what reads a run's model.zip: name -> (the run directory, a scratch directory) -> exit status
    "evaluate": lambda run, tmp: main(["evaluate", str(run), "--json"]),
    "render": lambda run, tmp: main(["render", "--run", str(run), "--route", "route03", "--traffic", "none",
                                     "--seconds", "1", "--size", "64", "--out", str(tmp / "r.gif")]),
    "export": lambda run, tmp: main(["export", str(run), "--out", str(tmp / "exported")]),
    "load": lambda run, tmp: load(run) and 0,
}
# fmt: on


@pytest.mark.parametrize("key", ["lr_schedule", "observation_space"])
@pytest.mark.parametrize("command", list(COMMANDS))
def test_a_pickle_in_model_zip_is_never_loaded(key, command, runs, tmp_path, capsys):
    """The entry is rebuilt from run.json instead: the command succeeds, as with the clean zip, and the payload
    never runs."""
    run, marker = tmp_path / "run", tmp_path / "MARKER"
    shutil.copytree(runs / "sac", run)
    plant_in_data(run / "model.zip", key, marker)
    assert COMMANDS[command](run, tmp_path) == 0
    assert not marker.exists(), f"the pickled {key} of model.zip ran ({command})"
    if command == "evaluate":  # the same rows as the clean run
        crafted = capsys.readouterr().out
        assert main(["evaluate", str(runs / "sac"), "--json"]) == 0
        assert capsys.readouterr().out == crafted


@pytest.mark.parametrize("command", ["evaluate", "load"])
def test_a_pickled_entry_that_cannot_be_rebuilt_is_refused_naming_it(command, runs, tmp_path, capsys):
    run, marker = tmp_path / "run", tmp_path / "MARKER"
    shutil.copytree(runs / "sac", run)
    plant_in_data(run / "model.zip", "surprise", marker)
    if command == "load":
        with pytest.raises(ValueError, match="'surprise'"):
            load(run)
    else:
        assert main(["evaluate", str(run)]) == 2
        err = one_line(capsys)
        assert "'surprise'" in err and "model.zip" in err, err
    assert not marker.exists()


def test_a_pickle_among_the_tensors_of_model_zip_is_refused(runs, tmp_path, capsys):
    """SB3 reads the zip's ``.pth`` files with ``torch.load(weights_only=True)``: a payload there is refused."""
    run, marker = tmp_path / "run", tmp_path / "MARKER"
    shutil.copytree(runs / "sac", run)
    buf = io.BytesIO()
    torch.save({"x": Payload(marker)}, buf)
    rewrite_zip(run / "model.zip", lambda name, data: buf.getvalue() if name == "pytorch_variables.pth" else data)
    assert main(["evaluate", str(run)]) == 2
    assert "model.zip" in one_line(capsys)
    assert not marker.exists()


def test_a_model_read_without_its_pickles_acts_as_sb3s_own_load(runs):
    from stable_baselines3 import SAC

    ours, _ = load(runs / "sac")
    theirs = SAC.load(runs / "sac" / "model.zip", device="cpu")
    obs = np.random.default_rng(0).uniform(-1, 1, (20, *ours.observation_space.shape)).astype(np.float32)
    assert np.array_equal(ours.predict(obs, deterministic=True)[0], theirs.predict(obs, deterministic=True)[0])
    assert ours.observation_space == theirs.observation_space and ours.action_space == theirs.action_space


# -- checkpoints --------------------------------------------------------------------------------------
def resum(folder: Path) -> None:
    """``SHA256SUMS`` recomputed for the files it lists, as a forger would."""
    sums = folder / "SHA256SUMS"
    names = [line.partition("  ")[2] for line in sums.read_text().splitlines()]
    sums.write_text("".join(f"{hashlib.sha256((folder / n).read_bytes()).hexdigest()}  {n}\n" for n in names))


def plant_in_checkpoint(folder: Path, kind: str, marker: Path) -> list[str]:
    """The payload put into the checkpoint's files of ``kind``; returns their names."""
    names = [line.partition("  ")[2] for line in (folder / "SHA256SUMS").read_text().splitlines()]
    if kind == "pickle":  # a file of the checkpoint that is (or was) a pickle
        hit = [n for n in names if n.endswith(".pkl")]
        for n in hit:
            (folder / n).write_bytes(pickle.dumps(Payload(marker)))
    elif kind == "npz":  # its arrays: an object array pickles its items
        hit = [n for n in names if n.endswith(".npz")]
        for n in hit:
            np.savez(folder / n, a0=np.array([Payload(marker), 1], dtype=object), allow_pickle=True)
    else:  # model.zip: a pickled entry SB3 knows, or one it does not
        hit = ["model.zip"]
        plant_in_data(folder / "model.zip", "lr_schedule" if kind == "zip-known" else "surprise", marker)
    assert hit, f"no {kind} file in {names}"
    resum(folder)
    return hit


@pytest.mark.parametrize("kind", ["pickle", "npz", "zip-known", "zip-unknown"])
def test_a_crafted_checkpoint_never_runs_its_payload(kind, runs, tmp_path, capsys):
    run, marker = tmp_path / "run", tmp_path / "MARKER"
    shutil.copytree(runs / "crashed", run)
    hit = plant_in_checkpoint(checkpoint.latest(run), kind, marker)
    rc = main(["train", *QUICK, "--out", str(run), "--checkpoint-every", "10", "--resume"])
    assert not marker.exists(), f"the checkpoint's {hit} ran its payload"
    if kind == "zip-known":  # rebuilt from the configuration: the run resumes as usual
        assert rc == 0 and (run / "model.zip").exists()
    else:
        assert rc == 2
        err = one_line(capsys)
        assert "step_000000020" in err and any(h in err for h in hit), err


def test_a_refused_global_is_named(runs, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(runs / "crashed", run)
    plant_in_checkpoint(checkpoint.latest(run), "pickle", tmp_path / "MARKER")
    assert main(["train", *QUICK, "--out", str(run), "--checkpoint-every", "10", "--resume"]) == 2
    err = one_line(capsys)
    assert "env.pkl" in err and "builtins.exec" in err, err


def test_a_checkpoint_of_an_older_version_is_refused(runs, tmp_path, capsys):
    """A ``state.pkl`` (the pickled state of older checkpoints) is never read, even with valid sums."""
    run, marker = tmp_path / "run", tmp_path / "MARKER"
    shutil.copytree(runs / "crashed", run)
    folder = checkpoint.latest(run)
    (folder / "state.pkl").write_bytes(pickle.dumps(Payload(marker)))
    with (folder / "SHA256SUMS").open("a") as f:
        f.write("0" * 64 + "  state.pkl\n")
    resum(folder)
    assert main(["train", *QUICK, "--out", str(run), "--checkpoint-every", "10", "--resume"]) == 2
    err = one_line(capsys)
    assert "state.pkl" in err and "older" in err and "without --resume" in err, err
    assert not marker.exists()


SUMS_DAMAGE = {  # how SHA256SUMS is made partial -> what the message names
    "empty": (lambda lines, folder: [], "model.zip"),
    "partial": (lambda lines, folder: lines[:1], "does not list"),
    "extra-file": (lambda lines, folder: (folder / "notes.txt").write_text("x") and lines, "notes.txt"),
    "foreign-entry": (lambda lines, folder: [*lines, f"{'0' * 64}  ../run.json"], "../run.json"),
}


@pytest.mark.parametrize("damage", list(SUMS_DAMAGE))
def test_a_partial_sums_file_is_a_corrupt_checkpoint(damage, runs, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(runs / "crashed", run)
    folder = checkpoint.latest(run)
    sums = folder / "SHA256SUMS"
    change, named = SUMS_DAMAGE[damage]
    sums.write_text("".join(f"{line}\n" for line in change(sums.read_text().splitlines(), folder)))
    assert main(["train", *QUICK, "--out", str(run), "--checkpoint-every", "10", "--resume"]) == 2
    err = one_line(capsys)
    assert "step_000000020" in err and "SHA256SUMS" in err and named in err, err


# -- the env's allowlist ------------------------------------------------------------------------------
def test_every_wrapper_of_a_training_env_is_on_the_allowlist(tmp_path):
    """A training env with every option that adds a wrapper, mid-episode, in SB3's vectorised wrapper, is
    written and read back (``dump_env`` refuses what ``load_env`` would)."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sirl.common import safestate
    from sirl.training import make_env
    from sirl.wrappers import ResidualActionWrapper

    env = make_env("route03", "light", 0, record_to=tmp_path / "first.csv", training_reward="infraction",
                   lane_reward=0.1, pose_features=True, flagged_interval_m=2.0, flagged_keys=["swerve"])  # fmt: skip
    vec = DummyVecEnv([lambda: Monitor(ResidualActionWrapper(env))])
    vec.reset()
    for _ in range(5):
        vec.step(np.zeros((1, 2), dtype=np.float32))
    safestate.dump_env(vec, tmp_path / "env.pkl")
    back = safestate.load_env(tmp_path / "env.pkl")
    assert np.array_equal(back.envs[0].unwrapped.ego, vec.envs[0].unwrapped.ego)


@pytest.mark.parametrize(
    ("blob", "named"),
    [
        (pickle.dumps(Payload(Path("/nonexistent/x"))), "builtins.exec"),
        (b"cos\nsystem\n(S'true'\ntR.", "os.system"),
        (pickle.dumps(getattr), "builtins.getattr"),
        (pickle.dumps(shutil.rmtree), "shutil.rmtree"),
        (pickle.dumps(checkpoint.save), "sirl.common.checkpoint.save"),
    ],
)
def test_the_env_unpickler_refuses_code_naming_it(blob, named, tmp_path):
    from sirl.common import safestate

    (tmp_path / "env.pkl").write_bytes(blob)
    with pytest.raises(pickle.UnpicklingError, match=named.replace(".", r"\.")):
        safestate.load_env(tmp_path / "env.pkl")


@pytest.mark.parametrize("via", ["reduce", "generator_ctor"])
def test_the_env_unpickler_calls_no_class_of_the_env(via, tmp_path):
    """A class on the allowlist is made by ``__new__`` alone: a pickle calling it (``Monitor(env, filename)``
    would create a file), directly or through numpy's generator reconstructor, is refused."""
    import importlib

    from stable_baselines3.common.monitor import Monitor

    from sirl.common import safestate

    ctor = getattr(importlib.import_module("numpy.random._pickle"), "__generator_ctor")

    class Call:
        def __reduce__(self):
            return (Monitor, (None, str(tmp_path / "made"))) if via == "reduce" else (ctor, ("x", Monitor))

    (tmp_path / "env.pkl").write_bytes(pickle.dumps(Call()))
    with pytest.raises(pickle.UnpicklingError, match="Monitor"):
        safestate.load_env(tmp_path / "env.pkl")
    assert not list(tmp_path.glob("made*"))


@pytest.mark.parametrize("record", [True, False])
def test_a_restored_env_writes_only_the_runs_own_files(record, tmp_path):
    """A checkpoint's ``env.pkl`` is data: its first-episode recorder, pointed at another file with rows ready to be
    written, writes the run's own ``first_episode_actions.csv`` when the resumed run records one, and nothing when
    it does not; the file it named is never touched."""
    from sirl.common import safestate
    from sirl.wrappers import FirstEpisodeRecorder

    run, victim = tmp_path / "run", tmp_path / "victim.sh"
    victim.write_text("precious\n")
    with pytest.raises(RuntimeError):  # the first episode (20 steps) is still running at the step-10 checkpoint
        train("sac", "route03", 30, 1, run, checkpoint_every=10, callbacks=[Crash(15)], record_first_episode=True,
              **KW)  # fmt: skip
    folder = checkpoint.latest(run)
    vec = safestate.load_env(folder / "env.pkl")
    recorders = [e for e in _wrappers(vec.envs[0]) if isinstance(e, FirstEpisodeRecorder)]
    assert len(recorders) == 1
    recorders[0].path, recorders[0].done = victim, False
    recorders[0].rows = [{"echo PWNED #": 1}]
    safestate.dump_env(vec, folder / "env.pkl")
    resum(folder)
    train("sac", "route03", 30, 1, run, checkpoint_every=10, resume=True, record_first_episode=record, **KW)
    assert victim.read_text() == "precious\n", "the checkpoint's path was written"
    assert (run / "first_episode_actions.csv").exists() == record


def _wrappers(env):
    while env is not None:
        yield env
        env = getattr(env, "env", None)


def test_the_method_class_load_of_a_runs_model_zip_reads_it_as_the_run(tmp_path):
    """``SIRL.load("DIR/model.zip")``, stable-baselines3's habit, on a run directory's zip: read as the run (its
    pickled entries rebuilt from run.json), so a payload there never runs; a zip with no run.json beside it is
    stable-baselines3's own load, the user's own file."""
    from sirl.agents import SIRL

    run, marker = tmp_path / "run", tmp_path / "MARKER"
    train("sirl", "route03", 30, 1, run, **KW)
    plant_in_data(run / "model.zip", "lr_schedule", marker)
    model = SIRL.load(run / "model.zip")
    assert not marker.exists() and isinstance(model, SIRL)
