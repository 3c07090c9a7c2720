"""The dense expert: a privileged route follower (the paper's CARLA autopilot).

:class:`DenseExpert` drives by pure pursuit on the route's centre line (shifted left to pass a blocking
obstacle), with a speed profile that slows for turns, IDM car following, stopping at the stop line on red and
amber, yielding to pedestrians in or entering its path (it knows about those hidden behind parked cars),
waiting behind or going around a blocking obstacle when the oncoming lane is clear (squeezing past slowly
when a tighter pass keeps clear of the oncoming cars), and braking for cars whose footprint is about to cross
its path. It plans from a :class:`~sirl.experts.perception.Perception`, which can be made noisy.
"""

from __future__ import annotations

from numbers import Real

import gymnasium as gym
import numpy as np

from sirl.envs.dynamics import AMBER, BRAKE_THRESHOLD, RED
from sirl.envs.geometry import to_local, wrap_to_pi
from sirl.envs.traffic import NPC_LENGTH, NPC_WIDTH, Pedestrians
from sirl.experts.perception import ExpertParams, Perception

STOP_GAP = 0.3  # [m] a gap to where the expert stops below this brakes at once (throttle 0)
STANDING_SPEED = 0.5  # [m/s] below this a car before a stop line has not committed to cross it


def gap_to_stop_line(s_stop, s, length: float, stop_margin: float):
    """The gap [m] from the ego's front to where it stops for the stop line at route position ``s_stop``,
    ``stop_margin`` before the line, with the ego's centre at ``s`` (a number or an array) and its ``length``."""
    return s_stop - s - length / 2 - stop_margin


