"""The tables of the studies beyond the paper, one module a study (the paper's own: :mod:`sirl.experiments.tables`):

- :mod:`~sirl.experiments.studies.variants`: a row per SIRL variant beside the sparse expert (the target-entropy and
  the fusion-space studies);
- :mod:`~sirl.experiments.studies.ablation`: the ablation on route00, and each policy against the sparse expert
  episode by episode (also the fusion-space study's);
- :mod:`~sirl.experiments.studies.safe_sirl`: the safe-SIRL study's tables, verdicts and mechanisms.

Here: how the studies name their policies. A study's run has a variant label in its tags (``variant``), a column
of the episode tables that the runs without any lack.
"""

from __future__ import annotations

import numpy as np

from sirl import registry


def tagged(df):
    """Whether each row's run has a variant label (a column the runs without any lack)."""
    return df["variant"].notna() if "variant" in df else np.zeros(len(df), dtype=bool)


def policy_names(df):
    """Each row's policy: a learner's run by its variant; an expert's run by its variant where it has one (an
    expert driven with options of its own, e.g. the sparse expert with flagged queries: a policy beside the
    baseline, not the baseline), else by its method, so that the prior's name is the baseline alone."""
    learns = df["method"].map(lambda m: registry.get(m).learns).to_numpy(dtype=bool)
    variant = df["variant"] if "variant" in df else df["method"]
    return np.where(learns | tagged(df), variant, df["method"])


def by_config(evals, route: str):
    """The episodes on ``route``, named in ``config`` (:func:`policy_names`)."""
    e = evals[evals["eval_route"] == route].copy()
    e["config"] = policy_names(e)
    return e
