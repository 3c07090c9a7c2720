"""Pure dynamics (ego bicycle, IDM, light phases, driving score) against hand-derived values."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sirl.envs.dynamics import (
    AMBER,
    GREEN,
    RED,
    EgoParams,
    IDMParams,
    driving_score,
    ego_step,
    idm_accel,
    light_states,
)

P = EgoParams()
DT = 0.1


def state(v, h=0.0):
    return np.array([0.0, 0.0, h, v])


# -- ego_step -------------------------------------------------------------------------------
def test_brake_below_threshold_hand_values():
    out = ego_step(state(10.0), 0.0, 0.004, DT, P, 0.9, 6.5)
    # v: 10 - 6.5 * 0.1 = 9.35; x advances by the mean speed (10 + 9.35) / 2 * 0.1
    np.testing.assert_allclose(out, [0.9675, 0.0, 0.0, 9.35], atol=1e-12)


def test_throttle_at_threshold_does_not_brake():
    out = ego_step(state(10.0), 0.0, 0.005, DT, P, 0.9, 6.5)
    drag = P.max_accel / P.max_speed  # 0.2 1/s
    assert out[3] == pytest.approx(10.0 + (3.0 * 0.005 - drag * 10.0) * DT)
    assert out[3] > 9.35


def test_brake_never_below_zero():
    out = ego_step(state(0.3), 0.0, 0.0, DT, P, 0.9, 6.5)
    assert out[3] == 0.0
    assert out[0] == pytest.approx(0.5 * 0.3 * DT)  # mean of 0.3 and 0


@given(st.floats(0.0, 30.0), st.floats(0.0, 0.0049), st.floats(-1, 1), st.floats(1.0, 10.0))
def test_brake_property(v, throttle, steer, decel):
    out = ego_step(state(v), steer, throttle, DT, P, 0.9, decel)
    assert out[3] == pytest.approx(max(0.0, v - decel * DT))
    assert out[3] >= 0.0


def test_full_throttle_from_rest_one_step():
    out = ego_step(state(0.0), 0.0, 1.0, DT, P, 0.9, 6.5)
    assert out[3] == pytest.approx(P.max_accel * DT)  # 0.3 m/s


@pytest.mark.parametrize("t", [0.2, 0.6, 1.0])
def test_throttle_settles_at_fraction_of_max_speed(t):
    s = state(0.0)
    for _ in range(1000):  # 100 s, 20 time constants of max_speed / max_accel = 5 s
        s = ego_step(s, 0.0, t, DT, P, 0.9, 6.5)
    assert s[3] == pytest.approx(t * P.max_speed, abs=1e-3)


@given(st.floats(-np.pi, np.pi - 1e-9), st.floats(0.0, 15.0), st.floats(0.01, 1.0))
def test_straight_motion_without_steer(h, v, throttle):
    out = ego_step(state(v, h), 0.0, throttle, DT, P, 0.9, 6.5)
    assert out[2] == pytest.approx(h, abs=1e-12)
    d = 0.5 * (v + out[3]) * DT
    assert out[0] == pytest.approx(d * np.cos(h), abs=1e-12)
    assert out[1] == pytest.approx(d * np.sin(h), abs=1e-12)


def yaw_rate(v, steer, friction):
    out = ego_step(state(v), steer, v / P.max_speed, DT, P, friction, 6.5)  # throttle holding v
    return out[2] / DT


def expected_yaw(v, delta):
    beta = np.arctan(0.5 * np.tan(delta))
    return v * np.sin(beta) / (P.wheelbase / 2)


def test_grip_cap_hand_values():
    v = 14.0
    for mu in (0.9, 0.5):
        cap = np.arctan(mu * 9.81 * P.wheelbase / v**2)
        assert cap < P.max_steer
        assert yaw_rate(v, 1.0, mu) == pytest.approx(expected_yaw(v, cap), rel=1e-9)
    # more grip: a tighter turn at speed
    assert yaw_rate(v, 1.0, 0.9) > 1.5 * yaw_rate(v, 1.0, 0.5)
    # to the left too, symmetrically
    assert yaw_rate(v, -1.0, 0.9) == pytest.approx(-yaw_rate(v, 1.0, 0.9))


def test_no_grip_cap_at_low_speed():
    v = 2.0  # cap = atan(0.5 * 9.81 * 2.8 / 4) = 1.29 rad > max_steer
    assert yaw_rate(v, 1.0, 0.9) == pytest.approx(yaw_rate(v, 1.0, 0.5))
    assert yaw_rate(v, 1.0, 0.5) == pytest.approx(expected_yaw(v, P.max_steer), rel=1e-9)


def test_positive_steer_turns_right_on_screen():
    # heading 0 (+x): turning right means heading increases towards +y
    out = ego_step(state(5.0), 0.5, 0.4, DT, P, 0.9, 6.5)
    assert out[2] > 0 and out[1] > 0


def test_heading_stays_wrapped():
    out = ego_step(state(5.0, np.pi - 1e-3), 1.0, 0.4, DT, P, 0.9, 6.5)
    assert -np.pi <= out[2] < np.pi
    assert out[2] < 0  # wrapped past +pi


# -- IDM ----------------------------------------------------------------------------------
IDM = IDMParams()


def test_idm_free_road_from_rest_is_max_accel():
    assert idm_accel(np.array(0.0), np.array(10.0), np.array(np.inf), np.array(0.0), IDM) == pytest.approx(2.0)


def test_idm_at_desired_speed_free_road_is_zero():
    assert idm_accel(np.array(10.0), np.array(10.0), np.array(np.inf), np.array(0.0), IDM) == pytest.approx(0.0)


def test_idm_hand_value():
    # s* = 2.5 + 5 * 1.2 = 8.5; free = 1 - 0.5^4 = 0.9375; interaction = (8.5 / 50)^2 = 0.0289
    a = idm_accel(np.array(5.0), np.array(10.0), np.array(50.0), np.array(0.0), IDM)
    assert a == pytest.approx(2.0 * (0.9375 - 0.0289))


def test_idm_small_gap_brakes_and_is_clipped():
    a = idm_accel(np.array([5.0, 10.0, 1.0]), np.full(3, 10.0), np.array([5.0, 3.0, 2.0]), np.zeros(3), IDM)
    assert np.all(a < 0)
    assert a[1] == pytest.approx(-IDM.max_decel)  # (14.5 / 3)^2 * 2 is far beyond 8 m/s^2
    assert np.all(a >= -IDM.max_decel)


def test_idm_closing_in_brakes_harder():
    v, v0, gap = np.array(8.0), np.array(10.0), np.array(30.0)
    assert idm_accel(v, v0, gap, np.array(4.0), IDM) < idm_accel(v, v0, gap, np.array(0.0), IDM)


# -- lights -----------------------------------------------------------------------------------
G_, A_, R_ = 10.0, 3.0, 2.0  # period 15 s per arm, 45 s per 3-arm cycle


@pytest.mark.parametrize(
    ("t", "expected"),
    [
        (0.0, [GREEN, RED, RED]),
        (9.9, [GREEN, RED, RED]),
        (10.0, [AMBER, RED, RED]),
        (12.9, [AMBER, RED, RED]),
        (13.5, [RED, RED, RED]),  # all-red interval
        (15.0, [RED, GREEN, RED]),
        (25.5, [RED, AMBER, RED]),
        (29.0, [RED, RED, RED]),
        (30.0, [RED, RED, GREEN]),
        (45.0, [GREEN, RED, RED]),  # the cycle repeats
    ],
)
def test_light_phases(t, expected):
    s = light_states(t, np.zeros(1), np.array([3]), G_, A_, R_)
    np.testing.assert_array_equal(s, [expected])


def test_light_offsets_and_missing_arms():
    s = light_states(0.0, np.array([0.0, 15.0, 16.0]), np.array([3, 3, 2]), G_, A_, R_)
    np.testing.assert_array_equal(s, [[GREEN, RED, RED], [RED, GREEN, RED], [RED, GREEN, RED]])
    # a 2-arm junction's missing third arm stays red through its whole cycle
    for t in np.arange(0.0, 30.0, 0.5):
        assert light_states(t, np.zeros(2), np.array([3, 2]), G_, A_, R_)[1, 2] == RED


@given(st.floats(0.0, 1e4), st.lists(st.floats(0.0, 100.0), min_size=1, max_size=5))
def test_at_most_one_arm_not_red(t, offsets):
    n = np.array([3, 2, 3, 3, 2][: len(offsets)])
    s = light_states(t, np.array(offsets), n, G_, A_, R_)
    assert np.all((s != RED).sum(axis=1) <= 1)
    assert np.all(np.isin(s, [GREEN, AMBER, RED]))


def test_amber_follows_green_for_each_arm():
    times = np.arange(0.0, 45.0, 0.1)
    seq = np.array([light_states(t, np.zeros(1), np.array([3]), G_, A_, R_)[0] for t in times])
    for arm in range(3):
        changes = [(a, b) for a, b in zip(seq[:-1, arm], seq[1:, arm], strict=True) if a != b]
        assert (GREEN, AMBER) in changes
        assert all(b != AMBER or a == GREEN for a, b in changes)  # amber only after green
        assert all(b != GREEN or a == RED for a, b in changes)  # green only after red
        assert np.sum(seq[:, arm] == GREEN) == pytest.approx(100, abs=1)  # 10 s of 45 s


# -- driving score ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("args", "expected"),
    [
        ((100.0, 0, 0, 0, 0), 100.0),
        ((100.0, 1, 0, 0, 1), 100 * 0.5 * 0.7),
        ((80.0, 0, 1, 1, 0), 80 * 0.6 * 0.65),
        ((100.0, 2, 0, 0, 0), 25.0),
        ((50.0, 0, 0, 0, 2), 50 * 0.49),
        ((0.0, 3, 3, 3, 3), 0.0),
    ],
)
def test_driving_score(args, expected):
    assert driving_score(*args) == pytest.approx(expected)
