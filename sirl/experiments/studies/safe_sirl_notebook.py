"""The safe-SIRL notebook's design and its steps (``notebooks/safe_sirl.py``): which policies it drives, tabulates
and contrasts (``configs/studies/safe_sirl.yaml``'s parameters, each replaced by the notebook's parameter of that
name), and the steps that are more than one call of :mod:`sirl.experiments.studies.safe_sirl`."""

from __future__ import annotations

from dataclasses import dataclass

from sirl import registry
from sirl.errors import InputError
from sirl.experiments.probes import fresh_evals
from sirl.experiments.studies.safe_sirl import (
    mechanism_effects,
    safe_sirl_table,
    safe_sirl_verdicts,
    safety_ci_verdicts,
)

DESIGN_KEYS = ("gif_policies", "route_policies", "heldout_seeds", "fresh_policies", "probe_policies", "contrasts",
               "own_priors")  # fmt: skip


@dataclass(frozen=True)
class Design:
    """The notebook's design: every policy of the study (``policies``, a learner's run by its variant, an expert's
    by its method, before a screen keeps some) and what it does with them (the keys of :data:`DESIGN_KEYS`)."""

    policies: frozenset[str]
    gif_policies: dict[str, str]  # policy -> its GIF's file name under the figures folder
    route_policies: list[str]  # the designs on the other routes and test, and over the routes together
    heldout_seeds: list[int]  # the seeds held out of the swerve flag's decision (later designs saw every seed)
    fresh_policies: list[str]  # driven again on route00 on fresh episodes, beside the sparse expert
    own_priors: dict[str, str]  # policy -> the expert its prior drives as (those not named: the sparse expert)
    probe_policies: list[str]  # the learning policies whose penalised steps are split, beside the sparse expert
    contrasts: list[list[str]]  # [mechanism, with, without]


def design(study, **given) -> Design:
    """The design of ``study`` (a :class:`sirl.experiments.StudyRun` of ``safe_sirl``, before :meth:`only`): each
    of :data:`DESIGN_KEYS` from ``given`` where it is not None (the notebook's parameters), else the study's
    parameter. A key outside them, or a value that is not of its shape or names a policy the study does not run,
    is an :class:`~sirl.errors.InputError` naming it."""
    unknown = sorted(set(given) - set(DESIGN_KEYS))
    if unknown:
        raise InputError(f"design: unknown keys {unknown}; allowed: {list(DESIGN_KEYS)}")
    policies = frozenset(dict(s.tags).get("variant") or s.method for s in study.specs)
    values = {k: study.study.param(k) if given.get(k) is None else given[k] for k in DESIGN_KEYS}
    where = f"{study.study.path.name}: parameters"
    gifs = values["gif_policies"]
    if not isinstance(gifs, dict) or not all(isinstance(v, str) and v.endswith(".gif") for v in gifs.values()):
        raise InputError(f"{where}.gif_policies: bad value {gifs!r}; allowed: a mapping of policy -> NAME.gif")
    seeds = values["heldout_seeds"]
    if not isinstance(seeds, list) or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds):
        raise InputError(f"{where}.heldout_seeds: bad value {seeds!r}; allowed: a list of seeds (integers)")
    contrasts = values["contrasts"]
    if not isinstance(contrasts, list) or not all(isinstance(c, list | tuple) and len(c) == 3 for c in contrasts):
        raise InputError(f"{where}.contrasts: bad value {contrasts!r}; allowed: a list of [mechanism, with, without]")
    own = values["own_priors"]
    if not isinstance(own, dict) or not all(isinstance(v, str) for v in own.values()):
        raise InputError(f"{where}.own_priors: bad value {own!r}; allowed: a mapping of policy -> its prior's policy")
    named = {k: list(values[k]) for k in ("gif_policies", "route_policies", "fresh_policies", "probe_policies")}
    named["own_priors"] = [*own, *own.values()]
    named["contrasts"] = [p for c in contrasts for p in c[1:]]
    for key, names in named.items():
        bad = [p for p in names if p not in policies]
        if bad:
            raise InputError(f"{where}.{key}: unknown policy {bad[0]!r}; allowed: {sorted(policies)}")
    return Design(policies, **values)


def heldout_table(evals, train, seeds, own_priors=None):
    """:func:`safe_sirl_table` on route00 over ``seeds`` alone (the seeds held out of one decision: the swerve flag
    was added to the first design after the evaluation of seeds 0 and 1 of its first version, now "first - swerve
    flag"; every later design was chosen on all seeds); None where no run of them is done."""
    held = evals["train_seed"].isin(seeds)
    if not held.any():
        return None
    held_train = train[train["train_seed"].isin(seeds)] if len(train) else train
    return safe_sirl_table(evals[held], held_train, "route00", own_priors=own_priors)


def fresh_specs(study, policies):
    """The route00 runs of ``policies`` and of the plain sparse expert (the baseline's runs alone, no option of
    its own), to drive on fresh episodes (:func:`sirl.experiments.fresh_evals`: env seeds from each run's
    evaluation seed + 50, which no study's evaluation drives), deployed as evaluated."""
    plain_expert = [s for s in study.specs if s.method == registry.role("prior") and not s.tags]
    return [s for s in study.specs if s.route == "route00"
            and (s in plain_expert or dict(s.tags).get("variant") in policies)]  # fmt: skip


