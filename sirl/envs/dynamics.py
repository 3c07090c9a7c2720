"""Pure dynamics: the ego's kinematic bicycle, IDM car following and light phases.

Every function here is side-effect free and works on plain floats or numpy
arrays, so it can be tested against hand-derived values.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sirl.envs.geometry import wrap_to_pi

GREEN, AMBER, RED = 0, 1, 2
LIGHT_NAMES = {GREEN: "green", AMBER: "amber", RED: "red"}
BRAKE_THRESHOLD = 0.005  # the paper: brake when throttle < 0.005
G = 9.81  # [m/s^2]


@dataclass(frozen=True)
class EgoParams:
    """The ego car. Throttle t holds the speed ``t * max_speed`` against linear drag."""

    length: float = 4.6  # [m]
    width: float = 1.9  # [m]
    wheelbase: float = 2.8  # [m]
    max_steer: float = 0.6  # [rad] front-wheel angle at steer = +-1
    max_accel: float = 3.0  # [m/s^2] at full throttle from standstill
    max_speed: float = 15.0  # [m/s] reached at full throttle (drag = max_accel / max_speed)


def ego_step(
    state: np.ndarray,
    steer: float,
    throttle: float,
    dt: float,
    params: EgoParams,
    friction: float,
    brake_decel: float,
) -> np.ndarray:
    """One step of the kinematic bicycle: ``state = [x, y, heading, speed]``.

    Longitudinal: ``throttle >= 0.005`` gives ``a = max_accel * throttle - drag * v``
    with ``drag = max_accel / max_speed`` (so throttle t settles at ``t * max_speed``);
    ``throttle < 0.005`` brakes at ``brake_decel``. Speed never goes below 0.
    Lateral: the front-wheel angle ``steer * max_steer`` is capped so that the lateral
    acceleration ``v^2 tan(delta) / wheelbase`` stays within ``friction * g`` (grip).
    Positions integrate at the centre of gravity with slip angle
    ``beta = atan(tan(delta) / 2)``, as highway-env's ``Vehicle``.
    """
    x, y, h, v = state
    if throttle < BRAKE_THRESHOLD:
        v_new = max(0.0, v - brake_decel * dt)
    else:
        drag = params.max_accel / params.max_speed
        v_new = max(0.0, v + (params.max_accel * throttle - drag * v) * dt)
    delta = steer * params.max_steer
    if v > 0.1:
        cap = np.arctan(friction * G * params.wheelbase / (v * v))
        delta = float(np.clip(delta, -cap, cap))
    beta = np.arctan(0.5 * np.tan(delta))
    v_mid = 0.5 * (v + v_new)
    x += v_mid * np.cos(h + beta) * dt
    y += v_mid * np.sin(h + beta) * dt
    h += v_mid * np.sin(beta) / (params.wheelbase / 2) * dt
    return np.array([x, y, float(wrap_to_pi(h)), v_new])


@dataclass(frozen=True)
class IDMParams:
    """Intelligent Driver Model (Treiber et al. 2000)."""

    max_accel: float = 2.0  # a [m/s^2]
    comfort_decel: float = 3.0  # b [m/s^2]
    max_decel: float = 8.0  # [m/s^2] hardest braking an NPC does
    min_gap: float = 2.5  # s0 [m]
    time_headway: float = 1.2  # T [s]
    delta: float = 4.0


def idm_accel(v: np.ndarray, v0: np.ndarray, gap: np.ndarray, dv: np.ndarray, p: IDMParams) -> np.ndarray:
    """IDM acceleration [m/s^2]; ``gap`` bumper-to-bumper [m] (inf: free road), ``dv = v - v_leader``."""
    s_star = p.min_gap + np.maximum(0.0, v * p.time_headway + v * dv / (2 * np.sqrt(p.max_accel * p.comfort_decel)))
    free = 1.0 - (v / np.maximum(v0, 0.1)) ** p.delta
    interaction = (s_star / np.maximum(gap, 0.1)) ** 2
    return np.clip(p.max_accel * (free - interaction), -p.max_decel, p.max_accel)


def light_states(
    time: float, offsets: np.ndarray, n_arms: np.ndarray, green: float, amber: float, all_red: float
) -> np.ndarray:
    """Light state of every arm of every junction at ``time`` [s].

    Each junction serves its arms one at a time: arm k is green for ``green`` s,
    then amber for ``amber`` s, then every arm is red for ``all_red`` s before arm
    k+1 turns green. ``offsets`` [s] shift each junction's cycle. Returns an
    ``(n_junctions, max_arms)`` int array of GREEN/AMBER/RED (RED for missing arms).
    """
    period = green + amber + all_red
    n_arms = np.asarray(n_arms)
    cycle = period * n_arms
    phase = np.mod(time + np.asarray(offsets), cycle)
    active = np.floor(phase / period).astype(int)
    within = phase - active * period
    state_active = np.where(within < green, GREEN, np.where(within < green + amber, AMBER, RED))
    arms = np.arange(int(n_arms.max()))
    states = np.full((len(n_arms), len(arms)), RED, dtype=np.int64)
    is_active = arms[None, :] == active[:, None]
    states[is_active] = state_active
    states[arms[None, :] >= n_arms[:, None]] = RED
    return states


# The CARLA leaderboard's infraction penalty coefficients (its driving score multiplies one per infraction)
INFRACTION_FACTORS = {"collisions_pedestrian": 0.5, "collisions_vehicle": 0.6, "collisions_static": 0.65,
                      "red_lights": 0.7}  # fmt: skip


def driving_score(
    route_completion: float,
    collisions_pedestrian: int,
    collisions_vehicle: int,
    collisions_static: int,
    red_lights: int,
) -> float:
    """CARLA leaderboard driving score [0-100]: route completion times the infraction penalty.

    Penalty coefficients: pedestrian 0.50, vehicle 0.60, static 0.65, red light 0.70,
    each raised to the number of such infractions.
    """
    f = INFRACTION_FACTORS
    penalty = (f["collisions_pedestrian"] ** collisions_pedestrian * f["collisions_vehicle"] ** collisions_vehicle
               * f["collisions_static"] ** collisions_static * f["red_lights"] ** red_lights)  # fmt: skip
    return float(route_completion * penalty)
