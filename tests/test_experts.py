"""The experts: the dense expert stops for red lights and pedestrians, the sparse expert's query points,
hold vs gap, the Monte Carlo prior and the prior wrapper."""

from __future__ import annotations

import itertools

import gymnasium as gym
import numpy as np
import pytest

from sirl.envs.traffic import Obstacles, Pedestrians
from sirl.experts import DenseExpert, SparseExpert
from sirl.experts.sparse import monte_carlo_action
from sirl.wrappers import PriorInfoWrapper
from tests.helpers import LONG_GREEN, QUIET, drive, force_light, make_env


def _run(env, expert, steps: int, until=None) -> list[dict]:
    infos = []
    for _ in range(steps):
        _, _, term, trunc, info = env.step(expert.act())
        infos.append(info)
        if term or trunc or (until and until(env, info)):
            break
    return infos


def test_dense_expert_stops_at_the_stop_line_on_red_and_goes_on_green():
    env = make_env(0, route="route00", **QUIET, **LONG_GREEN)
    s_stop, junction, arm = env.route.stop_lines[0]
    force_light(env, junction, arm, green=False)
    expert = DenseExpert(env)
    infos = _run(env, expert, 400)
    front = env.route_s + env.ego_params.length / 2
    assert env.ego[3] < 0.05, "the ego should stand still at a red light"
    assert s_stop - 4.0 < front <= s_stop, f"stopped with its front at {front:.2f}, stop line at {s_stop:.2f}"
    assert expert.reason == "light"
    assert infos[-1]["metrics"]["red_lights"] == 0
    force_light(env, junction, arm, green=True)
    _run(env, expert, 200, until=lambda e, i: e.route_s > s_stop + 10)
    assert env.route_s > s_stop + 10 and env.m["red_lights"] == 0


def test_sparse_expert_stops_before_a_red_line_it_would_hold_a_creep_across():
    """Held commands: the stop line is approached as if ``interval_m`` nearer, so a standstill re-query
    that plans a slow approach cannot carry the car over the line before the next query."""
    env = make_env(0, route="route00", **QUIET, **LONG_GREEN)
    s_stop, junction, arm = env.route.stop_lines[0]
    force_light(env, junction, arm, green=False)
    expert = SparseExpert(env, interval_m=5.0, n_samples=1, seed=0)
    assert expert.dense.hold_m == 5.0
    infos = _run(env, expert, 600)
    front = env.route_s + env.ego_params.length / 2
    assert env.ego[3] < 0.05 and expert.standstill_queries > 10, "waits at the red light, re-querying"
    assert s_stop - 5.0 - 4.0 < front <= s_stop, f"stopped with its front at {front:.2f}, stop line at {s_stop:.2f}"
    assert infos[-1]["metrics"]["red_lights"] == 0
    force_light(env, junction, arm, green=True)
    _run(env, expert, 300, until=lambda e, i: e.route_s > s_stop + 10)
    assert env.route_s > s_stop + 10 and env.m["red_lights"] == 0


def test_a_car_standing_before_a_red_line_past_its_stop_point_stays():
    """Stopped with the front over the stop point (an overshoot) but the centre before the line: not committed."""
    env = make_env(0, route="route00", **QUIET, **LONG_GREEN)
    s_stop, junction, arm = env.route.stop_lines[0]
    force_light(env, junction, arm, green=True)
    drive(env, until=lambda e, i: e.route_s > s_stop - 1.2, target_speed=3.0)
    for _ in range(40):  # brake to a standstill about 1 m before the line
        env.step(np.array([0.0, 0.0]))
    assert env.ego[3] < 0.05 and s_stop - 1.5 < env.route_s < s_stop, env.route_s
    force_light(env, junction, arm, green=False)
    for expert in (DenseExpert(env), DenseExpert(env, hold_m=5.0)):
        a = expert.act()
        assert expert.reason == "light" and a[1] == 0.0, (expert.reason, a)
    infos = _run(env, DenseExpert(env), 100)
    assert env.route_s < s_stop and infos[-1]["metrics"]["red_lights"] == 0


