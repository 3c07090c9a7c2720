"""What ``sirl train --out DIR`` and ``sirl export --out DIR`` may write into, and what a fresh run may remove.

A run never overwrites, and never removes, what is not its own. ``train`` writes into:

- a new directory, or an empty one (lock files aside);
- a run directory (one holding ``run.json``) of the same configuration, with ``resume``;
- a run directory replaced with ``force``: only the run's own files go (:data:`RUN_FILES`, the checkpoints
  ``checkpoints/step_*`` and the TensorBoard logs ``tb/NAME_N``); anything else in it stays.

Anything else is refused (:class:`~sirl.errors.InputError`, exit 2) before anything is written or removed: a
non-empty directory without ``run.json``, and, with or without ``force``, the filesystem root, the home
directory, the repository root (the directory of this project's ``pyproject.toml``) and the shipped models'
``models/`` itself. A directory inside ``models/`` (a shipped model, or a new one) takes ``force`` to start a run
in (``resume`` goes on with one started there). ``export`` writes into a new or empty directory, or one that
holds the same run (the same ``run.json``), never the run directory itself.
"""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path

from sirl.errors import InputError

POLICY_FILE = "policy.pt"  # a policy-only run's actor weights (sirl.training.export_policy)
LOCKS = (".writer.lock", ".lock")  # sirl.common.runlock's, the runner's: not content
RUN_FILES = ("run.json", "model.zip", "episodes.csv", "first_episode_actions.csv", "eval.csv", "result.json",
             "eval_periodic.csv", POLICY_FILE)  # fmt: skip
# what a write of a run file killed midway leaves (sirl.common.atomic's mkstemp names; the older fixed ones)
LEFTOVER = re.compile("|".join([*(rf"\.{re.escape(n)}\.\w+\.(?:tmp|zip)" for n in RUN_FILES), r"\.model\.tmp\.zip",
                                 rf"\.{re.escape(POLICY_FILE)}\.tmp"]))  # fmt: skip
RUN_DIRS = {"checkpoints": re.compile(r"step_\d+|\.tmp-.*"), "tb": re.compile(r"\w+_\d+")}  # their own entries


def repo_root() -> Path | None:
    """The source tree this package runs from (the directory of its ``pyproject.toml``), or ``None`` (installed)."""
    root = Path(__file__).resolve().parents[2]
    try:
        text = (root / "pyproject.toml").read_text()
    except OSError:
        return None
    return root if re.search(r'^name\s*=\s*"sirl"', text, re.M) else None


def _protected(p: Path) -> str | None:
    """Why ``p`` (resolved) may never be a run directory, or ``None``."""
    root = repo_root()
    named = {Path(p.anchor): "the filesystem root"}
    try:
        named[Path.home().resolve()] = "the home directory"
    except (RuntimeError, KeyError):  # no $HOME and no password entry: no home directory to protect
        pass
    if root is not None:
        named.update({root: "the repository root", root / "models": "the shipped models' directory"})
    return named.get(p)


def _shipped(p: Path) -> bool:
    root = repo_root()
    return root is not None and (root / "models") in p.parents


def contents(out: str | Path) -> list[str]:
    """The names in ``out``, lock files and what a killed write of a run file left (:data:`LEFTOVER`) aside; empty
    for a missing directory."""
    p = Path(out)
    if not p.is_dir():
        return []
    return sorted(e.name for e in p.iterdir() if e.name not in LOCKS and not LEFTOVER.fullmatch(e.name))


def _shown(names: list[str]) -> str:
    return ", ".join(names[:4]) + (f" and {len(names) - 4} more" if len(names) > 4 else "")


