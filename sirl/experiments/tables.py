"""The paper's tables (long form: a row per method, route or sigma_psi and metric, with ``mean``, ``ci95``, ``n`` and
the paper's number in ``paper``) and the tables of the studies beyond the paper; built from the runner's
episode tables (:func:`sirl.runner.eval_episodes`, :func:`sirl.runner.training_episodes`).

Tables report, per method, the mean over seeds of each run's mean over its evaluation episodes, with a 95%
Student-t confidence interval over seeds (:mod:`sirl.experiments.stats`), beside the paper's CARLA numbers
(``configs/paper.yaml``). SIRL's TR gain over the sparse expert is paired by seed: both drive the same episodes.
"""

from __future__ import annotations

import numpy as np

from sirl import registry
from sirl.experiments.config import paper
from sirl.experiments.probes import RL_ONLY
from sirl.experiments.stats import (
    SAFETY_KINDS,
    TIE,
    fmt,
    iqm_ci,
    mean_ci,
    penalised_steps,
    per_seed,
    probability_of_improvement,
    summarise,
    worse_side,
)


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


def table3(train_episodes, route: str = "route00", seeds=None):
    """Table 3: the first training episode on ``route`` of each learning method (RC %, outside route lanes %,
    collisions, red lights), mean and 95% CI over seeds, with the paper's numbers (SIRL at its default sigma_psi).

    ``seeds``: the seeds every method must have a first episode for; a run whose budget ended before its first
    episode did is an error naming it (the table would silently average fewer seeds).
    """
    t = train_episodes
    first = _default_sigma(t[(t["episode"] == 0) & (t["train_route"] == route)])
    if seeds is not None:
        have = set(zip(first["method"], first["train_seed"], strict=True))
        missing = [f"{m} seed {s}" for m in registry.learners() for s in seeds if (m, s) not in have]
        if missing:
            raise ValueError(
                f"no first training episode on {route} for {', '.join(missing)}: its budget ended "
                "before the episode did; allowed: a budget of at least the route's time limit"
            )
    out = summarise(first, ["method"], list(TABLE3_METRICS))
    out["paper"] = [paper()["table3"].get(m, (None,) * 4)[TABLE3_METRICS.index(k)]
                    for m, k in zip(out["method"], out["metric"], strict=True)]  # fmt: skip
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


def variant_table(evals, train_episodes=None, route: str = "route00"):
    """Per policy (each SIRL variant of :func:`variant_specs`, the sparse expert): evaluation TR, RC, collisions
    and red lights on ``route``; each variant's TR gain over the sparse expert in percent, paired by seed (as
    Table 1's); and over training the fusion weight ``w``, ``sigma_pi`` and the training episodes' TR. Mean, 95%
    CI and n over seeds."""
    import pandas as pd

    prior = registry.role("prior")

    def label(df):
        return np.where((df["method"] == prior) & ~_tagged(df), prior, df["variant"])

    e = evals[evals["eval_route"] == route].copy()
    e["policy"] = label(e)
    metrics = ["total_reward", "route_completion", "collisions", "red_lights"]
    out = [summarise(e, ["policy"], metrics)]
    seeds = per_seed(e, ["policy"], ["total_reward"]).pivot_table(index="train_seed", columns="policy",
                                                                 values="total_reward")  # fmt: skip
    if prior in seeds:
        level = abs(seeds[prior].mean())
        for pol in [c for c in seeds.columns if c != prior]:
            gain = 100 * (seeds[pol] - seeds[prior]) / level if level > 0 else seeds[pol] * np.nan
            mean, half, n = mean_ci(gain)
            row = {"policy": pol, "metric": "tr_gain_over_sparse_pct", "mean": mean, "ci95": half, "n": n}
            out.append(pd.DataFrame([row]))
    if train_episodes is not None and len(train_episodes):
        t = train_episodes[train_episodes["method"] == registry.role("ours")].copy()
        t["policy"] = label(t)
        t = t.rename(columns={"total_reward": "train_total_reward"})
        out.append(summarise(t, ["policy"], ["w", "sigma_pi", "train_total_reward"]))
    out = pd.concat(out, ignore_index=True).sort_values(["policy", "metric"]).reset_index(drop=True)
    return out.assign(paper=None)  # not in the paper


ABLATION_COLUMNS = (
    "config", "n_seeds", "eval_episodes", "tr_mean", "tr_ci_low", "tr_ci_high", "tr_iqm", "tr_iqm_ci_low",
    "tr_iqm_ci_high", "tr_gain_pct", "tr_gain_ci_low", "tr_gain_ci_high", "prob_improvement", "driving_score",
    "collisions", "red_lights", "w", "sigma_pi",
)  # fmt: skip
ABLATION_EXTRA = ("collisions_vehicle", "collisions_pedestrian", "collisions_static", "outside_route_lanes",
                  "route_completion", "steps", "penalised_steps", "penalised_share")  # fmt: skip


