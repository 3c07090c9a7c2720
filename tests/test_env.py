"""The ``sirl/Town-v0`` env: API checks, config validation, metrics and its mechanisms."""

import re

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from helpers import LONG_GREEN, QUIET, drive, force_light, make_env, pursuit_action

import sirl  # noqa: F401  (registers sirl/Town-v0)
from sirl.envs import METRIC_KEYS, NAMED_ROUTES, TownEnv
from sirl.envs.dynamics import RED
from sirl.envs.geometry import to_local
from sirl.envs.traffic import NPC_LENGTH, Pedestrians
from sirl.errors import InputError

ROUTES = [*NAMED_ROUTES, "random"]


# -- gymnasium API -------------------------------------------------------------------------------
@pytest.mark.parametrize("traffic", ["none", "light", "dense"])
@pytest.mark.parametrize("route", ROUTES)
def test_check_env_routes_and_traffic(route, traffic):
    env = TownEnv(config={"route": route, "traffic": traffic})
    check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.parametrize("weather", ["clear", "rain", "fog", "night", "random"])
def test_check_env_weathers(weather):
    env = TownEnv(config={"route": "route01", "weather": weather})
    check_env(env.unwrapped, skip_render_check=True)


def test_gym_make_and_spaces():
    env = gym.make("sirl/Town-v0", config={"traffic": "none"})
    obs, _info = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    np.testing.assert_array_equal(env.action_space.low, [-1.0, 0.0])
    np.testing.assert_array_equal(env.action_space.high, [1.0, 1.0])
    env.close()


def test_weather_random_is_seeded_and_sets_physics():
    names = {make_env(seed, weather="random", **QUIET).weather_name for seed in range(12)}
    assert len(names) >= 3
    env = make_env(0, weather="rain", **QUIET)
    assert env.weather_name == "rain" and env.weather.friction < make_env(0, **QUIET).weather.friction


# -- determinism ----------------------------------------------------------------------------------
def _rollout(seed, n=200, action_seed=123):
    env = TownEnv(config={"route": "random", "weather": "random", "traffic": "dense"})
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(action_seed)
    out = [(obs, 0.0, info["metrics"])]
    for _ in range(n):
        a = np.array([rng.uniform(-0.3, 0.3), rng.uniform(0.0, 1.0)])
        obs, r, term, trunc, info = env.step(a)
        out.append((obs, r, info["metrics"]))
        if term or trunc:
            obs, info = env.reset()
    return out


def test_same_seed_same_episode():
    a, b = _rollout(7), _rollout(7)
    for (oa, ra, ma), (ob, rb, mb) in zip(a, b, strict=True):
        np.testing.assert_array_equal(oa, ob)
        assert ra == rb
        assert ma == mb


def test_other_seed_other_episode():
    a, b = _rollout(7, n=20), _rollout(8, n=20)
    assert any(not np.array_equal(oa, ob) for (oa, _, _), (ob, _, _) in zip(a, b, strict=True))


# -- config and action validation -----------------------------------------------------------------
@pytest.mark.parametrize(
    ("config", "key", "value"),
    [
        ({"no_such_key": 1}, "no_such_key", None),
        ({"route": "route99"}, "route", "route99"),
        ({"route": ["A1"]}, "route", "['A1']"),
        ({"traffic": "heavy"}, "traffic", "heavy"),
        ({"weather": "snow"}, "weather", "snow"),
        ({"pedestrians": -1}, "pedestrians", "-1"),
        ({"obstacles": -3}, "obstacles", "-3"),
        ({"red_light_runners": 2.5}, "red_light_runners", "2.5"),
        ({"simulation_frequency": 15, "policy_frequency": 10}, "simulation_frequency", "15"),
        ({"policy_frequency": 0}, "policy_frequency", "0"),
        ({"time_limit_s": -5.0}, "time_limit_s", "-5.0"),
        ({"deviation_threshold_m": float("nan")}, "deviation_threshold_m", "nan"),
        ({"light_green_s": 0}, "light_green_s", "0"),
        ({"render_view": "sky"}, "render_view", "sky"),
    ],
)
def test_bad_config_names_key_and_value(config, key, value):
    with pytest.raises(ValueError, match=re.escape(repr(key))) as err:
        TownEnv(config=config)
    if value is not None:
        assert value in str(err.value)


