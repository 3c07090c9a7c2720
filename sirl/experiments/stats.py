"""Statistics over seeds: per-seed means of evaluation episodes, Student-t confidence intervals, verdicts, and
their text (:func:`fmt`, :func:`markdown_table`: the claims' and the report's tables).

A run's number is the mean over its evaluation episodes; a method's is the mean over seeds of those, with the
half-width of a 95% Student-t confidence interval over seeds.
"""

from __future__ import annotations

import math

import numpy as np


def mean_ci(values, confidence: float = 0.95) -> tuple[float, float, int]:
    """Mean, half-width of the Student-t confidence interval, and n of the finite ``values``.

    The half-width is ``t_{(1+confidence)/2, n-1} * s / sqrt(n)`` with ``s`` the sample standard deviation;
    NaN for n < 2.
    """
    if not 0 < confidence < 1:
        raise ValueError(f"confidence: bad value {confidence!r}; allowed: a number in (0, 1)")
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    n = x.size
    if n == 0:
        return float("nan"), float("nan"), 0
    if n < 2:
        return float(x.mean()), float("nan"), 1
    from scipy import stats  # here: a second to import, not needed for fewer than 2 values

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


def markdown_table(rows: list[dict]) -> str:
    """``rows`` (dicts with the same keys) as a GitHub markdown table."""
    keys = list(rows[0]) if rows else []
    cell = [[str(r[k]).replace("|", "/") for k in keys] for r in rows]
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    return "\n".join(lines + ["| " + " | ".join(c) + " |" for c in cell])


def verdict(ours_mean: float, ours_ci: float, threshold: float, higher: bool = True) -> str:
    """Whether ``ours`` clears ``threshold``: 'agrees' if its 95% CI lies wholly on the claimed side, 'disagrees'
    if wholly on the other, 'inconclusive' otherwise (or with fewer than 2 seeds)."""
    if not np.isfinite(ours_mean) or not np.isfinite(ours_ci):
        return "inconclusive"
    lo, hi = ours_mean - ours_ci, ours_mean + ours_ci
    if higher:
        return "agrees" if lo > threshold else "disagrees" if hi < threshold else "inconclusive"
    return "agrees" if hi < threshold else "disagrees" if lo > threshold else "inconclusive"


# -- statistics made for RL evaluation (Agarwal et al. 2021, rliable) -------------------------------------------
# rliable's metrics are used as they are; its bootstrap (rliable.library) is not: rliable 1.2 needs arch < 8, and
# arch 7 fails to import under pandas 3 (pandas' deprecate_kwarg changed), so the stratified bootstrap below
# resamples as rliable.library.StratifiedBootstrap(task_bootstrap=False) does, with percentile intervals.

SAFETY_KINDS = ("collisions_vehicle", "collisions_pedestrian", "collisions_static", "red_lights")
TIE = 1e-9  # means this close are equal: the same counts averaged in another order differ in their last bits
SAFETY_LABELS = {"collisions_vehicle": "vehicles", "collisions_pedestrian": "pedestrians",
                 "collisions_static": "static", "red_lights": "red lights"}  # fmt: skip


def worse_side(kind: str, mean: float, half: float) -> tuple[float, float]:
    """A paired difference (policy less its reference) of ``kind``, ``mean`` +- ``half``, as its interval on the
    side where more is worse: a count's as it is, the driving score's negated (a lower score is worse)."""
    worse = -mean if kind == "driving_score" else mean
    return worse - half, worse + half


def _reward_terms(completion_bonus: float | None, deviation_penalty: float | None) -> tuple[float, float]:
    """The env's completion bonus and deviation penalty (its default config's, unless given)."""
    from sirl.envs.config import default_config

    c = default_config()
    bonus = c["completion_bonus"] if completion_bonus is None else completion_bonus
    penalty = c["deviation_penalty"] if deviation_penalty is None else deviation_penalty
    if not penalty > 0:
        raise ValueError(f"deviation_penalty: bad value {penalty!r}; allowed: a number > 0")
    return bonus, penalty


def total_reward_of(penalised, route_completion, completion_bonus: float | None = None,
                    deviation_penalty: float | None = None):  # fmt: skip
    """The env's TR of an episode with ``penalised`` steps off the desired pose and route completion
    ``route_completion``: ``completion_bonus * [RC = 100] - deviation_penalty * penalised``, the inverse of
    :func:`penalised_steps`. Scalars or arrays (element-wise)."""
    bonus, penalty = _reward_terms(completion_bonus, deviation_penalty)
    completed = np.asarray(route_completion, dtype=float) >= 100.0
    return bonus * completed - penalty * np.asarray(penalised, dtype=float)