def _tagged(df):
    """Whether each row's run has a variant label (a column the runs without any lack)."""
    return df["variant"].notna() if "variant" in df else np.zeros(len(df), dtype=bool)


def policy_names(df):
    """Each row's policy: a learner's run by its variant; an expert's run by its variant where it has one (an
    expert driven with options of its own, e.g. the sparse expert with flagged queries: a policy beside the
    baseline, not the baseline), else by its method, so that the prior's name is the baseline alone."""
    learns = df["method"].map(lambda m: registry.get(m).learns).to_numpy(dtype=bool)
    variant = df["variant"] if "variant" in df else df["method"]
    return np.where(learns | _tagged(df), variant, df["method"])


def _by_config(evals, route: str):
    """The episodes on ``route``, named in ``config`` (:func:`policy_names`)."""
    e = evals[evals["eval_route"] == route].copy()
    e["config"] = policy_names(e)
    return e


def ablation_table(evals, train_episodes=None, route: str = "route00", reps: int = 2000):
    """One row per policy (each SIRL variant, its ``[rl-only]`` deployment where present, the experts) on
    ``route``: :data:`ABLATION_COLUMNS` then :data:`ABLATION_EXTRA` and the probability of improvement's interval.

    A run's score is the mean over its evaluation episodes. TR: mean and 95% Student-t CI over seeds; rliable's
    IQM with a stratified bootstrap CI (runs x 1 task); the gain over the sparse expert in percent, paired by
    seed (as Table 1's) with its Student-t CI; rliable's probability of improvement over the sparse expert. The
    sparse expert's side of each pair is its mean over the same episodes (episode seeds) as the policy's.
    Safety and episode columns: means over seeds. ``w`` and ``sigma_pi``: means over the training episodes.
    The probability of improvement is left empty with fewer than 2 paired seeds.

    Where TR comes from: ``penalised_steps``, an episode's steps off the desired pose
    (:func:`sirl.experiments.stats.penalised_steps`; mean over seeds), and ``penalised_share``, that over
    ``steps``. A policy gains TR by fewer penalised steps per step driven (steering closer to the route) or by
    fewer steps (driving faster).
    """
    import pandas as pd

    prior = registry.role("prior")
    e = _by_config(evals, route)
    e["penalised_steps"] = penalised_steps(e["total_reward"], e["route_completion"])
    per_episode = [m for m in ABLATION_EXTRA if m != "penalised_share"]  # the share: a ratio of means, below
    metrics = ["total_reward", "driving_score", "collisions", "red_lights", *per_episode]
    seeds = per_seed(e, ["config"], metrics)
    episodes = e.groupby(["config", "train_seed"]).size().groupby("config").min()
    prior_episodes = e.loc[e["config"] == prior, ["train_seed", "seed", "total_reward"]]
    train = None
    if train_episodes is not None and len(train_episodes):
        train = train_episodes[train_episodes["method"] == registry.role("ours")].groupby("variant")[["w", "sigma_pi"]]
        train = train.mean()
    rows = []
    for config, g in seeds.groupby("config", sort=False):
        tr = g.set_index("train_seed")["total_reward"]
        mean, half, n = mean_ci(tr)
        scores = tr.to_numpy()[:, None]
        point, lo, hi = iqm_ci(scores, reps=reps)
        row = {"config": config, "n_seeds": n, "eval_episodes": int(episodes[config]), "tr_mean": mean,
               "tr_ci_low": mean - half, "tr_ci_high": mean + half, "tr_iqm": point, "tr_iqm_ci_low": lo,
               "tr_iqm_ci_high": hi}  # fmt: skip
        # the prior on this policy's own episodes (an rl-only deployment drives the first few of them)
        paired = e.loc[e["config"] == config, ["train_seed", "seed"]].merge(prior_episodes, on=["train_seed", "seed"])
        ref = paired.groupby("train_seed")["total_reward"].mean()
        common = tr.index.intersection(ref.index)
        level = abs(ref.loc[common].mean()) if len(common) else 0.0
        if config != prior and len(common) and level > 0:
            gm, gh, _ = mean_ci(100 * (tr.loc[common] - ref.loc[common]) / level)
            row.update(tr_gain_pct=gm, tr_gain_ci_low=gm - gh, tr_gain_ci_high=gm + gh)
            if len(common) >= 2:  # with one seed a side it is 0, 0.5 or 1: a comparison, not a probability
                ours, theirs = (x.loc[common].to_numpy()[:, None] for x in (tr, ref))
                p_imp, p_lo, p_hi = probability_of_improvement(ours, theirs, reps=reps)
                row.update(prob_improvement=p_imp, prob_improvement_ci_low=p_lo, prob_improvement_ci_high=p_hi)
        for m in metrics[1:]:
            row[m] = float(g[m].mean())
        row["penalised_share"] = row["penalised_steps"] / row["steps"]
        base = str(config).removesuffix(RL_ONLY)
        if train is not None and base in train.index:
            row["w"], row["sigma_pi"] = (float(train.loc[base, k]) for k in ("w", "sigma_pi"))
        rows.append(row)
    columns = [*ABLATION_COLUMNS, *ABLATION_EXTRA, "prob_improvement_ci_low", "prob_improvement_ci_high"]
    return pd.DataFrame(rows).reindex(columns=columns)