def test_bad_config_on_reset_options():
    env = make_env(0, **QUIET)
    with pytest.raises(ValueError, match=r"'traffic'.*'jam'"):
        env.reset(seed=0, options={"config": {"traffic": "jam"}})


@pytest.mark.parametrize("action", [[np.nan, 0.5], [0.0, np.inf], [-np.inf, 0.0], [0.1, 0.2, 0.3], [0.5], [], 0.3])
def test_bad_actions_raise(action):
    env = make_env(0, **QUIET)
    with pytest.raises(ValueError, match="action"):
        env.step(np.asarray(action, dtype=float))


def test_out_of_range_action_is_clipped():
    env = make_env(0, **QUIET)
    env.step(np.array([5.0, -2.0]))
    np.testing.assert_array_equal(env.last_action, [1.0, 0.0])


# -- metrics ---------------------------------------------------------------------------------------
def _check_metrics(m):
    assert set(m) == set(METRIC_KEYS) and len(m) == len(METRIC_KEYS)
    assert 0.0 <= m["route_completion"] <= 100.0
    assert 0.0 <= m["driving_score"] <= m["route_completion"] + 1e-9
    assert 0.0 <= m["outside_route_lanes"] <= 100.0 + 1e-9
    for k in ("collisions", "collisions_vehicle", "collisions_pedestrian", "collisions_static", "red_lights", "steps"):
        assert isinstance(m[k], int | np.integer) and m[k] >= 0, k
    assert m["collisions"] == m["collisions_vehicle"] + m["collisions_pedestrian"] + m["collisions_static"]
    assert m["distance_m"] >= 0.0


@pytest.mark.parametrize("policy", ["random", "pursuit"])
def test_metrics_keys_and_ranges(policy):
    env = TownEnv(config={"traffic": "dense", "route": "route01"})
    _, info = env.reset(seed=3)
    _check_metrics(info["metrics"])
    assert info["metrics"]["steps"] == 0 and info["metrics"]["route_completion"] == 0.0
    rng = np.random.default_rng(0)
    total, prev = 0.0, info["metrics"]
    for k in range(400):
        a = rng.uniform([-1, 0], [1, 1]) if policy == "random" else pursuit_action(env)
        _, r, term, trunc, info = env.step(a)
        m = info["metrics"]
        _check_metrics(m)
        total += r
        assert m["steps"] == k + 1
        assert m["total_reward"] == pytest.approx(total)
        assert m["route_completion"] >= prev["route_completion"]  # progress never goes back
        for key in ("collisions", "red_lights", "distance_m"):
            assert m[key] >= prev[key]
        prev = m
        if term or trunc:
            break
    if policy == "pursuit":
        assert prev["route_completion"] > 20.0  # the controller did drive along the route


# -- mechanisms ----------------------------------------------------------------------------------------
def test_npc_stops_at_red_light_and_goes_on_green():
    env = make_env(0, traffic="light", red_light_runners=False, pedestrians=False, obstacles=False)
    t, town = env.traffic, env.town
    assert not t.runner.any()
    lane = env.route.lane_ids[0]  # the ego's first lane, signalled at its end; the ego waits at its start
    length, j, arm = town.lane_length[lane], town.signal_junction[lane], town.signal_arm[lane]
    assert j >= 0
    t.lane[0], t.s[0], t.v[0], t.v0[0] = lane, length - 30.0, 8.0, 10.0
    t._pick_next(np.array([0]))
    t._pose()
    # default timings: 15 s per arm; starting at this arm's all-red, it is red for 32 s
    env.light_offsets[j] = (15.0 * arm + 13.0 - env.time) % 45.0
    was_red, left_at = [], None
    for k in range(450):
        env.step(np.array([0.0, 0.0]))  # the ego brakes and stays behind
        red = env.lights[j, arm] == RED
        was_red.append(red)
        if red and left_at is None:  # (after it left on green, its old light turns red again at 45 s)
            assert t.lane[0] == lane, "the NPC entered the junction on red"
            assert t.s[0] <= length - NPC_LENGTH / 2, "the NPC's front crossed the stop line on red"
        if k == 250:  # 25 s of red
            assert red and t.v[0] < 0.05, "the NPC did not come to rest at the red light"
            assert t.s[0] > length - 15.0, "the NPC stopped far before the stop line"
        if t.lane[0] != lane and left_at is None:
            left_at = k
    assert all(was_red[:300]) and not t.respawned[0]
    assert left_at is not None and not was_red[left_at], "the NPC did not go on when its light turned green"