def fresh_table(study, policies, episodes: int, train, workers: int | None = 1, own_priors=None):
    """:func:`safe_sirl_table` on route00 of :func:`fresh_specs`' runs, each driving ``episodes`` fresh episodes
    (:func:`sirl.experiments.fresh_evals`, in ``workers`` processes; cached per run), the training columns the
    runs' own; None where no learning run has its fresh episodes (its model is gone and they were not cached)."""
    fresh = fresh_evals(fresh_specs(study, policies), study.runs, episodes, workers=workers)
    if not (len(fresh) and fresh["method"].eq("sirl").any()):
        return None
    return safe_sirl_table(fresh, train, "route00", own_priors=own_priors)


def other_routes(profile) -> list[tuple[str, str]]:
    """``(trained on, driven on)`` beyond route00: each other training route of ``profile``, and route00's runs on
    the unseen ``test`` route."""
    return [(r, r) for r in profile.routes[1:]] + [("route00", "test")]


def _seeds_run(evals, policy, train_route, eval_route):
    """The seeds ``policy`` has finished there (a partial grid: some)."""
    e = evals[(evals["train_route"] == train_route) & (evals["eval_route"] == eval_route)]
    return tuple(sorted(e.loc[e["variant"] == policy, "train_seed"].unique()))


def route_tables(evals, train, policies, pairs, own_priors=None):
    """One :func:`safe_sirl_table` per ``(train_route, eval_route)`` of ``pairs`` and per set of seeds: the
    ``policies`` that have run exactly those seeds there, and the experts on the same episodes (a partial grid may
    have more of the experts, and one design fewer seeds than the other)."""
    routes = []
    for r, e in pairs:
        by_seeds = {}  # seeds -> the policies that have run exactly those there
        for p in policies:
            if seeds := _seeds_run(evals, p, r, e):
                by_seeds.setdefault(seeds, []).append(p)
        for seeds, ps in by_seeds.items():
            t = safe_sirl_table(evals[evals["train_seed"].isin(seeds)], train, r, e, own_priors=own_priors)
            experts = [registry.role("prior"), registry.role("reference")]
            routes.append(t[t["policy"].isin([*ps, *experts])].reset_index(drop=True))
    return routes


def route_verdicts(routes):
    """:func:`safe_sirl_verdicts` of each of :func:`route_tables`' tables (its learning policies against the
    sparse expert there), with its routes."""
    import pandas as pd

    return pd.concat([safe_sirl_verdicts(t).assign(train_route=t["train_route"].iloc[0],
                                                   eval_route=t["eval_route"].iloc[0]) for t in routes],
                     ignore_index=True)  # fmt: skip


def stacked(tables, columns):
    """``tables`` one below the other, with ``columns`` (empty where there is none)."""
    import pandas as pd

    return (pd.concat(tables, ignore_index=True) if tables else pd.DataFrame()).reindex(columns=columns)


def prior_gaps(evals, train, policies, pairs, allowed):
    """Each of ``policies`` less the sparse expert, trained and driven on each of ``pairs`` where it has run
    (:func:`mechanism_effects`, paired by seed on the same episodes, ``allowed`` the study's policies), with the
    safety verdicts read with the CIs (:func:`safety_ci_verdicts`), one row per policy and route."""
    import pandas as pd

    c = [[p, p, registry.role("prior")] for p in policies]
    gaps = pd.concat([mechanism_effects(evals, c, train, r, allowed, eval_route=e).assign(train_route=r, eval_route=e)
                      for r, e in pairs], ignore_index=True)  # fmt: skip
    gaps = safety_ci_verdicts(gaps[gaps["n_seeds"] > 0]).rename(columns={"mechanism": "policy"})
    return gaps.reset_index(drop=True)


def probed_specs(study, policies):
    """The runs whose penalised steps are split: the experts' plain runs and the runs of ``policies``."""
    return [s for s in study.specs if not (s.learns or s.tags) or dict(s.tags).get("variant") in policies]


def show_gifs(study, policies: dict[str, str], seconds: float) -> None:
    """Each of ``policies``' GIF on route00 (``{policy: file name}`` under the study's figures): ``sirl render`` of
    its first route00 run whose model is here, else (a run restored from the archive) the GIF rendered when it was
    trained, said so. The first GIF is shown, the others' paths printed."""
    from IPython.display import display

    from sirl.cli import main as sirl_cli
    from sirl.plots import shown

    for k, (policy, name) in enumerate(policies.items()):
        done = [s for s in study.specs if dict(s.tags).get("variant") == policy and s.route == "route00"
                and (study.runs / s.name() / "model.zip").exists()]  # fmt: skip
        gif = study.figures / name
        if done:
            args = ["render", "--run", str(study.runs / done[0].name()), "--every", "3", "--size", "360"]
            if sirl_cli([*args, "--seconds", str(seconds), "--out", str(gif)]) != 0:
                raise RuntimeError(f"sirl render of {policy!r} failed")
        elif gif.exists():  # no model here (a restored run): the GIF rendered when it was trained
            print(f"{policy}: {gif.name}, rendered by an earlier run of this notebook (no model of it here)")
        if gif.exists() and k == 0:
            display(shown(gif))
        elif gif.exists():
            print(f"{policy}: {gif}")
