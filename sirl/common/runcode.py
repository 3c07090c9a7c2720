"""The version of the code behind a run: part of every cached run's key, so part of every run's name.

The run code (:data:`RUN_CODE`) is the source that makes a run's numbers: the env, the experts, the agents and the
fusion, the wrappers, training and its callbacks, checkpoints (and their data formats), the episode loop,
evaluation, the registry (and ``configs/methods.yaml``), the run configuration's defaults, the spec and the runner.
A run's key hashes its canonical configuration (:meth:`sirl.config.RunConfig.key`) and :data:`RUN_CODE_VERSION`, a
version set by hand, not the files themselves:

- **bump** :data:`RUN_CODE_VERSION` when a change to the run code can change what an existing run computes (an
  episode, a number): every run is then computed afresh, and the archive of finished runs
  (:mod:`sirl.experiments.archive`) is no longer restored; remake ``tests/fixtures/checkpoint_env.pkl.gz``
  (``tests/test_checkpoint_compat.py`` says how);
- **keep** it for a change that cannot (an option that is off by default, a refactor, a faster path with the
  same numbers, a docstring): the cache and the archive stay valid.

:data:`RUN_CODE_HASH` is the hash of the run code's files at which the version was last confirmed. The test suite
fails when the files' hash differs from it (``tests/test_runcode.py``), so every change to the run code is that
decision: bump the version, or confirm it by updating :data:`RUN_CODE_HASH` alone. This module is not run code
itself (its own hash would otherwise depend on the hash it records).

Until this module, the key hashed the files directly; the version was frozen at that hash (``8660cd65a9e2``),
so no run's name changed. Until schema 1 of the run configuration, the key hashed the Python layout of the
runner's spec; the archive was renamed once (``data/PROFILE/runs/RENAMED.csv``:
:func:`sirl.experiments.archive.rekey`). The episode cache of the experts (:class:`sirl.evaluation.EpisodeSpec`)
still keys on its files' hash (:data:`EPISODE_CODE`): expert episodes are cheap to drive again and are not archived.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

ROOT = Path(__file__).parent.parent  # the package: RUN_CODE's patterns are relative to it

RUN_CODE = ("envs/*.py", "experts/*.py", "agents/*.py", "fusion.py", "wrappers.py", "callbacks.py", "training.py",
            "common/checkpoint.py", "common/safestate.py", "common/safezip.py", "episode.py", "evaluation.py",
            "registry.py", "config.py", "common/spec.py", "runner.py", "../configs/methods.yaml")  # fmt: skip
EPISODE_CODE = ("envs/*.py", "experts/*.py", "wrappers.py", "episode.py")  # what an expert's episode depends on

RUN_CODE_VERSION = "8660cd65a9e2"  # bump by hand: see the module's docstring
RUN_CODE_HASH = "b502d144d714"  # files_hash(RUN_CODE) at which RUN_CODE_VERSION was last confirmed

_FILES: dict[tuple[str, ...], str] = {}
_VERSIONS: dict[tuple[str, ...], str] = {}


def files_hash(patterns: tuple[str, ...] = RUN_CODE) -> str:
    """A hash of the files matching ``patterns`` (relative to the package), computed once per process."""
    if patterns not in _FILES:
        files = sorted({f.resolve() for p in patterns for f in (ROOT.glob(p) if "*" in p else [ROOT / p])})
        _FILES[patterns] = hashlib.sha1(b"".join(f.read_bytes() for f in files)).hexdigest()[:12]
    return _FILES[patterns]


def code_version(patterns: tuple[str, ...] = RUN_CODE) -> str:
    """The version keys are made with: :data:`RUN_CODE_VERSION` for the run code (or the grid's version, where a
    worker process was given one: :func:`use_version`), the files' hash for any other set of files."""
    if patterns not in _VERSIONS:
        _VERSIONS[patterns] = RUN_CODE_VERSION if patterns == RUN_CODE else files_hash(patterns)
    return _VERSIONS[patterns]


def use_version(version: str, patterns: tuple[str, ...] = RUN_CODE) -> None:
    """Make keys in this process with ``version`` (a grid's worker: the version of the process that made the grid,
    so that the names it computes are those the grid looks for)."""
    _VERSIONS[patterns] = version


def source_commit() -> str | None:
    """The git commit of the checkout the package runs from (12 hex digits, ``+changes`` where its tracked files
    differ from it), for a run's provenance; None outside a git checkout or without git."""
    import subprocess

    try:
        head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short=12", "HEAD"], capture_output=True,
                              text=True, timeout=10, check=True).stdout.strip()  # fmt: skip
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip()  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return None
    return head + ("+changes" if dirty else "") if head else None


def key_of(d: dict, patterns: tuple[str, ...] = RUN_CODE) -> str:
    """A short hash of ``d`` (JSON) and of the version of the code behind it."""
    blob = json.dumps(d, sort_keys=True, default=list) + code_version(patterns)
    return hashlib.sha1(blob.encode()).hexdigest()[:12]