def _drive_to(env, s_end, **kw):
    return drive(env, lambda e, _: e.route_s >= s_end, max_steps=1500, **kw)


@pytest.mark.parametrize("green", [False, True])
def test_ego_red_light_run_counted_once(green):
    env = make_env(0, route="route00", **QUIET, **LONG_GREEN)
    s_stop, junction, arm = env.route.stop_lines[0]
    assert s_stop == pytest.approx(130.0)
    force_light(env, junction, arm, green)
    steps = _drive_to(env, s_stop + 10.0)
    assert env.route_s >= s_stop + 10.0
    events = [k for k, (_, _, _, info) in enumerate(steps) if info["events"].get("red_lights")]
    assert steps[-1][3]["metrics"]["red_lights"] == (0 if green else 1)
    assert len(events) == (0 if green else 1)
    # keep driving up to the next stop line (280 m): still counted once
    steps = _drive_to(env, env.route.stop_lines[1][0] - 20.0)
    assert env.route_s > 250.0
    assert steps[-1][3]["metrics"]["red_lights"] == (0 if green else 1)
    assert steps[-1][3]["metrics"]["driving_score"] == pytest.approx(
        steps[-1][3]["metrics"]["route_completion"] * (1.0 if green else 0.7)
    )


def test_ego_stopping_at_red_is_not_counted():
    env = make_env(0, route="route00", **QUIET, **LONG_GREEN)
    s_stop, junction, arm = env.route.stop_lines[0]
    force_light(env, junction, arm, False)
    _drive_to(env, s_stop - 25.0)
    for _ in range(100):  # brake to a stop before the line
        _, _, _, _, info = env.step(np.array([pursuit_action(env)[0], 0.0]))
    assert info["speed"] == 0.0 and env.route_s < s_stop
    assert info["metrics"]["red_lights"] == 0


def _place_pedestrian(env, s, lateral):
    (p,), (h,) = env.route.polyline.at(np.array([s]))
    env.peds.pos[0] = p + lateral * np.array([-np.sin(h), np.cos(h)])
    env.peds.trigger_s[0] = 1e9  # stays where it is
    env.peds.state[0] = Pedestrians.WAITING


@pytest.mark.parametrize(("lateral", "expected"), [(0.0, 1), (3.5, 0)])
def test_pedestrian_collision_counted_once(lateral, expected):
    env = make_env(0, route="route00", traffic="none", pedestrians=1, obstacles=False)
    assert len(env.peds) == 1
    _place_pedestrian(env, 60.0, lateral)
    steps = _drive_to(env, 100.0, target_speed=10.0)
    assert env.route_s >= 100.0
    m = steps[-1][3]["metrics"]
    assert m["collisions_pedestrian"] == expected and m["collisions"] == expected
    assert sum(info["events"].get("collisions_pedestrian", 0) for *_, info in steps) == expected
    if expected:
        assert env.peds.state[0] == Pedestrians.HIT
        assert m["driving_score"] == pytest.approx(0.5 * m["route_completion"])