def penalised_steps(total_reward, route_completion, completion_bonus: float | None = None,
                    deviation_penalty: float | None = None):  # fmt: skip
    """The steps the env's reward penalised in an episode (its pose off the route's desired pose), recovered from
    the episode's TR and route completion: ``(completion_bonus * [RC = 100] - TR) / deviation_penalty``.

    TR is ``-deviation_penalty`` per penalised step plus ``completion_bonus`` on arriving, and the env's RC is
    100 exactly when it pays the bonus (``sirl.envs.town_env``), so this is exact for an episode driven with the
    env's reward. ``completion_bonus`` and ``deviation_penalty`` default to the env's default config. Scalars or
    arrays (element-wise).
    """
    bonus, penalty = _reward_terms(completion_bonus, deviation_penalty)
    completed = np.asarray(route_completion, dtype=float) >= 100.0
    return (bonus * completed - np.asarray(total_reward, dtype=float)) / penalty


def iqm(scores) -> float:
    """rliable's interquartile mean of a (runs x tasks) score matrix: the 25% trimmed mean over all scores."""
    from rliable import metrics

    return float(metrics.aggregate_iqm(np.asarray(scores, dtype=float)))


def stratified_bootstrap(statistic, *scores, reps: int = 2000, confidence: float = 0.95, seed: int = 0):
    """``(point, low, high)`` of ``statistic(*scores)`` with a stratified bootstrap percentile interval.

    Each of ``scores`` is a (runs x tasks) matrix (all of one shape where they are paired, e.g. a method and the
    expert on the same episodes); a resample draws runs with replacement within each task (column) separately,
    the same draw for every matrix, so tasks are never mixed and pairs stay paired.
    """
    if not 0 < confidence < 1:
        raise ValueError(f"confidence: bad value {confidence!r}; allowed: a number in (0, 1)")
    if isinstance(reps, bool) or not (isinstance(reps, int) and reps >= 1):
        raise ValueError(f"reps: bad value {reps!r}; allowed: an integer >= 1")
    mats = [np.asarray(s, dtype=float) for s in scores]
    if not mats or any(m.ndim != 2 or m.shape[0] < 1 for m in mats):
        raise ValueError(f"scores: bad shapes {[m.shape for m in mats]}; allowed: (runs x tasks) matrices")
    n_runs, n_tasks = mats[0].shape
    if any(m.shape != (n_runs, n_tasks) for m in mats[1:]):
        raise ValueError(f"scores: shapes {[m.shape for m in mats]} differ; paired matrices must have one shape")
    rng = np.random.default_rng(seed)
    cols = np.arange(n_tasks)[None, :]
    stats_ = np.empty(reps)
    for r in range(reps):
        rows = rng.integers(0, n_runs, size=(n_runs, n_tasks))
        stats_[r] = statistic(*(m[rows, cols] for m in mats))
    alpha = (1 - confidence) / 2
    low, high = np.quantile(stats_, [alpha, 1 - alpha])
    return float(statistic(*mats)), float(low), float(high)


def iqm_ci(scores, reps: int = 2000, confidence: float = 0.95, seed: int = 0) -> tuple[float, float, float]:
    """``(IQM, low, high)``: rliable's IQM with a stratified bootstrap interval (:func:`stratified_bootstrap`)."""
    return stratified_bootstrap(iqm, scores, reps=reps, confidence=confidence, seed=seed)


def probability_of_improvement(x, y, reps: int = 2000, confidence: float = 0.95, seed: int = 0):
    """``(P, low, high)``: rliable's probability that ``x`` beats ``y`` (Mann-Whitney U over runs, averaged over
    tasks; 0.5 for equal scores) with a stratified bootstrap interval, x and y resampled together."""
    from rliable import metrics

    return stratified_bootstrap(
        lambda a, b: float(metrics.probability_of_improvement(a, b)), x, y, reps=reps, confidence=confidence, seed=seed
    )


