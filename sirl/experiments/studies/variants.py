"""The variant studies' table (``beyond_target_entropy``, ``beyond_fusion_space``): a row per SIRL variant and the
sparse expert, long form as the paper's tables (:mod:`sirl.experiments.tables`)."""

from __future__ import annotations

import numpy as np

from sirl import registry
from sirl.experiments.stats import mean_ci, per_seed, summarise
from sirl.experiments.studies import tagged


def variant_table(evals, train_episodes=None, route: str = "route00"):
    """Per policy (each SIRL variant of :func:`variant_specs`, the sparse expert): evaluation TR, RC, collisions
    and red lights on ``route``; each variant's TR gain over the sparse expert in percent, paired by seed (as
    Table 1's); and over training the fusion weight ``w``, ``sigma_pi`` and the training episodes' TR. Mean, 95%
    CI and n over seeds."""
    import pandas as pd

    prior = registry.role("prior")

    def label(df):
        return np.where((df["method"] == prior) & ~tagged(df), prior, df["variant"])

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


target_entropy_table = variant_table  # the target-entropy study's variants are labelled by their target
