"""Beyond the paper, for a SIRL no less safe than its prior: the sparse expert's hazard flag, SIRL's
``sigma_psi_hazard`` (a prior tight where the expert knows best) and the infraction-aware training reward."""

from __future__ import annotations

import numpy as np
import pytest

from sirl.envs.dynamics import AMBER, BRAKE_THRESHOLD, GREEN, INFRACTION_FACTORS, RED, driving_score
from sirl.errors import InputError
from sirl.experts import SparseExpert
from sirl.experts.dense import STANDING_SPEED, STOP_GAP
from sirl.experts.sparse import HAZARD_SLOWDOWN, PEDESTRIAN_HAZARDS, is_hazard, light_changed, stands_at_stop_line
from sirl.wrappers import OFF_ROAD_FACTOR, InfractionPenaltyWrapper, PoseFeaturesWrapper, lane_penalty, pose_features
from tests.helpers import LONG_GREEN, LONG_PERIOD, QUIET, force_light, make_env, place_ego


def test_is_hazard_by_hand():
    assert not is_hazard(["cruise", "curve"], [0.0, 3.0]), "the road alone is no hazard, however much it slows"
    assert is_hazard(["cruise", "caution"], [0.0, 0.0]), "waiting pedestrians lower the speed aimed at"
    assert is_hazard(["obstacle"], [0.0])
    for why in ("light", "vehicle", "pedestrian", "crossing"):
        assert not is_hazard([why], [HAZARD_SLOWDOWN - 1e-6]), f"{why}: a small IDM term is no hazard"
        assert is_hazard(["cruise", why], [0.0, HAZARD_SLOWDOWN]), f"{why}: any sample slowed enough"
    assert not is_hazard([], [])


def test_is_hazard_of_some_kinds_by_hand():
    """The pedestrian flag: the hazard rule over the two reasons a pedestrian gives, and no other."""
    assert is_hazard(["cruise", "caution"], [0.0, 0.0], PEDESTRIAN_HAZARDS), "slowed near a waiting pedestrian"
    assert is_hazard(["pedestrian"], [HAZARD_SLOWDOWN], PEDESTRIAN_HAZARDS), "braking for one"
    assert not is_hazard(["pedestrian"], [HAZARD_SLOWDOWN - 1e-6], PEDESTRIAN_HAZARDS), "a small IDM term is none"
    for why in ("obstacle", "light", "vehicle", "crossing"):
        assert is_hazard([why], [10.0]) and not is_hazard([why], [10.0], PEDESTRIAN_HAZARDS), why
    with pytest.raises(ValueError, match="kinds: bad value 'cyclist'; allowed: any of"):
        is_hazard(["cruise"], [0.0], ("pedestrian", "cyclist"))


def test_the_sparse_expert_flags_a_pedestrian_as_a_hazard_of_its_own():
    """Near pedestrians the prior's ``pedestrian`` flag is up, always with its hazard flag; on a road without
    pedestrians it never is."""
    env = make_env(1, route="route00")
    expert = SparseExpert(env, n_samples=1, seed=0)
    flags, reasons = [], []
    for _ in range(300):
        p = expert()
        flags.append((p["pedestrian"], p["hazard"]))
        reasons.append(expert.dense.reason)
        env.step(p["mean"])
    pedestrian, hazard = np.array(flags).T
    assert pedestrian.any() and hazard[pedestrian].all(), "a subset of the hazard flag"
    assert set(np.array(reasons, dtype=object)[pedestrian]) <= set(PEDESTRIAN_HAZARDS)
    quiet = SparseExpert(make_env(1, route="route00", **QUIET), n_samples=1, seed=0)
    for _ in range(300):
        p = quiet()
        assert not p["pedestrian"]
        quiet.env.step(p["mean"])


def test_the_sparse_expert_flags_a_red_light_ahead_and_not_the_empty_road():
    env = make_env(0, route="route00", **QUIET, **LONG_GREEN)
    _, junction, arm = env.route.stop_lines[0]
    force_light(env, junction, arm, green=True)
    expert = SparseExpert(env, n_samples=1, seed=0)
    out = expert()
    assert out["fresh"] and out["hazard"] is False and expert.dense.reason in ("cruise", "curve")
    force_light(env, junction, arm, green=False)
    for _ in range(600):
        env.step(expert.act())
        if env.ego[3] < 0.05:
            break
    out = expert()  # standing at the red light: a standstill re-query
    assert expert.dense.reason == "light" and out["hazard"] is True


def test_the_sparse_expert_flags_a_swerve_around_an_obstacle_where_its_speed_is_no_hazard():
    """A blocking obstacle on an empty road: the expert passes it at its own speed (no speed hazard), and its
    prior says ``swerve`` while it steers around it, not before nor after."""
    env = make_env(3, route="route00", traffic="none", pedestrians=False, obstacles=1)
    assert env.obstacles.blocking.sum() == 1
    s_obs = float(env.route.polyline.project_many(np.c_[env.obstacles.x, env.obstacles.y], 0, 1e4)[0][0])
    expert = SparseExpert(env, n_samples=1, seed=0)
    trace = []
    for _ in range(1500):
        p = expert()
        trace.append((env.route_s, p["swerve"], p["hazard"], abs(env.lateral)))
        env.step(p["mean"])
        if env.route_s > s_obs + 40:
            break
    s, swerve, hazard, lateral = map(np.array, zip(*trace, strict=True))
    assert not swerve[s < s_obs - 30].any() and not swerve[s > s_obs + 30].any(), "only near the obstacle"
    alongside = np.abs(s - s_obs) < 4.0  # the ego beside the obstacle
    assert alongside.sum() >= 5 and swerve[alongside].all() and (lateral[alongside] > 0.5).all()
    assert swerve[(s > s_obs - 15) & (s < s_obs)].all(), "and from where it starts to steer out"
    assert not hazard[alongside].all(), "the speed hazard alone misses (part of) the pass"
    assert env.m["collisions_static"] == 0, "and it passes it without touching it"


