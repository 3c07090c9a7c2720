"""Checks of a run directory against what it claims: the model's class, and a resumed run's arguments.

- :func:`check_model`: ``model.zip`` must be of the method ``run.json`` names. stable-baselines3 loads a SIRL
  zip as SAC (or the reverse) without complaint and the run then evaluates silently, or fails later with
  "not enough values to unpack"; the zip's ``data`` tells them apart (SIRL's policy class and ensemble size,
  KL-SAC's ``target_kl``; SAC and Residual RL share everything they save).
- :func:`resolved`: a run spec with each default filled in, so that ``--resume --sigma-prior 0.01`` matches a run
  started without it (the default is 0.01 for SIRL) instead of being refused with "allowed: None".
"""

from __future__ import annotations

import inspect
import json
import zipfile
from pathlib import Path
from typing import Any

from sirl.errors import InputError

NAMES = {"sirl": "SIRL", "sac": "SAC", "residual": "Residual RL", "kl": "KL-SAC"}


def model_methods(path: str | Path) -> set[str]:
    """The methods whose models look like the zip at ``path`` (empty when it is not a readable SB3 zip)."""
    try:
        with zipfile.ZipFile(path) as z:
            data = json.loads(z.read("data"))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return set()  # left to the loader, which names the problem
    if data.get("policy_class", {}).get("__module__") == "sirl.agents.sirl" or "n_agents" in data:
        return {"sirl"}
    if "target_kl" in data:
        return {"kl"}
    return {"sac", "residual"}


def check_model(path: str | Path, method: str) -> None:
    """Raise :class:`InputError` when the model zip at ``path`` is not one of ``method``."""
    found = model_methods(path)
    if found and method not in found:
        names = " or ".join(NAMES[m] for m in sorted(found))
        raise InputError(f"{str(path)!r} is a {names} model, but run.json says method {method!r}")


def _defaults(method: str) -> dict[str, Any]:
    """What a run of ``method`` uses for a key its spec leaves out: the shared hyper-parameters and networks,
    then every keyword default of the method's class (found by signature, so a renamed parameter needs no
    change here)."""
    try:
        from sirl.training import HYPER, NET
    except ImportError:  # moved elsewhere: the class defaults alone
        HYPER, NET = {}, None
    classes = {"sirl": ("sirl.agents", "SIRL"), "kl": ("sirl.agents.kl", "KLSAC"),
               "residual": ("sirl.agents.residual", "ResidualSAC"), "sac": ("stable_baselines3", "SAC")}  # fmt: skip
    out: dict[str, Any] = {}
    if method in classes:
        import importlib

        module, name = classes[method]
        try:
            cls = getattr(importlib.import_module(module), name)
        except (ImportError, AttributeError):
            cls = None
        if cls is not None:
            for p in inspect.signature(cls.__init__).parameters.values():
                if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and isinstance(p.default, str | int | float):
                    out[p.name] = p.default  # JSON scalars only, as run.json holds them
    out.update(HYPER)
    if NET is not None:
        out["net_arch"] = list(NET)
    return out


def resolved(spec: dict[str, Any]) -> dict[str, Any]:
    """``spec`` (a run.json) with every key its method defaults filled in where it is missing or ``None``."""
    out = dict(spec)
    for key, value in _defaults(str(spec.get("method"))).items():
        if out.get(key) is None:
            out[key] = value
    return json.loads(json.dumps(out))  # tuples -> lists, as run.json holds them
