"""The experiments as data: ``configs/`` loaded and validated.

- ``configs/profiles.yaml``: the scales (:class:`Profile`: ``smoke``, ``quick``, ``paper``);
- ``configs/paper.yaml``: the paper's published numbers (:func:`paper`);
- ``configs/methods.yaml``: the methods (read by :mod:`sirl.registry`);
- ``configs/studies/NAME.yaml``: one file per study, naming its runs (:func:`load_study`; the runs themselves are
  made by :mod:`sirl.experiments.grids`); a top-level key that starts with ``_`` holds a YAML anchor (group keys
  that several run groups share, merged with ``<<: *NAME``) and is otherwise ignored.

Every error names the file, the key, the bad value and what is allowed.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from functools import cache
from pathlib import Path
from typing import Any

from sirl.common.limits import check_bounds
from sirl.errors import InputError
from sirl.registry import CONFIGS

PROFILE_KEYS = ("seeds", "steps", "long_steps", "routes", "eval_episodes", "generalise_from", "env_config", "hyper",
                "checkpoint_every", "caveat")  # fmt: skip
DEFAULT_PROFILE = "quick"  # the profile of make's targets, python -m sirl.experiments and the notebooks' parameter
STUDY_KEYS = ("description", "notebook", "parameters", "runs", "profiles", "weights")


def _read(path: Path) -> Any:
    import yaml

    try:
        return yaml.safe_load(path.read_text())
    except OSError as e:
        raise InputError(f"{path}: cannot be read ({e})") from e
    except yaml.YAMLError as e:
        raise InputError(f"{path}: not valid YAML ({e})") from e


def _fail(where: str, value: Any, allowed: str) -> None:
    raise InputError(f"{where}: bad value {value!r}; allowed: {allowed}")


def _int(v: Any, minimum: int) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= minimum


@dataclass(frozen=True)
class Profile:
    """The scale of the experiments (see ``configs/profiles.yaml``). Steps are env steps (10 per simulated s)."""

    name: str
    seeds: tuple[int, ...]
    steps: int
    long_steps: int
    routes: tuple[str, ...]
    eval_episodes: int
    generalise_from: tuple[str, ...]
    env_config: dict = field(default_factory=dict)
    hyper: dict = field(default_factory=dict)
    checkpoint_every: int | None = None
    caveat: str | None = None  # what its numbers cannot show, printed with every study run in it

    def __post_init__(self) -> None:
        where = f"profile {self.name}"
        if len(self.seeds) < 2 or not all(_int(s, 0) for s in self.seeds) or len(set(self.seeds)) < len(self.seeds):
            _fail(f"{where}: seeds", list(self.seeds), "at least 2 distinct integers >= 0 (for a confidence interval)")
        for key in ("steps", "long_steps", "eval_episodes"):
            if not _int(getattr(self, key), 1):
                _fail(f"{where}: {key}", getattr(self, key), "an integer >= 1")
        if not self.routes or not all(isinstance(r, str) for r in self.routes):
            _fail(f"{where}: routes", list(self.routes), "a non-empty list of route names")
        bad = [r for r in self.generalise_from if r not in self.routes]
        if bad:
            _fail(f"{where}: generalise_from", bad, f"routes of the profile {list(self.routes)}")
        for key in ("env_config", "hyper"):
            if not isinstance(getattr(self, key), dict):
                _fail(f"{where}: {key}", getattr(self, key), "a mapping")
        if self.checkpoint_every is not None and not _int(self.checkpoint_every, 1):
            _fail(f"{where}: checkpoint_every", self.checkpoint_every, "null or an integer >= 1")
        if self.caveat is not None and not isinstance(self.caveat, str):
            _fail(f"{where}: caveat", self.caveat, "null or a string")

    def replaced(self, where: str, **overrides) -> Profile:
        """This profile with ``overrides`` (keys of :data:`PROFILE_KEYS`; lists become tuples), each within the
        bounds of the command line (:func:`sirl.common.limits.check_bounds`)."""
        unknown = sorted(set(overrides) - set(PROFILE_KEYS))
        if unknown:
            raise InputError(f"{where}: unknown keys {unknown}; allowed: {list(PROFILE_KEYS)}")
        check_bounds(where, overrides)
        tuples = {f.name for f in fields(self) if f.type.startswith("tuple")}
        values = {k: tuple(v) if k in tuples and isinstance(v, list) else v for k, v in overrides.items()}
        return replace(self, **values)


def _profiles_file(configs: Path) -> dict[str, Profile]:
    path = configs / "profiles.yaml"
    raw = _read(path)
    if not isinstance(raw, dict) or not raw:
        _fail(str(path), raw, "a mapping of profile name -> its keys")
    out = {}
    for name, keys in raw.items():
        where = f"{path.name}: {name}"
        if not isinstance(keys, dict):
            _fail(where, keys, f"a mapping with the keys {list(PROFILE_KEYS)}")
        missing, unknown = sorted(set(PROFILE_KEYS) - set(keys)), sorted(set(keys) - set(PROFILE_KEYS))
        if missing or unknown:
            raise InputError(f"{where}: missing keys {missing}, unknown keys {unknown}; allowed: {list(PROFILE_KEYS)}")
        base = Profile(name, (0, 1), 1, 1, ("route00",), 1, ())
        out[name] = base.replaced(where, **{**keys, "env_config": keys["env_config"] or {},
                                            "hyper": keys["hyper"] or {}})  # fmt: skip
    return out


@cache
def profiles(configs: Path = CONFIGS) -> dict[str, Profile]:
    """Every profile of ``configs/profiles.yaml``."""
    return _profiles_file(Path(configs))


def profile(name: str, configs: Path = CONFIGS) -> Profile:
    """The profile called ``name``."""
    found = profiles(Path(configs))
    if name not in found:
        raise InputError(f"profile: bad value {name!r}; allowed: {list(found)}")
    return found[name]


@cache
def paper(configs: Path = CONFIGS) -> dict[str, Any]:
    """The paper's published numbers (``configs/paper.yaml``)."""
    path = Path(configs) / "paper.yaml"
    raw = _read(path)
    need = ("table1", "table2", "table3", "table4", "tr_gain_over_sparse_pct")
    if not isinstance(raw, dict) or sorted(raw) != sorted(need):
        _fail(str(path), sorted(raw) if isinstance(raw, dict) else raw, f"a mapping with the keys {list(need)}")
    return raw


