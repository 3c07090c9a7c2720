"""The runs of a study: its run groups (``configs/studies/NAME.yaml``) expanded into :class:`sirl.runner.RunSpec`.

A run group names ``methods`` and ``routes`` (``train``: the profile's routes; ``first``: its first; ``rest``:
the others; or a list),
and optionally ``seeds`` (a list: those of the profile's seeds, e.g. a screen at fewer seeds than the study;
default all of them), ``budget`` (``steps``, ``long_steps``, ``N*steps``, ``N*long_steps`` or a number of env steps;
experts take none), ``eval_routes`` (``train``: the training route; ``train+generalise``: and ``test`` where the
route is one of the profile's ``generalise_from``; or a list of routes, where ``train`` is the training route),
``eval_episodes`` (default the profile's),
``eval_seed_base`` (evaluation episode i of seed s: episode seed ``eval_seed_base + 100 s + i``; default 10 000,
the seeds every study before the confirmatory one used),
``sigma_psi`` (a list: one run per value), ``variants`` (``{label: hyper-parameter overrides}``, where a
``sigma_psi`` key sets the run's sigma_psi and an ``env_config`` mapping is laid over the profile's env
config, e.g. ``{env_config: {mode: gap}}`` for the sparse prior in gap mode; ``extends: LABEL`` takes another
variant of the study, by its label, and lays these overrides on it, its env config merged key by key; labels go to
the ``variant`` column) and ``tag_hyper`` (hyper keys copied into columns of their own). Each expands over the profile's
seeds. A value ``{param: NAME}`` is the study's parameter NAME (``{param: NAME, read_as: variance}``: its
square roots, for values that are a variance, as the paper's sigma_psi^2 may be). A group ``{from: STUDY}``
takes another study's runs, filtered by ``methods`` (a list or ``learners``), ``routes`` (``first``,
``generalise_from`` or a list) and ``seeds`` (``first`` or a list), so that the studies share runs.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

from sirl import registry
from sirl.common.limits import check_bounds
from sirl.errors import InputError
from sirl.experiments.config import Study, load_study
from sirl.registry import CONFIGS
from sirl.runner import RunSpec, spec

READINGS = ("std", "variance")  # a parameter's values read as sigma_psi itself, or as sigma_psi^2


def _value(study: Study, v):
    """``v``, or the study's parameter it names (``{param: NAME}``; ``read_as: variance``: the square roots)."""
    if not (isinstance(v, dict) and "param" in v and set(v) <= {"param", "read_as"}):
        return v
    values, reading = study.param(v["param"]), v.get("read_as", "std")
    if reading not in READINGS:
        raise InputError(f"{study.path.name}: read_as: bad value {reading!r}; allowed: {list(READINGS)}")
    return [math.sqrt(x) for x in values] if reading == "variance" else values


def _routes(study: Study, v, where: str) -> tuple[str, ...]:
    p = study.profile
    named = {"train": p.routes, "first": p.routes[:1], "rest": p.routes[1:], "generalise_from": p.generalise_from}
    if isinstance(v, str) and v in named:
        return tuple(named[v])
    if isinstance(v, list) and v and all(isinstance(r, str) for r in v):
        return tuple(v)
    raise InputError(f"{study.path.name}: {where}: bad value {v!r}; allowed: {list(named)} or a list of routes")


def _known(study: Study, routes: tuple[str, ...], where: str) -> None:
    """Every entry of ``routes`` names a route the env drives (checked here, not after a run's training)."""
    from sirl.envs.town import NAMED_ROUTES

    allowed = [*NAMED_ROUTES, "random"]
    bad = [r for r in routes if r not in allowed]
    if bad:
        raise InputError(f"{study.path.name}: {where}: bad value {bad!r}; allowed: 'train' or routes of {allowed}")


def _budget(study: Study, v, where: str) -> int:
    p = study.profile
    if isinstance(v, int) and not isinstance(v, bool) and v >= 1:
        return v
    m = re.fullmatch(r"(?:(\d+)\*)?(steps|long_steps)", str(v))
    if m is None:
        raise InputError(f"{study.path.name}: {where}: bad value {v!r}; allowed: steps, long_steps, N*steps, "
                         "N*long_steps or an integer >= 1")  # fmt: skip
    return int(m.group(1) or 1) * getattr(p, m.group(2))


def _variant_table(study: Study) -> dict:
    """Every variant of the study's own run groups, by label (a label given twice must say the same)."""
    table: dict = {}
    for g in study.runs:
        variants = _value(study, g.get("variants")) if "from" not in g else None
        for label, overrides in (variants or {}).items() if isinstance(variants, dict) else ():
            if table.setdefault(label, overrides) != overrides:
                raise InputError(f"{study.path.name}: variant {label!r} is defined twice, differently")
    return table


def _resolved(study: Study, table: dict, label, chain: tuple = ()) -> dict:
    """Variant ``label``'s overrides with ``extends`` resolved: its parent's (resolved), these laid on them."""
    raw = dict(table[label] or {})
    parent = raw.pop("extends", None)
    if parent is None:
        return raw
    if parent not in table or parent in (*chain, label):
        allowed = sorted(str(k) for k in table if k != label and k not in chain)
        raise InputError(f"{study.path.name}: variants[{label!r}].extends: bad value {parent!r}; allowed: another "
                         f"variant of the study, not one that extends it: {allowed}")  # fmt: skip
    base = _resolved(study, table, parent, (*chain, label))
    env = {**(base.get("env_config") or {}), **(raw.get("env_config") or {})}
    return {**base, **raw, **({"env_config": env} if env else {})}


