"""Fuzzing the env (random configs, random and extreme actions, the sparse expert's prior): only the documented
errors, every metric in range at every step.

``pytest -m slow -s tests/test_env_fuzz.py`` runs the bigger fuzz run whose figures are in RELIABILITY.md.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sirl.envs import METRIC_KEYS, NAMED_ROUTES
from sirl.envs.config import TRAFFIC, WEATHERS

configs = st.fixed_dictionaries(
    {
        "route": st.sampled_from([*NAMED_ROUTES, "random"]),
        "traffic": st.sampled_from(list(TRAFFIC)),
        "weather": st.sampled_from([*WEATHERS, "random"]),
        "pedestrians": st.one_of(st.booleans(), st.integers(0, 4)),
        "obstacles": st.one_of(st.booleans(), st.integers(0, 4)),
        "red_light_runners": st.one_of(st.booleans(), st.integers(0, 4)),
        "terminate_on_collision": st.booleans(),
        "policy_frequency": st.sampled_from([5, 10]),
    }
)

ACTION_KINDS = ("uniform", "bounds", "beyond", "zero", "nonfinite")

COUNTS = {"examples": 0, "episodes": 0, "steps": 0, "rejected": 0}


def _actions(rng: np.random.Generator, kind: str, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """One action of ``kind``: within the bounds, on them, far beyond them, zero, or NaN/inf (30 %)."""
    if kind == "uniform":
        return rng.uniform(low, high)
    if kind == "bounds":
        return np.where(rng.random(2) < 0.5, low, high)
    if kind == "beyond":
        return rng.choice([-1e9, -5.0, 5.0, 1e9], size=2)
    if kind == "zero":
        return np.zeros(2)
    a = rng.uniform(low, high)
    if rng.random() < 0.3:
        a[rng.integers(2)] = rng.choice([np.nan, np.inf, -np.inf])
    return a


def check_metrics(m: dict, steps: int) -> None:
    """Every documented metric present and in range."""
    assert set(METRIC_KEYS) <= set(m)
    for k in ("route_completion", "outside_route_lanes", "driving_score"):
        assert 0.0 <= m[k] <= 100.0, (k, m[k])
    for k in ("collisions", "collisions_vehicle", "collisions_pedestrian", "collisions_static", "red_lights"):
        assert isinstance(m[k], int | np.integer) and m[k] >= 0, (k, m[k])
    assert m["collisions"] == m["collisions_vehicle"] + m["collisions_pedestrian"] + m["collisions_static"]
    assert m["distance_m"] >= 0.0 and math.isfinite(m["distance_m"]) and math.isfinite(m["total_reward"])
    assert m["steps"] == steps


def fuzz_episodes(config: dict, seed: int, kind: str, time_limit_s: float, episodes: int, expert: dict) -> None:
    """``episodes`` episodes of the town with the sparse expert's prior (``expert``: its arguments), driven by
    ``kind`` actions."""
    from sirl.training import make_env

    env = make_env(seed=seed, time_limit_s=time_limit_s, **expert, **config)
    low, high = env.action_space.low, env.action_space.high
    rng = np.random.default_rng(seed)
    COUNTS["examples"] += 1
    for ep in range(episodes):
        obs, info = env.reset(seed=seed + ep)
        steps, done = 0, False
        while not done:
            a = _actions(rng, kind, low, high)
            if not np.all(np.isfinite(a)):
                with pytest.raises(ValueError, match="action: must be finite"):
                    env.step(a)
                COUNTS["rejected"] += 1
                continue  # the rejected action changed nothing: the episode goes on
            obs, reward, term, trunc, info = env.step(a)
            steps += 1
            done = term or trunc
            assert env.observation_space.contains(obs) and math.isfinite(reward)
            prior = info["prior"]
            assert np.all(np.isfinite(prior["mean"])) and np.all(prior["std"] >= 0)
            assert np.all(prior["mean"] >= low - 1e-6) and np.all(prior["mean"] <= high + 1e-6)
            check_metrics(info["metrics"], steps)
        COUNTS["episodes"] += 1
        COUNTS["steps"] += steps
    env.close()


def _fuzz_test(max_examples: int, max_time_s: float, episodes: int, derandomize: bool):
    @settings(max_examples=max_examples, deadline=None, derandomize=derandomize, database=None,
              suppress_health_check=[HealthCheck.too_slow])  # fmt: skip
    @given(
        config=configs,
        seed=st.integers(0, 2**20),
        kind=st.sampled_from(ACTION_KINDS),
        time_limit_s=st.floats(0.5, max_time_s),
        expert=st.fixed_dictionaries(
            {"n_samples": st.integers(1, 3), "mode": st.sampled_from(["hold", "gap"]), "interval_m": st.floats(0.5, 20)}
        ),
    )
    def run(config, seed, kind, time_limit_s, expert):
        fuzz_episodes(config, seed, kind, time_limit_s, episodes, expert)

    return run


def test_fuzz_env_only_documented_errors_and_metrics_in_range():
    _fuzz_test(max_examples=100, max_time_s=4.0, episodes=2, derandomize=True)()
    print(f"fuzz: {COUNTS}")


@pytest.mark.slow
def test_fuzz_env_many_episodes():
    """The bigger fuzz run of RELIABILITY.md (``-s`` prints the counts)."""
    before = dict(COUNTS)
    _fuzz_test(max_examples=500, max_time_s=20.0, episodes=3, derandomize=False)()
    print(f"fuzz (slow): { {k: COUNTS[k] - before[k] for k in COUNTS} }")
