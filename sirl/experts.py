"""The experts: a dense autopilot, the sparse expert and its Monte Carlo Gaussian prior.

- :class:`DenseExpert` is a privileged route follower (the paper's CARLA autopilot): pure pursuit on
  the route's centre line (shifted left to pass a blocking obstacle), a speed profile that slows for
  turns, IDM car following, stopping at the stop line on red and amber, yielding to pedestrians in or
  entering its path (it knows about those hidden behind parked cars), waiting behind or going around a
  blocking obstacle when the oncoming lane is clear, and braking for cars about to cross its path.
  It plans from a :class:`Perception`, a snapshot of the world that can be made noisy.
- :class:`SparseExpert` queries the dense expert only every ``interval_m`` metres of driving and holds
  its command in between (``mode="hold"``) or gives no prior in between (``mode="gap"``). Each query is
  a Monte Carlo estimate: the dense expert is run on ``n_samples`` noisy copies of its measurements
  (noise scale from the weather); the mean action is the prior's mean mu_psi, the sample std is reported.
- :class:`PriorInfoWrapper` puts any prior's output in ``info["prior"]`` on reset and every step.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from sirl.envs.agents import NPC_LENGTH, NPC_WIDTH, Pedestrians
from sirl.envs.dynamics import AMBER, BRAKE_THRESHOLD, RED
from sirl.envs.geometry import to_local, wrap_to_pi


@dataclass(frozen=True)
class ExpertParams:
    """Tuning of the dense expert (units in brackets)."""

    cruise_speed: float = 9.0  # [m/s]
    lateral_accel: float = 2.0  # [m/s^2] comfortable in curves
    comfort_decel: float = 2.5  # [m/s^2] planned braking
    max_accel: float = 2.0  # [m/s^2]
    lookahead_time: float = 0.55  # [s] pure pursuit look-ahead per m/s
    lookahead_min: float = 3.5  # [m]
    stop_margin: float = 1.5  # [m] front bumper to stop line
    min_gap: float = 3.0  # [m] to a leader at standstill
    time_headway: float = 1.2  # [s]
    corridor: float = 1.9  # [m] half-width of the path corridor for pedestrians and crossing cars
    vehicle_corridor: float = 2.3  # [m] |lateral| under which a car ahead is in our lane
    ped_stop_gap: float = 3.0  # [m] front bumper to a yielded-to pedestrian
    caution_speed: float = 6.0  # [m/s] near pedestrians waiting at the kerb
    obstacle_clearance: float = 0.6  # [m] side clearance when passing an obstacle
    bypass_view: float = 90.0  # [m] oncoming lane that must be clear to go around an obstacle
    crossing_horizon: float = 3.0  # [s] prediction horizon for crossing cars
    horizon: float = 60.0  # [m] how far ahead the planner looks


@dataclass
class Perception:
    """What the expert measures: the ego in the route's frame and the others in the world frame."""

    ego_xy: np.ndarray
    ego_heading: float
    speed: float
    route_s: float
    npc_xy: np.ndarray
    npc_heading: np.ndarray
    npc_speed: np.ndarray
    npc_lane: np.ndarray  # lane ids, their arc length [m] and the next lane each NPC will take
    npc_s: np.ndarray
    npc_next: np.ndarray
    ped_xy: np.ndarray
    ped_velocity: np.ndarray
    ped_state: np.ndarray
    obstacle_xy: np.ndarray
    obstacle_heading: np.ndarray
    obstacle_blocking: np.ndarray
    obstacle_size: tuple[float, float]
    brake_decel: float
    friction: float

    @classmethod
    def from_env(cls, env: gym.Env) -> Perception:
        u = env.unwrapped
        t, p, o = u.traffic, u.peds, u.obstacles
        return cls(
            ego_xy=u.ego[:2].copy(), ego_heading=float(u.ego[2]), speed=float(u.ego[3]), route_s=float(u.route_s),
            npc_xy=t.xy.copy(), npc_heading=t.heading.copy(), npc_speed=t.v.copy(),
            npc_lane=t.lane.copy(), npc_s=t.s.copy(), npc_next=t.next_lane.copy(),
            ped_xy=p.pos.copy(), ped_velocity=p.velocity, ped_state=p.state.copy(),
            obstacle_xy=np.stack([o.x, o.y], 1) if len(o) else np.zeros((0, 2)), obstacle_heading=o.heading.copy(),
            obstacle_blocking=o.blocking.copy(), obstacle_size=(o.length, o.width),
            brake_decel=u.weather.brake_decel, friction=u.weather.friction,
        )  # fmt: skip

    def noisy(
        self, rng: np.random.Generator, others_std: float, ego_std: tuple[float, float, float] = (0.1, 0.01, 0.1)
    ) -> Perception:
        """A copy with Gaussian measurement noise.

        ``others_std`` [m] on the positions of cars, pedestrians and obstacles (the weather's);
        ``ego_std`` = (position [m], heading [rad], speed [m/s]) of the ego's own localisation.
        """
        pos, hdg, spd = ego_std
        return replace(
            self,
            ego_xy=self.ego_xy + rng.normal(0.0, pos, 2),
            ego_heading=self.ego_heading + rng.normal(0.0, hdg),
            speed=max(0.0, self.speed + rng.normal(0.0, spd)),
            npc_xy=self.npc_xy + rng.normal(0.0, others_std, self.npc_xy.shape),
            npc_heading=self.npc_heading + rng.normal(0.0, 0.05, self.npc_heading.shape),
            npc_speed=np.maximum(0.0, self.npc_speed + rng.normal(0.0, 0.3, self.npc_speed.shape)),
            npc_s=self.npc_s + rng.normal(0.0, others_std, self.npc_s.shape),
            ped_xy=self.ped_xy + rng.normal(0.0, others_std, self.ped_xy.shape),
            obstacle_xy=self.obstacle_xy + rng.normal(0.0, others_std, self.obstacle_xy.shape),
        )