@pytest.mark.parametrize("hold_m", [-1.0, float("nan"), float("inf"), "5", True])
def test_dense_expert_rejects_a_bad_hold_distance(hold_m):
    env = make_env(0, **QUIET)
    with pytest.raises(ValueError, match="hold_m") as e:
        DenseExpert(env, hold_m=hold_m)
    assert repr(hold_m) in str(e.value)


def _pedestrian_behind_parked_car(env, s_ped: float, trigger_ahead: float) -> None:
    """Replace the scenario: one pedestrian stepping out from behind a parked car at route s_ped."""
    r, w = env.route, env.town.layout.lane_width
    (p,), (h,) = r.polyline.at(np.array([s_ped]))
    n = np.array([-np.sin(h), np.cos(h)])
    env.peds = Pedestrians(
        (p + (w / 2 + 1.5) * n)[None], (p - (1.5 * w + 1.5) * n)[None], np.array([1.6]),
        np.array([s_ped - trigger_ahead]), ["occluded"],
    )  # fmt: skip
    (q,), (hq,) = r.polyline.at(np.array([s_ped - 3.5]))
    lat = w / 2 + 1.15
    car = q + lat * np.array([-np.sin(hq), np.cos(hq)])
    env.obstacles = Obstacles(np.array([car[0]]), np.array([car[1]]), np.array([hq]), np.array([False]))
    env._contact_obs = np.zeros(1, dtype=bool)


def test_pedestrian_behind_a_parked_car_is_hidden_until_in_line_of_sight():
    env = make_env(0, route="route01", **QUIET)
    _pedestrian_behind_parked_car(env, s_ped=45.0, trigger_ahead=10.0)  # within the 60 m sensing range
    assert not env.pedestrian_visible()[0], "hidden behind the parked car from the route start"
    assert env._observe()[55] == 0.0, "a hidden pedestrian is not in the observation"
    env.obstacles.y[0] += 50.0  # take the parked car away: now in line of sight
    assert env.pedestrian_visible()[0]
    assert env._observe()[55] == 1.0
    env.obstacles.y[0] -= 50.0
    env.peds.pos[0] = env.route.polyline.at(np.array([45.0]))[0][0]  # stepped out into the lane
    assert env.pedestrian_visible()[0]


@pytest.mark.parametrize("trigger_ahead", [18.0, 28.0])
def test_dense_expert_yields_to_a_pedestrian_stepping_out(trigger_ahead):
    env = make_env(1, route="route01", **QUIET, **LONG_GREEN)
    s_ped = 90.0
    _pedestrian_behind_parked_car(env, s_ped, trigger_ahead)
    expert = DenseExpert(env)
    fronts_while_in_lane = []
    half_road = env.town.layout.lane_width / 2 + 1.0
    for _ in range(600):
        _, _, term, trunc, info = env.step(expert.act())
        _, lat = env.route.polyline.project_many(env.peds.pos, s_ped - 5, s_ped + 5)
        if abs(lat[0]) < half_road:  # the pedestrian is in (or at the edge of) the ego's lane
            fronts_while_in_lane.append(env.route_s + env.ego_params.length / 2)
        if env.route_s > s_ped + 20 or term or trunc:
            break
    assert info["metrics"]["collisions_pedestrian"] == 0
    assert fronts_while_in_lane, "the pedestrian crossed the ego's lane during the run"
    assert max(fronts_while_in_lane) < s_ped - 1.0, "the expert waits before the crossing point"
    assert env.route_s > s_ped + 20, "and drives on once the pedestrian has crossed"


def test_dense_expert_passes_a_blocking_obstacle_without_touching_it():
    env = make_env(3, route="route00", traffic="none", pedestrians=False, obstacles=1)
    assert env.obstacles.blocking.sum() == 1
    s_obs = float(env.route.polyline.project_many(np.c_[env.obstacles.x, env.obstacles.y], 0, 1e4)[0][0])
    infos = _run(DenseExpert(env).env, DenseExpert(env), 1500, until=lambda e, i: e.route_s > s_obs + 15)
    assert env.route_s > s_obs + 15
    assert infos[-1]["metrics"]["collisions_static"] == 0


