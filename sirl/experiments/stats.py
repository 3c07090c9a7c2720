"""Statistics over seeds: per-seed means of evaluation episodes, Student-t confidence intervals, verdicts.

A run's number is the mean over its evaluation episodes; a method's is the mean over seeds of those, with the
half-width of a 95% Student-t confidence interval over seeds.
"""

from __future__ import annotations

import numpy as np


def mean_ci(values, confidence: float = 0.95) -> tuple[float, float, int]:
    """Mean, half-width of the Student-t confidence interval, and n of the finite ``values``.

    The half-width is ``t_{(1+confidence)/2, n-1} * s / sqrt(n)`` with ``s`` the sample standard deviation;
    NaN for n < 2.
    """
    from scipy import stats

    if not 0 < confidence < 1:
        raise ValueError(f"confidence: bad value {confidence!r}; allowed: a number in (0, 1)")
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    n = x.size
    if n == 0:
        return float("nan"), float("nan"), 0
    if n < 2:
        return float(x.mean()), float("nan"), 1
    half = stats.t.ppf((1 + confidence) / 2, n - 1) * x.std(ddof=1) / np.sqrt(n)
    return float(x.mean()), float(half), n


def per_seed(df, by: list[str], metrics: list[str]):
    """Average the evaluation episodes of each run: one row per (``by``, ``train_seed``)."""
    return df.groupby([*by, "train_seed"], dropna=False)[metrics].mean().reset_index()


def summarise(df, by: list[str], metrics: list[str], confidence: float = 0.95):
    """Long table: ``by`` columns, ``metric``, ``mean``, ``ci95`` (half-width) and ``n`` (seeds)."""
    import pandas as pd

    seeds = per_seed(df, by, metrics)
    rows = []
    for keys, g in seeds.groupby(by, dropna=False, sort=False):
        keys = keys if isinstance(keys, tuple) else (keys,)
        for m in metrics:
            mean, half, n = mean_ci(g[m], confidence)
            rows.append({**dict(zip(by, keys, strict=True)), "metric": m, "mean": mean, "ci95": half, "n": n})
    return pd.DataFrame(rows)


def fmt(mean: float, half: float, digits: int = 2) -> str:
    """``mean ± half`` (just the mean where the interval is NaN; '-' where the mean is)."""
    if not np.isfinite(mean):
        return "-"
    return f"{mean:.{digits}f}" if not np.isfinite(half) else f"{mean:.{digits}f} ± {half:.{digits}f}"


def verdict(ours_mean: float, ours_ci: float, threshold: float, higher: bool = True) -> str:
    """Whether ``ours`` clears ``threshold``: 'agrees' if its 95% CI lies wholly on the claimed side, 'disagrees'
    if wholly on the other, 'inconclusive' otherwise (or with fewer than 2 seeds)."""
    if not np.isfinite(ours_mean) or not np.isfinite(ours_ci):
        return "inconclusive"
    lo, hi = ours_mean - ours_ci, ours_mean + ours_ci
    if higher:
        return "agrees" if lo > threshold else "disagrees" if hi < threshold else "inconclusive"
    return "agrees" if hi < threshold else "disagrees" if lo > threshold else "inconclusive"