def test_an_expert_pickled_before_the_swerve_and_pedestrian_flags_resumes_without_them():
    """A checkpoint holds the env's prior as pickled: one written before the flags existed resumes, each off
    until its next query."""
    import pickle

    expert = SparseExpert(make_env(0, route="route00", **QUIET), n_samples=1, seed=0)
    assert expert()["fresh"], "the first call queries"
    del expert.__dict__["swerve"], expert.__dict__["pedestrian"]  # as unpickled from such a checkpoint
    old = pickle.loads(pickle.dumps(expert))
    out = old()  # between queries: the held flags
    assert not out["fresh"] and out["swerve"] is False and out["pedestrian"] is False and out["hazard"] is False


def _swerve_trace(**kw):
    """The sparse expert (``kw``: its options) passing a blocking obstacle on an empty road, driving its own
    prior: per call, ``(odometer, fresh, swerve)``, and the expert."""
    env = make_env(3, route="route00", traffic="none", pedestrians=False, obstacles=1)
    s_obs = float(env.route.polyline.project_many(np.c_[env.obstacles.x, env.obstacles.y], 0, 1e4)[0][0])
    expert = SparseExpert(env, n_samples=1, seed=0, **kw)
    trace = []
    for _ in range(1500):
        p = expert()
        trace.append((expert._odometer, p["fresh"], p["swerve"]))
        env.step(p["mean"])
        if env.route_s > s_obs + 40:
            break
    return np.array(trace, dtype=float), expert


def test_a_prior_flagged_at_its_last_query_is_queried_every_flagged_interval_and_elsewhere_every_interval():
    """``flagged_interval_m``: 1 m between queries from a query that flags a swerve on, until one that does not;
    5 m before and after. Off (the paper's), the queries are the plain sparse expert's."""
    plain, p0 = _swerve_trace()
    off, _ = _swerve_trace(flagged_interval_m=None)
    np.testing.assert_array_equal(plain, off)
    trace, expert = _swerve_trace(flagged_interval_m=1.0)
    odo, fresh, swerve = trace.T
    q = np.flatnonzero((fresh == 1) & np.isin(odo, expert.query_odometer))  # distance-triggered, not standstill
    gaps, flagged_before = np.diff(odo[q]), swerve[q[:-1]] == 1  # a gap follows the flag its first query raised
    assert flagged_before.sum() >= 10, "the pass is queried often"
    step = np.diff(odo).max()  # one step of driving (about 0.9 m at the pass's speed)
    assert np.all(np.abs(gaps[flagged_before] - 1.0) <= step), "1 m apart, give or take a step, from a flagged query"
    assert abs(gaps[flagged_before].mean() - 1.0) < 0.15, "scheduled from where they were due: no drift"
    assert np.all(np.abs(gaps[~flagged_before] - 5.0) < 1.5), "5 m apart elsewhere"
    assert len(expert.query_odometer) > len(p0.query_odometer) + 10, "the queries it adds are counted"
    assert expert.dense.hold_m == 5.0, "the stop-line margin stays interval_m's"
    assert expert.env.unwrapped.m["collisions_static"] == 0


def test_flagged_interval_follows_only_the_flags_it_is_given():
    """``flagged_keys`` without the swerve flag: a pass round an obstacle at the road's speed raises none of them,
    so the queries stay 5 m apart."""
    trace, _ = _swerve_trace(flagged_interval_m=1.0, flagged_keys=["pedestrian"])
    plain, _ = _swerve_trace()
    np.testing.assert_array_equal(trace, plain)


@pytest.mark.parametrize(
    ("kwargs", "bad"),
    [
        ({"flagged_interval_m": 0.0}, "flagged_interval_m: bad value 0.0"),
        ({"flagged_interval_m": -1.0}, "flagged_interval_m: bad value -1.0"),
        ({"flagged_interval_m": float("nan")}, "flagged_interval_m: bad value nan"),
        ({"flagged_interval_m": True}, "flagged_interval_m: bad value True"),
        ({"flagged_interval_m": 6.0}, r"flagged_interval_m: bad value 6.0; allowed: .* at most interval_m \(5.0\)"),
        ({"flagged_interval_m": 1.0, "flagged_keys": ["cyclist"]}, "flagged_keys: bad value \\['cyclist'\\]"),
        ({"flagged_interval_m": 1.0, "flagged_keys": []}, "flagged_keys: bad value \\[\\]"),
        ({"flagged_keys": ["swerve", "swerve"]}, "flagged_keys: bad value"),
    ],
)
def test_the_flagged_interval_rejects_bad_values(kwargs, bad):
    with pytest.raises(ValueError, match=bad):
        SparseExpert(make_env(0, route="route00", **QUIET), **kwargs)


def test_make_env_gives_the_prior_its_flagged_interval_and_an_old_pickle_resumes_without_it():
    import pickle

    from sirl.training import make_env as make_town

    env = make_town("route00", "light", 0, flagged_interval_m=1.0, flagged_keys=["swerve"], pedestrians=False)
    prior = env.get_wrapper_attr("prior")
    assert (prior.flagged_interval_m, prior.flagged_keys) == (1.0, ("swerve",))
    expert = SparseExpert(make_env(0, route="route00", **QUIET), n_samples=1, seed=0)
    expert()
    del expert.__dict__["flagged_interval_m"], expert.__dict__["flagged_keys"]  # as a checkpoint before the option
    old = pickle.loads(pickle.dumps(expert))
    assert old._interval() == 5.0 and not old()["fresh"]


def test_light_changed_by_hand():
    assert light_changed((0, GREEN), (0, AMBER)) and light_changed((2, RED), (2, GREEN))
    assert not light_changed((0, GREEN), (0, GREEN)), "no change"
    assert not light_changed((0, RED), (1, GREEN)), "the next line coming into view is no change"
    assert not light_changed(None, (0, RED)) and not light_changed((0, GREEN), None)


