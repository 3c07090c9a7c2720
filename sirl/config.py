"""The run configuration: one typed, sectioned object per run, the source of its key and of ``run.json``.

A run is ``seed`` and five sections:

- :class:`EnvConfig`: the town (``route``, ``traffic`` and any other town config key, ``options``);
- :class:`PriorConfig`: the sparse expert that is the learners' control prior (and the sparse expert's run);
- :class:`ShapingConfig`: what the learner is trained on beyond the env's reward and observation;
- :class:`AgentConfig`: the method, its budget (env steps), sigma_psi and hyper-parameters (resolved:
  ``configs/methods.yaml`` with the run's own on top);
- :class:`EvalConfig`: the routes and episodes its deterministic policy is evaluated on, and their seeds.

The field defaults here are the defaults of the prior's and the shaping's options everywhere (the command line,
:func:`sirl.training.make_env`, the experts' table): nothing else restates them.

**The run key** (:meth:`RunConfig.key`) is the hash of :meth:`RunConfig.canonical` (every default filled in, keys
sorted, the :data:`SCHEMA` version) and of :data:`sirl.common.runcode.RUN_CODE_VERSION`. It depends on what the run
computes, never on how the code lays it out: a refactor renames no run. A field added after schema 1 states the
value at which a run is what it was before the field existed (``absent``, in its metadata); at that value it is
left out of the canonical form, so adding an option that is off by default renames no run either. A changed
default is a changed canonical form, so a new key.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import MISSING, asdict, dataclass, field, fields, replace
from typing import Any

from sirl.common.limits import check_bounds
from sirl.errors import InputError

SCHEMA = 1  # the canonical form's layout: bump (with a migration in :func:`_upgrade`) when a section is reshaped
EVAL_SEED = 10_000  # evaluation episode i of a run with seed s: seed EVAL_SEED + 100 s + i (EvalConfig.seed_base)
TRAFFIC_DEFAULT = "dense"  # the paper's tables: dense traffic
# periodic evaluation during training (run control, not part of a run): episode i of a run with seed s has seed
# PERIODIC_EVAL_SEED + 10**6 s + i, above every training seed (< 2**32, the first training episode's; the later
# ones continue its stream) and every final evaluation's (EVAL_SEED + 100 s + i; sirl evaluate's 1000 + i)
PERIODIC_EVAL_SEED = 2**40
LOG_EVERY = 1000  # training scalars (losses, w, sigma_pi, ...) go to TensorBoard every this many env steps


def _absent(value: Any) -> dict:
    """Field metadata: at ``value`` the run is what it was before the field existed (left out of the key)."""
    return {"absent": value}


@dataclass(frozen=True)
class PriorConfig:
    """The sparse expert (:class:`sirl.experts.SparseExpert`): the paper's control prior at these defaults.

    ``interval_m``: metres of driving between queries of the dense expert; ``mode``: ``hold`` (its command held in
    between) or ``gap`` (no prior in between); ``n_samples``: Monte Carlo samples per query. Beyond the paper (off
    by default): ``flagged_interval_m`` (queried this often while the last query flagged one of ``flagged_keys``),
    ``requery_on_light_change`` and ``stop_line_hold``.
    """

    interval_m: float = 5.0
    mode: str = "hold"
    n_samples: int = 8
    flagged_interval_m: float | None = field(default=None, metadata=_absent(None))
    flagged_keys: tuple[str, ...] = ("swerve", "pedestrian")
    requery_on_light_change: bool = field(default=False, metadata=_absent(False))
    stop_line_hold: bool = field(default=False, metadata=_absent(False))


@dataclass(frozen=True)
class ShapingConfig:
    """What a learner is trained on, beyond the paper (its metrics stay the env's): ``training_reward`` ``tr``
    (the paper's) or ``infraction``; ``lane_reward`` (None: off); ``pose_features`` (two observation entries)."""

    training_reward: str = field(default="tr", metadata=_absent("tr"))
    lane_reward: float | None = field(default=None, metadata=_absent(None))
    pose_features: bool = field(default=False, metadata=_absent(False))


@dataclass(frozen=True)
class EnvConfig:
    """The town: ``route`` (a name, or a list of nodes), ``traffic`` and ``options``, any other town config key
    (:data:`sirl.envs.config`; the town's own defaults are run code, :mod:`sirl.common.runcode`)."""

    route: str | tuple[str, ...] = "route00"
    traffic: str = TRAFFIC_DEFAULT
    options: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class AgentConfig:
    """The method (:mod:`sirl.registry`), its training budget in env steps (0 for an expert), sigma_psi (None for
    a method without one) and its hyper-parameters, resolved."""

    method: str = "sirl"
    steps: int = 0
    sigma_psi: float | None = None
    hyper: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class EvalConfig:
    """Evaluation: ``episodes`` episodes on each of ``routes`` (empty: the training route) with the deterministic
    policy, from episode seed ``seed_base + 100 * seed`` on (the experts drive the same ones)."""

    routes: tuple[str, ...] = ()
    episodes: int = 1
    seed_base: int = field(default=EVAL_SEED, metadata=_absent(EVAL_SEED))


SECTIONS = {"env": EnvConfig, "prior": PriorConfig, "shaping": ShapingConfig, "agent": AgentConfig,
            "evaluation": EvalConfig}  # fmt: skip
PRIOR_FIELDS = tuple(f.name for f in fields(PriorConfig))
SHAPING_FIELDS = tuple(f.name for f in fields(ShapingConfig))


class Pairs(tuple):
    """A frozen dict: sorted ``(key, value)`` pairs (:func:`freeze`), turned back into a dict by :func:`thaw`."""

    __slots__ = ()


def freeze(value: Any) -> Any:
    """Lists as tuples and dicts as :class:`Pairs`, recursively: hashable."""
    if isinstance(value, dict):
        return Pairs(sorted((k, freeze(v)) for k, v in value.items()))
    if isinstance(value, list | tuple):
        return tuple(freeze(v) for v in value)
    return value


def thaw(pairs: tuple) -> dict[str, Any]:
    """:class:`Pairs` (or any ``(key, value)`` pairs) as a dict; tuples as lists, as JSON holds them (:func:`plain`)."""
    return {k: plain(v) for k, v in pairs}


def split_options(env_config: dict[str, Any]) -> tuple[dict, dict, dict]:
    """``env_config`` (the flat mapping of studies, profiles and the command line) as ``(town options, prior
    options, shaping options)``: the keys of :class:`PriorConfig` and :class:`ShapingConfig` are theirs."""
    town = {k: v for k, v in env_config.items() if k not in PRIOR_FIELDS and k not in SHAPING_FIELDS}
    return (town, {k: env_config[k] for k in PRIOR_FIELDS if k in env_config},
            {k: env_config[k] for k in SHAPING_FIELDS if k in env_config})  # fmt: skip


def plain(value: Any) -> Any:
    """``value`` as JSON holds it: tuples as lists, frozen pairs (:class:`Pairs`) as dicts."""
    if isinstance(value, Pairs):
        return {k: plain(v) for k, v in value}
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    return value


@dataclass(frozen=True)
class RunConfig:
    """One run: ``seed`` and its five sections. Build a checked one from plain values with
    :func:`sirl.common.spec.run_config` (the method's defaults filled in), or from its dump (``run.json``) with
    :meth:`from_dict`; :meth:`to_dict` and :meth:`from_dict` round-trip."""

    seed: int = 0
    env: EnvConfig = field(default_factory=EnvConfig)
    prior: PriorConfig = field(default_factory=PriorConfig)
    shaping: ShapingConfig = field(default_factory=ShapingConfig)
    agent: AgentConfig = field(default_factory=AgentConfig)
    evaluation: EvalConfig = field(default_factory=EvalConfig)

    def __eq__(self, other: object) -> bool:  # equal exactly where the keys' canonical forms are (1 and 1.0 differ)
        return isinstance(other, RunConfig) and self._canonical_json() == other._canonical_json()

    def __hash__(self) -> int:  # usable as a grid's key: two runs of one key are one
        return hash(self._canonical_json())

    def _canonical_json(self) -> str:
        return json.dumps(self.canonical(), sort_keys=True)

    def env_args(self) -> dict[str, Any]:
        """The env's config as :func:`sirl.training.make_env` takes it: ``route``, ``traffic``, the town's other
        options and the prior's and the shaping's options that are not at their default."""
        route = self.env.route if isinstance(self.env.route, str) else list(self.env.route)
        changed = normalised_options(plain({**asdict(self.prior), **asdict(self.shaping)}))
        return {"route": route, "traffic": self.env.traffic, **thaw(freeze({**self.env.options, **changed}))}

    def training(self) -> RunConfig:
        """What is trained: this configuration with the default evaluation section (two runs that differ only in
        what they evaluate share their training)."""
        return replace(self, evaluation=EvalConfig())

    def to_json(self) -> dict[str, Any]:
        """``run.json``: :meth:`to_dict` with the :data:`SCHEMA` version and the ``run_code_version`` it is computed
        with (:func:`sirl.common.runcode.code_version`)."""
        from sirl.common import runcode

        return {"schema": SCHEMA, "run_code_version": runcode.code_version(), **self.to_dict()}

    def to_dict(self) -> dict[str, Any]:
        """Every field, every default filled in, as JSON holds it (``run.json``'s ``config``)."""
        return plain({"seed": self.seed, **{name: asdict(getattr(self, name)) for name in SECTIONS}})

    @classmethod
    def from_dict(cls, d: Any, where: str = "config") -> RunConfig:
        """The configuration ``d`` dumps (:meth:`to_dict`, or :meth:`canonical` with its ``schema``); an
        :class:`~sirl.errors.InputError` naming the first bad key and what is allowed."""
        if not isinstance(d, dict):
            raise InputError(f"{where}: bad value {type(d).__name__}; allowed: an object with the keys "
                             f"{['seed', *SECTIONS]}")  # fmt: skip
        d = _upgrade(dict(d), where)
        unknown = sorted(set(d) - {"seed", *SECTIONS})
        if unknown or "seed" not in d:
            raise InputError(f"{where}: bad keys {unknown or ['(no seed)']}; allowed: {['seed', *SECTIONS]}")
        sections = {}
        for name, section in SECTIONS.items():
            raw = d.get(name, {})
            allowed = [f.name for f in fields(section)]
            if not isinstance(raw, dict) or sorted(set(raw) - set(allowed)):
                bad = sorted(set(raw) - set(allowed)) if isinstance(raw, dict) else raw
                raise InputError(f"{where}.{name}: bad keys {bad!r}; allowed: {allowed}")
            check_bounds(f"{where}.{name}", raw)  # the command line's bounds (a net_arch of 10**5 widths: refused)
            values = {k: tuple(v) if isinstance(v, list) and k != "hyper" else v for k, v in raw.items()}
            sections[name] = section(**values)
        check_bounds(where, {"seed": d["seed"]})
        return cls(d["seed"], **sections)

    def canonical(self) -> dict[str, Any]:
        """What the key hashes: :meth:`to_dict` with the :data:`SCHEMA` version, less the fields at their
        ``absent`` value (a field added after schema 1, at the value that is the run as it was before it)."""
        d = self.to_dict()
        for name, section in SECTIONS.items():
            for f in fields(section):
                if "absent" in f.metadata and d[name][f.name] == plain(f.metadata["absent"]):
                    del d[name][f.name]
        return {"schema": SCHEMA, **d}

    def key(self, version: str | None = None) -> str:
        """The run key: a short hash of :meth:`canonical` (keys sorted) and of the run code's version
        (:func:`sirl.common.runcode.code_version`: :data:`~sirl.common.runcode.RUN_CODE_VERSION`, or a grid's)."""
        from sirl.common import runcode

        blob = self._canonical_json() + (version or runcode.code_version())
        return hashlib.sha1(blob.encode()).hexdigest()[:12]


def _upgrade(d: dict, where: str) -> dict:
    """A dump of an older schema as this one's (none yet: schema 1 is the first); the ``schema`` key dropped."""
    schema = d.pop("schema", SCHEMA)
    if schema != SCHEMA:
        raise InputError(f"{where}.schema: bad value {schema!r}; allowed: {SCHEMA} (this version's run configuration)")
    return d


def normalised_options(options: dict[str, Any]) -> dict[str, Any]:
    """``options`` less the prior's and the shaping's options at their defaults: a run asked for with
    ``interval_m: 5.0`` is the run asked for without it."""
    out = dict(options)
    for section in (PriorConfig, ShapingConfig):
        for k in [k for k in out if k in section.__dataclass_fields__]:
            if freeze(out[k]) == freeze(default(section, k)):
                del out[k]
    return out


def default(section: type, name: str) -> Any:
    """The default of field ``name`` of ``section`` (a section class): the one place it is set."""
    for f in fields(section):
        if f.name == name:
            return f.default if f.default is not MISSING else f.default_factory()
    raise KeyError(name)
