"""``sirl/Town-v0``: drive a route through the town with lights, pedestrians, obstacles and traffic."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from highway_env.envs.common.abstract import AbstractEnv
from highway_env.road.road import Road
from highway_env.vehicle.kinematics import Vehicle

from sirl.envs import observation as ob
from sirl.envs.config import (
    OBSTACLES_PER_M,
    PEDESTRIANS_PER_M,
    RED_LIGHT_RUNNER_SHARE,
    TRAFFIC,
    WEATHERS,
    resolve_count,
    validate_config,
)  # fmt: skip
from sirl.envs.dynamics import RED, EgoParams, driving_score, ego_step, light_states
from sirl.envs.geometry import rectangle_corners, rectangles_overlap, to_local, wrap_to_pi
from sirl.envs.town import Route, TownMap, default_town
from sirl.envs.traffic import (
    NPC_LENGTH,
    NPC_WIDTH,
    PARKED_LENGTH,
    PARKED_WIDTH,
    PED_SIZE,
    Obstacles,
    Pedestrians,
    Traffic,
    route_slots,
)  # fmt: skip
from sirl.errors import InputError

METRIC_KEYS = (
    "total_reward", "route_completion", "outside_route_lanes", "collisions", "collisions_vehicle",
    "collisions_pedestrian", "collisions_static", "red_lights", "driving_score", "distance_m", "steps",
)  # fmt: skip


class EgoVehicle(Vehicle):
    """The ego as a highway-env ``Vehicle`` (for rendering and highway-env tooling).

    Its state is written by :class:`TownEnv`; it has no behaviour of its own.
    """

    LENGTH, WIDTH = EgoParams.length, EgoParams.width

    def act(self, action=None) -> None:  # the env drives it
        pass

    def step(self, dt: float) -> None:
        pass


class TownEnv(AbstractEnv):
    """Drive a route of the town with continuous (steer, throttle) actions.

    See the README for the config keys, the observation table, the reward and the
    metrics. ``info["metrics"]`` holds the running episode metrics at every step.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(self, config: dict | None = None, render_mode: str | None = None, town: TownMap | None = None):
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(
                f"render_mode: bad value {render_mode!r}; allowed: {[None, *self.metadata['render_modes']]}"
            )
        self.town = town or default_town()
        self.ego_params = EgoParams()
        self._renderer = None
        self.render_overlay: dict = {}  # extra readout lines of render() (e.g. SIRL's fusion weight w)
        super().__init__(config, render_mode)

    # -- configuration and spaces -------------------------------------------------------
    @classmethod
    def default_config(cls) -> dict:
        from sirl.envs.config import default_config

        return default_config()

    def configure(self, config: dict | None) -> None:
        config = {} if config is None else config  # anything but a dict: validate_config names `config`
        self.config = validate_config({**self.config, **config} if isinstance(config, dict) else config)

    def define_spaces(self) -> None:
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(ob.OBS_SIZE,), dtype=np.float32)
        self.action_space = spaces.Box(np.array([-1.0, 0.0], dtype=np.float32), np.array([1.0, 1.0], dtype=np.float32))

    # -- episode ------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        gym.Env.reset(self, seed=seed)
        previous = self.config
        if options and "config" in options:
            self.configure(options["config"])
        self.time = 0.0
        self.done = False
        try:
            self._reset()
        except Exception:  # a config that validates but cannot be built (e.g. a route through unknown nodes)
            self.config = previous  # the next reset() works again
            raise
        self._terminated = False
        obs = self._observe()
        info = self._info()
        if self.render_mode == "human":
            self.render()
        return obs, info

    def _reset(self) -> None:
        c, rng = self.config, self.np_random
        self.route: Route = self.town.named_route(c["route"], rng)
        wname = c["weather"] if c["weather"] != "random" else list(WEATHERS)[rng.integers(len(WEATHERS))]
        self.weather_name, self.weather = wname, WEATHERS[wname]
        self.dt = 1.0 / c["simulation_frequency"]
        self.frames = c["simulation_frequency"] // c["policy_frequency"]
        n_j = len(self.route.junctions)
        self.time_limit = c["time_limit_s"] or 60.0 + 45.0 * n_j + self.route.length / 5.0
        # lights
        cycle = (c["light_green_s"] + c["light_amber_s"] + c["light_all_red_s"]) * self.town.junction_arms
        self.light_offsets = rng.uniform(0.0, 1.0, len(cycle)) * cycle
        self.lights = self._lights()
        # ego at the route start
        (xy,), (h,) = self.route.polyline.at(np.array([0.0]))
        self.ego = np.array([xy[0], xy[1], h, 0.0])
        self.last_action = np.zeros(2)
        self.road = Road(network=self.town.network, vehicles=[], road_objects=[], np_random=rng)
        self.vehicle = EgoVehicle(None, xy, h, 0.0)
        self.vehicle.road = self.road
        self.road.vehicles.append(self.vehicle)
        self._hint, self.route_s, self.lateral, self.heading_error = 0, 0.0, 0.0, 0.0
        self.progress = 0.0
        self._next_stop = 0
        # static obstacles and pedestrians along the route
        self._place_obstacles_and_pedestrians()
        # traffic
        n_npc = TRAFFIC[c["traffic"]]
        n_run = resolve_count(c["red_light_runners"], n_npc, RED_LIGHT_RUNNER_SHARE, minimum=1 if n_npc else 0)
        self.traffic = Traffic(self.town, rng, n_npc, n_run)
        self.traffic.add_nudges(self.obstacles)
        if n_npc:
            avoid = self.route.polyline.at(np.linspace(0.0, 40.0, 9))[0]
            self.traffic.place(np.arange(n_npc), self.ego[:2], 20.0, Traffic.ACTIVE_RADIUS, avoid)
        # metrics
        self.m = dict.fromkeys(METRIC_KEYS, 0)
        self.m.update(
            total_reward=0.0, route_completion=0.0, outside_route_lanes=0.0, driving_score=0.0, distance_m=0.0
        )
        self._outside_m = 0.0
        self._contact_npc = np.zeros(n_npc, dtype=bool)
        self._contact_obs = np.zeros(len(self.obstacles), dtype=bool)
        self.step_events: dict[str, int] = {}
        self.collision_log: list[dict] = []  # one entry per counted collision, for explaining them

    def _place_obstacles_and_pedestrians(self) -> None:
        c, rng, r = self.config, self.np_random, self.route
        w = self.town.layout.lane_width
        n_block = resolve_count(c["obstacles"], r.length, OBSTACLES_PER_M)
        n_ped = resolve_count(c["pedestrians"], r.length, PEDESTRIANS_PER_M, minimum=2)
        ox, oy, oh, ob_ = [], [], [], []
        block_s = route_slots(r, self.town, n_block, rng, 60.0, [])
        for s in block_s:
            (p,), (h,) = r.polyline.at(np.array([s]))
            protrusion = rng.uniform(0.8, 1.6)  # [m] into the lane, from the kerb
            lat = w / 2 - protrusion + PARKED_WIDTH / 2
            ox.append(p[0] - np.sin(h) * lat)
            oy.append(p[1] + np.cos(h) * lat)
            oh.append(h + rng.normal(0, 0.05))
            ob_.append(True)
        kinds = ["occluded", "midblock", "crosswalk"]
        ped_kind = [kinds[k] for k in rng.choice(3, size=n_ped, p=[0.4, 0.3, 0.3])]
        n_cross = sum(k == "crosswalk" for k in ped_kind)
        cross_s = route_slots(r, self.town, n_cross, rng, 30.0, [], near_junction=True)
        mid_s = route_slots(r, self.town, n_ped - len(cross_s), rng, 35.0, block_s)
        slots = [*cross_s, *mid_s]
        ped_kind = ["crosswalk"] * len(cross_s) + [k for k in ped_kind if k != "crosswalk"][: len(mid_s)]
        ped_kind += ["midblock"] * (len(slots) - len(ped_kind))
        starts, ends, speeds, triggers = [], [], [], []
        right_kerb, left_kerb = w / 2 + 1.5, -1.5 * w - 1.5
        for s, kind in zip(slots, ped_kind, strict=True):
            (p,), (h,) = r.polyline.at(np.array([s]))
            normal = np.array([-np.sin(h), np.cos(h)])
            from_right = kind == "occluded" or rng.random() < 0.5
            a, b = (right_kerb, left_kerb) if from_right else (left_kerb, right_kerb)
            starts.append(p + a * normal)
            ends.append(p + b * normal)
            speeds.append(rng.uniform(1.0, 1.8))
            triggers.append(s - rng.uniform(15.0, 35.0))
            if kind == "occluded":  # a parked car at the kerb between the ego and the pedestrian
                (q,), (hq,) = r.polyline.at(np.array([s - PARKED_LENGTH / 2 - 1.2]))
                lat = w / 2 + PARKED_WIDTH / 2 + 0.2
                ox.append(q[0] - np.sin(hq) * lat)
                oy.append(q[1] + np.cos(hq) * lat)
                oh.append(hq)
                ob_.append(False)
        self.obstacles = Obstacles(np.array(ox), np.array(oy), np.array(oh), np.array(ob_, dtype=bool))
        self.peds = Pedestrians(
            np.array(starts).reshape(-1, 2),
            np.array(ends).reshape(-1, 2),
            np.array(speeds),
            np.array(triggers),
            ped_kind,
        )

    # -- dynamics -----------------------------------------------------------------------
    def _lights(self) -> np.ndarray:
        c = self.config
        return light_states(
            self.time,
            self.light_offsets,
            self.town.junction_arms,
            c["light_green_s"],
            c["light_amber_s"],
            c["light_all_red_s"],
        )

    def _ego_for_traffic(self) -> dict:
        on_route = abs(self.lateral) < self.town.layout.lane_width / 2
        lane, lane_s = -1, 0.0
        if on_route:
            k = int(np.searchsorted(self.route.lane_start_s, self.route_s, side="right")) - 1
            lane, lane_s = self.route.lane_ids[k], self.route_s - self.route.lane_start_s[k]
        _, _, h, v = self.ego
        return {
            "xy": self.ego[:2], "heading": h, "velocity": np.array([v * np.cos(h), v * np.sin(h)]), "speed": v,
            "lane": lane, "lane_s": lane_s, "length": self.ego_params.length, "width": self.ego_params.width,
            "respawn_min": max(70.0, self.weather.sensing_range + 10.0), "avoid": self.ego[:2][None, :],
        }  # fmt: skip

    def _track_route(self) -> None:
        s, lat, _, self._hint = self.route.polyline.project(self.ego[:2], self._hint)
        (_,), (h,) = self.route.polyline.at(np.array([s]))
        self.route_s, self.lateral = s, lat
        self.heading_error = float(wrap_to_pi(self.ego[2] - h))
        self.progress = max(self.progress, s)

    def _collisions(self) -> None:
        p = self.ego_params
        ego_rect = rectangle_corners(self.ego[0], self.ego[1], self.ego[2], p.length, p.width)
        ev = self.step_events
        # vehicles
        if self.traffic.n:
            self._contact_npc &= ~self.traffic.respawned
            near = np.linalg.norm(self.traffic.xy - self.ego[:2], axis=1) < 6.0
            contact = np.zeros(self.traffic.n, dtype=bool)
            if near.any():
                t = self.traffic
                rects = rectangle_corners(t.xy[near, 0], t.xy[near, 1], t.heading[near], NPC_LENGTH, NPC_WIDTH)
                contact[near] = rectangles_overlap(ego_rect[None], rects)
            new = contact & ~self._contact_npc
            if new.any():
                ev["collisions_vehicle"] = ev.get("collisions_vehicle", 0) + int(new.sum())
                t = self.traffic
                for k in np.flatnonzero(new):
                    self._log_collision("vehicle", t.xy[k], t.v[k], runner=bool(t.runner[k]))
                self.ego[3] = 0.0
                self.traffic.v[new] = 0.0
            self._contact_npc = contact
        # pedestrians
        live = self.peds.state != Pedestrians.HIT
        if len(self.peds) and live.any():
            near = live & (np.linalg.norm(self.peds.pos - self.ego[:2], axis=1) < 4.0)
            if near.any():
                rects = rectangle_corners(self.peds.pos[near, 0], self.peds.pos[near, 1], 0.0, PED_SIZE, PED_SIZE)
                hit = np.zeros(len(self.peds), dtype=bool)
                hit[near] = rectangles_overlap(ego_rect[None], rects)
                if hit.any():
                    ev["collisions_pedestrian"] = ev.get("collisions_pedestrian", 0) + int(hit.sum())
                    for k in np.flatnonzero(hit):
                        self._log_collision(
                            "pedestrian", self.peds.pos[k], self.peds.speed[k], scenario=self.peds.kind[k]
                        )
                    self.peds.state[hit] = Pedestrians.HIT
        # static obstacles
        if len(self.obstacles):
            o = self.obstacles
            near = np.hypot(o.x - self.ego[0], o.y - self.ego[1]) < 6.0
            contact = np.zeros(len(o), dtype=bool)
            if near.any():
                rects = rectangle_corners(o.x[near], o.y[near], o.heading[near], o.length, o.width)
                contact[near] = rectangles_overlap(ego_rect[None], rects)
            new = contact & ~self._contact_obs
            if new.any():
                ev["collisions_static"] = ev.get("collisions_static", 0) + int(new.sum())
                for k in np.flatnonzero(new):
                    self._log_collision("static", np.array([o.x[k], o.y[k]]), 0.0, blocking=bool(o.blocking[k]))
                self.ego[3] = 0.0
            self._contact_obs = contact

    def _log_collision(self, kind: str, xy: np.ndarray, other_speed: float, **extra) -> None:
        """Record who hit whom: the other agent's position in the ego's frame tells front, rear or side."""
        lon, lat = to_local(xy[0] - self.ego[0], xy[1] - self.ego[1], self.ego[2])
        where = "front" if lon > 1.5 else "rear" if lon < -1.5 else "side"
        self.collision_log.append({
            "time_s": round(float(self.time), 2), "kind": kind, "where": where, "ego_speed": float(self.ego[3]),
            "other_speed": float(other_speed), "rel_x": float(lon), "rel_y": float(lat), "route_s": float(self.route_s),
            **extra,
        })  # fmt: skip

    def _check_red_light(self, s_before: float) -> None:
        stops = self.route.stop_lines
        while self._next_stop < len(stops) and stops[self._next_stop][0] <= self.route_s:
            s_stop, j, arm = stops[self._next_stop]
            self._next_stop += 1
            near_route = abs(self.lateral) < self.town.layout.lane_width
            jid = self.town.junction_id[j]
            if s_before < s_stop and near_route and self.lights[jid, arm] == RED:
                self.step_events["red_lights"] = self.step_events.get("red_lights", 0) + 1

    def _simulate(self, action: np.ndarray) -> None:
        steer, throttle = float(action[0]), float(action[1])
        w = self.weather
        for _ in range(self.frames):
            before = self.ego[:2].copy()
            s_before = self.route_s
            self.ego = ego_step(self.ego, steer, throttle, self.dt, self.ego_params, w.friction, w.brake_decel)
            self.time += self.dt
            self.lights = self._lights()
            self._track_route()
            self.peds.step(self.dt, self.progress)
            walking = self.peds.state == Pedestrians.WALKING
            self.traffic.step(
                self.dt, self.lights, self._ego_for_traffic(), self.peds.pos[walking], self.peds.velocity[walking]
            )
            self._collisions()
            self._check_red_light(s_before)
            moved = float(np.hypot(*(self.ego[:2] - before)))
            self.m["distance_m"] += moved
            if abs(self.lateral) > self.town.layout.lane_width / 2:
                self._outside_m += moved

    def step(self, action) -> tuple[np.ndarray, float, bool, bool, dict]:
        """One policy step. After ``terminated`` the episode is over: ``step`` raises ``RuntimeError`` until
        ``reset()`` (it would otherwise pay the completion bonus again on every step); after ``truncated`` only
        the time limit has passed and stepping on is allowed, as before."""
        if getattr(self, "_terminated", False):
            raise RuntimeError("step() after the episode terminated; call reset() first")
        raw = np.asarray(action)
        if raw.shape != (2,) or raw.dtype.kind not in "fiu":  # not complex, bool, text or a (2, 1) array
            shown = raw.tolist() if raw.size <= 8 else "an array"  # one line, whatever the array
            raise InputError(f"action: bad value {shown!r} (shape {raw.shape}, dtype {raw.dtype}); allowed: 2 real "
                             "numbers, shape (2,): (steer, throttle)")  # fmt: skip
        a = raw.astype(float)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action: must be finite, got {a.tolist()}")
        a = np.clip(a, self.action_space.low, self.action_space.high)
        self.last_action = a
        self.step_events = {}
        self._simulate(a)
        for k, v in self.step_events.items():
            self.m[k] += v
        self.m["collisions"] = (
            self.m["collisions_vehicle"] + self.m["collisions_pedestrian"] + self.m["collisions_static"]
        )
        c = self.config
        deviates = (
            abs(self.lateral) > c["deviation_threshold_m"] or abs(self.heading_error) > c["heading_threshold_rad"]
        )
        reward = -c["deviation_penalty"] if deviates else 0.0
        arrived = self.progress >= self.route.length - 0.5
        if arrived:
            reward += c["completion_bonus"]
        terminated = bool(
            arrived or abs(self.lateral) > c["termination_deviation_m"]
            or (c["terminate_on_collision"] and self.m["collisions"] > 0)
        )  # fmt: skip
        truncated = bool(not terminated and self.time >= self.time_limit - 1e-9)
        self._terminated = terminated
        self.m["total_reward"] += reward
        self.m["steps"] += 1
        self._sync_vehicle()
        obs = self._observe()
        info = self._info()
        info["deviates"] = deviates
        if self.render_mode == "human":
            self.render()
        return obs, float(reward), terminated, truncated, info

    # -- observation, info --------------------------------------------------------------
    def _observe(self) -> np.ndarray:
        return ob.build_observation(self)

    def pedestrian_visible(self) -> np.ndarray:
        """Which pedestrians the ego can see now (range and line of sight; no noise)."""
        return ob.pedestrian_visible(self)

    def _info(self, obs=None, action=None) -> dict:
        m = self.m
        L = max(self.route.length - 0.5, 1e-6)
        m["route_completion"] = float(min(100.0, 100.0 * self.progress / L))
        m["outside_route_lanes"] = float(100.0 * self._outside_m / m["distance_m"]) if m["distance_m"] > 0 else 0.0
        m["driving_score"] = driving_score(
            m["route_completion"],
            m["collisions_pedestrian"],
            m["collisions_vehicle"],
            m["collisions_static"],
            m["red_lights"],
        )
        return {
            "metrics": dict(m),
            "route": self.route.name,
            "weather": self.weather_name,
            "lateral_error_m": float(self.lateral),
            "heading_error_rad": float(self.heading_error),
            "speed": float(self.ego[3]),
            "events": dict(self.step_events),
        }

    # -- rendering ----------------------------------------------------------------------
    def _sync_vehicle(self) -> None:
        self.vehicle.position = self.ego[:2].copy()
        self.vehicle.heading = float(self.ego[2])
        self.vehicle.speed = float(self.ego[3])
        self.vehicle.action = {"steering": float(self.last_action[0]) * self.ego_params.max_steer, "acceleration": 0.0}

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' to gymnasium.make")
            return None
        from sirl.envs.render import TownRenderer

        if self._renderer is None:
            self._renderer = TownRenderer(self)
        self._sync_vehicle()
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # keep gymnasium's checker and copies happy
    def __deepcopy__(self, memo: dict[int, Any]):
        raise TypeError("TownEnv is not meant to be deep-copied; make a new env with the same config and seed")