def _to_amber(env, junction: str, arm: int) -> None:
    """With :data:`LONG_GREEN` timings, ``arm`` of ``junction`` turns amber now."""
    jid = env.town.junction_names.index(junction)
    cycle = LONG_PERIOD * int(env.town.junction_arms[jid])
    env.light_offsets[jid] = (arm * LONG_PERIOD + LONG_GREEN["light_green_s"] - env.time) % cycle
    env.lights = env._lights()
    assert env.lights[jid, arm] == AMBER


def _amber_trace(**kw):
    """The sparse expert (``kw``: its options) driving its own prior on an empty route00 towards a green light that
    turns amber about 25 m before the line: per call ``(route s, fresh)``, the call at the change, and the expert."""
    env = make_env(0, route="route00", **QUIET, **LONG_GREEN)
    s_stop, junction, arm = env.route.stop_lines[0]
    force_light(env, junction, arm, True)
    expert = SparseExpert(env, n_samples=1, seed=0, **kw)
    trace, change = [], None
    for k in range(400):
        # between two distance queries (the next at least 2 m on, about two steps), so no other query is due
        if change is None and env.route_s >= s_stop - 25.0 and expert._next_query - expert._odometer >= 2.0:
            _to_amber(env, junction, arm)
            change = k
        p = expert()
        trace.append((env.route_s, p["fresh"]))
        env.step(p["mean"])
    return np.array(trace, dtype=float), change, expert


def test_the_prior_requeried_on_a_light_change_redecides_a_held_go_at_amber():
    """``requery_on_light_change``: the light of the next stop line turning amber between two distance queries is a
    query at once (counted apart), and the prior stops before the line; before it, the queries are the plain
    expert's. Off (the paper's), that call is no query."""
    on, change, expert = _amber_trace(requery_on_light_change=True)
    off, change_off, plain = _amber_trace()
    assert change == change_off and change > 10
    np.testing.assert_array_equal(on[:change], off[:change])
    assert on[change, 1] == 1 and expert.light_queries >= 1, "a query at the change (and at red, 3 s on, if due)"
    assert off[change, 1] == 0 and plain.light_queries == 0
    assert len(expert.query_odometer) <= len(plain.query_odometer), "no distance query more"
    s_stop = expert.env.unwrapped.route.stop_lines[0][0]
    u = expert.env.unwrapped
    assert u.m["red_lights"] == 0 and u.route_s < s_stop and u.ego[3] < 0.1, "it stops before the line"


def test_make_env_gives_the_prior_the_light_requery_and_an_old_pickle_resumes_without_it():
    import pickle

    from sirl.training import make_env as make_town

    prior = make_town("route00", "light", 0, requery_on_light_change=True).get_wrapper_attr("prior")
    assert prior.requery_on_light_change is True and prior.light_queries == 0
    expert = SparseExpert(make_env(0, route="route00", **QUIET), n_samples=1, seed=0)
    expert()
    for k in ("requery_on_light_change", "light_queries", "_light_at_query"):
        del expert.__dict__[k]  # as a checkpoint written before the option
    old = pickle.loads(pickle.dumps(expert))
    assert not old()["fresh"] and old.light_queries == 0


@pytest.mark.parametrize("bad", [1, "yes", None])
def test_a_bad_light_requery_is_named(bad):
    with pytest.raises(ValueError, match=f"requery_on_light_change: bad value {bad!r}; allowed: true or false"):
        SparseExpert(make_env(0, route="route00", **QUIET), requery_on_light_change=bad)


def test_stands_at_stop_line_by_hand():
    """The dense expert's light rule for a standing car, at the car's own position: brake where it has reached the
    place it stops at (the gap there below STOP_GAP), before the line, on amber or red; not moving, past the line,
    on green, or farther back (where it creeps up)."""
    assert stands_at_stop_line(-6.0, 0.04, 0.0, RED), "stopped for another hazard with its centre on the line"
    assert stands_at_stop_line(STOP_GAP - 1e-6, 9.0, STANDING_SPEED - 1e-6, AMBER)
    assert not stands_at_stop_line(-6.0, 0.04, 0.0, GREEN)
    assert not stands_at_stop_line(-6.0, 0.0, 0.0, RED) and not stands_at_stop_line(-6.0, -0.1, 0.0, RED), "crossed"
    assert not stands_at_stop_line(-6.0, 0.04, STANDING_SPEED, RED), "moving: it may have committed"
    assert not stands_at_stop_line(STOP_GAP, 9.0, 0.0, RED), "farther back the expert creeps up to its place"


def _standing_on_the_line(seed: int, to_line: float, **kw):
    """A sparse expert (``kw``: its options; 8 noisy samples) on an empty route00 whose ego stands with its centre
    ``to_line`` m before the first stop line, that light red; the env and the expert."""
    env = make_env(0, route="route00", **QUIET, **LONG_GREEN)
    s_stop, junction, arm = env.route.stop_lines[0]
    force_light(env, junction, arm, green=False)
    place_ego(env, s_stop - to_line)
    return env, SparseExpert(env, seed=seed, **kw)


def test_the_stop_line_hold_keeps_a_car_standing_on_the_line_at_red_from_crossing_it():
    """The failure it is for: the car stands with its centre 4 cm before the line at red. Without the hold, the
    prior's samples read their own noisy positions and for some seeds their majority drives on, over the line on
    red; with it, every seed brakes, raises the hazard flag and stays before the line, and a query it changes is
    counted. Where the samples already brake, the hold changes nothing."""
    went = 0
    for seed in range(20):
        env, plain = _standing_on_the_line(seed, 0.04)
        p = plain()
        _, held = _standing_on_the_line(seed, 0.04, stop_line_hold=True)
        h = held()
        assert h["fresh"] and h["mean"][1] == 0.0 and h["hazard"] is True
        np.testing.assert_array_equal(h["mean"][0], p["mean"][0])
        if p["mean"][1] >= BRAKE_THRESHOLD:
            went += 1
            assert held.stop_line_holds == 1
            for _ in range(10):
                env.step(plain.act())
            assert env.m["red_lights"] == 1, "the plain prior's go crosses the line on red"
        else:
            assert held.stop_line_holds == 0 and h["hazard"] == p["hazard"]
            np.testing.assert_array_equal(h["mean"], p["mean"])
        for _ in range(10):
            held.env.step(held.act())
        u = held.env.unwrapped
        assert u.m["red_lights"] == 0 and u.route_s < u.route.stop_lines[0][0]
    assert 0 < went < 20, f"the samples split about the line: {went} of 20 seeds drove on without the hold"


