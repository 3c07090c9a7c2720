"""Building a run configuration (:class:`sirl.config.RunConfig`) from plain values, and reading ``run.json``.

:func:`run_config` is where the command line, the studies and the Python API meet: it checks every value, fills
in the method's defaults (sigma_psi and hyper-parameters from ``configs/methods.yaml``, through
:mod:`sirl.registry`) and splits a flat ``env_config`` into the town's, the prior's and the shaping's sections,
so ``run.json`` says everything the run used, and a run asked for with ``sigma_psi=None`` (or ``interval_m: 5.0``)
is the same run as one asked for with the default's value. :func:`train_spec` is the same for a learning method's
training (the default evaluation section). ``run.json`` is :meth:`RunConfig.to_json`; :func:`read_run_json` loads
it back to an equal configuration.
"""

from __future__ import annotations

import inspect
import math
from typing import Any

from sirl import registry
from sirl.common.limits import check_bounds
from sirl.config import (
    EVAL_SEED,
    PRIOR_FIELDS,
    SECTIONS,
    TRAFFIC_DEFAULT,
    AgentConfig,
    EnvConfig,
    EvalConfig,
    PriorConfig,
    RunConfig,
    ShapingConfig,
    freeze,
    normalised_options,
    split_options,
    thaw,  # fmt: skip
)
from sirl.errors import InputError

__all__ = ["TRAFFIC_DEFAULT", "read_run_json", "run_config", "train_spec"]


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


def run_config(method: str, route, seed: int, steps: int = 0, *, sigma_psi: float | None = None,
               traffic: str = TRAFFIC_DEFAULT, env_config: dict | None = None, hyper: dict | None = None,
               eval_routes: tuple[str, ...] | None = None, eval_episodes: int = 1,
               eval_seed_base: int = EVAL_SEED) -> RunConfig:  # fmt: skip
    """A checked :class:`RunConfig`: ``method`` (a learner, or an expert with ``steps`` 0) on ``route`` with
    ``seed``; ``env_config``: any other town key and the prior's and the shaping's options, flat; the method's
    defaults filled in. ``eval_routes`` None: the default evaluation section (a training run's); else evaluation
    on those routes (empty: the training route), ``eval_episodes`` each, from seed ``eval_seed_base + 100 seed``.
    An :class:`~sirl.errors.InputError` names the first bad value and what is allowed."""
    m = registry.get(method)
    check_seed(seed)
    clash = sorted({"route", "traffic"} & set(env_config or {}))
    if clash:
        raise InputError(f"env_config: bad value {clash!r}; allowed: env config keys other than 'route' and 'traffic'")
    if m.learns:
        if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
            raise InputError(f"steps: bad value {steps!r}; allowed: an integer >= 1 (env steps)")
        check_sigma_psi(sigma_psi)
        sigma_psi, hyper = m.resolve(sigma_psi, hyper)
        allowed = _hyper_keys(m.cls())
        unknown = sorted(set(hyper) - {"net_arch"} - (allowed or set(hyper)))
        if unknown:
            raise InputError(f"hyper: unknown keys {unknown} for {method}; allowed: {sorted(allowed | {'net_arch'})}")
    else:
        if steps != 0:
            raise InputError(f"steps: bad value {steps!r}; allowed: 0 for {method} (it does not learn)")
        m.resolve(sigma_psi, hyper)  # raises for a sigma_psi or hyper-parameters
        options = sorted(set(PRIOR_FIELDS) & set(env_config or {}))
        if options and method != registry.role("prior"):
            raise InputError(f"env_config: bad value {options!r}; allowed: the prior's options "
                             f"{list(PRIOR_FIELDS)} only for {registry.role('prior')}, not {method}")  # fmt: skip
        hyper = {}
    evaluation = EvalConfig()
    if eval_routes is not None:
        if isinstance(eval_episodes, bool) or not (isinstance(eval_episodes, int) and eval_episodes >= 0):
            raise InputError(f"eval_episodes: bad value {eval_episodes!r}; allowed: an integer >= 0")
        if isinstance(eval_seed_base, bool) or not (isinstance(eval_seed_base, int) and 0 <= eval_seed_base < 2**31):
            raise InputError(f"eval_seed_base: bad value {eval_seed_base!r}; allowed: an integer in [0, 2**31)")
        evaluation = EvalConfig(tuple(eval_routes) or (route,), eval_episodes, eval_seed_base)
    return _config(method, route, seed, steps, sigma_psi, traffic, env_config or {}, hyper, evaluation)


def train_spec(method: str, route, seed: int, steps: int, sigma_psi: float | None = None,
               traffic: str = TRAFFIC_DEFAULT, env_config: dict | None = None,
               hyper: dict | None = None) -> RunConfig:  # fmt: skip
    """A learning method's training run (:func:`run_config` with the default evaluation section), as
    :func:`sirl.training.train` takes it."""
    if not registry.get(method).learns:
        raise InputError(f"method: bad value {method!r}; allowed: a learning method {list(registry.learners())}")
    return run_config(method, route, seed, steps, sigma_psi=sigma_psi, traffic=traffic, env_config=env_config,
                      hyper=hyper)  # fmt: skip


def _config(method: str, route, seed: int, steps: int, sigma_psi, traffic: str, env_config: dict, hyper: dict,
            evaluation: EvalConfig) -> RunConfig:  # fmt: skip
    """The configuration of resolved flat values: ``env_config`` split into its sections (:func:`split_options`),
    values normalised as a dump reads back (lists in dicts, tuples in fields)."""
    town, prior, shaping = split_options(thaw(freeze(normalised_options(env_config))))
    prior = {k: tuple(v) if isinstance(v, list) else v for k, v in prior.items()}
    route = route if isinstance(route, str) else tuple(route)
    return RunConfig(seed, EnvConfig(route, traffic, town), PriorConfig(**prior), ShapingConfig(**shaping),
                     AgentConfig(method, steps, sigma_psi, thaw(freeze(hyper))), evaluation)  # fmt: skip


def read_run_json(d: Any) -> RunConfig:
    """The configuration a ``run.json`` holds (:meth:`RunConfig.to_json`; or the flat spec written before the run
    configuration had sections); an :class:`~sirl.errors.InputError` naming what is wrong."""
    if isinstance(d, dict) and "schema" in d:
        return RunConfig.from_dict({k: v for k, v in d.items() if k != "run_code_version"}, "run.json")
    fields = {"method", "route", "seed", "steps", "sigma_psi", "traffic", "env_config", "hyper"}
    if not isinstance(d, dict) or set(d) != fields:
        got = sorted(d) if isinstance(d, dict) else type(d).__name__
        raise InputError(f"run.json: bad value {got!r}; allowed: an object with the keys "
                         f"{['schema', 'run_code_version', 'seed', *SECTIONS]}")  # fmt: skip
    check_bounds("run.json", d)
    return _config(d["method"], d["route"], d["seed"], d["steps"], d["sigma_psi"], d["traffic"],
                   dict(d["env_config"]), dict(d["hyper"]), EvalConfig())  # fmt: skip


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
