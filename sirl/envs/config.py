"""Configuration of :class:`sirl.envs.TownEnv`: defaults, presets and validation.

The env takes a highway-env style ``config`` dict. Every key is checked: an
unknown key, or a value outside what is allowed (its upper bounds: :data:`ENV_MAX`), raises a ``ValueError``
that names the key, the bad value and what is allowed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Integral, Real
from typing import Any

from sirl.envs.town import NAMED_ROUTES
from sirl.errors import InputError, number_text


@dataclass(frozen=True)
class Weather:
    """What a weather changes for a driver (documented in the README).

    sensing_range: distance [m] up to which other agents are observed.
    position_noise: std [m] of the noise on observed positions of other agents.
    friction: tyre-road friction coefficient; caps lateral acceleration at friction * g.
    brake_decel: deceleration [m/s^2] when braking (throttle < 0.005).
    """

    sensing_range: float
    position_noise: float
    friction: float
    brake_decel: float


WEATHERS: dict[str, Weather] = {
    "clear": Weather(sensing_range=60.0, position_noise=0.05, friction=0.9, brake_decel=6.5),
    "rain": Weather(sensing_range=45.0, position_noise=0.15, friction=0.5, brake_decel=4.0),
    "fog": Weather(sensing_range=25.0, position_noise=0.40, friction=0.85, brake_decel=6.0),
    "night": Weather(sensing_range=35.0, position_noise=0.25, friction=0.9, brake_decel=6.5),
}

#: NPC cars kept around the ego for each traffic preset.
TRAFFIC: dict[str, int] = {"none": 0, "light": 10, "dense": 30}

RED_LIGHT_RUNNER_SHARE = 0.2  # share of NPCs that run reds when red_light_runners=True
PEDESTRIANS_PER_M = 1 / 150.0  # scenario pedestrians per metre of route when pedestrians=True
OBSTACLES_PER_M = 1 / 300.0  # lane-blocking parked cars per metre of route when obstacles=True
RENDER_ZOOM_RANGE = (0.25, 8.0)  # allowed render_zoom

# Upper bounds, checked with the rest (check_env_config), so that a huge value is refused with a message naming it
# instead of hanging a reset ({"obstacles": 10**20}), overflowing ({"pedestrians": 10**20}) or turning the return
# into -inf ({"deviation_penalty": 1e308}). Far above anything useful; each is documented next to it.
#: env config key -> (largest allowed value, what it is)
ENV_MAX: dict[str, tuple[float, str]] = {
    "pedestrians": (200, "pedestrians per route, or True/False"),
    "obstacles": (100, "parked cars per route, or True/False"),
    "red_light_runners": (100, "NPCs that run reds, or True/False"),
    "simulation_frequency": (1000, "Hz"),
    "policy_frequency": (1000, "Hz"),
    "time_limit_s": (86_400, "seconds (a day)"),
    "deviation_threshold_m": (1e6, "metres"),
    "heading_threshold_rad": (math.pi, "radians (the heading error is wrapped to [-pi, pi])"),
    "termination_deviation_m": (1e6, "metres; 1e4 is how tests switch it off"),
    "deviation_penalty": (1e6, "reward per step"),
    "completion_bonus": (1e6, "reward"),
    "light_green_s": (3600, "seconds"),
    "light_amber_s": (3600, "seconds"),
    "light_all_red_s": (3600, "seconds"),
    "screen_width": (8192, "pixels"),
    "screen_height": (8192, "pixels"),
    "scaling": (100, "pixels per metre"),
}


def default_config() -> dict[str, Any]:
    """The default config of ``sirl/Town-v0`` (see the README for each key)."""
    return {
        # scenario
        "route": "route00",
        "traffic": "light",
        "weather": "clear",
        "pedestrians": True,
        "obstacles": True,
        "red_light_runners": True,
        "terminate_on_collision": False,
        # timing
        "simulation_frequency": 10,  # [Hz]
        "policy_frequency": 10,  # [Hz]
        "time_limit_s": None,  # [s]; None: 60 s + 45 s per junction + route length at 5 m/s
        # reward (the paper: -0.01 per step off the desired pose, +20 at 100% route completion)
        "deviation_threshold_m": 0.3,  # [m] lateral distance from the route's centre line
        "heading_threshold_rad": 0.1,  # [rad] heading error against the route
        "deviation_penalty": 0.01,
        "completion_bonus": 20.0,
        "termination_deviation_m": 5.0,  # [m] episode ends past this lateral deviation
        # traffic lights [s]
        "light_green_s": 10.0,
        "light_amber_s": 3.0,
        "light_all_red_s": 2.0,
        # rendering
        "screen_width": 600,  # [px]
        "screen_height": 600,  # [px]
        "scaling": 4.0,  # [px/m]
        "render_view": "ego",  # "ego" follows the ego, "town" shows the whole map
        "show_route": True,
        "render_zoom": 1.0,  # ego view at scaling * render_zoom px/m, in [0.25, 8]; the town view ignores it
        "render_readout": True,  # panel with time, speed, total reward, route completion, collisions, red lights
        "render_legend": True,  # key to the symbols
    }


def _is_bool(v: Any) -> bool:
    return isinstance(v, bool)


def _is_count(v: Any) -> bool:
    return isinstance(v, Integral) and not isinstance(v, bool) and v >= 0


def _real(v: Any) -> bool:
    return isinstance(v, Real) and not isinstance(v, bool) and math.isfinite(v)


def _fail(key: str, value: Any, allowed: str) -> None:
    raise InputError(f"config {key!r}: bad value {value!r}; allowed: {allowed}")


def check_env_config(c: dict[str, Any]) -> None:
    """Raise :class:`InputError` naming the key when a value of the full config ``c`` is out of bounds.

    Only what the env's own checks leave open: a name that is not a string (``{"traffic": ["light"]}``,
    unhashable), a number above its bound.
    """
    names = {"traffic": list(TRAFFIC), "weather": [*WEATHERS, "random"], "render_view": ["ego", "town"]}
    for key, allowed in names.items():
        if key in c and not isinstance(c[key], str):
            raise InputError(f"config {key!r}: bad value {c[key]!r}; allowed: {allowed}")
    for key, (hi, unit) in ENV_MAX.items():
        v = c.get(key)
        if isinstance(v, Real) and not isinstance(v, bool) and v > hi:  # NaN: left to the env's own checks
            raise InputError(f"config {key!r}: bad value {v!r}; allowed: at most {number_text(hi)} ({unit})")


def validate_config(config: dict[str, Any]) -> dict[str, Any]:
    """Return a full config (defaults updated by ``config``), or raise ``ValueError``."""
    defaults = default_config()
    if not isinstance(config, dict):
        raise InputError(f"config must be a dict, got {type(config).__name__}")
    unknown = sorted(set(config) - set(defaults))
    if unknown:
        raise InputError(f"config: unknown key {unknown[0]!r}; allowed keys: {sorted(defaults)}")
    c = {**defaults, **config}
    check_env_config(c)  # names that are not strings, numbers above their bounds

    r = c["route"]
    if isinstance(r, str):
        if r not in NAMED_ROUTES and r != "random":
            _fail("route", r, f"{[*NAMED_ROUTES, 'random']} or a list of node names")
    elif not (isinstance(r, list | tuple) and len(r) >= 2 and all(isinstance(n, str) for n in r)):
        _fail("route", r, f"{[*NAMED_ROUTES, 'random']} or a list of at least two node names")
    if c["traffic"] not in TRAFFIC:
        _fail("traffic", c["traffic"], str(list(TRAFFIC)))
    if c["weather"] not in [*WEATHERS, "random"]:
        _fail("weather", c["weather"], str([*WEATHERS, "random"]))
    for key in ("pedestrians", "obstacles", "red_light_runners"):
        if not (_is_bool(c[key]) or _is_count(c[key])):
            _fail(key, c[key], "True, False or a count >= 0")
    for key in ("terminate_on_collision", "show_route", "render_readout", "render_legend"):
        if not _is_bool(c[key]):
            _fail(key, c[key], "True or False")
    for key in ("simulation_frequency", "policy_frequency", "screen_width", "screen_height"):
        if not (isinstance(c[key], Integral) and not isinstance(c[key], bool) and c[key] > 0):
            _fail(key, c[key], "an integer > 0")
    if c["simulation_frequency"] % c["policy_frequency"]:
        _fail(
            "simulation_frequency",
            c["simulation_frequency"],
            f"an integer multiple of policy_frequency ({c['policy_frequency']})",
        )
    if c["time_limit_s"] is not None and not (_real(c["time_limit_s"]) and c["time_limit_s"] > 0):
        _fail("time_limit_s", c["time_limit_s"], "None or a number of seconds > 0")
    positive = ("deviation_threshold_m", "heading_threshold_rad", "termination_deviation_m", "scaling", "light_green_s")
    for key in positive:
        if not (_real(c[key]) and c[key] > 0):
            _fail(key, c[key], "a finite number > 0")
    for key in ("deviation_penalty", "completion_bonus", "light_amber_s", "light_all_red_s"):
        if not (_real(c[key]) and c[key] >= 0):
            _fail(key, c[key], "a finite number >= 0")
    if c["render_view"] not in ("ego", "town"):
        _fail("render_view", c["render_view"], "'ego' or 'town'")
    lo, hi = RENDER_ZOOM_RANGE
    if not (_real(c["render_zoom"]) and lo <= c["render_zoom"] <= hi):
        _fail("render_zoom", c["render_zoom"], f"a number in [{lo}, {hi}] (multiplier of scaling)")
    return c


def resolve_count(value: bool | int, base: float, per_unit: float, minimum: int = 1) -> int:
    """Turn an on/off-or-count config value into a count.

    ``True`` gives ``round(base * per_unit)``, at least ``minimum`` (e.g. pedestrians per metre of
    route, or red-light runners per NPC); ``False`` gives 0; a count is kept as it is.
    """
    if value is True:
        return max(minimum, round(base * per_unit))
    if value is False:
        return 0
    return value