def test_the_stop_line_hold_changes_nothing_farther_back_or_on_green():
    """Standing 20 m before a red line the expert creeps up to its place, and on green it drives: the hold's
    prior is the plain prior's, bit for bit."""
    for to_line, green in ((20.0, False), (0.04, True)):
        env, plain = _standing_on_the_line(3, to_line)
        _, held = _standing_on_the_line(3, to_line, stop_line_hold=True)
        if green:
            _, junction, arm = env.route.stop_lines[0]
            force_light(env, junction, arm, green=True)
            force_light(held.env, junction, arm, green=True)
        p, h = plain(), held()
        np.testing.assert_array_equal(h["mean"], p["mean"])
        assert p["mean"][1] >= BRAKE_THRESHOLD and held.stop_line_holds == 0 and h["hazard"] == p["hazard"]


def test_make_env_gives_the_prior_the_stop_line_hold_and_an_old_pickle_resumes_without_it():
    import pickle

    from sirl.training import make_env as make_town

    prior = make_town("route00", "light", 0, stop_line_hold=True).get_wrapper_attr("prior")
    assert prior.stop_line_hold is True and prior.stop_line_holds == 0
    assert make_town("route00", "light", 0).get_wrapper_attr("prior").stop_line_hold is False, "off by default"
    _, expert = _standing_on_the_line(0, 0.04, stop_line_hold=True)
    for k in ("stop_line_hold", "stop_line_holds"):
        del expert.__dict__[k]  # as a checkpoint written before the option
    old = pickle.loads(pickle.dumps(expert))
    assert old()["fresh"] and old.stop_line_holds == 0 and not old.stop_line_hold


@pytest.mark.parametrize("bad", [1, "yes", None])
def test_a_bad_stop_line_hold_is_named(bad):
    with pytest.raises(ValueError, match=f"stop_line_hold: bad value {bad!r}; allowed: true or false"):
        SparseExpert(make_env(0, route="route00", **QUIET), stop_line_hold=bad)


def test_an_expert_run_gives_the_prior_options_of_its_env_config_to_the_sparse_expert(monkeypatch):
    """The study's "sparse expert + flagged queries" row: the env config's prior options go to the sparse
    expert (as make_env gives them to a learner's prior), the rest to the env; the dense expert has no prior."""
    import sirl.evaluation
    from sirl.runner import drive_expert, spec

    seen = []
    monkeypatch.setattr(sirl.evaluation, "expert_episode", lambda e: seen.append(e) or {"total_reward": 1.0})
    s = spec("sparse-expert", "route00", 1, eval_episodes=2, env_config={"flagged_interval_m": 1.0, "weather": "fog"})
    rows = drive_expert(s)
    assert [e.seed for e in seen] == [s.eval_seed(), s.eval_seed() + 1] and len(rows) == 2
    assert all(e.expert == {"flagged_interval_m": 1.0} for e in seen)
    assert all(e.config == {"traffic": "dense", "weather": "fog"} for e in seen)
    with pytest.raises(InputError, match=r"env_config: bad value \['flagged_interval_m'\]; allowed: the prior's"):
        spec("dense-expert", "route00", 0, env_config={"flagged_interval_m": 1.0})


def test_an_expert_run_with_the_light_requery_and_the_stop_line_hold_reports_their_counts():
    """The study's rows of the prior alone with the light re-query and the stop-line hold: the options reach the
    driving expert, whose episode rows count its light queries and its stop-line holds; a run without them has no
    such columns."""
    from sirl.runner import drive_expert, spec

    short = {"eval_episodes": 1, "traffic": "none"}
    (on,) = drive_expert(spec("sparse-expert", "route00", 0, **short,
                              env_config={"requery_on_light_change": True, "stop_line_hold": True,
                                          "time_limit_s": 5.0}))  # fmt: skip
    (off,) = drive_expert(spec("sparse-expert", "route00", 0, **short, env_config={"time_limit_s": 5.0}))
    assert on["light_queries"] == 0 and on["distance_queries"] >= 1, "no light changes state in 5 s here"
    assert on["stop_line_holds"] == 0, "no stop line is reached in 5 s"
    assert "light_queries" not in off and "stop_line_holds" not in off and on["total_reward"] == off["total_reward"]


def _sirl(sigma_psi_hazard, **kw):
    from sirl.agents import SIRL
    from sirl.training import make_env as make_town

    env = make_town("route00", "light", 0, time_limit_s=5.0, pedestrians=False)
    return SIRL("MlpPolicy", env, sigma_psi=0.1, sigma_psi_hazard=sigma_psi_hazard, seed=0, **kw)


def test_sigma_psi_hazard_sets_the_priors_std_at_hazards_only():
    model = _sirl(0.001)
    mean = np.array([0.0, 0.5])
    priors = [{"mean": mean, "std": np.full(2, 0.01), "fresh": True, "hazard": h} for h in (True, False)]
    priors.append({"mean": mean, "std": np.full(2, np.inf), "fresh": False, "hazard": True})  # gap mode: none
    _, std = model._prior_tensors(priors, 3)
    std = std.numpy()
    assert std[0].tolist() == [0.001, 0.001] and std[1].tolist() == [0.1, 0.1] and np.isinf(std[2]).all()
    obs = np.zeros((3, *model.observation_space.shape), dtype=np.float32)
    _, w, _ = model.composite(obs, priors, deterministic=True)
    assert (w[0] < 1e-4).all() and (w[1] > 100 * w[0]).all() and (w[2] == 1.0).all()
    off = _sirl(None)
    _, std = off._prior_tensors(priors[:2], 2)
    assert std.tolist() == [[0.1, 0.1], [0.1, 0.1]], "off (the paper's): sigma_psi everywhere"
    with pytest.raises(ValueError, match=r"sigma_psi_hazard needs info\['prior'\]\['hazard'\]"):
        model._prior_tensors([{"mean": mean, "std": np.ones(2), "fresh": True}], 1)