def _prior_trace(mode: str, steps: int = 250, n_samples: int = 1):
    env = gym.make("sirl/Town-v0", config={"route": "route00", **QUIET, **LONG_GREEN})
    prior = SparseExpert(env, interval_m=5.0, mode=mode, n_samples=n_samples, seed=0)
    env = PriorInfoWrapper(env, prior)
    _, info = env.reset(seed=0)
    u = env.unwrapped
    force_light(u, u.route.stop_lines[0][1], u.route.stop_lines[0][2], green=True)
    trace = [info["prior"]]
    for _ in range(steps):
        _, _, term, trunc, info = env.step(trace[-1]["mean"])  # drive with the prior's mean
        trace.append(info["prior"])
        if term or trunc:
            break
    return prior, trace


def test_fresh_is_true_exactly_at_query_points_and_hold_holds():
    prior, trace = _prior_trace("hold")
    fresh = np.array([t["fresh"] for t in trace])
    assert fresh[0], "the first call queries"
    # one query per distance-triggered query point plus the standstill re-queries, no more
    assert fresh.sum() == len(prior.query_odometer) + prior.standstill_queries
    q = np.diff(prior.query_odometer)
    assert np.all(np.abs(q - 5.0) < 1.5), "queries are 5 m apart, give or take one step of driving"
    assert abs(q.mean() - 5.0) < 0.1, "query points are scheduled from where they were due: no drift"
    for prev, cur in itertools.pairwise(trace):
        if not cur["fresh"]:
            np.testing.assert_array_equal(cur["mean"], prev["mean"])  # held
        assert np.all(np.isfinite(cur["std"])) and np.all(cur["std"] == prior.sigma)


def test_gap_mode_gives_no_prior_between_queries_and_hold_does():
    _, hold = _prior_trace("hold")
    _, gap = _prior_trace("gap")
    assert [t["fresh"] for t in hold] == [t["fresh"] for t in gap], "same query points"
    for h, g in zip(hold, gap, strict=True):
        np.testing.assert_array_equal(h["mean"], g["mean"])
        if g["fresh"]:
            assert np.all(g["std"] == h["std"])
        else:
            assert np.all(np.isinf(g["std"])), "gap: no prior (infinite std) between queries"
            assert np.all(np.isfinite(h["std"]))
    assert not all(t["fresh"] for t in gap)


def test_mean_query_interval_is_within_10_percent_while_moving():
    prior, _ = _prior_trace("hold", steps=400)
    assert abs(prior.mean_query_interval() - 5.0) <= 0.5


def test_monte_carlo_prior_mean_and_spread():
    env = make_env(0, route="route00", traffic="dense", weather="fog")
    for _ in range(30):
        env.step(DenseExpert(env).act())
    exact = DenseExpert(env).plan(__import__("sirl.experts", fromlist=["Perception"]).Perception.from_env(env))
    mc = SparseExpert(env, n_samples=32, seed=0)
    mean, std = mc.query()
    assert np.all(std >= 0) and std[0] > 0, "noisy measurements spread the steering"
    assert abs(mean[0] - exact[0]) < 0.2
    no_noise = SparseExpert(env, n_samples=32, noise_scale=0.0, seed=0)
    m0, s0 = no_noise.query()
    np.testing.assert_allclose(m0, exact, atol=1e-6)
    assert np.all(s0 == 0)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"interval_m": 0.0}, "interval_m"),
        ({"interval_m": -1}, "interval_m"),
        ({"interval_m": float("nan")}, "interval_m"),
        ({"n_samples": 0}, "n_samples"),
        ({"n_samples": 2.5}, "n_samples"),
        ({"mode": "sometimes"}, "mode"),
        ({"sigma": 0.0}, "sigma"),
        ({"noise_scale": -1.0}, "noise_scale"),
    ],
)
def test_sparse_expert_rejects_bad_parameters(kwargs, name):
    env = make_env(0, **QUIET)
    with pytest.raises(ValueError, match=name) as e:
        SparseExpert(env, **kwargs)
    assert repr(next(iter(kwargs.values())))[:3] in str(e.value)