@dataclass(frozen=True)
class Study:
    """One ``configs/studies/NAME.yaml`` under one profile (with the study's own overrides for it applied)."""

    name: str
    profile: Profile
    description: str
    notebook: str
    parameters: dict[str, Any]
    runs: tuple[dict, ...]  # the run groups, as in the file (validated)
    path: Path
    weights: tuple[str, ...] = ()  # the training routes whose learners' actor weights the archive keeps

    def param(self, key: str) -> Any:
        if key not in self.parameters:
            raise InputError(f"{self.path.name}: parameter {key!r} is not defined; allowed: {list(self.parameters)}")
        return self.parameters[key]


GROUP_KEYS = ("methods", "routes", "budget", "eval_routes", "eval_episodes", "eval_seed_base", "sigma_psi",
              "variants", "tag_hyper", "seeds")  # fmt: skip
FROM_KEYS = ("from", "methods", "routes", "seeds")


def load_study(name: str, profile_name: str, configs: Path = CONFIGS) -> Study:
    """The study ``configs/studies/NAME.yaml`` under profile ``profile_name``, validated."""
    configs = Path(configs)
    path = configs / "studies" / f"{name}.yaml"
    if not path.exists():
        known = sorted(p.stem for p in (configs / "studies").glob("*.yaml"))
        raise InputError(f"study: bad value {name!r}; allowed: {known}")
    raw = _read(path)
    if not isinstance(raw, dict):
        _fail(str(path), raw, f"a mapping with the keys {list(STUDY_KEYS)}")
    unknown = sorted(k for k in set(raw) - set(STUDY_KEYS) if not str(k).startswith("_"))  # _KEY: a YAML anchor
    if unknown:
        raise InputError(f"{path.name}: unknown keys {unknown}; allowed: {list(STUDY_KEYS)}")
    for key in ("description", "notebook"):
        if not isinstance(raw.get(key), str):
            _fail(f"{path.name}: {key}", raw.get(key), "a string")
    overrides = (raw.get("profiles") or {}).get(profile_name) or {}
    if not isinstance(overrides, dict):
        _fail(f"{path.name}: profiles.{profile_name}", overrides, "a mapping of profile keys (and parameters)")
    overrides = dict(overrides)
    params = {**(raw.get("parameters") or {}), **(overrides.pop("parameters", None) or {})}
    p = profile(profile_name, configs).replaced(f"{path.name}: profiles.{profile_name}", **overrides)
    groups = raw.get("runs")
    if not isinstance(groups, list) or not groups:
        _fail(f"{path.name}: runs", groups, "a non-empty list of run groups")
    for i, g in enumerate(groups):
        allowed = FROM_KEYS if isinstance(g, dict) and "from" in g else GROUP_KEYS
        if not isinstance(g, dict) or sorted(set(g) - set(allowed)):
            extra = sorted(set(g) - set(allowed)) if isinstance(g, dict) else g
            _fail(f"{path.name}: runs[{i}]", extra, f"a mapping with keys among {list(allowed)}")
        if "from" not in g and not g.get("methods"):
            _fail(f"{path.name}: runs[{i}].methods", g.get("methods"), "a non-empty list of methods")
    weights = raw.get("weights", [])
    weights = list(p.routes[:1]) if weights == "first" else weights
    if not isinstance(weights, list) or not all(isinstance(w, str) and w in p.routes for w in weights):
        allowed = f"'first' or a list of the profile's routes {list(p.routes)}"
        _fail(f"{path.name}: weights", raw.get("weights"), allowed)
    return Study(name, p, raw["description"], raw["notebook"], params, tuple(groups), path, tuple(weights))
