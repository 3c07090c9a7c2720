"""A run directory against what it claims: ``model.zip`` must be a model of the method ``run.json`` names.

stable-baselines3 loads a SIRL zip as SAC (or the reverse) without complaint, and the run then evaluates
silently, or fails later with "not enough values to unpack". A zip's ``data`` holds the attributes its model
saved, so each method's own constructor parameters (those beyond stable-baselines3's SAC: SIRL's ensemble
size and fusion options, KL-SAC's ``target_kl``) tell the methods apart; SAC and Residual RL save the same.
"""

from __future__ import annotations

import inspect
import json
import zipfile
from pathlib import Path

from sirl import registry
from sirl.errors import InputError


def _own_parameters(cls: type) -> frozenset[str]:
    """The constructor parameters of ``cls`` that stable-baselines3's SAC does not have."""
    from stable_baselines3 import SAC

    def params(c: type) -> set[str]:
        return set(inspect.signature(c.__init__).parameters) - {"self", "kwargs", "args"}

    return frozenset(params(cls) - params(SAC))


def model_methods(path: str | Path) -> set[str]:
    """The learning methods whose models look like the zip at ``path`` (empty when it is no readable SB3 zip)."""
    try:
        with zipfile.ZipFile(path) as z:
            keys = set(json.loads(z.read("data")))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return set()  # left to the loader, which names the problem
    own = {m: _own_parameters(registry.get(m).cls()) for m in registry.learners()}
    fits = {m for m, p in own.items() if p <= keys}
    return {m for m in fits if not any(own[m] < own[other] for other in fits)}  # the most specific ones


def check_model(path: str | Path, method: str) -> None:
    """Raise :class:`InputError` when the model zip at ``path`` is not one of ``method``."""
    found = model_methods(path)
    if found and method not in found:
        names = " or ".join(repr(m) for m in sorted(found))
        raise InputError(f"{str(path)!r} is a model of method {names}, but run.json says method {method!r}")