def test_crossing_pedestrian_is_hit_when_not_braking():
    env = make_env(0, route="route00", traffic="none", pedestrians=1, obstacles=False)
    s_cross, speed = 80.0, 1.5
    (p,), (h,) = env.route.polyline.at(np.array([s_cross]))
    right = np.array([-np.sin(h), np.cos(h)])
    p_ = env.peds
    p_.start[0], p_.end[0] = p + 3.25 * right, p - 7.0 * right
    p_.pos[0] = p_.start[0].copy()
    p_.direction[0] = -right
    p_.speed[0] = speed
    p_.state[0] = Pedestrians.WAITING
    # the ego cruises at ~10 m/s; starting to walk when the ego is 20 m away puts the pedestrian
    # ~3 m across (in the lane centre) as the ego arrives
    p_.trigger_s[0] = 1e9
    _drive_to(env, s_cross - 22.0, target_speed=10.0)
    assert env.ego[3] > 8.0
    p_.trigger_s[0] = 0.0
    steps = _drive_to(env, s_cross + 20.0, target_speed=10.0)
    assert steps[-1][3]["metrics"]["collisions_pedestrian"] == 1


def _all_green(env):
    for _, junction, arm in env.route.stop_lines:
        force_light(env, junction, arm, True)


def _seed_with_blocking_obstacle(min_protrusion=1.1):
    for seed in range(40):
        env = make_env(seed, route="route00", traffic="none", pedestrians=False, obstacles=1, **LONG_GREEN)
        _all_green(env)
        o = env.obstacles
        if len(o) != 1 or not o.blocking[0]:
            continue
        s, lat, _h, _ = env.route.polyline.project(np.array([o.x[0], o.y[0]]), 0, 0, 10**6)
        inner = lat - o.width / 2  # the obstacle's edge nearest the lane centre
        if env.town.layout.lane_width / 2 - inner >= min_protrusion:
            return env, s, inner
    raise AssertionError("no seed with a clearly lane-blocking obstacle")


def test_static_collision_counted_once():
    env, s_obs, inner = _seed_with_blocking_obstacle()
    assert inner < env.ego_params.width / 2 - 0.1  # the ego following the centre line must touch it
    contact_steps, first = 0, None
    steps = []
    for _ in range(1500):
        _, _r, term, trunc, info = env.step(pursuit_action(env, target_speed=8.0))
        steps.append(info)
        if env._contact_obs.any():
            contact_steps += 1
        if first is None and info["events"].get("collisions_static"):
            first = info
        if term or trunc or env.route_s > s_obs + 20.0:
            break
    assert first is not None, "no static collision"
    assert first["speed"] == 0.0  # the collision stops the ego
    assert contact_steps >= 2  # the contact lasted several steps...
    m = steps[-1]["metrics"]
    assert m["collisions_static"] == 1 and m["collisions"] == 1  # ...but counts once
    assert m["driving_score"] == pytest.approx(0.65 * m["route_completion"])


def test_parked_kerb_car_is_not_hit_on_the_centre_line():
    env, s_obs, _ = _seed_with_blocking_obstacle()
    o = env.obstacles
    # move the obstacle out to the kerb, clear of the lane
    (p,), (h,) = env.route.polyline.at(np.array([s_obs]))
    lat = env.town.layout.lane_width / 2 + o.width / 2 + 0.2
    o.x[0], o.y[0], o.heading[0] = p[0] - np.sin(h) * lat, p[1] + np.cos(h) * lat, h
    steps = _drive_to(env, s_obs + 20.0, target_speed=8.0)
    assert steps[-1][3]["metrics"]["collisions_static"] == 0


def test_route_completion_pays_bonus_and_terminates():
    env = make_env(0, route="route01", **QUIET, **LONG_GREEN)
    _all_green(env)
    steps = drive(env, lambda e, i: False, max_steps=2000, target_speed=12.0)
    r, term, trunc, info = steps[-1]
    assert term and not trunc
    assert r >= 20.0 - 0.011
    assert all(rr <= 0.0 for rr, *_ in steps[:-1])
    m = info["metrics"]
    assert m["route_completion"] == 100.0 and m["driving_score"] == 100.0
    assert m["red_lights"] == 0 and m["collisions"] == 0
    assert m["total_reward"] == pytest.approx(sum(rr for rr, *_ in steps))
    assert m["distance_m"] == pytest.approx(env.route.length, rel=0.03)