def _group(study: Study, g: dict, i: int, table: dict) -> list[RunSpec]:
    p, where = study.profile, f"runs[{i}]"
    methods = _value(study, g["methods"])
    for m in methods:
        registry.get(m)
    routes = _routes(study, _value(study, g.get("routes", "train")), f"{where}.routes")
    eval_routes = _value(study, g.get("eval_routes", "train"))
    n_eval = _value(study, g.get("eval_episodes", p.eval_episodes))
    seed_base = {"eval_seed_base": g["eval_seed_base"]} if "eval_seed_base" in g else {}
    sigmas = _value(study, g.get("sigma_psi", [None]))
    variants = _value(study, g.get("variants")) or {None: {}}
    tag_keys = _value(study, g.get("tag_hyper", []))
    seeds = _value(study, g.get("seeds", list(p.seeds)))
    if not isinstance(seeds, list) or not all(isinstance(x, int) and not isinstance(x, bool) for x in seeds):
        raise InputError(f"{study.path.name}: {where}.seeds: bad value {seeds!r}; allowed: a list of seeds")
    seeds = [x for x in p.seeds if x in seeds]
    if not isinstance(sigmas, list) or not isinstance(variants, dict) or not isinstance(tag_keys, list):
        raise InputError(f"{study.path.name}: {where}: sigma_psi must be a list, variants a mapping, tag_hyper a list")
    variants = {label: _resolved(study, table, label) if label in table else overrides
                for label, overrides in variants.items()}  # fmt: skip
    check_bounds(f"{study.path.name}: {where}", {"eval_episodes": n_eval, "sigma_psi": sigmas})  # the CLI's bounds
    out = []
    for method in methods:
        learns = registry.get(method).learns
        steps = _budget(study, _value(study, g.get("budget", "steps")), f"{where}.budget") if learns else 0
        check_bounds(f"{study.path.name}: {where}", {"budget": steps})
        for route in routes:
            if eval_routes == "train":
                evals = (route,)
            elif eval_routes == "train+generalise":
                evals = (route, "test") if route in p.generalise_from else (route,)
            else:  # a list: "train" in it is the training route, every other entry a route's name
                evals = tuple(route if r == "train" else r for r in _routes(study, eval_routes, f"{where}.eval_routes"))
                _known(study, evals, f"{where}.eval_routes")
            for label, overrides in variants.items():
                hyper = dict(overrides or {})
                variant_sigma = hyper.pop("sigma_psi", None)
                variant_env = hyper.pop("env_config", None) or {}
                if not isinstance(variant_env, dict):
                    raise InputError(f"{study.path.name}: {where}.variants[{label!r}].env_config: bad value "
                                     f"{variant_env!r}; allowed: a mapping of env config keys")  # fmt: skip
                bounded = {**hyper, "sigma_psi": variant_sigma, "env_config": variant_env}
                check_bounds(f"{study.path.name}: {where}.variants[{label!r}]", bounded)
                tags = {"variant": label} if label is not None else {}
                tags.update({k: hyper[k] for k in tag_keys if k in hyper})
                for sigma in sigmas:
                    sigma = variant_sigma if sigma is None else sigma
                    for seed in seeds:
                        common = {
                            "eval_routes": evals,
                            "eval_episodes": n_eval,
                            "env_config": {**p.env_config, **variant_env},
                            **seed_base,
                        }
                        if learns:
                            out.append(spec(method, route, seed, steps, sigma_psi=sigma, hyper={**p.hyper, **hyper},
                                            tags=tags, **common))  # fmt: skip
                        else:
                            out.append(spec(method, route, seed, tags=tags, **common))
    return out


def _derived(study: Study, g: dict, configs: Path) -> list[RunSpec]:
    source = study_specs(load_study(g["from"], study.profile.name, configs), configs)
    methods = g.get("methods")
    if methods == "learners":
        methods = list(registry.learners())
    routes = g.get("routes")
    if routes is not None:
        routes = _routes(study, routes, "runs.routes")
    seeds = g.get("seeds")
    if seeds == "first":
        seeds = [min(s.seed for s in source)] if source else []
    return [s for s in source if (methods is None or s.method in methods) and (routes is None or s.route in routes)
            and (seeds is None or s.seed in seeds)]  # fmt: skip


def study_specs(study: Study, configs: Path = CONFIGS) -> list[RunSpec]:
    """Every run of ``study``, in the order of its groups (each run once)."""
    out: list[RunSpec] = []
    table = _variant_table(study)  # every variant by its label, for extends
    for i, g in enumerate(study.runs):
        out += _derived(study, g, configs) if "from" in g else _group(study, g, i, table)
    return list(dict.fromkeys(out))


def seed_major(specs: list[RunSpec]) -> list[RunSpec]:
    """``specs`` with every run of the first seed before any of the next (otherwise in their order): a grid
    cut short then covers every configuration with a few seeds rather than a few configurations with all."""
    return sorted(specs, key=lambda s: s.seed)
