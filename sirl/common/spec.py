"""What one training run is: :class:`TrainSpec`, the object that travels from the command line or a study to
:func:`sirl.training.train`. ``run.json`` is its run configuration (:class:`sirl.config.RunConfig`) dumped with
the schema version and the version of the run code (:mod:`sirl.common.runcode`), and loads back to an equal spec.

A spec holds resolved values: the method's default sigma_psi and hyper-parameters (``configs/methods.yaml``,
through :mod:`sirl.registry`) are filled in when it is made, so ``run.json`` says everything the run used, and
a run asked for with ``sigma_psi=None`` is the same run as one asked for with the default's value.
"""

from __future__ import annotations

import inspect
import math
from dataclasses import asdict, dataclass
from typing import Any

from sirl import registry
from sirl.common.limits import check_bounds
from sirl.config import SCHEMA, SECTIONS, TRAFFIC_DEFAULT, Pairs, RunConfig, default, freeze, plain, thaw
from sirl.errors import InputError

__all__ = ["TRAFFIC_DEFAULT", "Pairs", "TrainSpec", "freeze", "thaw", "train_spec"]


def _hyper_keys(cls: type) -> set[str] | None:
    """The keyword arguments ``cls`` accepts (following ``**kwargs`` up the class hierarchy); None: any."""
    keys: set[str] = set()
    for klass in cls.__mro__:
        if "__init__" not in vars(klass):
            continue
        params = inspect.signature(klass.__init__).parameters
        keys |= {n for n, p in params.items() if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
        if not any(p.kind is p.VAR_KEYWORD for p in params.values()):
            return keys - {"self", "policy", "env", "seed", "tensorboard_log", "_init_setup_model"}
    return None


@dataclass(frozen=True)
class TrainSpec:
    """One training run: ``method`` on ``route`` for ``steps`` env steps with ``seed``.

    ``sigma_psi``: the prior's std (methods that take one; resolved to the method's default).
    ``env_config``: env config keys beside ``route`` and ``traffic``; ``hyper``: the method's keyword arguments,
    resolved (``configs/methods.yaml`` with the run's overrides on top). Both as sorted ``(key, value)`` pairs,
    so that a spec is hashable; build one with :func:`train_spec`.
    """

    method: str
    route: str | tuple[str, ...]
    seed: int
    steps: int
    sigma_psi: float | None = None
    traffic: str = TRAFFIC_DEFAULT
    env_config: tuple[tuple[str, Any], ...] = ()
    hyper: tuple[tuple[str, Any], ...] = ()

    def env_args(self) -> dict[str, Any]:
        """The env's config as :func:`sirl.training.make_env` takes it: ``route``, ``traffic`` and ``env_config``."""
        route = self.route if isinstance(self.route, str) else list(self.route)
        return {"route": route, "traffic": self.traffic, **thaw(self.env_config)}

    def to_json(self, config: RunConfig | None = None) -> dict[str, Any]:
        """``run.json``: the run configuration (``config``, default this spec's: :meth:`RunConfig.from_spec`) with
        every default filled in, its ``schema`` version and the ``run_code_version`` it is computed with."""
        from sirl.common import runcode

        config = RunConfig.from_spec(self) if config is None else config
        return {"schema": SCHEMA, "run_code_version": runcode.code_version(), **config.to_dict()}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> TrainSpec:
        """The spec a ``run.json`` holds (as written by :meth:`to_json`; or the flat spec written before the run
        configuration had sections)."""
        if isinstance(d, dict) and "schema" in d:
            d = {k: v for k, v in d.items() if k != "run_code_version"}
            return cls.from_config(RunConfig.from_dict(d, "run.json"))
        fields = {"method", "route", "seed", "steps", "sigma_psi", "traffic", "env_config", "hyper"}
        if not isinstance(d, dict) or set(d) != fields:
            got = sorted(d) if isinstance(d, dict) else type(d).__name__
            raise InputError(f"run.json: bad value {got!r}; allowed: an object with the keys "
                             f"{['schema', 'run_code_version', 'seed', *SECTIONS]}")  # fmt: skip
        check_bounds("run.json", d)
        return cls(**{**d, "route": freeze(d["route"]), "env_config": freeze(normalised_options(d["env_config"])),
                      "hyper": freeze(d["hyper"])})  # fmt: skip

    @classmethod
    def from_config(cls, c: RunConfig) -> TrainSpec:
        """The training part of a run configuration (its evaluation section is the runner's)."""
        changed = normalised_options(plain({**asdict(c.prior), **asdict(c.shaping)}))  # those not at their default
        options = {**c.env.options, **changed}
        return cls(c.agent.method, freeze(c.env.route), c.seed, c.agent.steps, c.agent.sigma_psi, c.env.traffic,
                   freeze(options), freeze(c.agent.hyper))  # fmt: skip


def normalised_options(env_config: dict[str, Any]) -> dict[str, Any]:
    """``env_config`` less the prior's and the shaping's options at their defaults: a run asked for with
    ``interval_m: 5.0`` is the run asked for without it."""
    from sirl.config import PriorConfig, ShapingConfig

    out = dict(env_config)
    for section in (PriorConfig, ShapingConfig):
        for k in [k for k in out if k in section.__dataclass_fields__]:
            if freeze(out[k]) == freeze(default(section, k)):
                del out[k]
    return out


def train_spec(method: str, route, seed: int, steps: int, sigma_psi: float | None = None,
               traffic: str = TRAFFIC_DEFAULT, env_config: dict | None = None,
               hyper: dict | None = None) -> TrainSpec:  # fmt: skip
    """A checked :class:`TrainSpec` with the method's defaults filled in; ``ValueError`` naming a bad field."""
    m = registry.get(method)
    if not m.learns:
        raise InputError(f"method: bad value {method!r}; allowed: a learning method {list(registry.learners())}")
    check_seed(seed)
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise InputError(f"steps: bad value {steps!r}; allowed: an integer >= 1 (env steps)")
    check_sigma_psi(sigma_psi)
    sigma_psi, hyper = m.resolve(sigma_psi, hyper)
    allowed = _hyper_keys(m.cls())
    unknown = sorted(set(hyper) - {"net_arch"} - (allowed or set(hyper)))
    if unknown:
        raise InputError(f"hyper: unknown keys {unknown} for {method}; allowed: {sorted(allowed | {'net_arch'})}")
    clash = sorted({"route", "traffic"} & set(env_config or {}))
    if clash:
        raise InputError(f"env_config: bad value {clash!r}; allowed: env config keys other than 'route' and 'traffic'")
    options = freeze(normalised_options(env_config or {}))
    return TrainSpec(method, freeze(route), seed, steps, sigma_psi, traffic, options, freeze(hyper))


def check_seed(seed) -> None:
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**32:
        raise InputError(f"seed: bad value {seed!r}; allowed: an integer in [0, 2**32 - 1]")


def check_sigma_psi(sigma_psi) -> None:
    ok = sigma_psi is None or (
        not isinstance(sigma_psi, bool) and isinstance(sigma_psi, int | float) and math.isfinite(sigma_psi)
        and sigma_psi > 0
    )  # fmt: skip
    if not ok:
        raise InputError(f"sigma_psi: bad value {sigma_psi!r}; allowed: None (the method's default) or a number > 0")
