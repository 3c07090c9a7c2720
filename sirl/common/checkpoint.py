"""Checkpoints of a training run: a resumed run ends exactly where an uninterrupted one with the same seed would.

A checkpoint is taken every ``every`` env steps, between two iterations of stable-baselines3's learning loop
(after the gradient steps of step ``n``, before the action of step ``n + 1``), into
``DIR/checkpoints/step_<n:09d>/``, and carries no code (:data:`FILES`):

- ``model.zip``: the model's own ``save`` (networks, optimisers, entropy coefficients, ``num_timesteps``,
  ``_n_updates``, the episode counters, SIRL's per-episode fusion stats, ...), read without its pickles
  (:mod:`sirl.common.safezip`): what the configuration determines (spaces, policy class, schedule) is rebuilt
  from the model the resumed run makes afresh, the run's progress (``_last_obs``, the episode-info deques, ...)
  comes from ``state.json``;
- ``state.json`` and ``state.npz`` (:func:`sirl.common.safestate.dump`: JSON, and arrays read with
  ``allow_pickle=False``): what ``save`` leaves out or pickles: the replay buffer (its filled part only;
  KL-SAC's prior columns included), the agent's current prior (``_last_prior``), the random states (python,
  numpy, torch, the action space's), the episode log's rows so far and the progress entries of ``model.zip``;
- ``env.pkl``: the whole vectorised env as it is mid-episode (the town, the prior wrapper, the sparse expert and
  its own random stream, SB3's ``Monitor``), read by an allowlist unpickler that calls no code
  (:func:`sirl.common.safestate.load_env`);
- ``SHA256SUMS``, listing exactly these four files (:mod:`sirl.common.checksums`), and ``COMPLETE``, written last.

A checkpoint is built in ``DIR/checkpoints/.tmp-<n>/`` and renamed into place, so a run killed at any moment
leaves complete checkpoints and at most one ``.tmp-`` directory, which :func:`latest` ignores and the next
save removes. The last :data:`KEEP` complete checkpoints are kept. A checkpoint of older versions (a
``state.pkl``, a pickle that could run code) is refused, not read.

Resuming (:func:`restore`) loads the model without resetting the env (``_last_obs`` is kept), puts the saved env
back, then the random states (``load`` reseeds everything, so they go last); the run goes on with
``learn(steps - num_timesteps, reset_num_timesteps=False)``.
"""

from __future__ import annotations

import json
import os
import random
import shutil
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sirl.common import checksums, safestate, safezip
from sirl.common.interrupts import deferring
from sirl.errors import InputError

KEEP = 2  # complete checkpoints kept per run
EXTRA_ATTRS = ("_last_prior",)  # agent attributes that model.save leaves out but a resumed run needs
FILES = ("model.zip", "state.json", "state.npz", "env.pkl")  # a checkpoint's files, all in its SHA256SUMS
LEGACY = "state.pkl"  # the pickled state of checkpoints before FILES: refused
BUFFER_REBUILT = ("observation_space", "action_space", "device")  # the replay buffer's, from the resumed model
_PREFIX, _TMP = "step_", ".tmp-"


def checkpoint_dir(out: str | Path) -> Path:
    """Where the checkpoints of the run in ``out`` live; an :class:`InputError` when that name is a link (its
    target would receive the checkpoints and never be cleared)."""
    path = Path(out) / "checkpoints"
    if path.is_symlink():
        raise InputError(f"{str(path)!r} is a link; allowed: a directory of the run's own (or nothing); remove it")
    return path


def _step_of(path: Path) -> int | None:
    try:
        return int(path.name[len(_PREFIX) :]) if path.name.startswith(_PREFIX) else None
    except ValueError:
        return None


def complete(out: str | Path) -> list[Path]:
    """The complete checkpoints of the run in ``out``, oldest first (partial ones are ignored)."""
    root = checkpoint_dir(out)
    found = [p for p in root.glob(f"{_PREFIX}*") if _step_of(p) is not None and (p / "COMPLETE").exists()]
    return sorted(found, key=_step_of)


def latest(out: str | Path) -> Path | None:
    """The complete checkpoint with the most env steps, or ``None``."""
    found = complete(out)
    return found[-1] if found else None