SAFE_SIRL_COLUMNS = (
    "policy", "n_seeds", "eval_episodes", "tr_mean", "tr_gain_pct", "tr_gain_ci_low", "tr_gain_ci_high",
    "driving_score", "collisions", "collisions_pedestrian", "red_lights", "train_collisions", "train_red_lights",
)  # fmt: skip
SAFE_SIRL_EXTRA = ("train_route", "eval_route", "tr_ci_low", "tr_ci_high", "prob_improvement", "collisions_vehicle",
                   "collisions_static", "route_completion", "steps", "w", "train_episodes",
                   "expert_train_collisions", "expert_train_red_lights", "penalised_steps",
                   "penalised_share")  # fmt: skip


PAIRED_COLUMNS = (
    "config", "n_seeds", "pairs", "tr_diff", "tr_diff_sd", "tr_diff_se", "better", "worse", "collisions_diff",
    "red_lights_diff", "driving_score_diff",
)  # fmt: skip


def paired_episodes(evals, route: str = "route00"):
    """Each policy against the sparse expert, episode by episode, on ``route``: :data:`PAIRED_COLUMNS`, one row per
    policy (named as in :func:`ablation_table`) in the order of ``evals``, the sparse expert itself left out.

    A pair is one evaluation episode of a policy's run and the sparse expert's episode of the same training seed and
    episode seed (the same traffic, pedestrians and lights). ``tr_diff`` is the mean over the pairs of the policy's
    TR less the expert's, with its sample standard deviation and standard error (sd / sqrt(pairs)); ``better`` and
    ``worse`` count the pairs where the policy's TR is above and below. The pairs of all seeds are pooled, so the
    standard error ignores the seed level: a screen's measure of the noise, where the claims rest on the seeds
    (:func:`ablation_table`'s gain and its interval). ``*_diff``: the same mean difference for the safety metrics.
    """
    import pandas as pd

    prior = registry.role("prior")
    e = _by_config(evals, route)
    metrics = ["total_reward", "collisions", "red_lights", "driving_score"]
    expert = e.loc[e["config"] == prior, ["train_seed", "seed", *metrics]]
    if expert.duplicated(["train_seed", "seed"]).any():
        raise ValueError(f"the sparse expert drives an episode seed twice for one training seed on {route}")
    rows = []
    for config, g in e[e["config"] != prior].groupby("config", sort=False):
        both = g.merge(expert, on=["train_seed", "seed"], suffixes=("", "_expert"), validate="one_to_one")
        d = {m: both[m] - both[f"{m}_expert"] for m in metrics}
        n, tr = len(both), d["total_reward"]
        sd = float(tr.std(ddof=1)) if n > 1 else float("nan")
        se = sd / np.sqrt(n) if n > 1 else float("nan")
        rows.append({"config": config, "n_seeds": both["train_seed"].nunique(), "pairs": n,
                     "tr_diff": float(tr.mean()) if n else float("nan"), "tr_diff_sd": sd, "tr_diff_se": se,
                     "better": int((tr > 0).sum()), "worse": int((tr < 0).sum()),
                     **{f"{m}_diff": float(d[m].mean()) if n else float("nan") for m in metrics[1:]}})  # fmt: skip
    return pd.DataFrame(rows, columns=list(PAIRED_COLUMNS))


MECHANISM_METRICS = ("total_reward", "driving_score", "collisions", *SAFETY_KINDS)
MECHANISM_TRAIN = ("collisions", "red_lights")  # summed over each run's training episodes
MECHANISM_COLUMNS = (
    "mechanism", "with", "without", "n_seeds", "eval_episodes", "tr_gain_pts", "tr_gain_pts_ci_low",
    "tr_gain_pts_ci_high", "seeds_better", "seeds_worse",
    *(f"{m}_{s}" for m in MECHANISM_METRICS for s in ("diff", "ci95")),
    *(f"train_{m}_{s}" for m in MECHANISM_TRAIN for s in ("diff", "ci95")),
)  # fmt: skip


