"""sirl: Sparse Imitation Reinforcement Learning on a highway-env town.

``import sirl`` registers the gymnasium env ``sirl/Town-v0``; :func:`load` gives a trained model.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from sirl import register as _register  # noqa: F401  (the env's id)

try:
    __version__ = version("sirl")
except PackageNotFoundError:  # a source tree that was not installed
    __version__ = "0.1.0"


def load(path: str | Path, env=None):
    """The trained model of a run, ready to drive: ``path`` is a directory of ``sirl train`` (``model.zip``) or of
    ``sirl export`` (``policy.pt``, the shipped ``models/`` too), or a file in one (its ``model.zip``,
    ``policy.pt`` or ``run.json``). The model is of the class its ``run.json`` names, on the CPU; a policy-only
    run's drives but cannot train. ``env``: the env to attach (default: none for a full run, the run's own env for
    a policy-only one). The run's spec too: :func:`sirl.training.load`, which this calls."""
    from sirl.training import load as load_run

    p = Path(path)
    return load_run(p.parent if p.is_file() else p, env=env)[0]