def _pack_buffer(buffer) -> dict[str, Any]:
    """The replay buffer's attributes (less :data:`BUFFER_REBUILT`) with every per-transition array cut to its
    filled part."""
    n = buffer.buffer_size if buffer.full else buffer.pos
    state = {k: v for k, v in vars(buffer).items() if k not in BUFFER_REBUILT}
    cut = [k for k, v in state.items() if isinstance(v, np.ndarray) and v.shape[:1] == (buffer.buffer_size,)]
    for k in cut:
        state[k] = state[k][:n]
    return {"class": _name(type(buffer)), "state": state, "cut": cut}


def _unpack_buffer(packed: dict[str, Any], buffer):
    """``buffer`` (the resumed model's own, of the class the configuration gives) filled from
    :func:`_pack_buffer`: cut arrays padded with zeros to the full size."""
    if _name(type(buffer)) != packed["class"]:
        raise ValueError(f"state.json: a replay buffer of class {packed['class']}, the run's is {_name(type(buffer))}")
    state = dict(packed["state"])
    for k in packed["cut"]:
        part = state[k]
        full = np.zeros((state["buffer_size"], *part.shape[1:]), dtype=part.dtype)  # as SB3 allocates it
        full[: len(part)] = part
        state[k] = full
    buffer.__dict__.update(state)
    return buffer