def test_large_deviation_terminates():
    env = make_env(0, route="route00", **QUIET)
    for k in range(300):  # noqa: B007
        _, r, term, trunc, info = env.step(np.array([1.0, 0.5]))
        if term or trunc:
            break
    assert term and not trunc and k < 200
    assert info["lateral_error_m"] > 5.0  # hard right: off to the right
    assert info["metrics"]["route_completion"] < 100.0
    assert r <= 0.0


def test_small_deviation_does_not_terminate_but_is_penalised():
    env = make_env(0, route="route00", **QUIET)
    steps = _drive_to(env, 100.0, offset=-3.5)
    assert not any(term for _, term, _, _ in steps)
    assert all(abs(info["lateral_error_m"]) < 5.0 for *_, info in steps)
    assert steps[-1][0] == pytest.approx(-0.01)  # off the desired pose costs 0.01 per step
    assert steps[-1][3]["deviates"]


def test_outside_route_lanes_percentage():
    env = make_env(0, route="route00", **QUIET)
    assert env.route.stop_lines[0][0] > 100.0  # a straight first lane of 130 m
    steps = _drive_to(env, 50.0)
    assert steps[-1][3]["metrics"]["outside_route_lanes"] == 0.0
    xy = [env.ego[:2].copy()]
    lat = []
    for _ in range(1000):  # the oncoming lane
        env.step(pursuit_action(env, offset=-3.5))
        xy.append(env.ego[:2].copy())
        lat.append(env.lateral)
        if env.route_s >= 100.0:
            break
    info = env._info()
    m = info["metrics"]
    assert abs(info["lateral_error_m"] + 3.5) < 0.3
    # recount from the trajectory: metres driven with |lateral| > lane_width / 2, over all metres
    d = np.linalg.norm(np.diff(np.array(xy), axis=0), axis=1)
    outside = d[np.abs(lat) > 1.75].sum()
    assert m["outside_route_lanes"] == pytest.approx(100.0 * outside / m["distance_m"], abs=1e-6)
    assert m["distance_m"] == pytest.approx(steps[-1][3]["metrics"]["distance_m"] + d.sum())
    # half the 100 m in the oncoming lane, less the part of the lane change before |lateral| reaches 1.75 m:
    # pure pursuit (look-ahead 0.9 v ~ 9 m) gets there ~7 m after the switch, hence 43 % (40..50 % allowed)
    assert 40.0 <= m["outside_route_lanes"] <= 50.0
    assert m["distance_m"] == pytest.approx(100.0, abs=3.0)


def test_observation_reports_forced_light():
    env = make_env(0, route="route00", **QUIET, **LONG_GREEN)
    s_stop, junction, arm = env.route.stop_lines[0]
    force_light(env, junction, arm, False)
    _drive_to(env, s_stop - 40.0)
    obs, *_ = env.step(np.array([0.0, 0.5]))
    i = 6 + 16  # after the head and the 8 route points
    np.testing.assert_allclose(obs[i : i + 4], [1.0, 0.0, 0.0, 1.0])
    assert obs[i + 4] == pytest.approx((s_stop - env.route_s) / 60.0, abs=1e-5)
    # the first route point (3 m ahead) is in the ego frame: straight ahead on a straight lane
    assert abs(obs[6 + 1]) < 0.02 and obs[6] == pytest.approx(3.0 / 50.0, abs=0.02)


def test_vehicle_collision_counted_once():
    env = make_env(0, route="route00", traffic="light", pedestrians=False, obstacles=False, **LONG_GREEN)
    _all_green(env)
    t = env.traffic
    lane = env.route.lane_ids[0]
    # a (nearly) parked NPC in the ego's lane 70 m ahead of the route start
    t.lane[0], t.s[0], t.v[0], t.v0[0] = lane, 70.0, 0.0, 0.1
    t._pick_next(np.array([0]))
    t._pose()
    steps = _drive_to(env, 110.0, target_speed=10.0)
    events = [info["events"].get("collisions_vehicle", 0) for *_, info in steps]
    assert sum(events) >= 1
    k = int(np.argmax(events))
    assert steps[k][3]["speed"] == 0.0  # the collision stops the ego
    m = steps[-1][3]["metrics"]
    # the ego pushes on through the stopped car: one contact, one collision (other NPCs may add more)
    assert events[k] == 1 and m["collisions_vehicle"] == sum(events)
    assert m["collisions"] == m["collisions_vehicle"]