class DenseExpert:
    """Privileged autopilot for :class:`~sirl.envs.town_env.TownEnv` (wrapped or not).

    ``act()`` returns the env's action ``[steer, throttle]`` for the env's current state.

    ``hold_m`` is how far [m] a command may be held before the next plan (0: replanned every step; a
    :class:`SparseExpert` sets its query interval). A stop line that says stop is then approached as if it
    were ``hold_m`` nearer, so that the car can still stop after holding the command that far: an approach
    planned for a replanning driver would otherwise be held across the line.
    """

    def __init__(self, env: gym.Env, params: ExpertParams | None = None, hold_m: float = 0.0) -> None:
        if not (isinstance(hold_m, Real) and not isinstance(hold_m, bool) and np.isfinite(hold_m) and hold_m >= 0):
            raise ValueError(f"hold_m: bad value {hold_m!r}; allowed: a number of metres >= 0")
        self.env = env
        self.params = params or ExpertParams()
        self.hold_m = float(hold_m)
        self.reason = ""  # what limited the speed at the last plan (for debugging and tests)
        self.reasons = np.array([], dtype=object)  # the same for each sample of the last plan
        self.slowdown = np.array([])  # how far [m/s^2] the reason held the acceleration below the road's own
        self.swerve = np.array([], dtype=bool)  # per sample of the last plan: steering around an obstacle

    def act(self) -> np.ndarray:
        return self.plan(Perception.from_env(self.env))

    # -- planning -----------------------------------------------------------------------
    def plan(self, z: Perception) -> np.ndarray:
        """The action ``[steer, throttle]`` for perception ``z``; sets :attr:`reason`."""
        return self.plan_batch([z])[0]

    def plan_batch(self, zs: list[Perception] | Perception) -> np.ndarray:
        """Actions ``(k, 2)`` for ``k`` perceptions of the same scene (e.g. Monte Carlo samples), vectorised.

        ``zs``: a list of perceptions, or one batched perception (:meth:`Perception.noisy` with ``k``).
        Every sample is planned independently; :attr:`reasons` tells what limited the speed of each
        (:attr:`reason`: of the first), :attr:`slowdown` by how much (the free road's acceleration less the
        planned one, m/s^2).
        """
        u, p = self.env.unwrapped, self.params
        ego, poly = u.ego_params, u.route.polyline
        z0 = Perception.stack(zs) if isinstance(zs, list) else zs  # shared fields, and the sampled ones (k, ...)
        if np.ndim(z0.speed) == 0:  # one unbatched perception
            z0 = Perception.stack([z0])
        ego_xy, ego_h, v = z0.ego_xy, z0.ego_heading, z0.speed
        k = len(v)
        s0, d0 = poly.project_many(ego_xy, z0.route_s - 10.0, z0.route_s + 10.0)
        # agents near any sample's ego; each sample then only sees those near its own ego
        r2 = (p.horizon + 10.0) ** 2
        npc_near = ((z0.npc_xy - ego_xy[:, None]) ** 2).sum(-1) < r2  # (k, n)
        live = (z0.ped_state == Pedestrians.WALKING) | (z0.ped_state == Pedestrians.WAITING)
        ped_near = live[None] & (((z0.ped_xy - ego_xy[:, None]) ** 2).sum(-1) < r2)
        npc, ped = np.flatnonzero(npc_near.any(0)), np.flatnonzero(ped_near.any(0))
        obs = np.flatnonzero(z0.obstacle_blocking)
        n1, n2 = len(npc), len(npc) + len(ped)
        sc = {
            "k": k, "s0": s0, "d0": d0, "v": v, "npc": npc, "ped": ped,
            "npc_xy": z0.npc_xy[:, npc].reshape(k, n1, 2), "npc_heading": z0.npc_heading[:, npc],
            "npc_speed": z0.npc_speed[:, npc], "npc_lane_s": z0.npc_s[:, npc],
            "ped_xy": z0.ped_xy[:, ped].reshape(k, len(ped), 2),
            "obs_xy": z0.obstacle_xy[:, obs].reshape(k, len(obs), 2),
        }  # fmt: skip
        pts = np.concatenate([sc["npc_xy"], sc["ped_xy"], sc["obs_xy"]], axis=1)
        s_lo, s_hi = float(s0.min()) - 15.0, float(s0.max()) + p.horizon + 25.0
        S, D = poly.project_many(pts.reshape(-1, 2), s_lo, s_hi, max_distance=12.0)  # NaN: not near our path
        S, D = S.reshape(k, -1), D.reshape(k, -1)
        seen = np.concatenate([npc_near[:, npc], ped_near[:, ped], np.ones((k, len(obs)), bool)], axis=1)
        seen &= (S >= s0[:, None] - 15.0) & (S <= s0[:, None] + p.horizon + 25.0)  # each sample's own window
        S, D = np.where(seen, S, np.nan), np.where(seen, D, np.nan)
        look = np.maximum(p.lookahead_min, p.lookahead_time * v)
        s_ego = s0[:, None] + np.maximum(v, 3.0)[:, None] * _CROSSING_TS[None, :]
        nd, nt = len(_CURVE_DS), len(_CROSSING_TS)
        queries = np.concatenate([(s0 + look)[:, None], s0[:, None] + _CURVE_DS, s_ego, np.nan_to_num(S)], axis=1)
        at_xy, at_h = poly.at(queries)
        k0 = 1 + nd + nt
        H = at_h[:, k0:]
        sc.update(
            npc_s=S[:, :n1], npc_d=D[:, :n1], npc_h=H[:, :n1], ped_s=S[:, n1:n2], ped_d=D[:, n1:n2],
            ped_h=H[:, n1:n2], obs_s=S[:, n2:], obs_d=D[:, n2:], s_ego=s_ego,
            ego_path_xy=at_xy[:, 1 + nd : k0], ego_path_h=at_h[:, 1 + nd : k0], ego_xy=ego_xy, ego_h=ego_h,
        )  # fmt: skip
        # 1. obstacles: a lateral offset profile, or a stop when the oncoming lane is busy
        offset, gap_obstacle, squeeze = self._obstacle_plan(z0, sc)
        # 2. steering: pure pursuit to the (offset) centre line
        th = at_h[:, 0]
        shift = offset((s0 + look)[:, None])[:, 0]  # [m] the centre line's sideways shift at the pursuit target
        self.swerve = shift != 0.0
        target = at_xy[:, 0] + shift[:, None] * np.stack([-np.sin(th), np.cos(th)], 1)
        lon, lat = to_local(target[:, 0] - ego_xy[:, 0], target[:, 1] - ego_xy[:, 1], ego_h)
        delta = np.arctan2(2.0 * ego.wheelbase * lat, np.maximum(lon * lon + lat * lat, 1e-6))
        steer = np.clip(delta / ego.max_steer, -1.0, 1.0)
        # 3. speed: curves ahead, caution near waiting pedestrians
        kappa = np.abs(wrap_to_pi(np.diff(at_h[:, 1 : 1 + nd], axis=1))) / 2.5
        v_curve = np.sqrt(min(p.lateral_accel, 0.5 * z0.friction * 9.81) / np.maximum(kappa, 1e-4))
        v_allowed = np.sqrt(v_curve**2 + 2 * p.comfort_decel * _CURVE_DS[None, :-1]).min(axis=1)
        cruise = min(p.cruise_speed, np.sqrt(2 * z0.brake_decel * 9.0))
        v_des = np.minimum(cruise, v_allowed)
        gap_ped, caution = self._pedestrian_gaps(z0, sc, offset)
        reasons = np.where(v_des >= cruise - 1e-9, "cruise", "curve").astype(object)
        reasons[caution & (v_des > p.caution_speed)] = "caution"
        v_des = np.where(caution, np.minimum(v_des, p.caution_speed), v_des)
        reasons[squeeze & (v_des > p.squeeze_speed)] = "obstacle"
        v_des = np.where(squeeze, np.minimum(v_des, p.squeeze_speed), v_des)
        a_free = p.max_accel * (1.0 - (v / np.maximum(v_des, 0.1)) ** 4)

        # 4. every reason to slow down or stop: stop points, and cars to follow (IDM)
        def stop_accel(gap: np.ndarray) -> np.ndarray:  # approach no faster than a comfortable stop allows
            vv = v.reshape(-1, *([1] * (gap.ndim - 1)))
            a = np.minimum(a_free.reshape(vv.shape), 1.5 * (np.sqrt(2 * p.comfort_decel * np.maximum(gap, 0.0)) - vv))
            return np.where(gap < STOP_GAP, -10.0, a)

        gap_v, v_lead = self._vehicle_gaps(z0, sc, offset)
        brake_term = v[:, None] * (v[:, None] - v_lead) / (2 * np.sqrt(p.max_accel * p.comfort_decel))
        s_star = p.min_gap + np.maximum(0.0, v[:, None] * p.time_headway + brake_term)
        a_idm = p.max_accel * (
            1.0 - (v / np.maximum(v_des, 0.1))[:, None] ** 4 - (s_star / np.maximum(gap_v, 0.05)) ** 2
        )
        candidates = {
            "obstacle": stop_accel(gap_obstacle),
            "light": stop_accel(self._light_gaps(u, s0, v, z0) - self.hold_m),  # a held command can still stop
            "vehicle": np.where(np.isfinite(gap_v), a_idm, np.inf).min(axis=1, initial=np.inf),
            "pedestrian": stop_accel(gap_ped).min(axis=1, initial=np.inf),
            "crossing": stop_accel(self._crossing_gaps(sc, offset, u.town, z0)),
        }
        acc = a_free.copy()
        for why, a in candidates.items():
            reasons[a < acc] = why
            acc = np.minimum(acc, a)
        self.reasons, self.reason, self.slowdown = reasons, reasons[0], a_free - acc
        return np.stack([steer, self._throttle(acc, v)], axis=1).astype(np.float32)

    def _throttle(self, acc: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Map wanted accelerations to the env's throttle (brake, i.e. 0, below 0.005)."""
        ego = self.env.unwrapped.ego_params
        drag = ego.max_accel / ego.max_speed
        brake = (acc < -np.maximum(1.2, drag * v + 0.5)) | ((v < 0.2) & (acc < 0.0))
        return np.where(brake, 0.0, np.clip((acc + drag * v) / ego.max_accel, BRAKE_THRESHOLD, 1.0))

    def _light_gaps(self, u, s0: np.ndarray, v: np.ndarray, z: Perception) -> np.ndarray:
        """Gap [m] to the next stop line of the route when its light says stop (inf otherwise)."""
        p = self.params
        gap_out = np.full(len(s0), np.inf)
        pending = np.ones(len(s0), dtype=bool)
        for s_stop, j, arm in u.route.stop_lines:
            gap = gap_to_stop_line(s_stop, s0, u.ego_params.length, p.stop_margin)
            here = pending & ~((s_stop < s0 - 0.5) | (gap > p.horizon))
            if not here.any():
                continue
            state = u.lights[u.town.junction_id[j], arm]
            standing = (v < STANDING_SPEED) & (s0 < s_stop)  # before the line: not committed, whatever the gap
            stop = (state == RED) | ((state == AMBER) & ((gap > v * v / (2 * 0.8 * z.brake_decel) - 1.0) | standing))
            stop &= here & ((gap > -u.ego_params.length / 2) | standing)  # not yet past it
            gap_out = np.where(stop, gap, gap_out)
            pending &= ~here
            if not pending.any():
                break
        return gap_out

    def _vehicle_gaps(self, z: Perception, sc: dict, offset) -> tuple[np.ndarray, np.ndarray]:
        """Gaps (k, n) to cars ahead in our lane (also the exit lane after a turn) and their speeds."""
        p = self.params
        s, d, s0 = sc["npc_s"], sc["npc_d"], sc["s0"][:, None]
        cos_rel = np.cos(sc["npc_heading"] - sc["npc_h"])
        ok = (s - s0 > 0.5) & (np.abs(d - offset(s)) < p.vehicle_corridor) & (cos_rel > -0.3)
        gaps = np.where(ok, s - s0 - (self.env.unwrapped.ego_params.length + NPC_LENGTH) / 2, np.inf)
        return gaps, sc["npc_speed"] * np.maximum(cos_rel, 0.0)

    def _pedestrian_gaps(self, z: Perception, sc: dict, offset) -> tuple[np.ndarray, np.ndarray]:
        """Gaps (k, m) to stop before pedestrians in or entering our path; caution (k,) near waiting ones."""
        p = self.params
        idx, s, hr, s0 = sc["ped"], sc["ped_s"], sc["ped_h"], sc["s0"][:, None]
        if not len(idx):
            return np.full((sc["k"], 0), np.inf), np.zeros(sc["k"], dtype=bool)
        vel = z.ped_velocity[idx][None]
        vd = -vel[..., 0] * np.sin(hr) + vel[..., 1] * np.cos(hr)  # lateral speed in the route frame
        rel = sc["ped_d"] - offset(s)
        ahead = (s - s0 > -2.0) & (s - s0 < p.horizon)
        walking = (z.ped_state[idx] == Pedestrians.WALKING)[None]
        rel_future = rel + vd * (np.maximum(s - s0, 0.0) / np.maximum(sc["v"], 1.0)[:, None] + 1.5)
        half = p.corridor + 0.8
        entering = (np.sign(rel) != np.sign(rel_future)) | (np.abs(rel_future) < half)
        not_left = ~((np.abs(rel) > p.corridor) & (rel * vd > 0))  # walking away on the far side
        yield_ = ahead & walking & ((np.abs(rel) < half) | entering) & not_left
        gaps = np.where(yield_, s - s0 - self.env.unwrapped.ego_params.length / 2 - p.ped_stop_gap, np.inf)
        caution = np.any(ahead & ~walking & (np.abs(rel) < 9.0) & (s - s0 < 40.0), axis=1)
        return gaps, caution

    def _crossing_gaps(self, sc: dict, offset, town, z: Perception) -> np.ndarray:
        """Gap (k,) to where a car's predicted path meets ours within 3 s (red-light runners, junctions).

        Each NPC is predicted along its own lanes (the one it is on and the next it will take) at
        constant speed; the ego along its path at its current speed (at least 3 m/s). They meet where
        their footprints (boxes at their predicted headings, plus a margin) overlap at the same time, so a
        car standing across our path counts. Cars following in our lane are left to the IDM; cars behind
        us are ignored.
        """
        p, k, idx = self.params, sc["k"], sc["npc"]
        if not len(idx):
            return np.full(k, np.inf)
        xy, exy = sc["npc_xy"], sc["ego_xy"][:, None, :]
        lon, _ = to_local(xy[..., 0] - exy[..., 0], xy[..., 1] - exy[..., 1], sc["ego_h"][:, None])
        dist = np.hypot(xy[..., 0] - exy[..., 0], xy[..., 1] - exy[..., 1])
        following = (np.abs(sc["npc_d"] - offset(sc["npc_s"])) < p.vehicle_corridor) & (
            np.cos(sc["npc_heading"] - sc["npc_h"]) > 0.8
        )
        keep = (dist < 40.0) & (lon > -2.0) & ~following  # (k, n)
        if not keep.any():
            return np.full(k, np.inf)
        cols = np.flatnonzero(keep.any(axis=0))
        keep = keep[:, cols]
        he = sc["ego_path_h"]
        pe = sc["ego_path_xy"] + offset(sc["s_ego"])[..., None] * np.stack([-np.sin(he), np.cos(he)], -1)
        lane = np.broadcast_to(z.npc_lane[idx[cols]][None, :, None], (k, len(cols), len(_CROSSING_TS)))
        sn = sc["npc_lane_s"][:, cols, None] + sc["npc_speed"][:, cols, None] * _CROSSING_TS
        over = sn > town.lane_length[lane]
        sn = np.where(over, sn - town.lane_length[lane], sn)
        lane = np.where(over, z.npc_next[idx[cols]][None, :, None], lane)
        pn, hn = town.pose(lane.ravel(), sn.ravel())
        pn, hn = pn.reshape(*lane.shape, 2), hn.reshape(lane.shape)
        # footprints overlap (with a margin): the car's box in the frame of our path at the same time
        lon, lat = to_local(pn[..., 0] - pe[:, None, :, 0], pn[..., 1] - pe[:, None, :, 1], he[:, None, :])
        c, sn_ = np.abs(np.cos(hn - he[:, None, :])), np.abs(np.sin(hn - he[:, None, :]))
        ego = self.env.unwrapped.ego_params
        m_lon, m_lat = _CROSSING_MARGIN
        near_lon = np.abs(lon) < ego.length / 2 + c * NPC_LENGTH / 2 + sn_ * NPC_WIDTH / 2 + m_lon
        near_lat = np.abs(lat) < ego.width / 2 + sn_ * NPC_LENGTH / 2 + c * NPC_WIDTH / 2 + m_lat
        hit = (near_lon & near_lat & keep[..., None]).any(axis=1)  # (k, t); opposite lanes are 3.5 m apart
        first = np.argmax(hit, axis=1)
        reach = sc["s_ego"][np.arange(k), first] - sc["s0"]
        return np.where(hit.any(axis=1), np.maximum(0.0, reach - 7.0), np.inf)

    def _obstacle_plan(self, z: Perception, sc: dict):
        """Lateral offset profile around the next blocking obstacle, or the gap (k,) to stop behind it, and
        which samples squeeze past it (slowly, with the least clearance)."""
        p, u, k = self.params, self.env.unwrapped, sc["k"]
        s0 = sc["s0"]
        length, width = z.obstacle_size
        s, d = sc["obs_s"], sc["obs_d"]
        ok = np.isfinite(s) & (s - s0[:, None] > -length) & (s - s0[:, None] < p.horizon)
        none = np.full(k, np.inf)
        if not ok.any():
            return _no_offset, none, np.zeros(k, dtype=bool)
        j = np.argmin(np.where(ok, s, np.inf), axis=1)
        has = ok.any(axis=1)  # samples that see an obstacle ahead
        s_obs = np.where(has, s[np.arange(k), j], s0 + 1e3)
        d_obs = np.where(has, d[np.arange(k), j], 0.0)
        inner = d_obs - width / 2  # the obstacle's edge nearest the route's centre line
        half_w, oncoming_edge = u.ego_params.width / 2, -(u.town.layout.lane_width - NPC_WIDTH / 2)
        need = np.where(has, np.minimum(0.0, inner - half_w - p.obstacle_clearance), 0.0)
        # go when already alongside, when the swerve stays clear of the oncoming lane's cars, or when
        # no oncoming car reaches the passing zone before we are through; otherwise wait behind it.
        # Where only a tighter pass stays clear of them, squeeze past slowly (a queue in the oncoming
        # lane would otherwise keep us waiting for ever)
        stays_clear = need - half_w > oncoming_edge + 0.4
        tight = np.where(has, np.minimum(0.0, inner - half_w - p.squeeze_clearance), 0.0)
        squeeze = ~stays_clear & (tight - half_w > oncoming_edge + 0.3)
        need = np.where(squeeze, tight, need)
        stays_clear |= squeeze
        squeeze &= s_obs - s0 < 30.0
        committed = s0 > s_obs - length / 2 - 4.0
        go = committed | stays_clear | self._oncoming_clear(sc, s_obs + length / 2 + 6.0)
        gap = np.where((need < 0) & ~go, s_obs - length / 2 - s0 - u.ego_params.length / 2 - 4.0, np.inf)
        # waiting: hold the sideways shift already made (steering back now would drive into the obstacle)
        need = np.where(go, need, np.clip(sc["d0"], need, 0.0))
        start, end = s_obs - length / 2 - 14.0, s_obs + length / 2 + 8.0
        if not np.any(need < 0):
            return _no_offset, gap, squeeze

        def offset(q):
            q = np.asarray(q, dtype=float)
            shape = (k,) + (1,) * (q.ndim - 1)
            a, b, n = start.reshape(shape), end.reshape(shape), need.reshape(shape)
            return n * np.minimum(np.clip((q - a) / 10.0, 0.0, 1.0), np.clip((b + 8.0 - q) / 8.0, 0.0, 1.0))

        return offset, gap, squeeze

    def _oncoming_clear(self, sc: dict, s_end: np.ndarray) -> np.ndarray:
        """(k,) No oncoming car is in, or reaches, ``[s0, s_end]`` before we are through it."""
        if not len(sc["npc"]):
            return np.ones(sc["k"], dtype=bool)
        s, d, s0 = sc["npc_s"], sc["npc_d"], sc["s0"][:, None]
        oncoming = (d < -1.0) & (d > -6.5) & (np.cos(sc["npc_heading"] - sc["npc_h"]) < 0)
        t_pass = (s_end - sc["s0"]) / np.maximum(sc["v"], 4.0) + 2.0
        reach = s - sc["npc_speed"] * t_pass[:, None]  # where each car will be when we are through
        conflict = oncoming & np.isfinite(s) & (reach < s_end[:, None] + 5.0) & (s > s0 - 5.0)
        return ~conflict.any(axis=1)


_CURVE_DS = np.arange(0.0, 45.0, 2.5)  # [m] where the speed profile samples the route's curvature
_CROSSING_TS = np.linspace(0.0, 3.0, 13)  # [s] prediction times of the crossing check
_CROSSING_MARGIN = (0.2, 0.1)  # [m] added to the footprints' half length and half width in the crossing check


def _no_offset(q):
    return np.zeros_like(np.asarray(q, dtype=float))
