"""The verification of a reproduction (:mod:`sirl.experiments.verify`): recomputed runs against the archived seeds."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from sirl.errors import InputError
from sirl.experiments import archive
from sirl.experiments import verify as V
from sirl.runner import run_grid, spec

SHORT = {"time_limit_s": 6.0}  # 60-step episodes
SMALL = {"learning_starts": 50, "net_arch": [32, 32], "n_agents": 2}


def test_the_prediction_interval_is_the_hand_derived_one():
    lo, hi = V.prediction_interval([1.0, 2.0, 3.0])  # mean 2, sd 1, t(0.975, 2) = 4.302653, sqrt(4/3)
    half = 4.302652729911275 * math.sqrt(4 / 3)
    assert lo == pytest.approx(2 - half) and hi == pytest.approx(2 + half)
    assert all(math.isnan(x) for x in V.prediction_interval([5.0]))
    assert V.prediction_interval([4.0, 4.0]) == (4.0, 4.0)


def _runs(values, seeds=None):
    seeds = seeds or list(range(len(values)))
    return pd.DataFrame({"run": [f"r{s}" for s in seeds], "train_seed": seeds, "eval_route": "route00",
                         "episodes": 20, **{m: values for m in V.METRICS}})  # fmt: skip


def test_the_exact_rate_test_against_hand_derived_cases():
    assert V.same_rate(0, 20, 0, 60), "no event on either side: nothing tells them apart"
    assert not V.same_rate(5, 20, 0, 60), "5 of 5 events on a quarter of the episodes: 0.025 ** (1 / 5) = 0.48 > 0.25"
    assert V.same_rate(1, 20, 3, 60), "1 of 4 on a quarter of the episodes"
    assert V.same_rate(1, 20, 0, 60), "one event against none in 60 episodes cannot be told apart"


def test_compare_flags_a_learner_outside_the_interval_and_an_expert_unlike_its_own_seed():
    theirs = _runs([10.0, 11.0, 12.0])
    inside, outside = _runs([11.5], [0]), _runs([40.0], [0])
    assert V.compare(inside, theirs, deterministic=False).within.all()
    assert (V.compare(outside, theirs, deterministic=False).verdict == "outside").all()
    zeros = _runs([0.0, 0.0, 0.0])
    t = V.compare(_runs([0.05], [0]), zeros, deterministic=False).set_index("metric")
    assert t.loc["red_lights", "within"] and t.loc["red_lights", "test"] == "exact rate", "not a t-interval of zeros"
    assert t.loc["total_reward", "verdict"] == "not judged", "every seed 0.0: no spread to judge a TR of 0.05 by"
    assert V.compare(_runs([0.0], [0]), zeros, deterministic=False).within.all(), "equal to seeds all alike"
    spread = V.compare(_runs([13.0], [0]), _runs([2.0, 13.0, 8.0]), deterministic=False).set_index("metric")
    assert spread.loc["collisions", "within"] and spread.loc["collisions", "test"] == "interval", (
        "seeds that spread are judged by the interval: a pooled Poisson test would call seed 0 itself outside"
    )
    t = V.compare(_runs([10.0], [0]), theirs, deterministic=True)
    assert t.within.all() and (t.same_seed_archived == 10.0).all() and (t.n_seeds == 3).all()
    assert set(t.test) == {"equal"}
    assert not V.compare(_runs([11.0], [0]), theirs, deterministic=True).within.any(), "an expert must be equal"


def test_a_route_the_archive_lacks_is_not_judged_not_passed():
    mine = _runs([0.7], [0]).assign(eval_route="test")
    t = V.compare(mine, _runs([0.0, 0.0, 0.0]), deterministic=False)
    assert set(t.verdict) == {"not judged"} and set(t.test) == {"no archived seeds"} and not t.within.any()


@pytest.mark.parametrize("bad", ["sirl:route00", "nope:route00:0", "sirl:route00:x"])
def test_a_bad_pick_is_named(bad):
    with pytest.raises(InputError, match=f"--runs: bad value '{bad}'"):
        V.parse_pick(bad)


@pytest.fixture(scope="module")
def archived(tmp_path_factory):
    """Two seeds of a small SIRL cell and of the sparse expert, finished and archived."""
    root = tmp_path_factory.mktemp("verify")
    specs = [spec(m, "route03", seed, 130 if m == "sirl" else 0, env_config=SHORT, traffic="light",
                  hyper=SMALL if m == "sirl" else None, eval_episodes=2) for m in ("sirl", "sparse-expert")
             for seed in (0, 1)]  # fmt: skip
    run_grid(specs, root / "runs", workers=1, progress=False)
    archive.save(specs, root / "runs", root / "archive")
    return root, specs


def test_a_recomputed_run_on_this_machine_lies_within_and_equals_its_archived_seed(archived, tmp_path):
    root, specs = archived
    table = V.verify(specs, [("sirl", "route03", 0), ("sparse-expert", "route03", 1)], root / "archive", tmp_path)
    assert set(table.method) == {"sirl", "sparse-expert"} and len(table) == 2 * len(V.METRICS)
    assert table.within.all() and (table.n_seeds == 2).all()
    assert table.level.min() == pytest.approx(1 - 0.05 / len(V.METRICS)), "Bonferroni over the learner's numbers"
    assert (table.recomputed == table.same_seed_archived).all(), "same seed, same machine: the same numbers"
    lines = V.lines(table)
    assert len(lines) == len(table) and all(line.startswith("within ") for line in lines)
    assert "total_reward" in lines[0] and "99% interval for a new seed" in lines[0]


def test_a_cell_with_one_archived_seed_is_refused_naming_it(archived, tmp_path):
    root, specs = archived
    extra = spec("sirl", "route03", 2, 130, env_config=SHORT, traffic="light", hyper=SMALL, eval_episodes=2)
    with pytest.raises(InputError, match=r"2 of its cell's 3 seeds are archived .*, not its own"):
        V.verify([*specs, extra], [("sirl", "route03", 2)], root / "archive", tmp_path)
    assert not list(tmp_path.iterdir()), "nothing recomputed for a check that cannot be made"
