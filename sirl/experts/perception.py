"""What the dense expert perceives: its tuning (:class:`ExpertParams`) and the world (:class:`Perception`).

A :class:`Perception` holds the ego in the route's frame and the other agents in the world frame, read from
the env (:meth:`Perception.from_env`); :meth:`Perception.noisy` draws Gaussian measurement noise on it, one
copy or ``k`` copies batched on a leading axis (the sparse expert's Monte Carlo samples).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import gymnasium as gym
import numpy as np


@dataclass(frozen=True)
class ExpertParams:
    """Tuning of the dense expert (units in brackets)."""

    cruise_speed: float = 9.0  # [m/s]
    lateral_accel: float = 2.0  # [m/s^2] comfortable in curves
    comfort_decel: float = 2.5  # [m/s^2] planned braking
    max_accel: float = 2.0  # [m/s^2]
    lookahead_time: float = 0.9  # [s] pure pursuit look-ahead per m/s
    lookahead_min: float = 4.5  # [m]
    stop_margin: float = 1.5  # [m] front bumper to stop line
    min_gap: float = 3.0  # [m] to a leader at standstill
    time_headway: float = 1.2  # [s]
    corridor: float = 1.9  # [m] half-width of the path corridor for pedestrians and crossing cars
    vehicle_corridor: float = 2.3  # [m] |lateral| under which a car ahead is in our lane
    ped_stop_gap: float = 3.0  # [m] front bumper to a yielded-to pedestrian
    caution_speed: float = 6.0  # [m/s] near pedestrians waiting at the kerb
    obstacle_clearance: float = 0.6  # [m] side clearance when passing an obstacle
    squeeze_clearance: float = 0.35  # [m] the least side clearance, passing slowly, when oncoming cars leave no more
    squeeze_speed: float = 3.0  # [m/s]
    bypass_view: float = 90.0  # [m] oncoming lane that must be clear to go around an obstacle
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
        self, rng: np.random.Generator, others_std: float, scale: float = 1.0, k: int | None = None
    ) -> Perception:
        """A copy with Gaussian measurement noise, every std multiplied by ``scale``.

        ``others_std`` [m] on the positions of cars, pedestrians and obstacles (the weather's); the ego's
        own localisation gets 0.1 m, 0.01 rad and 0.1 m/s; other cars' headings 0.05 rad, speeds 0.3 m/s.
        With ``k``, ``k`` independent noisy copies as one *batched* perception: every noisy field gets a
        leading axis of ``k`` (the rest is shared), all drawn at once; :meth:`DenseExpert.plan_batch` takes it.
        """
        c = () if k is None else (k,)
        sd = scale

        def noise(std: float, shape: tuple[int, ...]) -> np.ndarray:
            return rng.normal(0.0, std * sd, c + shape)

        return replace(
            self,
            ego_xy=self.ego_xy + noise(0.1, (2,)),
            ego_heading=self.ego_heading + noise(0.01, ()),
            speed=np.maximum(0.0, self.speed + noise(0.1, ())),
            npc_xy=self.npc_xy + noise(others_std, self.npc_xy.shape),
            npc_heading=self.npc_heading + noise(0.05, self.npc_heading.shape),
            npc_speed=np.maximum(0.0, self.npc_speed + noise(0.3, self.npc_speed.shape)),
            npc_s=self.npc_s + noise(others_std, self.npc_s.shape),
            ped_xy=self.ped_xy + noise(others_std, self.ped_xy.shape),
            obstacle_xy=self.obstacle_xy + noise(others_std, self.obstacle_xy.shape),
        )

    @staticmethod
    def stack(zs: list[Perception]) -> Perception:
        """Perceptions of one scene as one batched perception (the noisy fields stacked on a new axis 0)."""
        return replace(zs[0], **{f: np.stack([np.asarray(getattr(z, f)) for z in zs]) for f in _SAMPLED})


_SAMPLED = ("ego_xy", "ego_heading", "speed", "npc_xy", "npc_heading", "npc_speed", "npc_s", "ped_xy", "obstacle_xy")