def test_time_limit_truncates_with_frame_skip():
    env = make_env(0, **QUIET, time_limit_s=2.0, simulation_frequency=10, policy_frequency=5)
    for k in range(100):  # noqa: B007
        _, _, term, trunc, info = env.step(np.array([0.0, 0.0]))
        if term or trunc:
            break
    assert trunc and not term
    assert k + 1 == 10  # 2 s at 5 policy steps per second
    assert env.time == pytest.approx(2.0) and info["metrics"]["steps"] == 10


def test_default_time_limit():
    env = make_env(0, route="route00", **QUIET)
    assert env.time_limit == pytest.approx(60.0 + 45.0 * 3 + env.route.length / 5.0)


def test_reset_with_seed_reproduces_and_random_route_varies():
    env = TownEnv(config={"route": "random"})
    o1, _ = env.reset(seed=11)
    nodes1 = env.route.nodes
    routes = set()
    for _ in range(8):
        env.reset()
        routes.add(env.route.nodes)
    o2, _ = env.reset(seed=11)
    np.testing.assert_array_equal(o1, o2)
    assert env.route.nodes == nodes1
    assert len(routes | {nodes1}) >= 2


def test_terminate_on_collision():
    env = make_env(0, route="route00", traffic="none", pedestrians=1, obstacles=False, terminate_on_collision=True)
    _place_pedestrian(env, 40.0, 0.0)
    steps = _drive_to(env, 80.0, target_speed=10.0)
    _r, term, _trunc, info = steps[-1]
    assert term and info["metrics"]["collisions_pedestrian"] == 1
    assert env.route_s < 45.0


@pytest.mark.parametrize("route", ["route00", "test"])
@pytest.mark.parametrize("seed", [0, 1])
def test_scenario_counts(route, seed):
    env = make_env(seed, route=route, traffic="light")
    length = env.route.length
    o, p = env.obstacles, env.peds
    assert o.blocking.sum() == max(1, round(length / 300.0))  # obstacles=True: one per 300 m
    assert len(p) == max(2, round(length / 150.0))  # pedestrians=True: one per 150 m
    assert (~o.blocking).sum() == sum(k == "occluded" for k in p.kind)  # a parked car per occluded pedestrian
    assert env.traffic.n == 10 and env.traffic.runner.sum() == 2  # 20 % red-light runners
    # every pedestrian starts walking before the ego reaches its crossing
    s_cross = [env.route.polyline.project((a + b) / 2, 0, 0, 10**6)[0] for a, b in zip(p.start, p.end, strict=True)]
    assert np.all(p.trigger_s < np.array(s_cross))
    env2 = make_env(seed, route=route, traffic="dense", pedestrians=3, obstacles=0, red_light_runners=4)
    # counts given as integers are taken as they are (parked cars for occluded pedestrians are not obstacles)
    assert len(env2.peds) == 3 and env2.obstacles.blocking.sum() == 0
    assert env2.traffic.n == 30 and env2.traffic.runner.sum() == 4


def _npc_turning_towards_a_standing_ego(env):
    """NPC 0 at the start of a turning connector at 8 m/s; the ego stands on the connector 11.5 m along it,
    off to the side of the NPC's heading (outside its straight look-ahead cone until it is too late)."""
    from sirl.envs.town import CONNECTOR, STRAIGHT

    town, t = env.town, env.traffic
    lane = next(ln.id for ln in town.lanes if ln.kind == CONNECTOR and ln.turn != STRAIGHT and ln.length > 13)
    t.lane[0], t.s[0], t.v[0], t.v0[0] = lane, 0.5, 8.0, 9.0
    t._pick_next(np.array([0]))
    t._pose()
    (p,), (h,) = town.pose(np.array([lane]), np.array([12.0]))
    env.ego[:] = [p[0], p[1], h, 0.0]
    _, lat = to_local(p[0] - t.xy[0, 0], p[1] - t.xy[0, 1], t.heading[0])
    assert abs(lat) > (1.9 + env.ego_params.width) / 2 + 0.8, "the ego must start outside the NPC's straight cone"
    return [env.step(np.array([0.0, 0.0]))[4]["metrics"]["collisions_vehicle"] for _ in range(60)][-1]