def mechanism_effects(evals, contrasts, train_episodes=None, route: str = "route00", policies=None,
                      eval_route: str | None = None):  # fmt: skip
    """What each mechanism brings: one row per contrast ``(mechanism, with, without)``, two policies (named as in
    :func:`ablation_table`: a learner's run by its variant, an expert's by its method) that differ in that
    mechanism alone, each trained on ``route`` and evaluated on ``eval_route`` (default ``route``).
    :data:`MECHANISM_COLUMNS`.

    Paired by seed on the same episodes: for each training seed both have, the mean over the evaluation episodes
    both drive (the same episode seeds) of ``with`` less ``without``; then the mean and the half-width of the 95%
    Student-t CI over seeds (``*_diff``, ``*_ci95``) for TR and each safety metric. ``tr_gain_pts``: TR's
    difference in points of the gain over the sparse expert (100 x the difference / |the expert's mean TR on
    those episodes|, as :func:`ablation_table`'s gain), with its CI; ``seeds_better`` / ``seeds_worse``: the seeds
    where ``with``'s TR is above / below. ``train_*``: the same paired difference of each run's training
    collisions and red lights, summed over its training episodes (a run has as many as it drives in its steps).
    A contrast with a side not run yet has ``n_seeds`` 0. ``policies``: the names allowed (e.g. a study's); a
    name outside them raises ``ValueError``.
    """
    import pandas as pd

    contrasts = [tuple(c) for c in contrasts]
    for c in contrasts:
        if len(c) != 3 or not all(isinstance(x, str) for x in c) or c[1] == c[2]:
            raise ValueError(f"contrasts: bad value {list(c)!r}; allowed: [mechanism, with, without], "
                             "three strings with two different policies")  # fmt: skip
        bad = [x for x in c[1:] if policies is not None and x not in policies]
        if bad:
            raise ValueError(f"contrasts: unknown policy {bad[0]!r}; allowed: {sorted(policies)}")
    e = _by_config(evals[evals["train_route"] == route], eval_route or route)
    cols = ["train_seed", "seed", *MECHANISM_METRICS]
    expert = e.loc[e["config"] == registry.role("prior"), ["train_seed", "seed", "total_reward"]]
    runs = None
    if train_episodes is not None and len(train_episodes):
        t = train_episodes[(train_episodes["train_route"] == route)
                           & (train_episodes["method"] == registry.role("ours"))]  # fmt: skip
        runs = t.groupby(["variant", "train_seed"])[list(MECHANISM_TRAIN)].sum()
    rows = []
    for mechanism, with_, without in contrasts:
        row = {"mechanism": mechanism, "with": with_, "without": without, "n_seeds": 0}
        both = e.loc[e["config"] == with_, cols].merge(e.loc[e["config"] == without, cols], on=["train_seed", "seed"],
                                                        suffixes=("", "_without"), validate="one_to_one")  # fmt: skip
        if len(both):
            seeds = both.groupby("train_seed")
            d = {m: seeds[m].mean() - seeds[f"{m}_without"].mean() for m in MECHANISM_METRICS}
            tr = d["total_reward"]
            row.update(n_seeds=len(tr), eval_episodes=int(seeds.size().min()), seeds_better=int((tr > 0).sum()),
                       seeds_worse=int((tr < 0).sum()))  # fmt: skip
            for m in MECHANISM_METRICS:
                row[f"{m}_diff"], row[f"{m}_ci95"], _ = mean_ci(d[m])
            ref = both[["train_seed", "seed"]].merge(expert, on=["train_seed", "seed"])
            level = abs(ref.groupby("train_seed")["total_reward"].mean().mean()) if len(ref) else 0.0
            if level > 0:
                gm, gh, _ = mean_ci(100 * tr / level)
                row.update(tr_gain_pts=gm, tr_gain_pts_ci_low=gm - gh, tr_gain_pts_ci_high=gm + gh)
            if runs is not None and {with_, without} <= set(runs.index.get_level_values("variant")):
                a, b = runs.loc[with_], runs.loc[without]  # per training seed; an expert has no training episodes
                common = a.index.intersection(b.index).intersection(tr.index)
                for m in MECHANISM_TRAIN:
                    row[f"train_{m}_diff"], row[f"train_{m}_ci95"], _ = mean_ci(a.loc[common, m] - b.loc[common, m])
        rows.append(row)
    return pd.DataFrame(rows).reindex(columns=list(MECHANISM_COLUMNS))


