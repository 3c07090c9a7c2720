"""The safe-SIRL confirmation's table (``configs/studies/safe_sirl_confirm.yaml``, its rule fixed there before any
run): the design against each reference on the same episodes, route by route, pooled over the training routes
(``all``), on ``test`` and on ``random``, with the statistics the pre-registration names.

A seed is the unit: its score is the mean over its episodes (``all``: over every training route's; ``test``: over
each training route's models on ``test``). TR's gain is Student-t over the seeds, with rliable's IQM (stratified
bootstrap) and the probability of improvement beside it. The safety counts are read on the pooled episodes as
counts with exact intervals (:func:`sirl.experiments.stats.rate_ratio_ci`), never as a t-interval of zeros.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from sirl.experiments import stats
from sirl.experiments.studies import policy_names

TRAINING_ROUTES = ("route00", "route01", "route02", "route03")
COUNTS = ("collisions_vehicle", "collisions_pedestrian", "collisions_static", "red_lights")
PAIR = ["train_route", "train_seed", "eval_route", "seed"]  # one episode, driven by the design and a reference


def _episodes(evals: pd.DataFrame, route: str) -> pd.DataFrame:
    """The episodes of ``route``: a training route's own; ``all``: every training route's own; ``test`` and
    ``random``: those evaluation routes, from whichever training routes drove them."""
    if route == "all":
        keep = evals["eval_route"].eq(evals["train_route"]) & evals["train_route"].isin(TRAINING_ROUTES)
    elif route in TRAINING_ROUTES:
        keep = evals["train_route"].eq(route) & evals["eval_route"].eq(route)
    else:
        keep = evals["eval_route"].eq(route)
    return evals[keep]


def paired(evals: pd.DataFrame, design: str, reference: str) -> pd.DataFrame:
    """The design's episodes joined with the reference's on the same episodes (``PAIR``): columns ``X`` (the
    design's) and ``X_ref``. An episode either side lacks is left out."""
    e = evals.assign(policy=policy_names(evals))
    metrics = ["total_reward", "driving_score", *COUNTS]
    ours = e[e["policy"] == design][[*PAIR, *metrics]]
    ref = e[e["policy"] == reference][[*PAIR, *metrics]]
    return ours.merge(ref, on=PAIR, suffixes=("", "_ref"))


def _training(train: pd.DataFrame | None, design: str, routes: tuple[str, ...]) -> dict[str, float]:
    """The design's training infractions per seed (summed over its runs on ``routes``), as means over seeds."""
    if train is None or train.empty:
        return {"train_collisions": np.nan, "train_red_lights": np.nan}
    t = train.assign(policy=policy_names(train))
    t = t[(t["policy"] == design) & t["train_route"].isin(routes)]
    per_seed = t.groupby("train_seed")[["collisions", "red_lights"]].sum()
    return {"train_collisions": float(per_seed["collisions"].mean()) if len(per_seed) else np.nan,
            "train_red_lights": float(per_seed["red_lights"].mean()) if len(per_seed) else np.nan}  # fmt: skip


def row(evals: pd.DataFrame, design: str, reference: str, route: str, train: pd.DataFrame | None = None) -> dict:
    """One row of the table: ``design`` against ``reference`` on ``route`` (see :func:`_episodes`)."""
    p = paired(_episodes(evals, route), design, reference)
    seeds = p.groupby("train_seed")[["total_reward", "total_reward_ref"]].mean()
    gains = 100 * (seeds["total_reward"] - seeds["total_reward_ref"]) / seeds["total_reward_ref"].abs()
    mean, half, n = stats.mean_ci(gains)
    out = {"policy": design, "reference": reference, "route": route, "n_seeds": n,
           "min_seed": int(seeds.index.min()) if n else np.nan,
           "eval_seed_min": int(p["seed"].min()) if len(p) else np.nan,
           "eval_seed_max": int(p["seed"].max()) if len(p) else np.nan,
           "eval_episodes": len(p), "tr_gain_pct": mean, "tr_gain_ci_low": mean - half,
           "tr_gain_ci_high": mean + half}  # fmt: skip
    if n >= 2:
        out["tr_iqm"], out["tr_iqm_ci_low"], out["tr_iqm_ci_high"] = stats.iqm_ci(seeds[["total_reward"]].to_numpy())
        out["p_improvement"] = stats.probability_of_improvement(
            seeds["total_reward"].to_numpy()[:, None], seeds["total_reward_ref"].to_numpy()[:, None]
        )[0]
    out["tr_verdict"] = ("confirmed" if n >= 2 and mean - half > 0 else "not confirmed") if n else "no runs"
    out["driving_score"], out["driving_score_ref"] = p["driving_score"].mean(), p["driving_score_ref"].mean()
    for c in COUNTS:
        ours, ref = int(p[c].sum()), int(p[f"{c}_ref"].sum())
        ratio, low, high = stats.rate_ratio_ci(ours, ref)
        out |= {c: ours / len(p) if len(p) else np.nan, f"{c}_ref": ref / len(p) if len(p) else np.nan,
                f"{c}_ratio": ratio, f"{c}_ratio_ci_low": low, f"{c}_ratio_ci_high": high,
                f"{c}_verdict": stats.rate_verdict(ours, ref) if len(p) else "no runs"}  # fmt: skip
    if len(p):
        out["red_lights_upper"] = stats.poisson_upper(int(p["red_lights"].sum()), len(p))
        out["red_lights_ref_upper"] = stats.poisson_upper(int(p["red_lights_ref"].sum()), len(p))
    routes = TRAINING_ROUTES if route == "all" else (route,) if route in TRAINING_ROUTES else ()
    return out | _training(train, design, routes)


def confirm_table(evals: pd.DataFrame, design: str, references: list[str], train: pd.DataFrame | None = None,
                  routes: tuple[str, ...] = (*TRAINING_ROUTES, "all", "test", "random")) -> pd.DataFrame:  # fmt: skip
    """``data/PROFILE/safe_sirl_confirm.csv``: a row per reference and route, and the headline verdict of the
    rule (``headline``: on the ``all`` row against the first reference, the paper's sparse expert)."""
    rows = [row(evals, design, ref, route, train) for ref in references for route in routes]
    table = pd.DataFrame(rows)
    worse = table[[f"{c}_verdict" for c in COUNTS]].eq("worse").any(axis=1)
    table["headline"] = ""
    head = (table["reference"] == references[0]) & (table["route"] == "all")
    table.loc[head, "headline"] = np.where(
        table.loc[head, "tr_verdict"].eq("confirmed") & ~worse[head], "confirmed", "not confirmed"
    )
    return table