def _name(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


@deferring  # Ctrl-C waits for the save to finish
def save(out: str | Path, model, rows: list[dict]) -> Path:
    """Checkpoint ``model`` (at ``model.num_timesteps``) and the episode log ``rows`` of the run in ``out``."""
    step = int(model.num_timesteps)
    root = checkpoint_dir(out)
    root.mkdir(parents=True, exist_ok=True)
    for stale in root.glob(f"{_TMP}*"):  # left by a run killed while saving
        shutil.rmtree(stale, ignore_errors=True)
    tmp, final = root / f"{_TMP}{step}", root / f"{_PREFIX}{step:09d}"
    tmp.mkdir()
    model.save(tmp / "model.zip")
    state = {
        "step": step,
        "buffer": _pack_buffer(model.replay_buffer),
        "extra": {k: getattr(model, k) for k in EXTRA_ATTRS if hasattr(model, k)},
        "progress": {k: getattr(model, k) for k in safezip.PROGRESS_KEYS if hasattr(model, k)},
        "rng": {
            "python": random.getstate(),
            "numpy": np.random.get_state(),  # noqa: NPY002  (SB3's replay sampling uses the global RNG)
            "torch": torch.get_rng_state(),
            "action_space": model.action_space.np_random.bit_generator.state,
        },
        "rows": list(rows),
    }
    safestate.dump(state, tmp, "state")
    safestate.dump_env(model.get_env(), tmp / "env.pkl")
    checksums.write(tmp, list(FILES))  # checked by restore()
    (tmp / "COMPLETE").write_text(f"{step}\n")
    if final.exists():  # saved before: moved aside, not deleted, so that a crash here loses nothing
        os.replace(final, root / f"{_TMP}old-{step}")
    os.replace(tmp, final)
    shutil.rmtree(root / f"{_TMP}old-{step}", ignore_errors=True)
    for old in complete(out)[:-KEEP]:
        shutil.rmtree(old, ignore_errors=True)
    return final


def restore(path: str | Path, template) -> tuple[Any, list[dict]]:
    """The model and the episode log's rows, as they were at checkpoint ``path``; ``template``: a model the run's
    configuration makes afresh (its class, spaces, policy class and schedule are the resumed model's).

    Raises ``ValueError`` naming the checkpoint when it cannot be read, or is of an older format.
    """
    path = Path(path)
    if (path / LEGACY).exists():
        raise InputError(
            f"checkpoint {str(path)!r}: {LEGACY} is a checkpoint of an older sirl (a pickle, which this version "
            "never loads: it could run code); train the run again without --resume, or resume it with the older "
            "version"
        )
    try:
        checksums.verify(path, FILES)
        state = safestate.load(path, "state")
        try:
            env = safestate.load_env(path / "env.pkl")
        except Exception as e:
            raise ValueError(f"env.pkl: {e}") from e
        progress = {k: v for k, v in state["progress"].items() if k in safezip.PROGRESS_KEYS}
        values = {**safezip.rebuilt(template), **progress}
        model = safezip.load(type(template), path / "model.zip", values, env=None, device="cpu", force_reset=False)
        model.set_env(env, force_reset=False)
        # as in the original run, the model samples the env's own action space (its random stream included)
        model.observation_space, model.action_space = model.env.observation_space, model.env.action_space
        model.replay_buffer = _unpack_buffer(state["buffer"], model.replay_buffer)
        model.replay_buffer.device = model.device
        for k, v in state["extra"].items():
            if k not in EXTRA_ATTRS:
                raise ValueError(f"state.json: extra: bad key {k!r}; allowed: {list(EXTRA_ATTRS)}")
            setattr(model, k, v)
        rng = state["rng"]  # last: load() reseeded everything
        random.setstate(rng["python"])
        np.random.set_state(rng["numpy"])  # noqa: NPY002
        torch.set_rng_state(rng["torch"])
        model.action_space.np_random.bit_generator.state = rng["action_space"]
        rows = list(state["rows"])
    except Exception as e:  # any unreadable part: a truncated zip, a refused global, a missing file
        raise InputError(
            f"checkpoint {str(path)!r}: unreadable ({safezip.describe(e)}); remove it to resume from an earlier one"
        ) from e
    return model, rows


def clear(out: str | Path) -> None:
    """Remove all checkpoints of the run in ``out`` (``checkpoints/step_*`` and ``.tmp-*``; anything else there
    stays, and so does the directory then)."""
    from sirl.common.rundir import RUN_DIRS, clear_dir

    clear_dir(checkpoint_dir(out), RUN_DIRS["checkpoints"])


def _normalised(spec: dict) -> dict:
    """A ``run.json`` (this schema's, or the flat spec of older runs) as flat ``section.field`` keys, less the
    evaluation section (a run trains the same whatever it is evaluated on)."""
    from sirl.common.spec import read_run_json
    from sirl.config import SECTIONS

    d = json.loads(json.dumps(spec))  # tuples -> lists, as run.json holds them
    if "schema" not in d:
        d = read_run_json(d).to_json()
    flat = {k: d[k] for k in ("schema", "run_code_version", "seed") if k in d}
    for section in SECTIONS:
        if section != "evaluation" and isinstance(d.get(section), dict):
            flat.update({f"{section}.{k}": v for k, v in d[section].items()})
    return flat


def resume_point(out: str | Path, spec: dict) -> Path | str | None:
    """Where ``train(..., resume=True)`` goes on from in ``out``.

    ``"complete"``: the run finished (``model.zip`` there, ``run.json`` matching); a checkpoint's path;
    ``None``: nothing to resume and nothing to lose (no ``episodes.csv``), so start from scratch (with a note
    on stderr). Raises ``ValueError`` when ``run.json`` records another spec (naming the first differing key),
    when it is unreadable, or when ``out`` holds episodes but no complete checkpoint.
    """
    out = Path(out)
    run_json = out / "run.json"
    if run_json.exists():
        try:
            saved = json.loads(run_json.read_text())
            if not isinstance(saved, dict):
                raise ValueError("not a JSON object")
        except ValueError as e:
            raise InputError(f"resume: {str(run_json)!r} is unreadable ({e})") from e
        try:
            new, saved = _normalised(spec), _normalised(saved)  # the method's defaults are filled in (sirl.common.spec)
        except ValueError as e:
            raise InputError(f"resume: {str(run_json)!r} is not a run configuration ({e})") from e
        for key in [*new, *(k for k in saved if k not in new)]:
            if new.get(key) != saved.get(key):
                raise InputError(
                    f"resume: {key}: bad value {new.get(key)!r}; allowed: {saved.get(key)!r}, "
                    f"as the run in {str(out)!r} was started (run.json)"
                )
    elif (out / "model.zip").exists() or latest(out) is not None:
        raise InputError(f"resume: {str(out)!r} has a model or checkpoints but no run.json to check the spec against")
    if (out / "model.zip").exists():
        return "complete"
    found = latest(out)
    if found is not None:
        return found
    if (out / "episodes.csv").exists():
        raise InputError(
            f"resume: {str(out)!r} has episodes.csv but no complete checkpoint (train with --checkpoint-every N); "
            "allowed: --force (without --resume) to start over"
        )
    print(f"sirl: no checkpoint in {str(out)!r}: starting from scratch", file=sys.stderr)
    return None
