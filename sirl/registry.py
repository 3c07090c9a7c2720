"""The one method registry: every method's name, class, label, defaults and how it acts.

The entries live in ``configs/methods.yaml`` (see its header); this module reads them once and is the only
place in the package that knows which methods exist. Everything else asks it: the command line's choices,
the runner, training (:meth:`Method.build`), evaluation (:attr:`Method.acts`) and the tables (:func:`labels`,
the paper's row order).
"""

from __future__ import annotations

import importlib
import inspect
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

from sirl.errors import InputError

ACTS = ("composite", "policy", "prior+residual", "expert")
ROLES = ("ours", "prior", "reference")
CONFIGS = Path(__file__).resolve().parents[1] / "configs"


@dataclass(frozen=True)
class Method:
    """One method of ``configs/methods.yaml``."""

    name: str
    label: str
    acts: str  # one of ACTS
    class_path: str  # "module:Class": the agent's class, or the expert's
    takes_sigma_psi: bool = False
    role: str | None = None  # one of ROLES
    colour: str | None = None
    hyper: dict[str, Any] = field(default_factory=dict)  # learner_hyper with the method's own on top

    @property
    def learns(self) -> bool:
        return self.acts != "expert"

    @property
    def uses_prior_to_act(self) -> bool:
        """Whether its deployed policy reads ``info["prior"]`` (SIRL's phi, Residual RL's prior + residual)."""
        return self.acts in ("composite", "prior+residual")

    def cls(self) -> type:
        """The agent's (or the expert's) class, imported on first use."""
        module, name = self.class_path.split(":")
        return getattr(importlib.import_module(module), name)

    def sigma_psi_default(self) -> float | None:
        """The class's own default sigma_psi, or None for a method without one."""
        if not self.takes_sigma_psi:
            return None
        return inspect.signature(self.cls()).parameters["sigma_psi"].default

    def resolve(self, sigma_psi: float | None = None, hyper: dict | None = None) -> tuple[float | None, dict]:
        """``(sigma_psi, hyper)`` as a run uses them: the defaults with ``sigma_psi`` and ``hyper`` on top.

        A sigma_psi or hyper-parameters for a method that takes none is a ``ValueError``.
        """
        hyper = dict(hyper or {})
        if not self.learns:
            if sigma_psi is not None or hyper:
                bad = "sigma_psi" if sigma_psi is not None else "hyper"
                value = sigma_psi if sigma_psi is not None else hyper
                raise InputError(f"{bad}: bad value {value!r}; allowed: none for {self.name} (it does not learn)")
            return None, {}
        if sigma_psi is not None and not self.takes_sigma_psi:
            raise InputError(
                f"sigma_psi: bad value {sigma_psi!r}; allowed: None for {self.name} (it takes no prior std)"
            )
        if "sigma_psi" in hyper:
            raise InputError("hyper: key 'sigma_psi'; allowed: other keys (sigma_psi is a field of its own)")
        return (self.sigma_psi_default() if sigma_psi is None else sigma_psi), {**self.hyper, **hyper}

    def expert(self, env, seed: int | None = None, **options):
        """A fresh expert driving ``env`` (the sparse expert seeded with ``seed`` and given ``options``)."""
        if self.learns:
            raise InputError(f"method {self.name!r} learns: build a model of it with Method.build")
        cls = self.cls()
        takes = inspect.signature(cls).parameters
        return cls(env, **({"seed": seed} if "seed" in takes else {}), **options)

    def build(self, env, seed: int, sigma_psi: float | None, hyper: dict, tensorboard_log: str | None = None):
        """A fresh model of this method on ``env`` with resolved ``sigma_psi`` and ``hyper`` (:meth:`resolve`)."""
        kw = dict(hyper)
        net_arch = kw.pop("net_arch", None)
        if net_arch is not None:
            kw["policy_kwargs"] = {**kw.get("policy_kwargs", {}), "net_arch": list(net_arch)}
        if self.takes_sigma_psi:
            kw["sigma_psi"] = sigma_psi
        return self.cls()("MlpPolicy", env, seed=seed, tensorboard_log=tensorboard_log, **kw)


@cache
def _load() -> dict[str, Method]:
    import yaml

    path = CONFIGS / "methods.yaml"
    raw = yaml.safe_load(path.read_text())
    if not isinstance(raw, dict) or not isinstance(raw.get("methods"), dict):
        raise InputError(f"{path}: bad value; allowed: a mapping with 'learner_hyper' and 'methods'")
    common = raw.get("learner_hyper") or {}
    out = {}
    for name, entry in raw["methods"].items():
        where = f"{path.name}: methods.{name}"
        keys = ("class", "label", "acts", "sigma_psi", "role", "colour", "hyper")
        unknown = sorted(set(entry) - set(keys))
        if unknown:
            raise InputError(f"{where}: unknown keys {unknown}; allowed: {list(keys)}")
        if entry.get("role") not in (None, *ROLES):
            raise InputError(f"{where}.role: bad value {entry['role']!r}; allowed: {list(ROLES)}")
        acts = entry.get("acts")
        if acts not in ACTS:
            raise InputError(f"{where}.acts: bad value {acts!r}; allowed: {list(ACTS)}")
        if not isinstance(entry.get("class"), str) or entry["class"].count(":") != 1:
            raise InputError(f"{where}.class: bad value {entry.get('class')!r}; allowed: 'module:Class'")
        learns = acts != "expert"
        hyper = {**common, **(entry.get("hyper") or {})} if learns else {}
        out[name] = Method(name, entry.get("label", name), acts, entry["class"], bool(entry.get("sigma_psi")),
                           entry.get("role"), entry.get("colour"), hyper)  # fmt: skip
    roles = [m.role for m in out.values() if m.role]
    if sorted(roles) != sorted(set(roles)):
        raise InputError(f"{path.name}: a role is given to more than one method: {roles}")
    return out


def get(name: str) -> Method:
    """The method called ``name``; a ``ValueError`` naming the allowed ones otherwise."""
    methods = _load()
    if name not in methods:
        raise InputError(f"method: bad value {name!r}; allowed: {list(methods)}")
    return methods[name]


def names() -> tuple[str, ...]:
    """Every method, in the paper's row order (Table 1)."""
    return tuple(_load())


def learners() -> tuple[str, ...]:
    """The learning methods, in the paper's order."""
    return tuple(m.name for m in _load().values() if m.learns)


def experts() -> tuple[str, ...]:
    """The hand-crafted experts."""
    return tuple(m.name for m in _load().values() if not m.learns)


def labels() -> dict[str, str]:
    """``{name: label}`` for tables and figures."""
    return {m.name: m.label for m in _load().values()}


def role(name: str) -> str:
    """The method with role ``name`` (:data:`ROLES`): ``ours`` (SIRL), ``prior`` (the sparse expert) or
    ``reference`` (the dense expert)."""
    for m in _load().values():
        if m.role == name:
            return m.name
    raise InputError(f"role: bad value {name!r}; allowed: {[m.role for m in _load().values() if m.role]}")
