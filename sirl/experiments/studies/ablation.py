"""The ablation on route00 (``ablation_route00``; the fusion-space study's paired episodes too): one row per policy,
each SIRL variant's TR and safety beside the sparse expert's on the same episodes."""

from __future__ import annotations

import numpy as np

from sirl import registry
from sirl.experiments.probes import RL_ONLY
from sirl.experiments.stats import iqm_ci, mean_ci, penalised_steps, per_seed, probability_of_improvement
from sirl.experiments.studies import by_config

ABLATION_COLUMNS = (
    "config", "n_seeds", "eval_episodes", "tr_mean", "tr_ci_low", "tr_ci_high", "tr_iqm", "tr_iqm_ci_low",
    "tr_iqm_ci_high", "tr_gain_pct", "tr_gain_ci_low", "tr_gain_ci_high", "prob_improvement", "driving_score",
    "collisions", "red_lights", "w", "sigma_pi",
)  # fmt: skip


ABLATION_EXTRA = ("collisions_vehicle", "collisions_pedestrian", "collisions_static", "outside_route_lanes",
                  "route_completion", "steps", "penalised_steps", "penalised_share")  # fmt: skip


def paired_gain(e, config: str, reference: str, ours=None):
    """``(tr, ref, gain)``: ``config``'s mean TR per training seed (``ours`` where given, e.g. from
    :func:`per_seed`), ``reference``'s over the same episodes (episode seeds; an rl-only deployment drives the first
    few of them), both on the seeds they share, and TR's gain in percent of the reference's level (``100 (tr - ref) /
    |mean ref|``, as Table 1's), per seed; empty where they share none or the level is 0. ``e``: evaluation episodes
    with a ``config`` column (:func:`by_config`)."""
    mine = e.loc[e["config"] == config, ["train_seed", "seed"]]
    if ours is None:
        ours = e.loc[e["config"] == config].groupby("train_seed")["total_reward"].mean()
    theirs = e.loc[e["config"] == reference, ["train_seed", "seed", "total_reward"]]
    ref = mine.merge(theirs, on=["train_seed", "seed"]).groupby("train_seed")["total_reward"].mean()
    common = ours.index.intersection(ref.index)
    level = abs(ref.loc[common].mean()) if len(common) else 0.0
    gain = 100 * (ours.loc[common] - ref.loc[common]) / level if level > 0 else ours.iloc[:0]
    return ours.loc[common], ref.loc[common], gain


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
    e = by_config(evals, route)
    e["penalised_steps"] = penalised_steps(e["total_reward"], e["route_completion"])
    per_episode = [m for m in ABLATION_EXTRA if m != "penalised_share"]  # the share: a ratio of means, below
    metrics = ["total_reward", "driving_score", "collisions", "red_lights", *per_episode]
    seeds = per_seed(e, ["config"], metrics)
    episodes = e.groupby(["config", "train_seed"]).size().groupby("config").min()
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
        paired_tr, ref, gain = paired_gain(e, config, prior, ours=tr)
        if config != prior and len(gain):
            gm, gh, _ = mean_ci(gain)
            row.update(tr_gain_pct=gm, tr_gain_ci_low=gm - gh, tr_gain_ci_high=gm + gh)
            if len(gain) >= 2:  # with one seed a side it is 0, 0.5 or 1: a comparison, not a probability
                ours, theirs = (x.to_numpy()[:, None] for x in (paired_tr, ref))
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
    e = by_config(evals, route)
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