def test_hazard_keys_choose_the_priors_flags_that_count():
    model = _sirl(0.001, hazard_keys=["hazard", "swerve"])
    mean = np.array([0.0, 0.5])
    flags = [(False, False), (True, False), (False, True), (True, True)]
    priors = [{"mean": mean, "std": np.full(2, 0.01), "fresh": True, "hazard": h, "swerve": s} for h, s in flags]
    _, std = model._prior_tensors(priors, 4)
    assert std.numpy()[:, 0].tolist() == [0.1, 0.001, 0.001, 0.001], "any flag of the keys makes it tight"
    _, std = _sirl(0.001)._prior_tensors(priors, 4)
    assert std.numpy()[:, 0].tolist() == [0.1, 0.001, 0.1, 0.001], "the default: 'hazard' alone, swerve ignored"
    with pytest.raises(ValueError, match=r"needs info\['prior'\]\['swerve'\]"):
        model._prior_tensors([{"mean": mean, "std": np.ones(2), "fresh": True, "hazard": False}], 1)


def test_a_mapping_of_hazard_keys_holds_each_flags_own_action_dimensions():
    """{hazard: [1], swerve: [0, 1]}: a speed hazard holds the throttle alone (the steering keeps sigma_psi, so the
    learners keep their say there), a swerve holds both; a list is the mapping of each flag to every dimension."""
    model = _sirl(0.001, hazard_keys={"hazard": [1], "swerve": [0, 1]})
    mean = np.array([0.0, 0.5])
    flags = [(False, False), (True, False), (False, True), (True, True)]
    priors = [{"mean": mean, "std": np.full(2, 0.01), "fresh": True, "hazard": h, "swerve": s} for h, s in flags]
    priors.append({"mean": mean, "std": np.full(2, np.inf), "fresh": False, "hazard": True, "swerve": True})
    _, std = model._prior_tensors(priors, 5)
    std = std.numpy()
    assert std[:4].tolist() == [[0.1, 0.1], [0.1, 0.001], [0.001, 0.001], [0.001, 0.001]]
    assert np.isinf(std[4]).all(), "where the prior gives none (gap mode), none is made"
    obs = np.zeros((5, *model.observation_space.shape), dtype=np.float32)
    _, w, _ = model.composite(obs, priors, deterministic=True)
    assert w[1, 1] < 1e-4 and w[1, 0] > 100 * w[1, 1], "at a speed hazard the learners steer, the prior holds speed"
    as_list = _sirl(0.001, hazard_keys=["hazard", "swerve"])
    as_map = _sirl(0.001, hazard_keys={"hazard": [0, 1], "swerve": [0, 1]})
    assert np.array_equal(as_list._prior_tensors(priors, 5)[1], as_map._prior_tensors(priors, 5)[1])


def test_a_model_with_mapped_hazard_keys_drives_the_same_after_save_and_load(tmp_path):
    from sirl.agents import SIRL

    model = _sirl(0.001, hazard_keys={"hazard": [1], "swerve": [0, 1]})
    model.save(tmp_path / "m.zip")
    loaded = SIRL.load(tmp_path / "m.zip")
    assert loaded.hazard_keys == {"hazard": [1], "swerve": [0, 1]}
    priors = [{"mean": np.array([0.2, -0.5]), "std": np.full(2, 0.01), "fresh": True, "hazard": True, "swerve": False}]
    assert loaded._prior_tensors(priors, 1)[1].tolist() == [[0.1, 0.001]]


@pytest.mark.parametrize("bad", [{"hazard": []}, {"hazard": [2]}, {"hazard": [-1]}, {"hazard": [1, 1]},
                                 {"hazard": 1}, {"hazard": [True]}, {"hazard": ["throttle"]}])  # fmt: skip
def test_bad_hazard_dimensions_are_named(bad):
    with pytest.raises(ValueError, match=r"hazard_keys\['hazard'\]: bad value .*allowed: .*dimensions in 0\.\.1"):
        _sirl(0.001, hazard_keys=bad)


@pytest.mark.parametrize(("text", "keys"), [("hazard,swerve", ["hazard", "swerve"]),
                                            ("hazard:1,swerve:0+1", {"hazard": [1], "swerve": [0, 1]}),
                                            ("hazard:1,swerve", None), ("hazard:x", None), (":1", None),
                                            ("hazard,hazard", None), ("hazard,", None)])  # fmt: skip
def test_the_command_lines_hazard_keys(text, keys):
    import argparse

    from sirl.cli import _keys

    if keys is None:
        with pytest.raises(argparse.ArgumentTypeError, match=r"invalid value .*allowed: comma-separated keys"):
            _keys(text)
    else:
        assert _keys(text) == keys


@pytest.mark.parametrize("bad", [[], "hazard", [1], ("hazard", None), {}, {1: [0]}])
def test_bad_hazard_keys_are_named(bad):
    with pytest.raises(ValueError, match=r"hazard_keys: bad value"):
        _sirl(0.001, hazard_keys=bad)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), True, "0.01"])
def test_a_bad_sigma_psi_hazard_is_named(bad):
    with pytest.raises(ValueError, match=r"sigma_psi_hazard: bad value"):
        _sirl(bad)


