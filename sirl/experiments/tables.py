"""The paper's tables (long form: a row per method, route or sigma_psi and metric, with ``mean``, ``ci95``, ``n`` and
the paper's number in ``paper``), built from the runner's episode tables (:func:`sirl.runner.eval_episodes`,
:func:`sirl.runner.training_episodes`), and how a long table is shown and written. The studies beyond the paper
have theirs in :mod:`sirl.experiments.studies`.

Tables report, per method, the mean over seeds of each run's mean over its evaluation episodes, with a 95%
Student-t confidence interval over seeds (:mod:`sirl.experiments.stats`), beside the paper's CARLA numbers
(``configs/paper.yaml``). SIRL's TR gain over the sparse expert is paired by seed: both drive the same episodes.
"""

from __future__ import annotations

import numpy as np

from sirl import registry
from sirl.experiments.config import paper
from sirl.experiments.stats import fmt, mean_ci, per_seed, summarise


def table2_variance(evals, values: tuple[float, ...], train_episodes=None, route: str = "route00"):
    """Table 2 with the paper's values read as variances: SIRL at sigma_psi = sqrt(value) for each of ``values``
    (the paper's sigma_psi^2), as :func:`table2`, with the paper's number of that value and the value itself in
    ``paper_sigma_psi_sq``."""
    import math

    sigmas = {math.sqrt(v): v for v in values}
    out = table2(evals, tuple(sigmas), train_episodes, route)
    value = out["sigma_psi"].map(lambda s: sigmas[min(sigmas, key=lambda x: abs(x - s))])
    p = paper()["table2"]
    out["paper"] = [p.get(v, (None, None))[0 if m == "route_completion" else 1] if m in ("route_completion",
                    "total_reward") else None for v, m in zip(value, out["metric"], strict=True)]  # fmt: skip
    out.insert(1, "paper_sigma_psi_sq", value)
    return out


TABLE3_METRICS = ("route_completion", "outside_route_lanes", "collisions", "red_lights")


def table1(evals, routes: tuple[str, ...]):
    """Table 1 (long form): TR and RC of every method on its training route among ``routes``, with the paper's
    numbers (SIRL at its default sigma_psi; the sigma study's runs are Table 2's)."""
    df = _default_sigma(evals[evals["eval_route"] == evals["train_route"]])
    out = summarise(df, ["method", "train_route"], ["total_reward", "route_completion"])
    out = out.rename(columns={"train_route": "route"})
    out = out[out["route"].isin(routes)]

    def published(row):
        tr, rc = paper()["table1"].get(row["method"], {}).get(row["route"], (None, None))
        return tr if row["metric"] == "total_reward" else rc

    out["paper"] = out.apply(published, axis=1)
    return _ordered(out)


def _default_sigma(df):
    """``df`` without the runs of a sigma_psi study: rows of a method that takes a sigma_psi are kept only at its
    default (``configs/methods.yaml`` through :mod:`sirl.registry`)."""
    default = {m: registry.get(m).sigma_psi_default() for m in df["method"].unique()}
    want = df["method"].map(default)
    return df[want.isna() | np.isclose(df["sigma_psi"].astype(float), want.astype(float))]


def _ordered(out):
    order = {m: i for i, m in enumerate(registry.names())}
    return out.sort_values(by="method", key=lambda c: c.map(order), kind="stable").reset_index(drop=True)


def wide(long, columns: str = "route"):
    """A readable table: a row per method, ``ours`` and ``paper`` per (``columns`` value, metric)."""
    import pandas as pd

    short = {"total_reward": "TR", "route_completion": "RC"}
    rows = {}
    for _, r in long.iterrows():
        row = rows.setdefault(registry.labels().get(r["method"], r["method"]), {})
        name = f"{r[columns]} {short.get(r['metric'], r['metric'])}"
        row[f"{name} ours"] = fmt(r["mean"], r["ci95"])
        p = r.get("paper")
        row[f"{name} paper"] = "-" if p is None or (isinstance(p, float) and np.isnan(p)) else f"{p:g}"
    return pd.DataFrame.from_dict(rows, orient="index")