def safe_sirl_table(evals, train_episodes, train_route: str = "route00", eval_route: str | None = None,
                    reps: int = 2000):  # fmt: skip
    """One row per policy trained on ``train_route`` and evaluated on ``eval_route`` (default the same):
    :data:`SAFE_SIRL_COLUMNS` then :data:`SAFE_SIRL_EXTRA`; the evaluation columns as :func:`ablation_table`'s
    (TR's gain over the sparse expert paired by seed, safety means over seeds).

    Safe while learning: ``train_collisions`` and ``train_red_lights`` are each run's sums over its training
    episodes (mean over seeds; ``train_episodes`` their number), and ``expert_train_*`` what the sparse expert
    makes in as many episodes (its mean per evaluation episode on the training route, times that number).
    """

    eval_route = train_route if eval_route is None else eval_route
    e = evals[evals["train_route"] == train_route]
    t = train_episodes[train_episodes["train_route"] == train_route] if len(train_episodes) else train_episodes
    table = ablation_table(e, t, route=eval_route, reps=reps).rename(columns={"config": "policy"})
    table.insert(1, "train_route", train_route)
    table.insert(2, "eval_route", eval_route)
    prior = registry.role("prior")
    expert = evals[(policy_names(evals) == prior) & (evals["train_route"] == train_route)
                   & (evals["eval_route"] == train_route)]  # fmt: skip
    rate = {k: float(per_seed(expert, ["method"], [k])[k].mean()) if len(expert) else float("nan")
            for k in ("collisions", "red_lights")}  # fmt: skip
    if len(t):
        ours = t[t["method"] == registry.role("ours")]
        runs = ours.groupby(["variant", "train_seed"]).agg(
            train_collisions=("collisions", "sum"), train_red_lights=("red_lights", "sum"),
            train_episodes=("collisions", "size"))  # fmt: skip
        means = runs.groupby("variant").mean()
        for col in means.columns:
            table[col] = table["policy"].map(means[col])
        table["expert_train_collisions"] = table["train_episodes"] * rate["collisions"]
        table["expert_train_red_lights"] = table["train_episodes"] * rate["red_lights"]
    return table.reindex(columns=[*SAFE_SIRL_COLUMNS, *SAFE_SIRL_EXTRA])


PENALISED_SPLIT_COLUMNS = ("policy", "train_route", "n_seeds", "episodes", "tr_mean", "steps", "penalised",
                           "flagged_share", "penalised_flagged_share", "penalised_stopped_share",
                           "penalised_rate_flagged", "penalised_rate_unflagged", "w_unflagged", "ceiling_tr",
                           "ceiling_gain_pct")  # fmt: skip


def penalised_split_table(where):
    """Where each policy's penalised steps fall, from :func:`sirl.experiments.penalised_where_runs`' rows (each on
    its training route): one row per policy (a learning run's variant, an expert's method) and training route.

    ``n_seeds`` runs and their ``episodes``; means per episode of ``tr_mean``, ``steps`` and ``penalised`` (steps
    off the desired pose); over all its episodes' steps, ``flagged_share`` (the steps the prior flags a hazard:
    where a SIRL with ``sigma_psi_hazard`` holds phi at the prior), ``penalised_flagged_share`` and
    ``penalised_stopped_share`` (of the penalised steps, those on flagged steps and those at a standstill), and the
    penalised rates per flagged and per unflagged step; ``w_unflagged``, the mean over episodes of the fusion
    weight on the unflagged steps. ``ceiling_tr``: the mean TR of the same episodes without a penalised unflagged
    step (:func:`sirl.experiments.stats.total_reward_of`), the most that steering better on the unflagged steps
    alone could bring on those states; ``ceiling_gain_pct``: that over ``tr_mean``, in %.
    """
    import pandas as pd

    from sirl.experiments.stats import total_reward_of

    if where.empty:
        return pd.DataFrame(columns=list(PENALISED_SPLIT_COLUMNS))
    w = pd.concat([_by_config(where, r) for r in where["eval_route"].unique()]).rename(columns={"config": "policy"})
    w["ceiling_tr"] = total_reward_of(w["penalised_flagged"], w["route_completion"])
    rows = []
    for (policy, route), g in w.groupby(["policy", "train_route"], sort=False):
        sums = g[["steps", "flagged", "penalised", "penalised_flagged", "penalised_stopped"]].sum()
        unflagged = sums["steps"] - sums["flagged"]
        tr, ceiling = float(g["total_reward"].mean()), float(g["ceiling_tr"].mean())
        rows.append({"policy": policy, "train_route": route, "n_seeds": g["train_seed"].nunique(),
                     "episodes": len(g), "tr_mean": tr, "steps": float(g["steps"].mean()),
                     "penalised": float(g["penalised"].mean()), "flagged_share": _ratio(sums["flagged"], sums["steps"]),
                     "penalised_flagged_share": _ratio(sums["penalised_flagged"], sums["penalised"]),
                     "penalised_stopped_share": _ratio(sums["penalised_stopped"], sums["penalised"]),
                     "penalised_rate_flagged": _ratio(sums["penalised_flagged"], sums["flagged"]),
                     "penalised_rate_unflagged": _ratio(sums["penalised"] - sums["penalised_flagged"], unflagged),
                     "w_unflagged": float(g["w_unflagged"].mean()), "ceiling_tr": ceiling,
                     "ceiling_gain_pct": 100.0 * (_ratio(ceiling, tr) - 1.0)})  # fmt: skip
    return pd.DataFrame(rows, columns=list(PENALISED_SPLIT_COLUMNS))