def test_the_infraction_penalty_is_what_the_driving_score_takes_from_a_completed_route():
    env = InfractionPenaltyWrapper(make_env(0, route="route00", **QUIET))
    assert env.penalties == pytest.approx(
        {"collisions_pedestrian": 10.0, "collisions_vehicle": 8.0, "collisions_static": 7.0, "red_lights": 6.0}
    )
    assert env.penalty({}) == 0.0 and env.penalty({"collisions_vehicle": 2, "red_lights": 1}) == pytest.approx(22.0)
    for kind, f in INFRACTION_FACTORS.items():  # one infraction: the score's factor of a completed route
        args = {k: int(k == kind) for k in INFRACTION_FACTORS}
        score = driving_score(100.0, args["collisions_pedestrian"], args["collisions_vehicle"],
                              args["collisions_static"], args["red_lights"])  # fmt: skip
        assert 20.0 * (1 - score / 100.0) == pytest.approx(env.penalties[kind]) and score == pytest.approx(100 * f)
    with pytest.raises(ValueError, match=r"scale: bad value -1"):
        InfractionPenaltyWrapper(make_env(0, route="route00", **QUIET), scale=-1)


def test_the_infraction_reward_changes_the_learners_reward_and_not_the_metrics():
    """A red light run on purpose: the wrapped env pays 6 less on that step; TR and the metrics are the env's."""
    from sirl.training import make_env as make_town

    def run(reward):
        env = make_town("route00", "none", 0, training_reward=reward, pedestrians=False, obstacles=False,
                        **LONG_GREEN)  # fmt: skip
        env.reset(seed=0)
        u = env.unwrapped
        _, junction, arm = u.route.stop_lines[0]
        force_light(u, junction, arm, green=False)
        rewards, info = [], {}
        for _ in range(2000):
            _, r, term, trunc, info = env.step(env.prior.act() * [1.0, 0.0] + [0.0, 1.0])  # its steer, full throttle
            rewards.append(r)
            if info["metrics"]["red_lights"] or term or trunc:
                break
        return np.array(rewards), info["metrics"]

    tr, m_tr = run("tr")
    inf, m_inf = run("infraction")
    assert m_tr["red_lights"] == 1 and m_tr == m_inf, "the same episode, the same metrics (TR included)"
    assert (inf - tr)[:-1].tolist() == [0.0] * (len(tr) - 1) and inf[-1] - tr[-1] == pytest.approx(-6.0)
    with pytest.raises(InputError, match=r"training_reward: bad value 'safe'; allowed: \['tr', 'infraction'\]"):
        make_town("route00", "light", 0, training_reward="safe")


def test_the_lane_penalty_by_hand():
    assert lane_penalty(0.0, 0.0, 0.3, 0.1, 0.1) == 0.0, "on the centre line, along it"
    assert lane_penalty(0.3, 0.0, 0.3, 0.1, 0.1) == pytest.approx(0.05), "half its bound at TR's threshold"
    assert lane_penalty(-0.15, 0.1, 0.3, 0.1, 0.1) == pytest.approx(0.05), "the larger of the two errors"
    assert lane_penalty(0.0, -0.2, 0.3, 0.1, 0.1) == pytest.approx(0.1), "its bound at twice the threshold"
    assert lane_penalty(4.0, 3.0, 0.3, 0.1, 0.1) == pytest.approx(0.1), "and no more beyond"
    grid = [lane_penalty(x, 0.0, 0.3, 0.1, 1.0) for x in np.linspace(0.0, 1.0, 41)]
    assert bool(np.all(np.diff(grid) >= 0)) and max(grid) == 1.0


def test_the_lane_reward_charges_the_pose_error_and_leaving_the_road_and_leaves_the_metrics():
    """Steering hard left off the road: each step pays lane_penalty of the pose after it, the last one
    OFF_ROAD_FACTOR x the weight more; the episode, TR and the metrics are the env's."""
    from sirl.training import make_env as make_town

    def run(lane_reward):
        env = make_town("route00", "none", 0, training_reward="tr", lane_reward=lane_reward, pedestrians=False,
                        obstacles=False)  # fmt: skip
        env.reset(seed=0)
        u, c = env.unwrapped, env.unwrapped.config
        rewards, terms, info, term = [], [], {}, False
        for _ in range(400):
            _, r, term, trunc, info = env.step(np.array([1.0, 0.6]))
            rewards.append(r)
            terms.append(lane_penalty(u.lateral, u.heading_error, c["deviation_threshold_m"],
                                      c["heading_threshold_rad"], 0.1))  # fmt: skip
            if term or trunc:
                break
        return np.array(rewards), np.array(terms), info["metrics"], term

    tr, _, m_tr, term_tr = run(None)
    lane, terms, m_lane, term = run(0.1)
    assert term and term_tr and m_tr == m_lane, "the same episode, ended off the road, the same metrics"
    assert terms.max() == pytest.approx(0.1) and terms[0] < 0.1, "the term grows with the pose error"
    assert (tr - lane)[:-1] == pytest.approx(terms[:-1])
    assert tr[-1] - lane[-1] == pytest.approx(terms[-1] + OFF_ROAD_FACTOR * 0.1)
    assert OFF_ROAD_FACTOR * 0.1 > 0.1 / (1 - 0.99), "above what the term costs the rest of an episode"
    for bad in (0.0, -0.1, float("nan"), True, "0.1"):
        with pytest.raises(ValueError, match=r"lane_reward: bad value"):
            make_town("route00", "none", 0, lane_reward=bad)


def test_the_pose_features_by_hand():
    assert pose_features(0.0, 0.0, 0.3, 0.1).tolist() == [0.0, 0.0], "on the centre line, along it"
    assert pose_features(0.3, -0.1, 0.3, 0.1) == pytest.approx([0.5, -0.5]), "0.5 at TR's threshold, signed"
    assert pose_features(-0.15, 0.05, 0.3, 0.1) == pytest.approx([-0.25, 0.25])
    assert pose_features(4.0, -3.0, 0.3, 0.1).tolist() == [1.0, -1.0], "1 from twice the threshold on"
    grid = [pose_features(x, 0.0, 0.3, 0.1)[0] for x in np.linspace(-1.0, 1.0, 41)]
    assert np.all(np.diff(grid) >= 0), "monotone in the offset"