def paired_safety(ours, ref, confidence: float = 0.95, events: dict | None = None) -> dict:
    """Whether ``ours`` is no less safe than ``ref`` on the same episodes: two per-seed tables (index: seed, one
    row per training seed, each the mean over that seed's paired evaluation episodes) with the columns
    :data:`SAFETY_KINDS` and ``driving_score``; ``events``: each kind's event counts over all the paired episodes,
    ``{kind: (ours, ref)}``, and ``"episodes"``: their number.

    Per kind (and for the driving score) the paired difference ours - ref over seeds, its mean and Student-t CI;
    per kind with ``events``, the exact interval of the rate ratio (:func:`rate_ratio_ci`). The verdict:
    ``"less safe"`` where some kind is shown worse or the driving score's t-CI lies wholly below 0. A kind is shown
    worse by its t-CI over seeds lying wholly above 0 where the seeds' differences spread, and where they do not
    (every seed the same difference: a CI of width 0 shows nothing) by the exact interval lying wholly above 1 (a
    Poisson test pooling the seeds' episodes, which is not used where they spread: the seeds' rates differ).
    ``"no less safe"`` where no kind's mean is worse and the driving score's is not lower (within :data:`TIE`): a
    reading of the point estimates, which for a kind with no event on either side says nothing beyond the
    per-episode bound the text gives (:func:`poisson_upper`). ``"inconclusive"`` otherwise.
    Returns ``{"verdict", "text", "diff": {kind: (mean, half)}}``.
    """
    ours, ref = ours.sort_index(), ref.sort_index()
    if list(ours.index) != list(ref.index):
        raise ValueError(f"paired_safety: seeds differ: {list(ours.index)} and {list(ref.index)}")
    diff, less, worse_mean = {}, False, False
    for kind in (*SAFETY_KINDS, "driving_score"):
        mean, half, _ = mean_ci(ours[kind] - ref[kind], confidence)
        diff[kind] = (mean, half)
        low, _ = worse_side(kind, mean, half)
        spread = np.isfinite(half) and half > TIE
        if spread and low > TIE:
            less = True
        if worse_side(kind, mean, 0.0)[0] > TIE:
            worse_mean = True
        exact = events is not None and kind in events and not spread
        if exact and rate_verdict(*events[kind], confidence) == "worse":
            less = True
    verdict_ = "less safe" if less else "no less safe" if not worse_mean else "inconclusive"
    names = {**SAFETY_LABELS, "driving_score": "DS"}
    parts = [f"{names[k]} {ours[k].mean():.2f}/{ref[k].mean():.2f}" for k in (*SAFETY_KINDS, "driving_score")]
    out = {"verdict": verdict_, "text": ", ".join(parts), "diff": diff}
    if events is not None:
        out["text"] += (
            "; events in "
            + f"{events['episodes']} episodes each: "
            + ", ".join(
                _events_text(names[k], *events[k], events["episodes"], confidence) for k in SAFETY_KINDS if k in events
            )
        )
    return out


def _events_text(name: str, ours: int, ref: int, episodes: int, confidence: float) -> str:
    """One kind's counts with their exact reading: the rate ratio's interval, or each side's upper bound per
    episode where neither side has an event."""
    ratio, low, high = rate_ratio_ci(ours, ref, confidence)
    if math.isnan(ratio):
        return f"{name} 0/0 (each at most {poisson_upper(0, episodes, confidence):.2g} per episode)"
    return f"{name} {ours}/{ref} (ratio {ratio:.2g} [{low:.2g}, {high:.2g}])"


def clopper_pearson(events: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """The exact (Clopper-Pearson) interval of a binomial proportion: ``events`` in ``trials``. With 0 events the
    lower end is 0 and the upper end is ``1 - (alpha/2) ** (1 / trials)``: 0 red lights in 400 episodes bound the
    rate at 0.0092 per episode, which a t-interval of zeros ([0, 0]) would hide."""
    from scipy.stats import beta

    if not (isinstance(events, int) and isinstance(trials, int) and 0 <= events <= trials and trials >= 1):
        raise ValueError(f"events, trials: bad value {(events, trials)!r}; allowed: integers 0 <= events <= trials")
    a = 1 - confidence
    low = 0.0 if events == 0 else float(beta.ppf(a / 2, events, trials - events + 1))
    high = 1.0 if events == trials else float(beta.ppf(1 - a / 2, events + 1, trials - events))
    return low, high


def rate_ratio_ci(ours: int, ref: int, confidence: float = 0.95) -> tuple[float, float, float]:
    """``(ratio, low, high)``: the ratio of two Poisson counts over equal exposure (the same episodes), ours / ref,
    with its exact conditional interval: given the ``ours + ref`` events, ours is binomial with p = r / (1 + r), so
    the Clopper-Pearson interval of p gives r's. ``nan`` ratio where neither side has an event (nothing to compare:
    report each side's :func:`clopper_pearson` bound instead); ``inf`` ends where one side has none."""
    n = ours + ref
    if n == 0:
        return math.nan, math.nan, math.nan
    lo, hi = clopper_pearson(ours, n, confidence)
    ratio = math.inf if ref == 0 else ours / ref
    return ratio, lo / (1 - lo), (math.inf if hi >= 1 else hi / (1 - hi))


def rate_verdict(ours: int, ref: int, confidence: float = 0.95) -> str:
    """The safety reading of two event counts on the same episodes: ``worse`` where the exact interval of the rate
    ratio lies above 1, ``safer`` where below, ``not distinguishable`` otherwise, ``no event`` where neither side
    has one."""
    _, low, high = rate_ratio_ci(ours, ref, confidence)
    if math.isnan(low):
        return "no event"
    return "worse" if low > 1 else "safer" if high < 1 else "not distinguishable"


def poisson_upper(events: int, exposure: int, confidence: float = 0.95) -> float:
    """The exact upper end of a Poisson rate's two-sided interval: ``events`` in ``exposure`` episodes (with none:
    ``-ln(alpha/2) / exposure``, 0.0092 per episode for none in 400)."""
    from scipy.stats import chi2

    if not (isinstance(events, int) and events >= 0 and isinstance(exposure, int) and exposure >= 1):
        raise ValueError(f"events, exposure: bad value {(events, exposure)!r}; allowed: integers >= 0 and >= 1")
    return float(chi2.ppf(1 - (1 - confidence) / 2, 2 * events + 2) / 2 / exposure)
