"""The other agents of the town: NPC traffic, pedestrians and static obstacles.

All state lives in numpy arrays and is stepped in a vectorised way; the
random generator is always the env's seeded ``np_random``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sirl.envs.dynamics import AMBER, RED, IDMParams, idm_accel
from sirl.envs.geometry import to_local
from sirl.envs.town import CONNECTOR, ROAD, Route, TownMap

NPC_LENGTH, NPC_WIDTH = 4.6, 1.9  # [m]
PED_SIZE = 0.6  # [m] side of the square a pedestrian occupies
PARKED_LENGTH, PARKED_WIDTH = 4.6, 1.9  # [m]
NPC_COLORS = ((100, 200, 255), (80, 160, 230), (150, 190, 255), (60, 130, 200))
RUNNER_COLOR = (200, 0, 150)


@dataclass
class Obstacles:
    """Static obstacles: lane-blocking broken-down cars and parked cars at the kerb."""

    x: np.ndarray = field(default_factory=lambda: np.zeros(0))
    y: np.ndarray = field(default_factory=lambda: np.zeros(0))
    heading: np.ndarray = field(default_factory=lambda: np.zeros(0))
    blocking: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    length: float = PARKED_LENGTH
    width: float = PARKED_WIDTH

    def __len__(self) -> int:
        return len(self.x)


class Pedestrians:
    """Pedestrians that cross the ego's route when the ego comes within ``trigger`` metres.

    States: 0 waiting on the pavement, 1 walking across, 2 arrived, 3 hit by the ego.
    """

    WAITING, WALKING, ARRIVED, HIT = 0, 1, 2, 3

    def __init__(
        self, start: np.ndarray, end: np.ndarray, speed: np.ndarray, trigger_s: np.ndarray, kind: list[str]
    ) -> None:
        self.start = start.reshape(-1, 2)
        self.end = end.reshape(-1, 2)
        self.pos = self.start.copy()
        d = self.end - self.start
        self.direction = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
        self.speed = speed
        self.trigger_s = trigger_s
        self.kind = kind
        self.state = np.zeros(len(speed), dtype=np.int64)

    def __len__(self) -> int:
        return len(self.speed)

    @property
    def velocity(self) -> np.ndarray:
        return self.direction * (self.speed * (self.state == self.WALKING))[:, None]

    @property
    def heading(self) -> np.ndarray:
        return np.arctan2(self.direction[:, 1], self.direction[:, 0])

    def step(self, dt: float, ego_progress: float) -> None:
        self.state[(self.state == self.WAITING) & (ego_progress >= self.trigger_s)] = self.WALKING
        walking = self.state == self.WALKING
        self.pos[walking] += self.direction[walking] * (self.speed[walking] * dt)[:, None]
        done = walking & (np.einsum("ij,ij->i", self.end - self.pos, self.direction) <= 0)
        self.pos[done] = self.end[done]
        self.state[done] = self.ARRIVED


def route_slots(
    route: Route,
    town: TownMap,
    n: int,
    rng: np.random.Generator,
    min_gap: float,
    taken: list[float],
    margin: float = 22.0,
    first: float = 45.0,
    near_junction: bool = False,
) -> list[float]:
    """Draw up to ``n`` route arc lengths on road lanes (not in junctions), ``min_gap`` apart.

    ``near_junction``: draw right after a junction (where crosswalks are) instead of mid-block.
    """
    intervals = []
    for lid, s0 in zip(route.lane_ids, route.lane_start_s, strict=True):
        lane = town.lanes[lid]
        if lane.kind != ROAD:
            continue
        if near_junction:
            lo = hi = s0 + 4.0
            if s0 == 0.0:
                continue
        else:
            lo, hi = s0 + margin, min(s0 + lane.length - margin, route.length - margin)
        lo = max(lo, first)
        if hi >= lo:
            intervals.append((lo, hi))
    out: list[float] = []
    if not intervals:
        return out
    widths = np.array([hi - lo + 1e-3 for lo, hi in intervals])
    for _ in range(50 * max(n, 1)):
        if len(out) >= n:
            break
        k = rng.choice(len(intervals), p=widths / widths.sum())
        s = float(rng.uniform(*intervals[k]))
        if all(abs(s - t) >= min_gap for t in [*taken, *out]):
            out.append(s)
    return sorted(out)


class Traffic:
    """NPC cars: IDM along their lanes, random turns, stop at red unless they are red-light runners.

    Positions follow the lane centre lines (with a lateral nudge around blocking
    obstacles). Leaders are the next car on the same or the next lane, the stop
    line on red/amber, and anything in a short cone ahead (the ego, pedestrians,
    cars crossing at junctions).
    """

    CONE_LENGTH = 25.0  # [m]
    PATH_LOOKAHEAD = 22.0  # [m] how far along its own path an NPC looks for the ego
    _PATH_DS = np.arange(1.0, PATH_LOOKAHEAD + 0.1, 1.5)  # [m] samples of that path, from the NPC's centre
    PATH_MARGIN = 0.3  # [m] an NPC stops where its footprint on that path would come this close to the ego's
    ACTIVE_RADIUS = 160.0  # [m] NPCs farther than this from the ego are respawned
    STUCK_S = 60.0  # [s] an NPC stopped this long (not at a red light) is respawned

    def __init__(self, town: TownMap, rng: np.random.Generator, n: int, n_runners: int, idm: IDMParams | None = None):
        self.town = town
        self.rng = rng
        self.idm = idm or IDMParams()
        self.n = n
        self.lane = np.zeros(n, dtype=np.int64)
        self.s = np.zeros(n)
        self.v = np.zeros(n)
        self.v0 = np.zeros(n)
        self.next_lane = np.zeros(n, dtype=np.int64)
        self.stopped = np.zeros(n)
        self.runner = np.zeros(n, dtype=bool)
        self.runner[: min(n_runners, n)] = True
        self.color = [RUNNER_COLOR if r else NPC_COLORS[i % len(NPC_COLORS)] for i, r in enumerate(self.runner)]
        self.xy = np.zeros((n, 2))
        self.heading = np.zeros(n)
        self.respawned = np.zeros(n, dtype=bool)  # set on the steps an NPC was (re)placed
        # spawn candidates every 5 m on road lanes, away from junctions
        lanes, ss = [], []
        for lane in town.lanes:
            if lane.kind == ROAD and lane.length > 14:
                grid = np.arange(6.0, lane.length - 6.0, 5.0)
                lanes.append(np.full(len(grid), lane.id))
                ss.append(grid)
        self.cand_lane = np.concatenate(lanes)
        self.cand_s = np.concatenate(ss)
        self.cand_xy, _ = town.pose(self.cand_lane, self.cand_s)
        self.nudge = np.zeros(len(town.xy))  # lateral offset [m] per lane sample

    def add_nudges(self, obstacles: Obstacles) -> None:
        """Make NPCs swerve left around blocking obstacles (a profile per lane sample)."""
        t = self.town
        for k in np.flatnonzero(obstacles.blocking):
            p = np.array([obstacles.x[k], obstacles.y[k]])
            d = np.linalg.norm(t.xy - p, axis=1)
            g = int(np.argmin(d))
            lane = int(np.searchsorted(t.lane_offset, g, side="right") - 1)
            off, cnt = t.lane_offset[lane], t.lane_count[lane]
            s_lane = np.arange(cnt) * t.lane_step[lane]
            s_obs = (g - off) * t.lane_step[lane]
            lon, lat = to_local(p[0] - t.xy[g, 0], p[1] - t.xy[g, 1], t.heading[g])
            inner = lat - obstacles.width / 2  # obstacle's inner edge, lateral from lane centre
            need = min(0.0, inner - NPC_WIDTH / 2 - 0.35)  # NPC's required lateral offset
            half = obstacles.length / 2 + 3.0
            ramp = 12.0
            dist = np.abs(s_lane - s_obs - lon)
            w = np.clip((half + ramp - dist) / ramp, 0.0, 1.0)
            self.nudge[off : off + cnt] = np.minimum(self.nudge[off : off + cnt], need * w)

    def _pose(self) -> None:
        t = self.town
        f = np.clip(self.s / t.lane_step[self.lane], 0.0, t.lane_count[self.lane] - 1.0)
        g = t.lane_offset[self.lane] + np.rint(f).astype(np.int64)
        lat = self.nudge[g]
        self.xy, self.heading = t.pose(self.lane, self.s, lat)

    def _pick_next(self, idx: np.ndarray) -> None:
        lanes = self.lane[idx]
        n_succ = self.town.n_succ[lanes]
        choice = (self.rng.random(len(idx)) * n_succ).astype(np.int64)
        self.next_lane[idx] = self.town.succ[lanes, np.minimum(choice, n_succ - 1)]

    def place(self, idx: np.ndarray, ego_xy: np.ndarray, r_min: float, r_max: float, avoid: np.ndarray) -> None:
        """(Re)place NPCs ``idx`` on free candidate spots ``r_min``..``r_max`` m from the ego."""
        d = np.linalg.norm(self.cand_xy - ego_xy, axis=1)
        ok = (d >= r_min) & (d <= r_max)
        if avoid.size:
            ok &= np.min(np.linalg.norm(self.cand_xy[:, None, :] - avoid[None, :, :], axis=2), axis=1) > 12.0
        placed = []
        for i in idx:
            others = np.array([self.xy[j] for j in range(self.n) if j != i and j not in idx] + placed).reshape(-1, 2)
            free = ok.copy()
            if len(others):
                free &= np.min(np.linalg.norm(self.cand_xy[:, None, :] - others[None], axis=2), axis=1) > 12.0
            pool = np.flatnonzero(free)
            if not len(pool):
                pool = np.flatnonzero(ok) if ok.any() else np.arange(len(self.cand_s))
            c = pool[self.rng.integers(len(pool))]
            self.lane[i], self.s[i] = self.cand_lane[c], self.cand_s[c]
            self.v0[i] = self.rng.uniform(7.0, 11.0)
            self.v[i] = self.v0[i] * self.rng.uniform(0.5, 1.0)
            self.stopped[i] = 0.0
            placed.append(self.cand_xy[c])
            self.respawned[i] = True
        self._pick_next(np.asarray(idx, dtype=np.int64))
        self._pose()

    def leader_gaps(
        self, lights: np.ndarray, ego: dict, peds_xy: np.ndarray, peds_v: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Bumper-to-bumper gap [m] and speed difference to each NPC's nearest leader."""
        t, n = self.town, self.n
        gap = np.full(n, np.inf)
        lead_v = np.zeros(n)
        # agents on lanes: NPCs, and the ego when it is on a lane of its route
        a_lane, a_s, a_v, a_len = self.lane, self.s, self.v, np.full(n, NPC_LENGTH)
        if ego["lane"] >= 0:
            a_lane = np.append(a_lane, ego["lane"])
            a_s = np.append(a_s, ego["lane_s"])
            a_v = np.append(a_v, ego["speed"])
            a_len = np.append(a_len, ego["length"])
        order = np.lexsort((a_s, a_lane))
        sl = a_lane[order]
        same = sl[1:] == sl[:-1]
        follower, leader = order[:-1][same], order[1:][same]
        m = follower < n
        f, ld = follower[m], leader[m]
        gap[f] = a_s[ld] - a_s[f] - (a_len[ld] + NPC_LENGTH) / 2
        lead_v[f] = a_v[ld]
        # first agent of each lane, for followers on the previous lane
        first = np.full(len(t.lanes), -1, dtype=np.int64)
        starts = np.r_[True, ~same]
        first[sl[starts]] = order[starts]
        nxt = first[self.next_lane]
        has = (nxt >= 0) & ~np.isfinite(gap)
        i = np.flatnonzero(has)
        j = nxt[has]
        gap[i] = t.lane_length[self.lane[i]] - self.s[i] + a_s[j] - (a_len[j] + NPC_LENGTH) / 2
        lead_v[i] = a_v[j]
        # stop lines
        junction, arm = t.signal_junction[self.lane], t.signal_arm[self.lane]
        signalled = junction >= 0
        state = np.where(signalled, lights[np.maximum(junction, 0), np.maximum(arm, 0)], 0)
        to_end = t.lane_length[self.lane] - self.s
        can_stop = to_end - NPC_LENGTH / 2 > self.v**2 / (2 * self.idm.comfort_decel)
        stop = signalled & ~self.runner & ((state == RED) | ((state == AMBER) & can_stop))
        # do not block the junction: wait at the line while the exit road has no room just after it
        exit_lane = t.succ[self.next_lane, 0]
        first_on_exit = first[exit_lane]
        exit_s = np.where(first_on_exit >= 0, a_s[np.maximum(first_on_exit, 0)], np.inf)
        exit_v = np.where(first_on_exit >= 0, a_v[np.maximum(first_on_exit, 0)], np.inf)
        no_room = (exit_s < NPC_LENGTH + 5.0) & (exit_v < 2.0)
        stop |= signalled & ~self.runner & no_room & can_stop
        g_stop = to_end - NPC_LENGTH / 2 - 0.5
        closer = stop & (g_stop < gap)
        gap[closer], lead_v[closer] = g_stop[closer], 0.0
        # cone ahead: pedestrians and other NPCs (the ego is looked for along the NPC's path, below)
        targets = [self.xy, peds_xy]
        tv = [self.v[:, None] * np.stack([np.cos(self.heading), np.sin(self.heading)], 1), peds_v]
        tw = [np.full(n, NPC_WIDTH), np.full(len(peds_xy), 0.6)]
        tl = [np.full(n, NPC_LENGTH), np.full(len(peds_xy), 0.6)]
        txy, tvel, twid, tlen = (np.concatenate(a) for a in (targets, tv, tw, tl))
        if len(txy) and n:
            dx = txy[None, :, 0] - self.xy[:, None, 0]
            dy = txy[None, :, 1] - self.xy[:, None, 1]
            lon, lat = to_local(dx, dy, self.heading[:, None])
            hit = (lon > 0) & (lon < self.CONE_LENGTH) & (np.abs(lat) < (NPC_WIDTH + twid[None, :]) / 2 + 0.3)
            hit[np.arange(n), np.arange(n)] = False
            # two NPCs in each other's cone (meeting at a merge): only the higher index yields
            mutual = hit[:, :n] & hit[:, :n].T
            hit[:, :n] &= ~(mutual & (np.arange(n)[:, None] < np.arange(n)[None, :]))
            g = np.where(hit, lon - (NPC_LENGTH + tlen[None, :]) / 2, np.inf)
            k = np.argmin(g, axis=1)
            gmin = g[np.arange(n), k]
            c, s_ = np.cos(self.heading), np.sin(self.heading)
            vproj = tvel[k, 0] * c + tvel[k, 1] * s_
            closer = gmin < gap
            gap[closer], lead_v[closer] = gmin[closer], vproj[closer]
        # the ego anywhere on an NPC's own path ahead: a straight cone would miss an ego that a turning
        # path bends towards, and would stop a turning NPC for an ego beside its path (gridlock)
        g_ego, v_ego = self._ego_on_path(ego)
        closer = g_ego < gap
        gap[closer], lead_v[closer] = g_ego[closer], v_ego[closer]
        return gap, self.v - lead_v

    def _ego_on_path(self, ego: dict) -> tuple[np.ndarray, np.ndarray]:
        """Gap [m] along each NPC's path (its lane, the next and the one after) to where its footprint
        would first overlap the ego's (inf if not within ``PATH_LOOKAHEAD``), and the ego's speed along it."""
        t, n = self.town, self.n
        gap, v_along = np.full(n, np.inf), np.zeros(n)
        d = ego["xy"] - self.xy
        ahead = d[:, 0] * np.cos(self.heading) + d[:, 1] * np.sin(self.heading) > -6.0  # not behind the NPC
        near = np.flatnonzero(ahead & (np.hypot(d[:, 0], d[:, 1]) < self.PATH_LOOKAHEAD + 8.0))
        if not len(near):
            return gap, v_along
        ds = self._PATH_DS
        lane = np.repeat(self.lane[near][:, None], len(ds), 1)
        s = self.s[near][:, None] + ds[None, :]
        nxt = np.repeat(self.next_lane[near][:, None], len(ds), 1)
        for _ in range(2):  # onto the next lane, then onto its first successor
            over = s > t.lane_length[lane]
            s = np.where(over, s - t.lane_length[lane], s)
            lane, nxt = np.where(over, nxt, lane), np.where(over, np.maximum(t.succ[nxt, 0], 0), nxt)
        xy, h = t.pose(lane.ravel(), s.ravel())
        xy, h = xy.reshape(*lane.shape, 2), h.reshape(lane.shape)
        eh = float(ego["heading"])
        dx, dy = xy[..., 0] - ego["xy"][0], xy[..., 1] - ego["xy"][1]
        lon, lat = to_local(dx, dy, eh)
        c, sn = np.abs(np.cos(h - eh)), np.abs(np.sin(h - eh))
        # the two footprints (rotated boxes) come within PATH_MARGIN of each other: separated along none of
        # the four axes (separating axis theorem). The ego's two axes alone test the NPC's bounding box in the
        # ego's frame, up to 1.4 times its size at 45 degrees: a turning NPC then stopped for an ego it would
        # pass more than a metre clear of, in front of that ego, which waited for it (a deadlock)
        hl, hw, m = ego["length"] / 2, ego["width"] / 2, self.PATH_MARGIN
        hit = (np.abs(lon) < hl + c * NPC_LENGTH / 2 + sn * NPC_WIDTH / 2 + m) & (
            np.abs(lat) < hw + sn * NPC_LENGTH / 2 + c * NPC_WIDTH / 2 + m
        )
        along, across = to_local(dx, dy, h)  # the ego's centre in each path sample's frame (sign aside)
        hit &= np.abs(along) < NPC_LENGTH / 2 + c * hl + sn * hw + m
        hit &= np.abs(across) < NPC_WIDTH / 2 + sn * hl + c * hw + m
        first = np.argmax(hit, axis=1)
        any_hit = hit.any(axis=1)
        rows = np.flatnonzero(any_hit)
        i = near[rows]
        gap[i] = np.maximum(ds[first[rows]] - 0.5, 0.0)
        hd = h[rows, first[rows]]
        v_along[i] = ego["velocity"][0] * np.cos(hd) + ego["velocity"][1] * np.sin(hd)
        return gap, v_along

    def step(self, dt: float, lights: np.ndarray, ego: dict, peds_xy: np.ndarray, peds_v: np.ndarray) -> None:
        if not self.n:
            return
        self.respawned[:] = False
        gap, dv = self.leader_gaps(lights, ego, peds_xy, peds_v)
        acc = idm_accel(self.v, self.v0, gap, dv, self.idm)
        v_new = np.maximum(0.0, self.v + acc * dt)
        # never drive into the leader within one step
        self.s += np.minimum(0.5 * (self.v + v_new) * dt, np.maximum(gap, 0.0))
        self.v = v_new
        t = self.town
        for _ in range(3):
            over = self.s > t.lane_length[self.lane]
            if not over.any():
                break
            idx = np.flatnonzero(over)
            self.s[idx] -= t.lane_length[self.lane[idx]]
            self.lane[idx] = self.next_lane[idx]
            self._pick_next(idx)
        waiting_red = (t.signal_junction[self.lane] >= 0) & (t.lane_length[self.lane] - self.s < 30.0)
        self.stopped = np.where(self.v < 0.1, self.stopped + dt, 0.0)
        self._pose()
        far = np.linalg.norm(self.xy - ego["xy"], axis=1) > self.ACTIVE_RADIUS
        stuck = (self.stopped > self.STUCK_S) & ~waiting_red
        stuck |= (self.stopped > 3 * self.STUCK_S) & (t.lane_kind[self.lane] == CONNECTOR)
        redo = np.flatnonzero(far | stuck)
        if len(redo):
            self.place(redo, ego["xy"], ego["respawn_min"], self.ACTIVE_RADIUS, ego["avoid"])