def table2(evals, sigmas: tuple[float, ...], train_episodes=None, route: str = "route00"):
    """Table 2: SIRL's RC and TR on ``route`` for each sigma_psi of ``sigmas`` (and the mean fusion weight w and
    sigma_pi while training)."""
    import pandas as pd

    ours = registry.role("ours")
    df = evals[(evals["method"] == ours) & (evals["train_route"] == route) & (evals["eval_route"] == route)]
    out = summarise(df, ["sigma_psi"], ["route_completion", "total_reward"])
    if train_episodes is not None and len(train_episodes) and "w" in train_episodes:
        t = train_episodes[(train_episodes["method"] == ours) & (train_episodes["train_route"] == route)]
        out = pd.concat([out, summarise(t, ["sigma_psi"], ["w", "sigma_pi"])], ignore_index=True)
    out = out[out["sigma_psi"].isin(sigmas)]
    p = paper()["table2"]
    out["paper"] = [
        p.get(s, (None, None))[0 if m == "route_completion" else 1] if m in ("route_completion", "total_reward")
        else None for s, m in zip(out["sigma_psi"], out["metric"], strict=True)
    ]  # fmt: skip
    return out.sort_values(["sigma_psi", "metric"], ascending=[False, True]).reset_index(drop=True)


def table3(train_episodes, route: str | tuple[str, ...] = "route00", seeds=None):
    """Table 3: the first training episode on ``route`` (a route, or several: then every run's first episode on
    each of them, a unit per run) of each learning method (RC %, outside route lanes %, collisions, red lights),
    mean and 95% CI, with the paper's numbers (SIRL at its default sigma_psi).

    ``seeds``: the seeds every method must have a first episode for on each route; a run whose budget ended before
    its first episode did is an error naming it (the table would silently average fewer runs).
    """
    t = train_episodes
    routes = (route,) if isinstance(route, str) else tuple(route)
    first = _default_sigma(t[(t["episode"] == 0) & t["train_route"].isin(routes)])
    if seeds is not None:
        have = set(zip(first["method"], first["train_route"], first["train_seed"], strict=True))
        missing = [f"{m} seed {s}" + ("" if len(routes) == 1 else f" on {r}") for m in registry.learners()
                   for r in routes for s in seeds if (m, r, s) not in have]  # fmt: skip
        if missing:
            raise ValueError(
                f"no first training episode on {'/'.join(routes)} for {', '.join(missing)}: its budget ended "
                "before the episode did; allowed: a budget of at least the route's time limit"
            )
    if len(routes) > 1:  # a unit per run: the route in its seed's place, so that summarise's units are runs
        first = first.assign(train_seed=first["train_route"] + "/" + first["train_seed"].astype(str))
    out = summarise(first, ["method"], list(TABLE3_METRICS))
    out["paper"] = [paper()["table3"].get(m, (None,) * 4)[TABLE3_METRICS.index(k)]
                    for m, k in zip(out["method"], out["metric"], strict=True)]  # fmt: skip
    return _ordered(out)


def table4_by_route(evals):
    """Table 4 per training route: TR and RC on ``test`` of the models of each training route (``train_route``),
    mean and 95% CI over seeds (:func:`table4` pools them)."""
    df = _default_sigma(evals[evals["eval_route"] == "test"])
    out = summarise(df, ["method", "train_route"], ["total_reward", "route_completion"])
    out.insert(2, "route", "test")
    return _ordered(out)


def table4(evals):
    """Table 4: TR and RC on the unseen ``test`` route, of the models trained on the profile's routes."""
    df = _default_sigma(evals[evals["eval_route"] == "test"])
    out = summarise(df, ["method"], ["total_reward", "route_completion"])
    out["paper"] = [paper()["table4"].get(m, (None, None))[0 if k == "total_reward" else 1]
                    for m, k in zip(out["method"], out["metric"], strict=True)]  # fmt: skip
    out.insert(1, "route", "test")
    return _ordered(out)


