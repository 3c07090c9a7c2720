"""The safe-SIRL study's tables (``safe_sirl``): its policies beside the sparse expert on each route, the goal's
verdicts by means and with CIs, over the training routes together, what each mechanism brings and where the
penalised steps fall."""

from __future__ import annotations

import numpy as np

from sirl import registry
from sirl.experiments.config import paper
from sirl.experiments.probes import RL_ONLY
from sirl.experiments.stats import SAFETY_KINDS, TIE, mean_ci, per_seed, rate_ratio_ci, worse_side
from sirl.experiments.studies import by_config, policy_names
from sirl.experiments.studies.ablation import ablation_table, paired_gain
from sirl.experiments.tables import pooled_gain_pct

SAFE_SIRL_COLUMNS = (
    "policy", "n_seeds", "eval_episodes", "tr_mean", "tr_gain_pct", "tr_gain_ci_low", "tr_gain_ci_high",
    "driving_score", "collisions", "collisions_pedestrian", "red_lights", "train_collisions", "train_red_lights",
)  # fmt: skip


SAFE_SIRL_EXTRA = ("train_route", "eval_route", "tr_ci_low", "tr_ci_high", "prob_improvement", "collisions_vehicle",
                   "collisions_static", "route_completion", "steps", "w", "train_episodes",
                   "expert_train_collisions", "expert_train_red_lights", "penalised_steps",
                   "penalised_share", "own_prior", "own_prior_n_seeds", "own_prior_gain_pct", "own_prior_gain_ci_low",
                   "own_prior_gain_ci_high")  # fmt: skip


MECHANISM_METRICS = ("total_reward", "driving_score", "collisions", *SAFETY_KINDS)


MECHANISM_TRAIN = ("collisions", "red_lights")  # summed over each run's training episodes