def test_the_pose_features_append_the_pose_at_trs_scale_and_change_nothing_else():
    """The same episode with and without: the first 80 entries, the rewards and the metrics are the same; the 2
    more are the env's pose at TR's scale, the observation's own entries 1 and 2 rescaled where unclipped."""
    from sirl.training import make_env as make_town

    def run(on):
        env = make_town("route00", "none", 0, pose_features=on, pedestrians=False, obstacles=False)
        obs, _ = env.reset(seed=0)
        u, c = env.unwrapped, env.unwrapped.config
        rows, rewards, info = [obs], [], {}
        for _ in range(400):
            obs, r, term, trunc, info = env.step(np.array([0.4, 0.6]))
            rows.append(obs)
            rewards.append(r)
            extra = pose_features(u.lateral, u.heading_error, c["deviation_threshold_m"], c["heading_threshold_rad"])
            if on:
                assert obs[80:].tolist() == extra.tolist()
            if term or trunc:
                break
        return env.observation_space, np.array(rows), rewards, info["metrics"]

    space_off, off, r_off, m_off = run(False)
    space_on, on, r_on, m_on = run(True)
    assert space_off.shape == (80,) and space_on.shape == (82,) and space_on.low[80:].tolist() == [-1.0, -1.0]
    assert m_on == m_off and r_on == r_off and np.array_equal(on[:, :80], off), "the paper's obs, rewards, metrics"
    inside = np.abs(on[:, 80]) < 1.0
    assert inside.sum() > 10 and not inside.all(), "the episode leaves the road: the feature saturates"
    assert on[inside, 80] * 0.6 == pytest.approx(on[inside, 1] * 5.0, abs=1e-5), "the offset, at TR's scale"
    assert on[np.abs(on[:, 81]) < 1.0, 81] * 0.2 == pytest.approx(on[np.abs(on[:, 81]) < 1.0, 2] * np.pi, abs=1e-5)
    for bad in (1, "true", None):
        with pytest.raises(InputError, match=r"pose_features: bad value"):
            make_town("route00", "none", 0, pose_features=bad)
    import gymnasium as gym

    with pytest.raises(ValueError, match=r"needs a flat Box observation space"):
        PoseFeaturesWrapper(gym.make("Blackjack-v1"))


def test_the_command_line_trains_with_both_and_run_json_says_so(tmp_path):
    import json

    from sirl.cli import main

    out = tmp_path / "run"
    args = ["train", "--steps", "120", "--out", str(out), "--traffic", "none", "--no-progress",
            "--sigma-psi-hazard", "0.001", "--hazard-keys", "hazard,swerve", "--training-reward", "infraction",
            "--lane-reward", "0.1", "--pose-features", "--flagged-interval-m", "1",
            "--requery-on-light-change", "--stop-line-hold", "--env-config",
            '{"time_limit_s": 4}']  # fmt: skip
    assert main(args) == 0
    spec = json.loads((out / "run.json").read_text())
    hyper, prior, shaping = spec["agent"]["hyper"], spec["prior"], spec["shaping"]
    assert hyper["sigma_psi_hazard"] == 0.001 and shaping["training_reward"] == "infraction"
    assert hyper["hazard_keys"] == ["hazard", "swerve"] and shaping["lane_reward"] == 0.1
    assert shaping["pose_features"] is True and prior["flagged_interval_m"] == 1.0
    assert prior["requery_on_light_change"] is True and prior["stop_line_hold"] is True
    assert main(["evaluate", str(out), "--episodes", "1"]) == 0, "its evaluation builds the env with them"
    from sirl.evaluation import evaluate

    row = evaluate(out)[0]  # the prior's queries of the episode, as an expert's episode reports them
    assert row["distance_queries"] >= 1 and row["standstill_queries"] >= 0 and row["light_queries"] >= 0
    assert row["stop_line_holds"] == 0, "no stop line is reached in 4 s"


def test_collision_window_by_hand():
    from sirl.experiments.probes import collision_window

    steps = [(0.1 * k, k % 2 == 0, k >= 6, k == 8, k - 5.0) for k in range(1, 11)]  # policy steps 1..10 of 0.1 s
    hit = {"time_s": 0.8, "where": "front", "ego_speed": 2.0, "blocking": True}
    got = collision_window(hit, steps, 0.1, before_s=0.4)  # the 4 steps before it: 5, 6, 7, 8
    assert got["w"] == pytest.approx(0.65) and got["hazard_share"] == 0.5 and got["swerve_share"] == 0.75
    assert got["pedestrian_share"] == 0.25
    assert (got["lateral_min"], got["lateral_max"], got["blocking"], got["where"]) == (0.0, 3.0, True, "front")
    empty = collision_window({**hit, "time_s": 0.0}, steps, 0.1, before_s=0.4)
    assert np.isnan(empty["w"]) and np.isnan(empty["lateral_max"]), "a hit at the reset has no window"


def test_red_light_windows_by_hand():
    from sirl.experiments.probes import red_light_windows

    lights = [(0, GREEN)] * 3 + [(0, AMBER)] * 3 + [(0, RED)] * 2 + [(1, GREEN)]  # crossing line 0 at step 8
    speeds, ws = [3.0, 2.0, 1.0, 0.2, 0.3, 1.0, 2.0, 3.0, 4.0], [0.9, 0.9, 0.9, 0.8, 0.6, 0.4, 0.4, 0.4, 0.5]
    fresh = [False, True, False, False, True, False, False, False, False]
    steps = [(0.1 * k, speeds[k], ws[k], fresh[k], lights[k], k == 8) for k in range(9)]
    (got,) = red_light_windows(steps)
    assert got["time_s"] == pytest.approx(0.8) and got["ego_speed"] == 4.0
    assert got["not_green_s"] == pytest.approx(0.5) and got["speed_then"] == 0.2, "amber from step 3"
    assert got["queries_since"] == 1 and got["last_query_s"] == pytest.approx(0.4)
    assert got["w_since"] == pytest.approx(np.mean([0.8, 0.6, 0.4, 0.4, 0.4]))
    never = red_light_windows([(0.1 * k, 1.0, 0.5, False, (0, RED), k == 3) for k in range(4)])[0]
    assert np.isnan(never["not_green_s"]) and np.isnan(never["last_query_s"]), "never seen green, never queried"
    assert red_light_windows([(*s[:5], False) for s in steps]) == [], "no red light, no row"