def _ratio(a, b) -> float:
    """``a / b``, NaN where ``b`` is 0 (a share of nothing)."""
    return float(a) / float(b) if b else float("nan")


MIN_SEEDS = 5


def safe_sirl_verdicts(table, prior: str | None = None, goal_pct: float | None = None, min_seeds: int = MIN_SEEDS):
    """The safe-SIRL goal checked per learning policy of a :func:`safe_sirl_table`, against ``prior`` (default
    the registry's prior) on the same episodes.

    ``tr_goal``: at least ``min_seeds`` seeds, a TR gain of at least ``goal_pct`` (default the paper's,
    ``configs/paper.yaml``) and its CI's low end above 0.
    ``worse_than_the_expert_on``: the driving score if lower than the prior's, and each collision kind and red
    lights where the mean is higher. ``worse_while_learning_on``: training collisions or red lights above what
    the prior makes in as many episodes. Comparisons of means (the CIs are in the table beside them), with means
    within :data:`TIE` of each other equal.
    """
    import pandas as pd

    prior = prior or registry.role("prior")
    goal_pct = paper()["tr_gain_over_sparse_pct"] if goal_pct is None else goal_pct
    rows = table.set_index("policy")
    if prior not in rows.index:
        raise ValueError(f"safe_sirl_verdicts: no row for the prior {prior!r}; policies: {sorted(rows.index)}")
    ref = rows.loc[prior]
    out = []
    for policy, r in rows.iterrows():
        if policy in registry.experts():
            continue
        goal = meets_tr_goal(r["n_seeds"], r["tr_gain_pct"], r["tr_gain_ci_low"], goal_pct, min_seeds)
        out.append({"policy": policy, "n_seeds": r["n_seeds"], "tr_gain_pct": r["tr_gain_pct"],
                    "tr_gain_ci_low": r["tr_gain_ci_low"], "tr_goal": bool(goal),
                    "worse_than_the_expert_on": _worse_by_means(r, ref),
                    "worse_while_learning_on": _worse_while_learning(r) if _trained(r) else np.nan})  # fmt: skip
    return pd.DataFrame(out)


VERDICT_COUNTS = ("driving_score", *SAFETY_KINDS)  # what "no less safe" compares with the prior


def _worse_by_means(r, ref) -> str:
    """The counts of :data:`VERDICT_COUNTS` where ``r``'s mean is worse than ``ref``'s (the driving score lower, a
    collision kind or red lights higher; within :data:`TIE` equal), or "nothing"."""
    return ", ".join(m for m in VERDICT_COUNTS if worse_side(m, r[m] - ref[m], 0.0)[0] > TIE) or "nothing"


def _trained(r) -> bool:
    """Whether ``r`` has training sums (not a policy that does not learn, e.g. an expert driven with options)."""
    return bool(np.isfinite(r.get("train_collisions", np.nan)))


def _worse_while_learning(r) -> str:
    """``collisions`` and/or ``red_lights`` where ``r``'s ``train_*`` is above its ``expert_train_*``, or "nothing"."""
    learning = [k for k in ("collisions", "red_lights") if r[f"train_{k}"] > r[f"expert_train_{k}"] + TIE]
    return ", ".join(learning) or "nothing"


def _ci_verdicts(r) -> tuple[str, str]:
    """``(shown_worse_on, not_shown_at_most_on)`` of a paired difference's row (``METRIC_diff``, ``METRIC_ci95``
    for each of :data:`VERDICT_COUNTS`): the counts whose CI lies wholly on the worse side, and those whose CI
    reaches it (:func:`safety_ci_verdicts`)."""
    ci = {m: worse_side(m, r[f"{m}_diff"], r[f"{m}_ci95"]) for m in VERDICT_COUNTS}
    worse = ", ".join(m for m, (low, _) in ci.items() if low > TIE) or "nothing"
    return worse, ", ".join(m for m, (_, high) in ci.items() if high > TIE) or "nothing"