def test_prior_wrapper_works_with_any_env_and_callable():
    calls = []

    def prior():
        calls.append(1)
        return {"mean": np.zeros(1), "std": np.ones(1), "fresh": len(calls) % 2 == 1}

    env = PriorInfoWrapper(gym.make("Pendulum-v1"), prior)
    _, info = env.reset(seed=0)
    assert info["prior"]["fresh"] is True
    _, _, _, _, info = env.step(np.zeros(1))
    assert info["prior"]["fresh"] is False and np.all(info["prior"]["std"] == 1)
    bad = PriorInfoWrapper(gym.make("Pendulum-v1"), lambda: {"mean": np.zeros(1)})
    with pytest.raises(ValueError, match="std"):
        bad.reset(seed=0)


def test_batched_plan_equals_planning_each_sample_alone():
    from dataclasses import replace

    from sirl.experts.perception import _SAMPLED, Perception

    env = make_env(4, route="route02", traffic="dense", weather="fog")
    expert, rng = DenseExpert(env), np.random.default_rng(0)
    checked = 0
    for step in range(400):
        if step % 20 == 0:
            z = Perception.from_env(env)
            zs = [z.noisy(rng, 2.0) for _ in range(6)]  # large noise: samples disagree on what they see
            batch = expert.plan_batch(zs)
            assert np.all(np.isfinite(batch))
            np.testing.assert_allclose(batch, np.stack([expert.plan(q) for q in zs]), atol=1e-5)
            # the batched perception (all samples drawn at once, as SparseExpert queries) plans the same
            zb = z.noisy(rng, 2.0, k=6)
            alone = [replace(zb, **{f: getattr(zb, f)[i] for f in _SAMPLED}) for i in range(6)]
            np.testing.assert_allclose(expert.plan_batch(zb), np.stack([expert.plan(q) for q in alone]), atol=1e-5)
            checked += 1
        env.step(expert.act())
    assert checked == 20


def _car_standing_across_the_route(env, lateral: float):
    """NPC 0 standing on a junction connector that crosses route00, its centre ``lateral`` m beside the
    route's centre line and about perpendicular to it (so its nose reaches into our lane)."""
    from sirl.envs.town import CONNECTOR

    town, route = env.town, env.route
    _, junction, _ = route.stop_lines[0]
    best = None
    for ln in town.lanes:
        if ln.kind != CONNECTOR or ln.node != junction or ln.id in route.lane_ids:
            continue
        ss = np.arange(0.0, ln.length, 0.1)
        xy, h = town.pose(np.full(len(ss), ln.id), ss)
        S, D = route.polyline.project_many(xy, 0.0, route.length, max_distance=12.0)
        _, hr = route.polyline.at(np.nan_to_num(S))
        ok = np.isfinite(S) & (np.abs(np.cos(h - hr)) < 0.5)
        err = np.where(ok, np.abs(np.abs(D) - lateral), np.inf)
        i = int(np.argmin(err))
        if err[i] < 0.05 and (best is None or err[i] < best[2]):
            best = (ln.id, ss[i], err[i], S[i])
    assert best is not None, "route00's first junction has a connector crossing it"
    lane, s, _, s_route = best
    t = env.traffic

    def hold() -> None:
        t.lane[0], t.s[0], t.v[0], t.v0[0] = lane, s, 0.0, 0.1
        t._pose()

    hold()
    return hold, float(s_route)


def test_dense_expert_stops_for_a_car_standing_across_its_path():
    """A car standing across the junction with its centre 3 m beside our path still blocks our lane:
    the expert must see it by footprint, not by centre distance."""
    env = make_env(0, route="route00", traffic="light", pedestrians=False, obstacles=False,
                   red_light_runners=False, **LONG_GREEN)  # fmt: skip
    env.traffic.place(np.arange(1, env.traffic.n), env.ego[:2], 150.0, 160.0, np.zeros((0, 2)))  # others away
    force_light(env, env.route.stop_lines[0][1], env.route.stop_lines[0][2], green=True)
    hold, s_car = _car_standing_across_the_route(env, lateral=3.0)
    expert = DenseExpert(env)
    for _ in range(500):
        _, _, term, trunc, info = env.step(expert.act())
        hold()
        if term or trunc:
            break
    assert info["metrics"]["collisions_vehicle"] == 0
    assert env.ego[3] < 0.1 and env.route_s < s_car, "the expert should wait before the car"