def test_npc_brakes_for_the_ego_on_its_turning_path():
    env = make_env(0, traffic="light", pedestrians=False, obstacles=False, red_light_runners=False,
                   termination_deviation_m=1e4)  # fmt: skip
    assert _npc_turning_towards_a_standing_ego(env) == 0
    assert env.traffic.v[0] < 0.1, "the NPC should wait in front of the ego"


def test_without_the_path_check_the_turning_npc_hits_the_ego(monkeypatch):
    """The control for the test above: with only the straight cone the same NPC drives into the ego."""
    from sirl.envs.traffic import Traffic

    monkeypatch.setattr(Traffic, "_ego_on_path", lambda self, ego: (np.full(self.n, np.inf), np.zeros(self.n)))
    env = make_env(0, traffic="light", pedestrians=False, obstacles=False, red_light_runners=False,
                   termination_deviation_m=1e4)  # fmt: skip
    assert _npc_turning_towards_a_standing_ego(env) >= 1


# -- the Python API's bad input and misuse -----------------------------------------------------------------------
@pytest.mark.parametrize("config", [[1, 2], "route03", ("route", "route03"), 3])
def test_a_config_that_is_not_a_dict_is_a_value_error_naming_config(config):
    with pytest.raises(ValueError, match="config"):
        gym.make("sirl/Town-v0", config=config)


@pytest.mark.parametrize("key", ["traffic", "weather", "render_view"])
def test_an_unhashable_name_is_a_value_error_naming_the_key(key):
    with pytest.raises(ValueError, match=key):
        gym.make("sirl/Town-v0", config={key: ["light"]})


def test_stepping_after_terminated_raises_instead_of_paying_the_bonus_again():
    env = gym.make("sirl/Town-v0", config={"route": "route03", "traffic": "none", "termination_deviation_m": 0.5})
    env.reset(seed=0)
    for _ in range(300):
        _, _, terminated, truncated, info = env.step(np.array([1.0, 1.0]))
        if terminated or truncated:
            break
    assert terminated, "drove off the route"
    total = info["metrics"]["total_reward"]
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.array([0.0, 0.0]))
    assert env.unwrapped.m["total_reward"] == total
    env.reset(seed=1)
    env.step(np.array([0.0, 0.5]))  # a new episode steps again


def test_a_bad_config_in_reset_options_leaves_the_previous_config_installed():
    env = gym.make("sirl/Town-v0", config={"route": "route03", "traffic": "none"})
    env.reset(seed=0)
    for bad in ({"route": ["A1", "ZZ9"]}, {"fog": 1}, {"obstacles": 10**20}, [1, 2]):
        with pytest.raises(ValueError):
            env.reset(seed=0, options={"config": bad})
        assert env.unwrapped.config["route"] == "route03"
        _, info = env.reset(seed=0)  # works again
        assert info["route"] == "route03"


@pytest.mark.parametrize(
    "action",
    [np.array([0.1 + 1j, 0.2]), np.array([True, False]), np.zeros((2, 1)), "go", [0.1], [[0.1, 0.2]]],
    ids=["complex", "bool", "(2, 1)", "text", "one number", "(1, 2)"],
)
def test_the_env_refuses_an_action_that_is_not_two_real_numbers(action):
    env = gym.make("sirl/Town-v0", config={"route": "route00", "traffic": "none"})
    env.reset(seed=0)
    with pytest.raises(InputError, match=r"action: bad value .*allowed: 2 real numbers, shape \(2,\)"):
        env.unwrapped.step(action)
    obs, *_ = env.unwrapped.step(np.array([0.0, 0.5], dtype=np.float32))  # float32, as a policy gives it
    assert obs.shape == env.observation_space.shape
    env.close()