def safety_ci_verdicts(gaps):
    """The safety verdicts of :func:`safe_sirl_verdicts` read with the CIs instead of the means, for rows of
    :func:`mechanism_effects` whose ``without`` is the prior (a policy less its prior, paired by seed on the same
    episodes). Per row two readings of "no less safe": ``shown_worse_on``, the counts whose 95% CI lies wholly
    on the worse side (a collision kind or red lights above 0, the driving score below 0), and
    ``not_shown_at_most_on``, those whose CI reaches the worse side (the strict reading: a count's upper end
    above 0, the driving score's lower end below 0). Each "nothing" when none; NaN with fewer than 2 seeds."""
    worse, unsure = [], []
    for _, r in gaps.iterrows():
        if not r["n_seeds"] >= 2:
            worse.append(np.nan)
            unsure.append(np.nan)
            continue
        shown, reached = _ci_verdicts(r)
        worse.append(shown)
        unsure.append(reached)
    return gaps.assign(shown_worse_on=worse, not_shown_at_most_on=unsure)


def meets_tr_goal(n_seeds, gain_pct, ci_low, goal_pct: float, min_seeds: int = MIN_SEEDS) -> bool:
    """The safe-SIRL TR goal: at least ``min_seeds`` seeds, a gain of at least ``goal_pct`` and a CI above 0."""
    return bool(n_seeds >= min_seeds and gain_pct >= goal_pct and ci_low > 0)


POOLED_SAFETY = ("driving_score", "collisions", *SAFETY_KINDS)  # per episode, the policy's and the expert's
POOLED_TRAINING = ("train_collisions", "train_red_lights")  # sums over the routes' runs, and the expert's
SAFE_SIRL_POOLED_COLUMNS = ("policy", "routes", "n_seeds", "tr_gain_pct", "tr_gain_ci_low", "tr_gain_ci_high",
                            "goal_pct", "tr_goal", *(c for m in (*POOLED_SAFETY, *POOLED_TRAINING)
                                                     for c in (m, f"expert_{m}")),
                            "worse_than_the_expert_on", "worse_while_learning_on", "shown_worse_on",
                            "not_shown_at_most_on")  # fmt: skip


