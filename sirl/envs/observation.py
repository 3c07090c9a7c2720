"""The route-relative state vector of ``sirl/Town-v0``.

Every entry is clipped to [-1, 1]. Positions of other agents are in the ego's
frame (x forward, y to the right), noisy and limited to the weather's sensing
range; pedestrians hidden behind parked cars or NPC cars (no line of sight from
the ego) are not observed. Missing slots are all zero with ``present = 0``.

:func:`build_observation` builds the vector from a :class:`~sirl.envs.town_env.TownEnv`'s state (its
``_observe``); :func:`pedestrian_visible` says which pedestrians the ego can see.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from sirl.envs.dynamics import GREEN, RED
from sirl.envs.geometry import segment_hits_rectangle, to_local, wrap_to_pi
from sirl.envs.traffic import NPC_LENGTH, NPC_WIDTH, Pedestrians

if TYPE_CHECKING:
    from sirl.envs.town_env import TownEnv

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


def build_observation(env: TownEnv) -> np.ndarray:
    """The observation vector of ``env`` in its current state (draws the position noise from ``env.np_random``)."""
    _, _, h, v = env.ego
    r, rng, w = env.route, env.np_random, env.weather
    L = max(r.length, 1e-6)
    head = [
        v / SPEED_SCALE,
        env.lateral / 5.0,
        env.heading_error / np.pi,
        *env.last_action,
        env.progress / L,
    ]
    ahead, _ = r.polyline.at(env.route_s + np.asarray(ROUTE_LOOKAHEAD_M))
    geo = to_ego_frame(ahead, env.ego[:2], h) / POS_SCALE
    # next light on the route
    light = [0.0, 0.0, 0.0, 0.0, 1.0]
    for s_stop, j, arm in r.stop_lines[env._next_stop :]:
        d = s_stop - env.route_s
        if 0 <= d <= LIGHT_RANGE:
            state = env.lights[env.town.junction_id[j], arm]
            light = [1.0, float(state == GREEN), float(state == 1), float(state == RED), d / LIGHT_RANGE]
        break
    noise = w.position_noise
    # vehicles
    t = env.traffic
    rel = to_ego_frame(t.xy, env.ego[:2], h) if t.n else np.zeros((0, 2))
    rel = rel + rng.normal(0.0, noise, rel.shape)
    vis = np.einsum("ij,ij->i", rel, rel) <= w.sensing_range**2
    vel = np.stack([t.v * np.cos(t.heading), t.v * np.sin(t.heading)], 1) if t.n else np.zeros((0, 2))
    rel_v = vel_to_ego_frame(vel, h) - np.array([v, 0.0])
    veh = agent_block(
        rel, rel_v, wrap_to_pi(t.heading - h), nearest_slots(rel, vis, N_VEHICLES), N_VEHICLES, True, True
    )
    # pedestrians, behind occluders or not
    p = env.peds
    live = p.state != Pedestrians.HIT
    rel_p = to_ego_frame(p.pos, env.ego[:2], h) + rng.normal(0.0, noise, (len(p), 2))
    vis_p = live & (np.einsum("ij,ij->i", rel_p, rel_p) <= w.sensing_range**2)
    if vis_p.any():
        occ = occluders(env)
        idx = np.flatnonzero(vis_p)
        vis_p[idx] = line_of_sight(env.ego[:2], p.pos[idx], occ)
    rel_pv = vel_to_ego_frame(p.velocity, h) - np.array([v, 0.0])
    ped = agent_block(rel_p, rel_pv, None, nearest_slots(rel_p, vis_p, N_PEDESTRIANS), N_PEDESTRIANS, True, False)
    # static obstacles
    o = env.obstacles
    rel_o = to_ego_frame(np.stack([o.x, o.y], 1), env.ego[:2], h) if len(o) else np.zeros((0, 2))
    rel_o = rel_o + rng.normal(0.0, noise, rel_o.shape)
    vis_o = np.einsum("ij,ij->i", rel_o, rel_o) <= w.sensing_range**2
    obs_ = agent_block(
        rel_o, None, wrap_to_pi(o.heading - h), nearest_slots(rel_o, vis_o, N_OBSTACLES), N_OBSTACLES, False, True
    )
    vec = np.concatenate([head, geo.ravel(), light, veh, ped, obs_])
    return np.clip(vec, -1.0, 1.0).astype(np.float32)


def occluders(env: TownEnv) -> tuple:
    """Rectangles ``(x, y, heading, length, width)`` that can hide a pedestrian: obstacles and NPC cars in range."""
    o, t = env.obstacles, env.traffic
    near = np.linalg.norm(t.xy - env.ego[:2], axis=1) < env.weather.sensing_range if t.n else np.zeros(0, bool)
    return (
        np.concatenate([o.x, t.xy[near, 0]]), np.concatenate([o.y, t.xy[near, 1]]),
        np.concatenate([o.heading, t.heading[near]]),
        np.concatenate([np.full(len(o), o.length), np.full(int(near.sum()), NPC_LENGTH)]),
        np.concatenate([np.full(len(o), o.width), np.full(int(near.sum()), NPC_WIDTH)]),
    )  # fmt: skip


def pedestrian_visible(env: TownEnv) -> np.ndarray:
    """Which pedestrians the ego can see now (range and line of sight; no noise)."""
    p = env.peds
    d = np.linalg.norm(p.pos - env.ego[:2], axis=1)
    vis = (p.state != Pedestrians.HIT) & (d <= env.weather.sensing_range)
    if vis.any():
        idx = np.flatnonzero(vis)
        vis[idx] = line_of_sight(env.ego[:2], p.pos[idx], occluders(env))
    return vis