def check_train_out(out: str | Path, resume: bool = False, force: bool = False, cli: bool = False) -> None:
    """Raise :class:`InputError` unless ``train`` may write into ``out`` (the module's rules); reads only.

    ``cli``: name the command line's flags (``--resume``, ``--force``) instead of the keyword arguments."""
    flag = {"resume": "--resume", "force": "--force", "out": "--out"} if cli else {
        "resume": "resume=True", "force": "force=True", "out": "out"}  # fmt: skip
    if resume and force:
        raise InputError(f"{flag['resume']} with {flag['force']}: allowed: one of them (go on with the run in "
                         f"{str(out)!r}, or replace it)")  # fmt: skip
    p = Path(os.path.realpath(out))
    if why := _protected(p):
        raise InputError(f"{flag['out']}: {str(out)!r} is {why}; allowed: a new or empty directory of its own, or "
                         f"a run directory (neither {flag['resume']} nor {flag['force']} applies here)")  # fmt: skip
    if _shipped(p) and not (force or (resume and (p / "run.json").is_file())):
        raise InputError(f"{flag['out']}: {str(out)!r} is inside the shipped models (models/); allowed: another "
                         f"directory, or {flag['force']} to train there")  # fmt: skip
    if p.exists() and not p.is_dir():
        raise InputError(f"{flag['out']}: {str(out)!r} is a file; allowed: a run directory")
    names = contents(p)
    if not names or ((p / "run.json").is_file() and (resume or force)):
        return
    if (p / "run.json").is_file():
        raise InputError(
            f"{flag['out']}: {str(out)!r} holds a run (run.json); allowed: {flag['resume']} to go "
            f"on with it (the same arguments), {flag['force']} to replace it, or another directory"
        )
    raise InputError(f"{flag['out']}: {str(out)!r} is not empty and holds no run (no run.json; it has "
                     f"{_shown(names)}); allowed: a new or empty directory ({flag['resume']} and {flag['force']} "
                     "apply to run directories only); nothing in it was changed")  # fmt: skip


def clear_run(out: str | Path) -> None:
    """Remove the run's own files from ``out`` (:data:`RUN_FILES`, its checkpoints and TensorBoard runs); the
    rest stays, and so does a ``checkpoints/`` or ``tb/`` holding anything else."""
    out = Path(out)
    for name in RUN_FILES:
        (out / name).unlink(missing_ok=True)
    clear_dir(out, LEFTOVER, keep=True)
    for name, own in RUN_DIRS.items():
        clear_dir(out / name, own)


def clear_dir(d: Path, own: re.Pattern, keep: bool = False) -> None:
    """Remove the entries of ``d`` whose names ``own`` matches, then ``d`` itself if that left it empty (unless
    ``keep``). A ``d`` that is a link is an :class:`InputError`: its target is not the run's."""
    if d.is_symlink():
        raise InputError(f"{str(d)!r} is a link; allowed: a directory of the run's own (or nothing); remove it")
    if not d.is_dir():
        return
    for entry in d.iterdir():
        if own.fullmatch(entry.name):
            shutil.rmtree(entry, ignore_errors=True) if entry.is_dir() else entry.unlink(missing_ok=True)
    if not keep and not any(d.iterdir()):
        d.rmdir()


def check_export_out(run_dir: str | Path, out: str | Path) -> None:
    """Raise :class:`InputError` unless ``export`` may write the run in ``run_dir`` into ``out``: not the run
    directory itself, not a protected directory; new, empty, or holding the same run (an earlier export)."""
    src, p = Path(os.path.realpath(run_dir)), Path(os.path.realpath(out))
    if p == src:
        raise InputError(f"--out: {str(out)!r} is the run directory itself; allowed: another directory (the "
                         "policy-only run is a directory of its own)")  # fmt: skip
    if why := _protected(p):
        raise InputError(f"--out: {str(out)!r} is {why}; allowed: a new or empty directory of its own")
    names = contents(p)
    if not names:
        return
    if not (p / "run.json").is_file():
        raise InputError(f"--out: {str(out)!r} is not empty and holds no run (no run.json; it has {_shown(names)}); "
                         "allowed: a new or empty directory, or an earlier export of the same run")  # fmt: skip
    try:
        same = json.loads((p / "run.json").read_text()) == json.loads((src / "run.json").read_text())
    except (OSError, ValueError):
        same = False
    if not same:
        raise InputError(f"--out: {str(out)!r} holds another run (its run.json differs from {str(run_dir)!r}'s); "
                         "allowed: a new or empty directory, or an earlier export of the same run")  # fmt: skip