def safe_sirl_pooled(evals, policies, routes, goal_pct: float | None = None, min_seeds: int = MIN_SEEDS,
                     train_episodes=None):  # fmt: skip
    """The paper's statistic for each of ``policies`` (variant labels), each trained and driven on every one of
    ``routes``, and the whole safe-SIRL goal read over the same routes together. One row per policy,
    :data:`SAFE_SIRL_POOLED_COLUMNS`; a policy without a seed run on every route: ``n_seeds`` 0, NaN.

    Over the seeds both the policy and the sparse expert have run on every route: TR's gain over the sparse expert,
    the sums over the routes (:func:`pooled_gain_pct`), with its mean and Student-t 95% CI over those seeds;
    ``tr_goal`` as :func:`safe_sirl_verdicts`' (``goal_pct`` default the paper's). Safety (:data:`POOLED_SAFETY`):
    the policy's and the expert's means per episode over those seeds and routes, and the verdicts of
    :func:`safe_sirl_verdicts` (``worse_than_the_expert_on``, by means) and of :func:`safety_ci_verdicts`
    (``shown_worse_on`` and ``not_shown_at_most_on``, with the CI over seeds of each seed's mean over the routes of
    the policy less the expert, paired on the same episodes). Safe while learning, with ``train_episodes`` (the
    study's training episodes; else NaN): ``train_collisions`` and ``train_red_lights``, each seed's sums over its
    runs on the routes (mean over seeds), against ``expert_train_*``, what the sparse expert makes in as many
    episodes on each route (its mean per evaluation episode there, over all its seeds, as :func:`safe_sirl_table`),
    summed over the routes; ``worse_while_learning_on`` compares them."""
    import pandas as pd

    prior = registry.role("prior")
    goal_pct = paper()["tr_gain_over_sparse_pct"] if goal_pct is None else goal_pct
    routes = list(routes)
    e = evals[(evals["eval_route"] == evals["train_route"]) & evals["train_route"].isin(routes)]
    e = e.assign(policy=policy_names(e))
    seeds = per_seed(e, ["policy", "train_route"], ["total_reward", *POOLED_SAFETY])
    sums = _pooled_training(e, train_episodes, routes, prior)
    rows = []
    for policy in policies:
        s = seeds[seeds["policy"].isin([policy, prior])]
        full = s.groupby("train_seed").filter(lambda g: len(g) == 2 * len(routes) and g["policy"].nunique() == 2)
        piv = full.pivot_table(index=["train_route", "train_seed"], columns="policy", values="total_reward")
        gain = pooled_gain_pct(piv, policy, prior) if len(full) else pd.Series(dtype=float)
        mean, half, n = mean_ci(gain) if len(gain) else (np.nan, np.nan, 0)
        row = {"policy": policy, "routes": ", ".join(routes), "n_seeds": n, "tr_gain_pct": mean,
               "tr_gain_ci_low": mean - half, "tr_gain_ci_high": mean + half, "goal_pct": goal_pct,
               "tr_goal": meets_tr_goal(n, mean, mean - half, goal_pct, min_seeds)}  # fmt: skip
        by_seed = {
            p: full[full["policy"] == p].groupby("train_seed")[list(POOLED_SAFETY)].mean() for p in (policy, prior)
        }
        diffs = by_seed[policy] - by_seed[prior]
        paired = {}  # each count's paired difference and CI half-width, as safety_ci_verdicts reads them
        for m in POOLED_SAFETY:
            row[m], row[f"expert_{m}"] = by_seed[policy][m].mean(), by_seed[prior][m].mean()
            paired[f"{m}_diff"], paired[f"{m}_ci95"] = mean_ci(diffs[m])[:2] if len(diffs) else (np.nan, np.nan)
        train = sums[sums["policy"] == policy].set_index("train_seed").reindex(by_seed[policy].index)
        for m in POOLED_TRAINING:  # NaN unless every seed has trained on every route
            row[m], row[f"expert_{m}"] = train[m].mean(skipna=False), train[f"expert_{m}"].mean(skipna=False)
        if n:
            row["worse_than_the_expert_on"] = _worse_by_means(row, {m: row[f"expert_{m}"] for m in VERDICT_COUNTS})
            trained = all(np.isfinite(row[m]) for m in POOLED_TRAINING)
            row["worse_while_learning_on"] = _worse_while_learning(row) if trained else np.nan
        if n >= 2:
            row["shown_worse_on"], row["not_shown_at_most_on"] = _ci_verdicts(paired)
        rows.append(row)
    return pd.DataFrame(rows, columns=list(SAFE_SIRL_POOLED_COLUMNS))


def _pooled_training(e, train_episodes, routes, prior):
    """Per policy and training seed, the training infractions summed over its runs on ``routes``, and what the
    sparse expert makes in as many episodes on each route, summed (:func:`safe_sirl_pooled`)."""
    import pandas as pd

    columns = ["policy", "train_seed", *(c for m in POOLED_TRAINING for c in (m, f"expert_{m}"))]
    if train_episodes is None or not len(train_episodes):
        return pd.DataFrame(columns=columns)
    expert = per_seed(e[e["policy"] == prior], ["train_route"], ["collisions", "red_lights"])
    rate = expert.groupby("train_route")[["collisions", "red_lights"]].mean()
    t = train_episodes[(train_episodes["method"] == registry.role("ours")) & train_episodes["train_route"].isin(routes)]
    runs = t.groupby(["variant", "train_route", "train_seed"]).agg(
        train_collisions=("collisions", "sum"), train_red_lights=("red_lights", "sum"),
        episodes=("collisions", "size")).reset_index()  # fmt: skip
    runs = runs[runs.groupby(["variant", "train_seed"])["train_route"].transform("nunique") == len(routes)]
    for m in ("collisions", "red_lights"):
        runs[f"expert_train_{m}"] = runs["episodes"] * runs["train_route"].map(rate[m])
    out = runs.groupby(["variant", "train_seed"])[columns[2:]].sum().reset_index()
    return out.rename(columns={"variant": "policy"})[columns]


def write_table(df, path) -> None:
    """``df`` to CSV at ``path``, atomically."""
    from pathlib import Path

    from sirl.atomic import write_csv_atomic

    write_csv_atomic(Path(path), df.to_dict("records"))


target_entropy_table = variant_table  # the target-entropy study's variants are labelled by their target


def show(long, digits: dict[str, int] | None = None):
    """A long table with ``ours`` = 'mean ± ci95' beside ``paper`` (``digits`` per metric; default 2)."""
    digits = {"w": 5, "sigma_pi": 3, **(digits or {})}
    ours = [fmt(m, c, digits.get(k, 2)) for m, c, k in zip(long["mean"], long["ci95"], long["metric"], strict=True)]
    keep = [c for c in long.columns if c not in ("mean", "ci95", "paper", "n")]
    return long[keep].assign(ours=ours, paper=long["paper"], n=long["n"])
