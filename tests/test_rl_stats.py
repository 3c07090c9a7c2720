"""rliable's IQM and probability of improvement with a stratified bootstrap, and the paired safety verdict."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from sirl.experiments import stats


def test_iqm_is_the_mean_of_the_middle_half():
    assert stats.iqm(np.arange(1, 9).reshape(8, 1)) == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    assert stats.iqm([[0.0], [10.0], [10.0], [1000.0]]) == pytest.approx(10.0)  # an outlier does not move it


def test_stratified_bootstrap_never_mixes_tasks():
    # task 0 is 1 on every run, task 1 is 100: every resample within tasks has the same mean, 50.5
    scores = np.array([[1.0, 100.0]] * 5)
    point, low, high = stats.stratified_bootstrap(np.mean, scores, reps=200)
    assert point == low == high == pytest.approx(50.5)


def test_bootstrap_interval_contains_the_point_and_is_reproducible():
    rng = np.random.default_rng(0)
    scores = rng.normal(10, 2, size=(6, 3))
    a = stats.iqm_ci(scores, reps=300, seed=1)
    b = stats.iqm_ci(scores, reps=300, seed=1)
    assert a == b
    assert a[1] <= a[0] <= a[2] and a[1] < a[2]


def test_probability_of_improvement():
    x, y = np.full((5, 2), 2.0), np.ones((5, 2))
    assert stats.probability_of_improvement(x, y, reps=50) == (1.0, 1.0, 1.0)
    assert stats.probability_of_improvement(y, x, reps=50) == (0.0, 0.0, 0.0)
    assert stats.probability_of_improvement(y, y, reps=50)[0] == 0.5
    # runs 3, 1 against 2, 0 (one task): of the 4 pairs, 3 > 2, 3 > 0, 1 > 0 win: P = 3/4
    assert stats.probability_of_improvement([[3.0], [1.0]], [[2.0], [0.0]], reps=10)[0] == pytest.approx(0.75)


def test_bootstrap_rejects_bad_input():
    with pytest.raises(ValueError, match=r"shapes .* differ"):
        stats.stratified_bootstrap(np.mean, np.ones((3, 2)), np.ones((4, 2)))
    with pytest.raises(ValueError, match="reps: bad value 0"):
        stats.iqm_ci(np.ones((3, 2)), reps=0)
    with pytest.raises(ValueError, match="bad shapes"):
        stats.iqm_ci(np.ones(3))


def _units(**cols):
    n = len(next(iter(cols.values())))
    base = {k: [0.0] * n for k in (*stats.SAFETY_KINDS, "driving_score")}
    return pd.DataFrame({**base, **cols}, index=pd.Index(range(n), name="train_seed"))


def test_paired_safety_verdicts():
    ref = _units(collisions_pedestrian=[0.5, 0.5, 0.5, 0.5], driving_score=[60.0, 60, 60, 60])
    same_or_better = _units(collisions_pedestrian=[0.0, 0.5, 0.0, 0.5], driving_score=[70.0, 60, 65, 60])
    assert stats.paired_safety(same_or_better, ref)["verdict"] == "no less safe"
    clearly_worse = _units(collisions_pedestrian=[2.0, 2.1, 1.9, 2.0], driving_score=[60.0, 60, 60, 60])
    out = stats.paired_safety(clearly_worse, ref)
    assert out["verdict"] == "less safe" and "pedestrians 2.00/0.50" in out["text"]
    noisy = _units(collisions_pedestrian=[0.0, 1.5, 0.0, 1.0], driving_score=[60.0, 60, 60, 60])
    assert stats.paired_safety(noisy, ref)["verdict"] == "inconclusive"  # more on average, CI reaches below 0
    lower_score = _units(collisions_pedestrian=[0.5] * 4, driving_score=[40.0, 41, 39, 40])
    assert stats.paired_safety(lower_score, ref)["verdict"] == "less safe"
    with pytest.raises(ValueError, match="seeds differ"):
        stats.paired_safety(ref.iloc[:2], ref)
    # the same rates in another float order (0.1 + 0.2 + 0.3 over 3 > 0.2 by 4e-17) are equal, not worse on average
    tie = _units(collisions_pedestrian=[(0.1 + 0.2 + 0.3) / 3] * 2, driving_score=[60.0, 60])
    assert stats.paired_safety(tie, _units(collisions_pedestrian=[0.2, 0.2], driving_score=[60.0, 60]))[
        "verdict"] == "no less safe"  # fmt: skip


def test_claims_report_safety_beside_tr(tmp_path):
    """A TR 'agrees' paid for with more collisions is not reported as 'agrees'."""
    from sirl.experiments.claims import _paid

    assert _paid("agrees", {"verdict": "less safe"}) == "agrees on TR, less safe than the sparse expert"
    assert _paid("agrees", {"verdict": "inconclusive"}) == "agrees on TR, safety inconclusive"
    assert _paid("agrees", {"verdict": "no less safe"}) == "agrees"
    assert _paid("inconclusive", {"verdict": "less safe"}) == "inconclusive"


# -- rare events: exact intervals, never a t-interval of zeros ---------------------------------------------------
def test_clopper_pearson_against_its_closed_forms():
    low, high = stats.clopper_pearson(0, 400)
    assert low == 0 and high == pytest.approx(1 - 0.025 ** (1 / 400))  # 0.0092: no red light in 400 episodes
    assert high == pytest.approx(0.00918, abs=1e-5)
    low, high = stats.clopper_pearson(1, 400)  # the sparse expert's one red light in 400
    assert low == pytest.approx(1 - 0.975 ** (1 / 400)) and high == pytest.approx(0.01385, abs=1e-4)
    low, high = stats.clopper_pearson(7, 7)
    assert high == 1 and low == pytest.approx(0.025 ** (1 / 7))
    for k in (0, 3, 10):  # it covers the point estimate and widens as the confidence grows
        lo95, hi95 = stats.clopper_pearson(k, 10)
        lo99, hi99 = stats.clopper_pearson(k, 10, 0.99)
        assert lo99 <= lo95 <= k / 10 <= hi95 <= hi99
    with pytest.raises(ValueError, match="events, trials"):
        stats.clopper_pearson(5, 4)


def test_the_rate_ratio_is_exact_symmetric_and_read_as_a_verdict():
    ratio, low, high = stats.rate_ratio_ci(10, 20)
    assert ratio == 0.5 and low < 0.5 < high
    inv = stats.rate_ratio_ci(20, 10)
    assert inv[1] == pytest.approx(1 / high) and inv[2] == pytest.approx(1 / low)
    p_high = 1 - 0.025 ** (1 / 20)  # 0 of the 20 events are ours: p = r / (1 + r) at most p_high
    assert stats.rate_ratio_ci(0, 20)[2] == pytest.approx(p_high / (1 - p_high))
    assert stats.rate_verdict(0, 20) == "safer" and stats.rate_verdict(20, 0) == "worse"
    assert stats.rate_verdict(0, 1) == "not distinguishable", "one red light against none: not told apart"
    assert stats.rate_verdict(0, 0) == "no event" and np.isnan(stats.rate_ratio_ci(0, 0)[0])


def test_paired_safety_counts_events_exactly_and_states_the_bounds_of_zeros():
    ref = _units(collisions_pedestrian=[0.0, 0.1, 0.0, 0.1], driving_score=[60.0, 60, 60, 60])
    ours = _units(collisions_pedestrian=[0.5, 0.0, 0.6, 0.0], driving_score=[60.0, 60, 60, 60])  # t-CI spans 0
    assert stats.paired_safety(ours, ref)["verdict"] == "inconclusive"
    events = {k: (0, 0) for k in stats.SAFETY_KINDS} | {"collisions_pedestrian": (11, 2), "episodes": 40}
    out = stats.paired_safety(ours, ref, events=events)
    assert out["verdict"] == "inconclusive", "the seeds spread: their t-CI decides, not a test pooling them"
    assert "pedestrians 11/2 (ratio 5.5 [" in out["text"] and "red lights 0/0 (each at most 0.092 per episode)" in out[
        "text"]  # fmt: skip
    even = _units(collisions_pedestrian=[0.55] * 4, driving_score=[60.0] * 4)  # every seed +0.45: a CI of width 0
    assert stats.paired_safety(even, ref.assign(collisions_pedestrian=0.1))["verdict"] == "inconclusive"
    assert stats.paired_safety(even, ref.assign(collisions_pedestrian=0.1), events=events)["verdict"] == "less safe"
    few = {**events, "collisions_pedestrian": (2, 0), "episodes": 20}  # +0.1 on each of 2 seeds: 2 events against 0
    twin = _units(collisions_pedestrian=[0.1, 0.1], driving_score=[60.0, 60])
    assert stats.paired_safety(twin, _units(collisions_pedestrian=[0.0, 0.0], driving_score=[60.0, 60]),
                               events=few)["verdict"] == "inconclusive", "2 against 0 is not shown worse"  # fmt: skip
    calm = stats.paired_safety(ref, ref, events={k: (0, 0) for k in stats.SAFETY_KINDS} | {"episodes": 40})
    assert calm["verdict"] == "no less safe" and "vehicles 0/0 (each at most" in calm["text"]


def test_figure5s_claim_is_read_route_by_route_against_the_experts_level():
    from sirl.experiments.claims import _by_second_episode

    def episodes(level):
        return pd.DataFrame([{"method": "sparse-expert", "train_route": r, "eval_route": r, "train_seed": s,
                              "total_reward": level} for r in ("route00", "route01") for s in range(3)])  # fmt: skip

    def curves(second, later):
        rows = []
        for r in ("route00", "route01"):
            for s in range(3):
                rows += [{"method": "sirl", "train_route": r, "train_seed": s, "episode": e,
                          "total_reward": {0: 0.0, 1: second + s}.get(e, later + s)} for e in range(4)]  # fmt: skip
        return pd.DataFrame(rows)

    text, v = _by_second_episode(curves(second=12.0, later=15.0), episodes(10.0), "sirl")
    assert v == "agrees" and "route00 2nd 3.0 ± 2.5 (agrees), later 6.0 ± 2.5 (agrees)" in text
    assert _by_second_episode(curves(second=2.0, later=15.0), episodes(10.0), "sirl")[1] == "disagrees"
    assert _by_second_episode(curves(second=9.0, later=15.0), episodes(10.0), "sirl")[1] == "inconclusive"
    one = curves(12.0, 15.0)
    text, v = _by_second_episode(one[one.episode == 0], episodes(10.0), "sirl")
    assert v == "inconclusive" and "route00: 0 seeds with a second training episode" in text