MECHANISM_COLUMNS = (
    "mechanism", "with", "without", "n_seeds", "eval_episodes", "tr_gain_pts", "tr_gain_pts_ci_low",
    "tr_gain_pts_ci_high", "seeds_better", "seeds_worse",
    *(f"{m}_{s}" for m in MECHANISM_METRICS for s in ("diff", "ci95")),
    *(f"train_{m}_{s}" for m in MECHANISM_TRAIN for s in ("diff", "ci95")),
    *(f"{k}_{s}" for k in SAFETY_KINDS for s in ("events", "events_without")),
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
    e = by_config(evals[evals["train_route"] == route], eval_route or route)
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
            for k in SAFETY_KINDS:  # the rare events as counts on the same episodes, read with exact tests
                row[f"{k}_events"], row[f"{k}_events_without"] = int(both[k].sum()), int(both[f"{k}_without"].sum())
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
                    reps: int = 2000, own_priors: dict[str, str] | None = None):  # fmt: skip
    """One row per policy trained on ``train_route`` and evaluated on ``eval_route`` (default the same):
    :data:`SAFE_SIRL_COLUMNS` then :data:`SAFE_SIRL_EXTRA`; the evaluation columns as :func:`ablation_table`'s
    (TR's gain over the sparse expert paired by seed, safety means over seeds).

    Safe while learning: ``train_collisions`` and ``train_red_lights`` are each run's sums over its training
    episodes (mean over seeds; ``train_episodes`` their number), and ``expert_train_*`` what the sparse expert
    makes in as many episodes (its mean per evaluation episode on the training route, times that number).

    Beside its own prior: ``own_prior``, the expert a learning policy's prior drives as (``own_priors[policy]``, e.g.
    the sparse expert with the options its prior has; default the sparse expert), and TR's gain over it on the same
    episodes, paired by seed as the gain over the sparse expert (``own_prior_gain_*``, Student-t over
    ``own_prior_n_seeds``); NaN where it has not driven them.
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
    own_priors, own_columns = own_priors or {}, list(SAFE_SIRL_EXTRA[-5:])
    table = table.assign(**{c: np.nan for c in own_columns}).astype({"own_prior": object})
    e_own = by_config(e, eval_route)
    for i, policy in table["policy"].items():
        if policy in registry.experts():
            continue
        own = own_priors.get(str(policy).removesuffix(RL_ONLY), prior)
        gain = paired_gain(e_own, policy, own)[2]
        gm, gh, n = mean_ci(gain) if len(gain) else (np.nan, np.nan, 0)
        table.loc[i, own_columns] = [own, n, gm, gm - gh, gm + gh]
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
    w = pd.concat([by_config(where, r) for r in where["eval_route"].unique()]).rename(columns={"config": "policy"})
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
    """``(shown_worse_on, not_shown_at_most_on)`` of a paired difference's row: the counts of :data:`VERDICT_COUNTS`
    shown worse, and those not shown at most the reference's (:func:`safety_ci_verdicts`).

    The driving score by its Student-t CI over seeds (``driving_score_diff``, ``driving_score_ci95``). Each rare
    event of :data:`SAFETY_KINDS` by the exact interval of its rate ratio on the same episodes (``KIND_events``,
    ``KIND_events_without``: :func:`sirl.experiments.stats.rate_ratio_ci`): shown worse where the interval lies above
    1; not shown at most where it reaches above 1, or where neither side has an event (nothing shows a rate at most
    another's then: a t-interval of zeros, [0, 0], would read as shown), or where the Student-t CI over seeds of the
    per-seed difference reaches the worse side (the exact test pools the seeds' episodes, so it speaks of these
    trained models; the seeds' spread is the t-CI's). A row without the event counts: its t-CI, a zero-width one
    read as not shown."""
    worse, unsure = [], []
    for m in VERDICT_COUNTS:
        if m in SAFETY_KINDS and f"{m}_events" in r and np.isfinite(r[f"{m}_events"]):
            _, low, high = rate_ratio_ci(int(r[f"{m}_events"]), int(r[f"{m}_events_without"]))
            shown, reached = low > 1, not high <= 1  # NaN (no event either side): not shown at most
            half = r.get(f"{m}_ci95", np.nan)
            if np.isfinite(half) and half > 0:  # the seeds' spread too: the exact test pools their episodes
                reached = reached or worse_side(m, r[f"{m}_diff"], half)[1] > TIE
        else:
            low, high = worse_side(m, r[f"{m}_diff"], r[f"{m}_ci95"])
            shown, reached = low > TIE, high > TIE or (m in SAFETY_KINDS and not r[f"{m}_ci95"] > 0)
        worse += [m] if shown else []
        unsure += [m] if reached else []
    return ", ".join(worse) or "nothing", ", ".join(unsure) or "nothing"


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
                            "not_shown_at_most_on", "own_prior", "own_prior_n_seeds", "own_prior_gain_pct",
                            "own_prior_gain_ci_low", "own_prior_gain_ci_high")  # fmt: skip


def safe_sirl_pooled(evals, policies, routes, goal_pct: float | None = None, min_seeds: int = MIN_SEEDS,
                     train_episodes=None, own_priors: dict[str, str] | None = None):  # fmt: skip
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
    summed over the routes; ``worse_while_learning_on`` compares them. Beside its own prior (``own_priors[policy]``,
    default the sparse expert): ``own_prior_gain_*``, the same statistic against it, over ``own_prior_n_seeds``."""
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
        full, gain = _pooled_gain(seeds, policy, prior, routes)
        mean, half, n = mean_ci(gain) if len(gain) else (np.nan, np.nan, 0)
        own = (own_priors or {}).get(policy, prior)
        own_gain = _pooled_gain(seeds, policy, own, routes)[1]
        om, oh, on = mean_ci(own_gain) if len(own_gain) else (np.nan, np.nan, 0)
        row = {"policy": policy, "routes": ", ".join(routes), "n_seeds": n, "tr_gain_pct": mean,
               "tr_gain_ci_low": mean - half, "tr_gain_ci_high": mean + half, "goal_pct": goal_pct,
               "tr_goal": meets_tr_goal(n, mean, mean - half, goal_pct, min_seeds), "own_prior": own,
               "own_prior_n_seeds": on, "own_prior_gain_pct": om, "own_prior_gain_ci_low": om - oh,
               "own_prior_gain_ci_high": om + oh}  # fmt: skip
        by_seed = {
            p: full[full["policy"] == p].groupby("train_seed")[list(POOLED_SAFETY)].mean() for p in (policy, prior)
        }
        diffs = by_seed[policy] - by_seed[prior]
        paired = {}  # each count's paired difference and CI half-width, as safety_ci_verdicts reads them
        for m in POOLED_SAFETY:
            row[m], row[f"expert_{m}"] = by_seed[policy][m].mean(), by_seed[prior][m].mean()
            paired[f"{m}_diff"], paired[f"{m}_ci95"] = mean_ci(diffs[m])[:2] if len(diffs) else (np.nan, np.nan)
        paired |= _event_counts(e[e["train_seed"].isin(by_seed[policy].index)], policy, prior)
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


def _pooled_gain(seeds, policy: str, reference: str, routes: list[str]):
    """``(full, gain)``: the per-seed rows of ``policy`` and ``reference`` over the seeds both ran on every one of
    ``routes``, and the paper's pooled gain per such seed (:func:`pooled_gain_pct`; empty without one)."""
    import pandas as pd

    s = seeds[seeds["policy"].isin([policy, reference])]
    full = s.groupby("train_seed").filter(lambda g: len(g) == 2 * len(routes) and g["policy"].nunique() == 2)
    piv = full.pivot_table(index=["train_route", "train_seed"], columns="policy", values="total_reward")
    return full, pooled_gain_pct(piv, policy, reference) if len(full) else pd.Series(dtype=float)


def _event_counts(e, policy: str, reference: str) -> dict[str, int]:
    """Each rare event of :data:`SAFETY_KINDS` summed over the episodes that ``policy`` and ``reference`` both drove
    (``KIND_events``, ``KIND_events_without``), as :func:`_ci_verdicts` reads them."""
    on = ["train_route", "train_seed", "eval_route", "seed"]
    both = e[e["policy"] == policy][[*on, *SAFETY_KINDS]].merge(
        e[e["policy"] == reference][[*on, *SAFETY_KINDS]], on=on, suffixes=("", "_without"), validate="one_to_one"
    )
    return {f"{k}_events{s}": int(both[f"{k}{s}"].sum()) for k in SAFETY_KINDS for s in ("", "_without")}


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
