"""The NPC/ego crossing deadlock: an NPC turning across the ego's lane stopped in front of a standing ego
for a conflict that only its bounding-box footprint check saw, while the ego waited for it (route00, seed 17:
the sparse expert stood 130 s at junction B1 and timed out at RC 62%)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import sirl  # noqa: F401  (registers sirl/Town-v0)
from sirl.episode import ExpertDriver, run_episode
from sirl.evaluation import expert_specs
from sirl.experts import SparseExpert
from tests.helpers import make_env, place_ego

EGO_ROUTE_S = 135.5  # [m] where the ego stood on route00: 5.5 m into the straight connector A1 -> B1 -> C1
NPC_TURN_S = 9.1  # [m] where the NPC stood, 9.1 m into its turn C1 -> B1 -> B2 (across the ego's lane)


def _the_seed_17_scene(env, ego_ahead: float = 0.0) -> None:
    """The two cars as route00 seed 17 left them at step 1000: the ego standing in junction B1, the turning
    NPC standing with its centre 6.3 m ahead of the ego's, across the ego's lane and at 130 degrees to it.
    ``ego_ahead``: the ego this far [m] further along its lane, its nose in the NPC's turn."""
    town, t = env.town, env.traffic
    assert env.route.lane_ids[1] == town._connector[("A1", "B1", "C1")]  # route00 enters B1 on this lane
    assert abs(env.route.lane_start_s[1] + 5.5 - EGO_ROUTE_S) < 1e-6
    t.place(np.arange(1, t.n), env.ego[:2], 150.0, 160.0, np.zeros((0, 2)))  # the other NPCs far away
    place_ego(env, EGO_ROUTE_S + ego_ahead)
    t.lane[0], t.s[0], t.v[0], t.v0[0], t.stopped[0] = town._connector[("C1", "B1", "B2")], NPC_TURN_S, 0.0, 9.0, 0.0
    t._pick_next(np.array([0]))
    t._pose()


def _scene_env():
    return make_env(0, route="route00", traffic="light", pedestrians=False, obstacles=False,
                    red_light_runners=False, termination_deviation_m=1e4)  # fmt: skip


def test_a_turning_npc_does_not_yield_to_an_ego_its_path_passes_clear_of():
    """Its path passes more than a metre clear of the standing ego: the NPC drives on."""
    env = _scene_env()
    _the_seed_17_scene(env)
    gap, _ = env.traffic._ego_on_path(env._ego_for_traffic())
    assert np.isinf(gap[0])
    s0, lane0 = env.traffic.s[0], env.traffic.lane[0]
    for _ in range(40):  # 4 s, the ego braking
        info = env.step(np.array([0.0, 0.0]))[4]
    assert env.traffic.lane[0] != lane0 or env.traffic.s[0] > s0 + 5.0, "the NPC should clear the junction"
    assert info["metrics"]["collisions_vehicle"] == 0


def test_a_turning_npc_still_yields_where_its_path_meets_the_ego():
    """The control: the ego 1.5 m further on, where the NPC's footprint would come within 0.12 m of it."""
    env = _scene_env()
    _the_seed_17_scene(env, ego_ahead=1.5)
    gap, _ = env.traffic._ego_on_path(env._ego_for_traffic())
    assert np.isfinite(gap[0])
    for _ in range(40):
        info = env.step(np.array([0.0, 0.0]))[4]
    assert env.traffic.v[0] < 0.1 and info["metrics"]["collisions_vehicle"] == 0


def test_the_sparse_expert_is_not_held_at_the_junction_by_the_turning_npc():
    """From the scene, the sparse expert (which waits for the NPC standing across its lane) drives on once the
    NPC has cleared; before, both stood until the NPC was respawned (60 s) and the next turning NPC did the same."""
    env = _scene_env()
    _the_seed_17_scene(env)
    expert = SparseExpert(env, interval_m=5.0, mode="hold", n_samples=8, seed=17)
    for _ in range(150):  # 15 s
        info = env.step(expert.act())[4]
    assert env.route_s > EGO_ROUTE_S + 20.0, "the ego should have left junction B1"
    assert info["metrics"]["collisions_vehicle"] == 0


@pytest.mark.parametrize("driver", ["sparse-expert", "dense-expert"])
def test_route00_seed_17_does_not_time_out(driver):
    """The episode of the experts table that deadlocked (the sparse expert: 3524 steps, RC 62%), both experts."""
    (spec,) = [s for s in expert_specs(18, 0) if (s.driver, s.route, s.seed) == (driver, "route00", 17)]
    env = gym.make("sirl/Town-v0", config={"route": spec.route, **spec.config})
    ep = run_episode(env, ExpertDriver(spec.driver, **spec.expert), spec.seed)
    assert ep.terminated and not ep.truncated
    assert ep.metrics["route_completion"] == 100.0