def test_dense_expert_keeps_passing_an_obstacle_when_an_oncoming_car_appears_late():
    """An oncoming car placed 45 m ahead while the expert starts to pass a blocking obstacle: it either
    finishes the pass or waits (holding its sideways shift), and goes on without touching anything."""
    env = make_env(3, route="route00", traffic="light", pedestrians=False, obstacles=1, red_light_runners=False)
    t, town = env.traffic, env.town
    t.place(np.arange(t.n), env.ego[:2], 150.0, 160.0, np.zeros((0, 2)))
    t.v[:], t.v0[:] = 0.0, 0.1  # everyone far away and (nearly) parked
    s_obs = float(env.route.polyline.project_many(np.c_[env.obstacles.x, env.obstacles.y], 0, 1e4)[0][0])
    expert, appeared, info = DenseExpert(env), False, {}
    for _ in range(1500):
        _, _, term, trunc, info = env.step(expert.act())
        if not appeared and env.route_s > s_obs - 16.0 and env.ego[3] > 5.0:
            lane = town.lanes[env.route.lane_at(env.route_s)]
            opposite = town.road_lane(lane.dst, lane.src)
            s_here = env.route_s - env.route.lane_start_s[list(env.route.lane_ids).index(lane.id)]
            t.lane[0], t.s[0], t.v[0], t.v0[0] = opposite, town.lane_length[opposite] - s_here - 45.0, 7.0, 7.0
            t._pick_next(np.array([0]))
            t._pose()
            appeared = True
        if term or trunc or env.route_s > s_obs + 20.0:
            break
    assert appeared, "the oncoming car was never placed"
    assert env.route_s > s_obs + 20.0
    assert info["metrics"]["collisions_static"] == 0 and info["metrics"]["collisions_vehicle"] == 0


def _samples(throttles, steer=0.1):
    """Hand-made Monte Carlo samples ``[steer, throttle]`` (the dense expert brakes with throttle 0)."""
    return np.array([[steer + 0.01 * i, th] for i, th in enumerate(throttles)], dtype=np.float32)


def test_monte_carlo_brake_is_decided_by_the_samples_majority():
    # 5 of 8 samples brake: the plain mean 3 * 0.3 / 8 = 0.1125 would not brake (threshold 0.005); the majority does
    acts = _samples([0.0] * 5 + [0.3] * 3)
    mean, std = monte_carlo_action(acts)
    assert mean[1] == 0.0 and mean[1] < 0.005
    assert mean[0] == pytest.approx(acts[:, 0].mean())  # steering: the mean of every sample
    np.testing.assert_allclose(std, acts.std(0, ddof=1), rtol=1e-6)  # the spread is the samples' spread
    # 3 of 8 brake: most drive and the mean (0.1875) drives too: the plain mean
    assert monte_carlo_action(_samples([0.0] * 3 + [0.3] * 5))[0][1] == pytest.approx(0.1875)
    # most drive but barely (5 at 0.006): the plain mean 0.00375 would brake; the driving samples' mean 0.006 drives
    assert monte_carlo_action(_samples([0.0] * 3 + [0.006] * 5))[0][1] == pytest.approx(0.006)
    # a sample at float32(0.005) = 0.00499999989 brakes in the env (its throttle < 0.005): counted as a brake here too
    assert float(monte_carlo_action(_samples([0.3] * 3 + [0.005] * 5))[0][1]) < 0.005  # as the env compares
    # a tie is no majority: the plain mean (here 0.15, a drive)
    assert monte_carlo_action(_samples([0.0] * 4 + [0.3] * 4))[0][1] == pytest.approx(0.15)
    # unanimous: the mean
    assert monte_carlo_action(_samples([0.0] * 8))[0][1] == 0.0
    assert monte_carlo_action(_samples([0.2, 0.4, 0.6]))[0][1] == pytest.approx(0.4)


def test_sparse_expert_query_brakes_when_most_samples_brake():
    env = make_env(0, **QUIET)
    mc = SparseExpert(env, n_samples=8, seed=0)
    acts = _samples([0.0] * 5 + [0.3] * 3)
    mc.dense.plan_batch = lambda zs: acts.copy()
    mean, _ = mc.query()
    assert mean[1] < 0.005, "the prior's mean throttle brakes as most samples do"
