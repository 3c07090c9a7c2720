"""``load`` of the method classes, for what ``sirl export`` writes as well as for stable-baselines3's zips.

``SIRL.load(path)`` (and ``ResidualSAC.load``, ``KLSAC.load``) takes a run directory (``sirl train``'s, with
``model.zip``, or ``sirl export``'s, with ``policy.pt``: the shipped ``models/`` too), or the ``policy.pt`` of
one, or the ``model.zip`` of a run directory (beside its ``run.json``: read without its pickles, as the run), and
gives the model :func:`sirl.training.load` gives (on the CPU; a policy-only run's drives but cannot train),
refusing a run of another class; any other path is stable-baselines3's own ``load``.
"""

from __future__ import annotations

import os
from pathlib import Path

from sirl.common.rundir import POLICY_FILE
from sirl.errors import InputError


class LoadsRuns:
    """Mixin (before the stable-baselines3 class) giving ``load`` run directories and ``policy.pt`` files."""

    @classmethod
    def load(cls, path, env=None, device="auto", **kwargs):
        p = Path(path) if isinstance(path, str | os.PathLike) else None
        in_run = (
            p is not None
            and p.name == "model.zip"
            and (p.parent / "run.json").is_file()
            and "custom_objects" not in kwargs
        )  # fmt: skip  (the safe reader's own call passes them)
        if p is None or not (p.is_dir() or p.name == POLICY_FILE or in_run):
            return super().load(path, env=env, device=device, **kwargs)
        from sirl import registry
        from sirl.training import load as load_run
        from sirl.training import read_config

        run_dir = p if p.is_dir() else p.parent
        method = read_config(run_dir).agent.method
        theirs = registry.get(method).cls()
        if not issubclass(theirs, cls):
            raise InputError(f"path: {str(path)!r} holds a run of method {method!r} ({theirs.__name__}); allowed: "
                             f"{theirs.__name__}.load or sirl.load for it, or a run of {cls.__name__}")  # fmt: skip
        return load_run(run_dir, env=env)[0]