def pooled_gain_pct(piv, ours: str, prior: str):
    """The paper's TR gain over several routes, per seed: ``piv`` has one row per (route, ``train_seed``), the
    route the first index level, and each policy's mean TR over the seed's evaluation episodes there as a column.
    Over the seeds run by both on every route where both have run: ``100 (sum_r ours(r, s) - sum_r prior(r, s))
    / |sum_r mean_s prior(r, s)|``, a Series by ``train_seed`` (NaN where the prior's total is 0; empty without
    such a seed)."""
    full = piv.dropna(subset=[ours, prior]).reset_index()
    route = full.columns[0]
    full = full[full.groupby("train_seed")[route].transform("nunique") == full[route].nunique()]
    total = full.groupby("train_seed")[[ours, prior]].sum()
    level = abs(full.groupby(route)[prior].mean().sum())
    return 100 * (total[ours] - total[prior]) / level if level > 0 else total[ours] * np.nan


def tr_gain_over_sparse(evals, route_column: str = "train_route", eval_route: str | None = None):
    """Per route: SIRL's TR gain over the sparse expert in percent, with the mean and 95% CI over seeds.

    Paired by seed (both drive the same evaluation episodes, with the same env and expert seeds): seed ``s``
    gives ``100 (TR_sirl(s) - TR_sparse(s)) / |mean_s TR_sparse(s)|``. "mean over routes" is the paper's
    statistic (its 15.79% is sum TR_sirl / sum TR_sparse - 1 over the four routes of Table 1): for each seed,
    ``100 (sum_r TR_sirl(r, s) - sum_r TR_sparse(r, s)) / |sum_r mean_s TR_sparse(r, s)|``, with its interval over
    seeds (seeds missing on some route are left out). SIRL runs of the sigma study are not counted.
    """
    import pandas as pd

    df = evals if eval_route is None else evals[evals["eval_route"] == eval_route]
    if eval_route is None:
        df = df[df["eval_route"] == df["train_route"]]
    df = _default_sigma(df)
    ours, prior = registry.role("ours"), registry.role("prior")
    seeds = per_seed(df[df["method"].isin([ours, prior])], ["method", route_column], ["total_reward"])
    piv = seeds.pivot_table(index=[route_column, "train_seed"], columns="method", values="total_reward")
    if not {ours, prior} <= set(piv.columns):
        return pd.DataFrame(columns=[route_column, "mean", "ci95", "n"])
    level = piv.groupby(route_column)[prior].transform("mean").abs()
    piv["gain_pct"] = 100 * (piv[ours] - piv[prior]) / level.where(level > 0)
    rows = []
    for route, g in piv.reset_index().groupby(route_column):
        mean, half, n = mean_ci(g["gain_pct"])
        rows.append({route_column: route, "mean": mean, "ci95": half, "n": n})
    pooled = pooled_gain_pct(piv, ours, prior)
    mean, half, n = mean_ci(pooled) if len(pooled) else (np.nan, np.nan, 0)
    rows.append({route_column: "mean over routes", "mean": mean, "ci95": half, "n": n})
    return pd.DataFrame(rows)


def write_table(df, path) -> None:
    """``df`` to CSV at ``path``, atomically."""
    from pathlib import Path

    from sirl.common.atomic import write_csv_atomic

    write_csv_atomic(Path(path), df.to_dict("records"))


def show(long, digits: dict[str, int] | None = None):
    """A long table with ``ours`` = 'mean ± ci95' beside ``paper`` (``digits`` per metric; default 2)."""
    digits = {"w": 5, "sigma_pi": 3, **(digits or {})}
    ours = [fmt(m, c, digits.get(k, 2)) for m, c, k in zip(long["mean"], long["ci95"], long["metric"], strict=True)]
    keep = [c for c in long.columns if c not in ("mean", "ci95", "paper", "n")]
    return long[keep].assign(ours=ours, paper=long["paper"], n=long["n"])
