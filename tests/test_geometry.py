"""Pure geometry helpers against hand-derived values and properties."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sirl.envs.geometry import (
    Polyline,
    rectangle_corners,
    rectangles_overlap,
    segment_hits_rectangle,
    to_local,
    wrap_to_pi,
)

finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


# -- wrap_to_pi ---------------------------------------------------------------------------
@given(finite)
def test_wrap_to_pi_range_and_same_angle(a):
    w = float(wrap_to_pi(a))
    assert -np.pi <= w < np.pi
    assert np.cos(w) == pytest.approx(np.cos(a), abs=1e-9)
    assert np.sin(w) == pytest.approx(np.sin(a), abs=1e-9)


def test_wrap_to_pi_half_open_just_below_minus_pi():
    # (a + pi) % (2 pi) rounds up to exactly 2 pi for a one ulp below -pi; the result must stay < pi
    a = np.nextafter(-np.pi, -10.0)
    assert float(wrap_to_pi(a)) < np.pi


def test_wrap_to_pi_values():
    np.testing.assert_allclose(
        wrap_to_pi(np.array([0.0, np.pi, -np.pi, 1.5 * np.pi, -1.5 * np.pi, 4 * np.pi + 0.1])),
        [0.0, -np.pi, -np.pi, -0.5 * np.pi, 0.5 * np.pi, 0.1],
        atol=1e-12,
    )


# -- to_local -----------------------------------------------------------------------------
def test_to_local_heading_zero_right_is_plus_y():
    lon, lat = to_local(np.array(2.0), np.array(1.0), 0.0)
    assert (float(lon), float(lat)) == pytest.approx((2.0, 1.0))


def test_to_local_heading_plus_y():
    # travelling along +y (down on screen): the driver's right is -x
    lon, lat = to_local(np.array([0.0, -1.0, 1.0]), np.array([3.0, 0.0, 0.0]), np.pi / 2)
    np.testing.assert_allclose(lon, [3.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(lat, [0.0, 1.0, -1.0], atol=1e-12)


def test_to_local_heading_pi():
    lon, lat = to_local(np.array(1.0), np.array(1.0), np.pi)
    assert (float(lon), float(lat)) == pytest.approx((-1.0, -1.0))


@given(finite, finite, st.floats(-10, 10))
def test_to_local_is_a_rotation(dx, dy, h):
    lon, lat = to_local(np.array(dx), np.array(dy), h)
    assert np.hypot(lon, lat) == pytest.approx(np.hypot(dx, dy), rel=1e-9, abs=1e-9)
    # rotating back by the heading recovers the world offset
    c, s = np.cos(h), np.sin(h)
    assert lon * c - lat * s == pytest.approx(dx, abs=1e-7)
    assert lon * s + lat * c == pytest.approx(dy, abs=1e-7)


# -- rectangles ---------------------------------------------------------------------------
def test_rectangle_corners_axis_aligned():
    c = rectangle_corners(1.0, 2.0, 0.0, 4.0, 2.0)
    assert c.shape == (4, 2)
    assert sorted(map(tuple, np.round(c, 9))) == [(-1.0, 1.0), (-1.0, 3.0), (3.0, 1.0), (3.0, 3.0)]


def sq(x, y, h=0.0, length=2.0, width=2.0):
    return rectangle_corners(x, y, h, length, width)


@pytest.mark.parametrize(
    ("b", "expected"),
    [
        (sq(1.0, 0.5), True),  # overlapping
        (sq(2.0, 0.0), True),  # touching edges counts as overlap
        (sq(2.0, 2.0), True),  # touching corners
        (sq(2.01, 0.0), False),  # separated along x
        (sq(0.0, -2.01), False),  # separated along y
        (sq(1.0 + np.sqrt(2) - 0.01, 0.0, np.pi / 4), True),  # diamond's tip just inside
        (sq(1.0 + np.sqrt(2) + 0.01, 0.0, np.pi / 4), False),  # diamond's tip just outside
        # bounding boxes overlap but the diamond's edge x + y = 3.8 - sqrt(2) passes beyond corner (1, 1)
        (sq(1.9, 1.9, np.pi / 4), False),
        (sq(1.6, 1.6, np.pi / 4), True),
    ],
)
def test_rectangles_overlap_cases(b, expected):
    a = sq(0.0, 0.0)
    assert bool(rectangles_overlap(a, b)) is expected
    assert bool(rectangles_overlap(b, a)) is expected


def test_rectangles_overlap_broadcasts():
    a = sq(0.0, 0.0)
    bs = rectangle_corners(np.array([1.0, 3.0, 0.0]), np.array([0.0, 0.0, -1.5]), 0.0, 2.0, 2.0)
    np.testing.assert_array_equal(rectangles_overlap(a[None], bs), [True, False, True])


@given(st.floats(-5, 5), st.floats(-5, 5), st.floats(-4, 4))
def test_rectangles_overlap_symmetric_and_self(x, y, h):
    a, b = sq(0.0, 0.0, 0.3, 4.0, 2.0), sq(x, y, h, 4.0, 2.0)
    assert bool(rectangles_overlap(a, b)) == bool(rectangles_overlap(b, a))
    assert bool(rectangles_overlap(b, b))
    if np.hypot(x, y) > 2 * np.hypot(2.0, 1.0) + 1e-9:  # farther than the circumcircles allow
        assert not rectangles_overlap(a, b)
    if np.hypot(x, y) < 1.0 - 1e-9:  # a centre inside the other's incircle
        assert rectangles_overlap(a, b)


# -- segment_hits_rectangle ----------------------------------------------------------------
RECT = (np.array(0.0), np.array(0.0), np.array(0.0), np.array(4.0), np.array(2.0))  # 4 m along x, 2 m along y


@pytest.mark.parametrize(
    ("p0", "p1", "expected"),
    [
        ((-5, 0), (5, 0), True),  # straight through
        ((-5, 1.5), (5, 1.5), False),  # passes beside (half width 1)
        ((-5, 0), (-2.5, 0), False),  # stops short (half length 2)
        ((-5, 0), (-2, 0), True),  # ends on the edge
        ((-0.5, 0.2), (0.5, -0.2), True),  # entirely inside
        ((0.3, 0.3), (0.3, 0.3), True),  # a point inside
        ((3, 3), (3, 3), False),  # a point outside
        ((0, -5), (0, 5), True),  # vertical through (no x motion)
        ((3, -5), (3, 5), False),  # vertical beside
        ((-4, -3), (4, 3), True),  # diagonal through the centre
        ((-4, 2), (0, 6), False),  # diagonal above
    ],
)
def test_segment_hits_rectangle_cases(p0, p1, expected):
    assert bool(segment_hits_rectangle(np.array(p0, float), np.array(p1, float), RECT)) is expected


def test_segment_hits_rotated_rectangle():
    rect = (np.array(10.0), np.array(0.0), np.array(np.pi / 2), np.array(4.0), np.array(2.0))  # long along y
    hits = segment_hits_rectangle(
        np.array([[5.0, 1.5], [5.0, 2.5], [10.0, -5.0]]), np.array([[15.0, 1.5], [15.0, 2.5], [10.0, 5.0]]), rect
    )
    np.testing.assert_array_equal(hits, [True, False, True])


# -- Polyline -------------------------------------------------------------------------------
def straight():
    x = np.arange(0.0, 10.01, 0.5)
    return Polyline(np.stack([x, np.zeros_like(x)], 1), np.zeros_like(x))


def l_shape():
    """(0,0) -> (10,0) then (10,0) -> (10,10): heading 0 then pi/2, a right turn on screen."""
    a = np.arange(0.0, 10.01, 0.5)
    pts = np.concatenate([np.stack([a, 0 * a], 1), np.stack([10 + 0 * a[1:], a[1:]], 1)])
    hdg = np.concatenate([np.zeros(len(a)), np.full(len(a) - 1, np.pi / 2)])
    return Polyline(pts, hdg)


def test_polyline_arc_length_and_at():
    p = l_shape()
    assert p.length == pytest.approx(20.0)
    xy, h = p.at(np.array([0.0, 4.0, 14.0, 25.0, -3.0]))
    np.testing.assert_allclose(xy, [[0, 0], [4, 0], [10, 4], [10, 10], [0, 0]], atol=1e-12)
    np.testing.assert_allclose(h[[0, 1, 2]], [0.0, 0.0, np.pi / 2], atol=1e-12)


@pytest.mark.parametrize(
    ("point", "s", "lat"),
    [((3.2, 0.7), 3.2, 0.7), ((3.2, -0.7), 3.2, -0.7), ((7.0, 0.0), 7.0, 0.0), ((0.25, 2.0), 0.25, 2.0)],
)
def test_polyline_project_straight(point, s, lat):
    got_s, got_lat, h, _ = straight().project(np.array(point, float))
    assert got_s == pytest.approx(s, abs=1e-9)
    assert got_lat == pytest.approx(lat, abs=1e-9)
    assert h == pytest.approx(0.0)


@pytest.mark.parametrize(
    ("point", "s", "lat", "heading"),
    [
        ((4.0, -1.0), 4.0, -1.0, 0.0),  # first leg, left of travel (y up)
        ((4.0, 1.0), 4.0, 1.0, 0.0),  # first leg, right
        ((9.0, 4.0), 14.0, 1.0, np.pi / 2),  # second leg heading +y: right is -x
        ((10.5, 4.0), 14.0, -0.5, np.pi / 2),  # second leg, left (+x)
        ((10.0, 7.25), 17.25, 0.0, np.pi / 2),
    ],
)
def test_polyline_project_l_shape(point, s, lat, heading):
    got_s, got_lat, h, _ = l_shape().project(np.array(point, float))
    assert got_s == pytest.approx(s, abs=1e-9)
    assert got_lat == pytest.approx(lat, abs=1e-9)
    assert h == pytest.approx(heading, abs=1e-9)


@given(st.floats(0.0, 20.0), st.floats(-0.4, 0.4))
def test_polyline_project_inverts_at(s, lat):
    p = l_shape()
    (xy,), (h,) = p.at(np.array([s]))
    point = xy + lat * np.array([-np.sin(h), np.cos(h)])
    got_s, got_lat, _, _ = p.project(point)
    if abs(s - 10.0) > 0.5:  # away from the corner the offset point projects back exactly
        assert got_s == pytest.approx(s, abs=1e-6)
        assert got_lat == pytest.approx(lat, abs=1e-6)