class DenseExpert:
    """Privileged autopilot for :class:`~sirl.envs.town_env.TownEnv` (wrapped or not).

    ``act()`` returns the env's action ``[steer, throttle]`` for the env's current state.
    """

    def __init__(self, env: gym.Env, params: ExpertParams | None = None) -> None:
        self.env = env
        self.params = params or ExpertParams()
        self.reason = ""  # what limited the speed at the last plan (for debugging and tests)

    def act(self) -> np.ndarray:
        return self.plan(Perception.from_env(self.env))

    # -- planning -----------------------------------------------------------------------
    def plan(self, z: Perception) -> np.ndarray:
        u, p = self.env.unwrapped, self.params
        route = u.route
        ego = u.ego_params
        s0 = float(route.polyline.project(z.ego_xy, u._hint)[0])
        v = z.speed
        cruise = min(p.cruise_speed, np.sqrt(2 * z.brake_decel * 9.0))
        # 1. obstacles: a lateral offset profile, or a stop when the oncoming lane is busy
        offset_fn, stop_obstacle = self._obstacle_plan(z, s0, route)
        # 2. steering: pure pursuit to the (offset) centre line
        look = max(p.lookahead_min, p.lookahead_time * v)
        (target,), (th,) = route.polyline.at(np.array([s0 + look]))
        target = target + offset_fn(s0 + look) * np.array([-np.sin(th), np.cos(th)])
        lon, lat = to_local(target[0] - z.ego_xy[0], target[1] - z.ego_xy[1], z.ego_heading)
        dist2 = max(lon * lon + lat * lat, 1e-6)
        delta = np.arctan2(2.0 * ego.wheelbase * lat, dist2)
        steer = float(np.clip(delta / ego.max_steer, -1.0, 1.0))
        # 3. speed: curves ahead, then every reason to slow down or stop as IDM leaders
        ds = np.arange(0.0, 45.0, 2.5)
        _, hs = route.polyline.at(s0 + ds)
        kappa = np.abs(wrap_to_pi(np.diff(hs))) / 2.5
        v_curve = np.sqrt(np.minimum(p.lateral_accel, 0.5 * z.friction * 9.81) / np.maximum(kappa, 1e-4))
        v_allowed = np.sqrt(v_curve**2 + 2 * p.comfort_decel * ds[:-1])
        v_des = float(min(cruise, v_allowed.min()))
        self.reason = "cruise" if v_des >= cruise - 1e-9 else "curve"
        leaders: list[tuple[float, float, str]] = []  # (gap [m], leader speed [m/s], why)
        if stop_obstacle is not None:
            leaders.append((stop_obstacle, 0.0, "obstacle"))
        leaders += self._light_leaders(u, s0, v, z)
        leaders += self._vehicle_leaders(z, s0, route, offset_fn)
        ped_gaps, caution = self._pedestrian_leaders(z, s0, route, offset_fn, v)
        leaders += ped_gaps
        if caution and v_des > p.caution_speed:
            v_des, self.reason = p.caution_speed, "caution"
        leaders += self._crossing_leaders(z, s0, route, offset_fn, v)
        acc = p.max_accel * (1.0 - (v / max(v_des, 0.1)) ** 4)
        free = acc
        for gap, vl, why in leaders:
            if why in ("light", "obstacle", "pedestrian", "crossing"):
                # a stop point: approach no faster than a comfortable stop allows, then hold the brake
                a = -10.0 if gap < 0.3 else min(free, 1.5 * (np.sqrt(2 * p.comfort_decel * gap) - v))
            else:  # a car ahead: IDM
                brake_term = v * (v - vl) / (2 * np.sqrt(p.max_accel * p.comfort_decel))
                s_star = p.min_gap + max(0.0, v * p.time_headway + brake_term)
                a = p.max_accel * (1.0 - (v / max(v_des, 0.1)) ** 4 - (s_star / max(gap, 0.05)) ** 2)
            if a < acc:
                acc, self.reason = a, why
        return np.array([steer, self._throttle(acc, v, z)], dtype=np.float32)

    def _throttle(self, acc: float, v: float, z: Perception) -> float:
        """Map a wanted acceleration to the env's throttle (brake below 0.005)."""
        ego = self.env.unwrapped.ego_params
        drag = ego.max_accel / ego.max_speed
        if acc < -max(1.2, drag * v + 0.5) or (v < 0.2 and acc < 0.0):
            return 0.0  # brake
        return float(np.clip((acc + drag * v) / ego.max_accel, BRAKE_THRESHOLD, 1.0))

    def _light_leaders(self, u, s0: float, v: float, z: Perception) -> list:
        p = self.params
        out = []
        for s_stop, j, arm in u.route.stop_lines:
            gap = s_stop - s0 - u.ego_params.length / 2 - p.stop_margin
            if s_stop < s0 - 0.5 or gap > p.horizon:
                continue
            state = u.lights[u.town.junction_names.index(j), arm]
            if state == RED or (state == AMBER and gap > v * v / (2 * 0.8 * z.brake_decel) - 1.0):
                if gap > -u.ego_params.length / 2:  # not yet past it
                    out.append((gap, 0.0, "light"))
            break
        return out

    def _vehicle_leaders(self, z: Perception, s0: float, route, offset_fn) -> list:
        p = self.params
        if not len(z.npc_xy):
            return []
        near = np.linalg.norm(z.npc_xy - z.ego_xy, axis=1) < p.horizon + 10
        if not near.any():
            return []
        s, d = route.polyline.project_many(z.npc_xy[near], s0, s0 + p.horizon)
        _, hr = route.polyline.at(s)
        rel_h = wrap_to_pi(z.npc_heading[near] - hr)
        ahead = s - s0 > 0.5
        in_lane = np.abs(d - offset_fn(s)) < p.vehicle_corridor
        same_way = np.cos(rel_h) > -0.3  # not an oncoming car in its own lane
        k = ahead & in_lane & same_way
        gaps = s[k] - s0 - (self.env.unwrapped.ego_params.length + NPC_LENGTH) / 2
        vl = z.npc_speed[near][k] * np.maximum(np.cos(rel_h[k]), 0.0)
        return [(float(g), float(w), "vehicle") for g, w in zip(gaps, vl, strict=True)]

    def _pedestrian_leaders(self, z: Perception, s0: float, route, offset_fn, v: float) -> tuple[list, bool]:
        p = self.params
        live = (z.ped_state == Pedestrians.WALKING) | (z.ped_state == Pedestrians.WAITING)
        if not live.any():
            return [], False
        idx = np.flatnonzero(live & (np.linalg.norm(z.ped_xy - z.ego_xy, axis=1) < p.horizon + 10))
        if not len(idx):
            return [], False
        s, d = route.polyline.project_many(z.ped_xy[idx], s0 - 5.0, s0 + p.horizon)
        _, hr = route.polyline.at(s)
        vel = z.ped_velocity[idx]
        vd = -vel[:, 0] * np.sin(hr) + vel[:, 1] * np.cos(hr)  # lateral speed in the route frame
        rel = d - offset_fn(s)
        ahead = s - s0 > -2.0
        walking = z.ped_state[idx] == Pedestrians.WALKING
        t_arrive = np.maximum(s - s0, 0.0) / max(v, 1.0)
        rel_future = rel + vd * (t_arrive + 1.5)
        inside = np.abs(rel) < p.corridor + 0.8
        entering = (np.sign(rel) != np.sign(rel_future)) | (np.abs(rel_future) < p.corridor + 0.8)
        not_left = ~((np.abs(rel) > p.corridor) & (rel * vd > 0))  # walking away on the far side
        yield_ = ahead & walking & (inside | entering) & not_left
        gaps = s[yield_] - s0 - self.env.unwrapped.ego_params.length / 2 - p.ped_stop_gap
        caution = bool(np.any(ahead & ~walking & (np.abs(rel) < 9.0) & (s - s0 < 40.0)))
        return [(float(g), 0.0, "pedestrian") for g in gaps], caution

    def _crossing_leaders(self, z: Perception, s0: float, route, offset_fn, v: float) -> list:
        """Cars whose predicted path meets ours within the horizon (red-light runners, cars in junctions).

        Each NPC is predicted along its own lanes (the one it is on and the next it will take) at
        constant speed; the ego along its path at its current speed (at least 3 m/s). Cars following
        in our lane are left to the IDM; cars behind us are ignored.
        """
        p = self.params
        town = self.env.unwrapped.town
        if not len(z.npc_xy):
            return []
        lon, _ = to_local(z.npc_xy[:, 0] - z.ego_xy[0], z.npc_xy[:, 1] - z.ego_xy[1], z.ego_heading)
        near = np.flatnonzero((np.linalg.norm(z.npc_xy - z.ego_xy, axis=1) < 40.0) & (lon > -2.0))
        if not len(near):
            return []
        s_r, d_r = route.polyline.project_many(z.npc_xy[near], s0 - 5.0, s0 + 45.0)
        _, h_r = route.polyline.at(s_r)
        following = (np.abs(d_r - offset_fn(s_r)) < p.vehicle_corridor) & (
            np.cos(wrap_to_pi(z.npc_heading[near] - h_r)) > 0.8
        )
        near = near[~following]
        if not len(near):
            return []
        ts = np.linspace(0.0, p.crossing_horizon, 13)
        s_ego = s0 + max(v, 3.0) * ts
        pe, he = route.polyline.at(s_ego)
        pe = pe + offset_fn(s_ego)[:, None] * np.stack([-np.sin(he), np.cos(he)], 1)
        lane = np.repeat(z.npc_lane[near][:, None], len(ts), 1)
        sn = z.npc_s[near][:, None] + z.npc_speed[near][:, None] * ts[None, :]
        over = sn > town.lane_length[lane]
        sn = np.where(over, sn - town.lane_length[lane], sn)
        lane = np.where(over, z.npc_next[near][:, None], lane)
        pn, _ = town.pose(lane.ravel(), sn.ravel())
        dist = np.linalg.norm(pn.reshape(len(near), len(ts), 2) - pe[None], axis=2)
        hit = (dist < 2.7).any(axis=0)  # cars pass 3.5 m apart in opposite lanes
        if not hit.any():
            return []
        k = int(np.argmax(hit))
        return [(max(0.0, float(s_ego[k] - s0) - 7.0), 0.0, "crossing")]

    def _obstacle_plan(self, z: Perception, s0: float, route) -> tuple[Callable, float | None]:
        """Lateral offset profile around blocking obstacles ahead, or the gap to stop behind one."""
        p = self.params
        u = self.env.unwrapped
        none = (lambda s: np.zeros_like(np.asarray(s, dtype=float)), None)
        blocking = np.flatnonzero(z.obstacle_blocking)
        if not len(blocking):
            return none
        s, d = route.polyline.project_many(z.obstacle_xy[blocking], s0 - 15.0, s0 + p.horizon + 20)
        length, width = z.obstacle_size
        ok = (s - s0 > -length) & (s - s0 < p.horizon) & np.isfinite(s)
        if not ok.any():
            return none
        k = int(np.argmin(np.where(ok, s, np.inf)))
        s_obs, d_obs = float(s[k]), float(d[k])
        inner = d_obs - width / 2  # the obstacle's edge nearest the route's centre line
        need = min(0.0, inner - u.ego_params.width / 2 - p.obstacle_clearance)
        start, end = s_obs - length / 2 - 14.0, s_obs + length / 2 + 8.0

        def offset(q):
            q = np.asarray(q, dtype=float)
            ramp_in = np.clip((q - start) / 10.0, 0.0, 1.0)
            ramp_out = np.clip((end + 8.0 - q) / 8.0, 0.0, 1.0)
            return need * np.minimum(ramp_in, ramp_out)

        if need == 0.0:
            return none
        # go when already alongside, when the swerve stays clear of the oncoming lane's cars, or when
        # no oncoming car reaches the passing zone before we are through; otherwise wait behind it
        lane_w = u.town.layout.lane_width
        stays_clear = need - u.ego_params.width / 2 > -(lane_w - NPC_WIDTH / 2) + 0.4
        committed = s0 > s_obs - length / 2 - 4.0
        if committed or stays_clear or self._oncoming_clear(z, s0, s_obs + length / 2 + 6.0, route):
            return offset, None
        gap = s_obs - length / 2 - s0 - u.ego_params.length / 2 - 4.0
        return none[0], gap

    def _oncoming_clear(self, z: Perception, s0: float, s_end: float, route) -> bool:
        """No oncoming car is in, or reaches, the stretch ``[s0, s_end]`` before we are through it."""
        p = self.params
        if not len(z.npc_xy):
            return True
        s, d = route.polyline.project_many(z.npc_xy, s0 - 5.0, s0 + p.bypass_view + 20)
        _, hr = route.polyline.at(s)
        oncoming = (d < -1.0) & (d > -6.5) & (np.cos(wrap_to_pi(z.npc_heading - hr)) < 0)
        t_pass = (s_end - s0) / max(z.speed, 4.0) + 2.0
        reach = s - z.npc_speed * t_pass  # where each car will be when we are through
        conflict = oncoming & np.isfinite(s) & (reach < s_end + 5.0) & (s > s0 - 5.0)
        return not bool(np.any(conflict))