def test_penalised_split_counts_by_hand():
    from sirl.experiments import penalised_split

    nan = float("nan")
    steps = [(True, True, 0.0, nan), (True, False, 3.0, nan), (False, True, 0.2, 0.5), (False, True, 5.0, 0.3),
             (False, False, 5.0, 0.1)]  # fmt: skip
    got = penalised_split(steps, stopped_mps=0.5)
    assert {k: got[k] for k in ("steps", "flagged", "penalised", "penalised_flagged", "penalised_stopped")} == {
        "steps": 5, "flagged": 2, "penalised": 3, "penalised_flagged": 1, "penalised_stopped": 2}  # fmt: skip
    assert got["w_unflagged"] == pytest.approx(0.3)
    assert np.isnan(penalised_split([(False, True, 1.0, nan)])["w_unflagged"]), "an expert's steps have no w"
    assert penalised_split([])["steps"] == 0


def _drive_expert(env_config: dict, seed: int):
    from sirl.episode import PriorDriver, run_episode
    from sirl.training import make_env as make_town

    return run_episode(make_town(seed=seed, **env_config), PriorDriver(), seed)


def test_probes_drive_the_runs_own_evaluation_episodes(tmp_path):
    """The probes' episodes are the evaluation's: as many collisions of each kind as the run's evaluation there,
    and as many penalised steps as its TR charges."""
    from sirl.common.spec import train_spec
    from sirl.evaluation import evaluate
    from sirl.experiments import collision_context, penalised_where, red_light_context
    from sirl.experiments.stats import penalised_steps
    from sirl.training import train

    env = {"time_limit_s": 30.0, "obstacles": 3, "pedestrians": False}  # seed 10003: a car hit, on an Intel Xeon
    hyper = {"learning_starts": 40, "net_arch": [16, 16], "n_agents": 2}
    train(train_spec("sirl", "route00", 0, 120, 0.1, "light", env, hyper), tmp_path / "sirl")
    seeds = [10_002, 10_003]
    evals = evaluate(tmp_path / "sirl", None, len(seeds), seeds[0])
    for kind in ("static", "vehicle", "pedestrian"):
        rows = collision_context(tmp_path / "sirl", seeds, kind=kind, before_s=2.0)
        assert len(rows) == sum(e[f"collisions_{kind}"] for e in evals), kind
        assert rows.empty or (rows["w"].between(0, 1).all() and rows["seed"].isin(seeds).all())
        assert rows.empty or (rows["pedestrian_share"] <= rows["hazard_share"]).all(), "a subset of the hazard flag"
    reds = red_light_context(tmp_path / "sirl", seeds)
    assert len(reds) == sum(e["red_lights"] for e in evals), "as many red lights as its evaluation"
    from sirl.experiments.probes import _probe_driver

    _, args, _ = _probe_driver(tmp_path / "sirl", None, "route01")  # another route, in the run's own env config
    assert args == {"route": "route01", "traffic": "light", **env}
    other = evaluate(tmp_path / "sirl", "route01", len(seeds), seeds[0])  # its evaluation there, the same seeds
    elsewhere = sum(len(collision_context(tmp_path / "sirl", seeds, kind=k, route="route01"))
                    for k in ("static", "vehicle", "pedestrian"))  # fmt: skip
    assert elsewhere == sum(e["collisions"] for e in other), "route: the episodes of its evaluation there"
    with pytest.raises(ValueError, match=r"route: bad value 'test' without a run_dir"):
        collision_context(None, seeds, route="test")
    where = penalised_where(seeds, run_dir=tmp_path / "sirl")
    assert where["total_reward"].tolist() == pytest.approx([e["total_reward"] for e in evals])
    assert where["steps"].tolist() == [e["steps"] for e in evals]
    assert where["w_unflagged"].between(0, 1).all()
    expert = penalised_where(seeds, env_args={"route": "route00", **env})  # the sparse expert's held command
    light = {"route": "route00", "traffic": "light", **env}  # seed 10003: the expert hits a car
    expert_evals = [_drive_expert(light, k).metrics for k in seeds]
    hits = {k: collision_context(None, seeds, kind=k, before_s=2.0, env_args=light)
            for k in ("static", "vehicle", "pedestrian")}  # fmt: skip
    assert {k: len(r) for k, r in hits.items()} == {k: sum(m[f"collisions_{k}"] for m in expert_evals) for k in hits}
    assert sum(map(len, hits.values())) > 0 and all(r.empty or r["w"].isna().all() for r in hits.values())
    for table in (where, expert):
        charged = penalised_steps(table["total_reward"], table["route_completion"])
        assert table["penalised"].tolist() == pytest.approx(list(charged)), "TR charges 0.01 per penalised step"
        assert (table["penalised_flagged"] <= table[["penalised", "flagged"]].min(axis=1)).all()
        assert (table["penalised_stopped"] <= table["penalised"]).all() and (table["flagged"] <= table["steps"]).all()
    assert expert["w_unflagged"].isna().all() and (expert["flagged"] > 0).any(), "the expert's prior flags hazards"
    train(train_spec("sac", "route00", 0, 60, None, "none", env, {"net_arch": [16, 16]}), tmp_path / "sac")
    for probe in (lambda: collision_context(tmp_path / "sac", [0]), lambda: penalised_where([0], tmp_path / "sac")):
        with pytest.raises(ValueError, match=r"run_dir: bad value .*\(sac\); allowed: a run of a composite method"):
            probe()
