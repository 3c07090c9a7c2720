"""The route-relative state vector of ``sirl/Town-v0``.

Every entry is clipped to [-1, 1]. Positions of other agents are in the ego's
frame (x forward, y to the right), noisy and limited to the weather's sensing
range; pedestrians hidden behind parked cars or NPC cars (no line of sight from
the ego) are not observed. Missing slots are all zero with ``present = 0``.
"""

from __future__ import annotations

import numpy as np

from sirl.envs.geometry import segment_hits_rectangle, to_local

ROUTE_LOOKAHEAD_M = (3.0, 6.0, 10.0, 15.0, 20.0, 30.0, 40.0, 50.0)
N_VEHICLES, N_PEDESTRIANS, N_OBSTACLES = 4, 3, 2
POS_SCALE = 50.0  # [m]
SPEED_SCALE = 15.0  # [m/s]
LIGHT_RANGE = 60.0  # [m]

#: (name, unit, how it is normalised) for every entry of the observation, in order.
FEATURES: list[tuple[str, str, str]] = [
    ("speed", "m/s", "/ 15"),
    ("lateral_offset", "m", "/ 5, right of the route's centre line positive"),
    ("heading_error", "rad", "/ pi, ego heading minus route heading"),
    ("last_steer", "-", "as given, [-1, 1]"),
    ("last_throttle", "-", "as given, [0, 1]"),
    ("route_completion", "-", "fraction of the route done, [0, 1]"),
]
for _d in ROUTE_LOOKAHEAD_M:
    FEATURES += [(f"route_{_d:g}m_x", "m", "/ 50, ego frame"), (f"route_{_d:g}m_y", "m", "/ 50, ego frame")]
FEATURES += [
    ("light_present", "-", "1 if a stop line of the route is within 60 m"),
    ("light_green", "-", "one-hot state of that light"),
    ("light_amber", "-", "one-hot"),
    ("light_red", "-", "one-hot"),
    ("light_distance", "m", "/ 60 to that stop line (1 if none)"),
]
for _k in range(N_VEHICLES):
    FEATURES += [
        (f"vehicle{_k}_{n}", u, s)
        for n, u, s in (
            ("present", "-", "1 if observed"),
            ("x", "m", "/ 50, ego frame"),
            ("y", "m", "/ 50, ego frame"),
            ("vx", "m/s", "/ 15, velocity relative to the ego, ego frame"),
            ("vy", "m/s", "/ 15, relative, ego frame"),
            ("sin_heading", "-", "relative heading"),
            ("cos_heading", "-", "relative heading"),
        )
    ]
for _k in range(N_PEDESTRIANS):
    FEATURES += [
        (f"pedestrian{_k}_{n}", u, s)
        for n, u, s in (
            ("present", "-", "1 if observed"),
            ("x", "m", "/ 50, ego frame"),
            ("y", "m", "/ 50, ego frame"),
            ("vx", "m/s", "/ 15, velocity relative to the ego, ego frame"),
            ("vy", "m/s", "/ 15, relative, ego frame"),
        )
    ]
for _k in range(N_OBSTACLES):
    FEATURES += [
        (f"obstacle{_k}_{n}", u, s)
        for n, u, s in (
            ("present", "-", "1 if observed"),
            ("x", "m", "/ 50, ego frame"),
            ("y", "m", "/ 50, ego frame"),
            ("sin_heading", "-", "relative heading"),
            ("cos_heading", "-", "relative heading"),
        )
    ]
OBS_SIZE = len(FEATURES)


def nearest_slots(rel_xy: np.ndarray, visible: np.ndarray, k: int) -> np.ndarray:
    """Indices of the ``k`` nearest visible agents (fewer if fewer are visible)."""
    idx = np.flatnonzero(visible)
    if len(idx) > k:
        d = np.einsum("ij,ij->i", rel_xy[idx], rel_xy[idx])
        idx = idx[np.argsort(d, kind="stable")[:k]]
    elif len(idx) > 1:
        d = np.einsum("ij,ij->i", rel_xy[idx], rel_xy[idx])
        idx = idx[np.argsort(d, kind="stable")]
    return idx


def line_of_sight(eye: np.ndarray, targets: np.ndarray, occluders: tuple) -> np.ndarray:
    """Whether each target point is visible from ``eye`` past the occluding rectangles."""
    if not len(targets):
        return np.zeros(0, dtype=bool)
    x, y, h, ln, wd = (np.asarray(a, dtype=float) for a in occluders)
    if not len(x):
        return np.ones(len(targets), dtype=bool)
    # shrink occluders a little so that a target touching one stays visible
    p0 = np.broadcast_to(eye, targets.shape)[:, None, :]
    p1 = targets[:, None, :]
    blocked = segment_hits_rectangle(p0, p1, (x[None], y[None], h[None], ln[None] * 0.9, wd[None] * 0.9))
    return ~blocked.any(axis=1)


def agent_block(rel_xy, rel_v, rel_h, idx, k, with_velocity, with_heading) -> np.ndarray:
    """Features of up to ``k`` agents, zero-padded."""
    width = 3 + 2 * with_velocity + 2 * with_heading
    out = np.zeros((k, width))
    n = len(idx)
    if n:
        out[:n, 0] = 1.0
        out[:n, 1:3] = rel_xy[idx] / POS_SCALE
        c = 3
        if with_velocity:
            out[:n, c : c + 2] = rel_v[idx] / SPEED_SCALE
            c += 2
        if with_heading:
            out[:n, c] = np.sin(rel_h[idx])
            out[:n, c + 1] = np.cos(rel_h[idx])
    return out.ravel()


def to_ego_frame(xy: np.ndarray, ego_xy: np.ndarray, ego_h: float) -> np.ndarray:
    lon, lat = to_local(xy[:, 0] - ego_xy[0], xy[:, 1] - ego_xy[1], ego_h)
    return np.stack([lon, lat], axis=1)


def vel_to_ego_frame(v: np.ndarray, ego_h: float) -> np.ndarray:
    lon, lat = to_local(v[:, 0], v[:, 1], ego_h)
    return np.stack([lon, lat], axis=1)