class ControlPrior(Protocol):
    """Any prior usable with :class:`PriorInfoWrapper`: ``reset(seed)`` and ``__call__() -> dict``."""

    def reset(self, seed: int | None = None) -> None: ...

    def __call__(self) -> dict[str, Any]: ...


class SparseExpert:
    """The dense expert queried every ``interval_m`` metres of driving (the paper's control prior).

    ``mode="hold"`` holds the last query's command in between; ``mode="gap"`` gives no prior in between
    (its ``std`` is infinite there, so a product of Gaussians falls back on the other factor; as a
    driver it still holds the last command). A query also happens every ``standstill_requery_s``
    seconds while the ego stands still, or a held brake would never be released.

    Each query runs the dense expert on ``n_samples`` noisy copies of its measurements (noise std:
    ``noise_scale`` x the weather's position noise) plus the noise-free one when ``n_samples == 1``;
    ``mean`` is the prior's mu_psi, ``sample_std`` the spread across samples. ``sigma`` (the paper's
    sigma_psi, a hyper-parameter in the agent's normalised action units) is what ``__call__`` reports as
    ``std`` in ``hold`` mode and at query points.
    """

    MODES = ("hold", "gap")

    def __init__(self, env: gym.Env, interval_m: float = 5.0, mode: str = "hold", n_samples: int = 8,
                 sigma: float = 0.01, noise_scale: float = 1.0, standstill_requery_s: float = 1.0,
                 params: ExpertParams | None = None, seed: int | None = None) -> None:  # fmt: skip
        if not (isinstance(interval_m, int | float) and np.isfinite(interval_m) and interval_m > 0):
            raise ValueError(f"interval_m: bad value {interval_m!r}; allowed: a number of metres > 0")
        if mode not in self.MODES:
            raise ValueError(f"mode: bad value {mode!r}; allowed: {list(self.MODES)}")
        if not (isinstance(n_samples, int) and not isinstance(n_samples, bool) and n_samples >= 1):
            raise ValueError(f"n_samples: bad value {n_samples!r}; allowed: an integer >= 1")
        if not (isinstance(sigma, int | float) and np.isfinite(sigma) and sigma > 0):
            raise ValueError(f"sigma: bad value {sigma!r}; allowed: a number > 0")
        if not (isinstance(noise_scale, int | float) and np.isfinite(noise_scale) and noise_scale >= 0):
            raise ValueError(f"noise_scale: bad value {noise_scale!r}; allowed: a number >= 0")
        self.env = env
        self.dense = DenseExpert(env, params)
        self.interval_m, self.mode, self.n_samples = float(interval_m), mode, n_samples
        self.sigma, self.noise_scale, self.standstill_requery_s = float(sigma), float(noise_scale), standstill_requery_s
        self.rng = np.random.default_rng(seed)
        self._clear()

    def _clear(self) -> None:
        self.mean = np.zeros(2, dtype=np.float32)
        self.sample_std = np.zeros(2, dtype=np.float32)
        self.fresh = False
        self._odometer = 0.0
        self._last_xy: np.ndarray | None = None
        self._next_query = 0.0
        self._last_query_time = -np.inf
        self.query_odometer: list[float] = []  # odometer [m] at each distance-triggered query
        self.standstill_queries = 0

    def reset(self, seed: int | None = None) -> None:
        """Forget the held command; call after ``env.reset`` (the wrapper does)."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self._clear()

    def query(self) -> tuple[np.ndarray, np.ndarray]:
        """Monte Carlo estimate of the dense expert's action: ``(mean, sample std)``."""
        z = Perception.from_env(self.env)
        if self.n_samples == 1 or self.noise_scale == 0.0:
            a = self.dense.plan(z)
            return a.astype(np.float32), np.zeros(2, dtype=np.float32)
        std = self.noise_scale * self.env.unwrapped.weather.position_noise
        acts = np.array([self.dense.plan(z.noisy(self.rng, std)) for _ in range(self.n_samples)])
        return acts.mean(0).astype(np.float32), acts.std(0, ddof=1).astype(np.float32)

    def update(self) -> bool:
        """Advance the odometer to the env's current state and query if due; returns ``fresh``."""
        u = self.env.unwrapped
        xy = u.ego[:2].copy()
        if self._last_xy is not None:
            self._odometer += float(np.hypot(*(xy - self._last_xy)))
        self._last_xy = xy
        due = self._odometer >= self._next_query
        standstill = not due and u.ego[3] < 0.3 and u.time - self._last_query_time >= self.standstill_requery_s - 1e-9
        if due or standstill:
            self.mean, self.sample_std = self.query()
            self._last_query_time = u.time
            if due:
                self.query_odometer.append(self._odometer)
                self._next_query = self._odometer + self.interval_m
            else:
                self.standstill_queries += 1
        self.fresh = bool(due or standstill)
        return self.fresh

    def __call__(self) -> dict[str, Any]:
        """The prior at the env's current state: ``{"mean", "std", "fresh", "sample_std"}``."""
        fresh = self.update()
        std = np.full(2, self.sigma, dtype=np.float32)
        if self.mode == "gap" and not fresh:
            std = np.full(2, np.inf, dtype=np.float32)
        return {"mean": self.mean.copy(), "std": std, "fresh": fresh, "sample_std": self.sample_std.copy()}

    def act(self) -> np.ndarray:
        """Drive: the held (or fresh) command."""
        self.update()
        return self.mean.copy()

    def mean_query_interval(self) -> float:
        """Mean distance [m] between consecutive distance-triggered queries of this episode."""
        q = np.asarray(self.query_odometer)
        return float(np.diff(q).mean()) if len(q) > 1 else float("nan")


class PriorInfoWrapper(gym.Wrapper):
    """Puts ``prior()`` into ``info["prior"]`` on reset and on every step, for any env and any prior.

    ``prior`` is a callable returning a dict with at least ``mean``, ``std`` (arrays of the action's
    shape) and ``fresh`` (bool) for the env's current state; if it has ``reset(seed)``, that is called
    after each ``env.reset``. The prior is evaluated after the env moved, so ``info["prior"]`` is the
    prior for the *next* action.
    """

    def __init__(self, env: gym.Env, prior: ControlPrior | Callable[[], dict[str, Any]]) -> None:
        super().__init__(env)
        self.prior = prior

    def _prior(self) -> dict[str, Any]:
        out = dict(self.prior())
        for key in ("mean", "std", "fresh"):
            if key not in out:
                raise ValueError(f"prior output: missing key {key!r}; a prior returns mean, std and fresh")
        return out

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        if hasattr(self.prior, "reset"):
            self.prior.reset(seed)
        info["prior"] = self._prior()
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["prior"] = self._prior()
        return obs, reward, terminated, truncated, info
