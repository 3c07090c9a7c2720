"""Bounds of every numeric env config key and command-line flag, checked before anything runs.

The env's own checks (:func:`sirl.envs.config.validate_config`) say what type and sign a value must have;
this module adds the upper bounds, so that a huge value is refused with a message naming it instead of
hanging a reset (``{"obstacles": 10**20}``), overflowing (``{"pedestrians": 10**20}``), turning the return
into ``-inf`` (``{"deviation_penalty": 1e308}``) or ending in a C++ error (``--net-arch 99999999999999999999``).
The bounds are far above anything useful; each is documented next to it.
"""

from __future__ import annotations

import math
import os
import tempfile
from numbers import Real
from pathlib import Path
from typing import Any

from sirl.errors import InputError

SEED_MAX = 2**32 - 1  # numpy's and gymnasium's seeds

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

#: command-line flag -> largest allowed value
FLAG_MAX: dict[str, float] = {
    "--seed": SEED_MAX,
    "--steps": 10**9,
    "--episodes": 10**6,
    "--checkpoint-every": 10**9,
    "--n-agents": 64,
    "--n-samples": 1000,
    "--interval-m": 10_000,
    "--sigma-psi": 100,
    "--target-entropy": 1e6,
    "--zoom": 8,
    "--bc-weight": 1e6,
    "--seconds": 3600,
    "--fps": 100,
    "--every": 10_000,
    "--size": 4096,
}
NET_ARCH_MAX = (16, 4096)  # --net-arch: at most this many layers of at most this width


def _fmt(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else f"{x:g}"


def flag_error(name: str, value: float) -> str | None:
    """The message for a flag's value above its bound, or ``None``."""
    hi = FLAG_MAX.get(name)
    if hi is None or value <= hi:
        return None
    return f"{name} must be at most {_fmt(hi)}, got {value!r}"


def net_arch_error(widths: list[int], text: str) -> str | None:
    layers, width = NET_ARCH_MAX
    if len(widths) > layers or max(widths) > width:
        return f"invalid value {text!r}; allowed: at most {layers} comma-separated widths, each 1..{width}"
    return None


def check_env_config(c: dict[str, Any]) -> None:
    """Raise :class:`InputError` naming the key when a value of the full config ``c`` is out of bounds.

    Only what the env's own checks leave open: a name that is not a string (``{"traffic": ["light"]}``,
    unhashable), a number above its bound.
    """
    from sirl.envs.config import TRAFFIC, WEATHERS

    names = {"traffic": list(TRAFFIC), "weather": [*WEATHERS, "random"], "render_view": ["ego", "town"]}
    for key, allowed in names.items():
        if key in c and not isinstance(c[key], str):
            raise InputError(f"config {key!r}: bad value {c[key]!r}; allowed: {allowed}")
    for key, (hi, unit) in ENV_MAX.items():
        v = c.get(key)
        if isinstance(v, Real) and not isinstance(v, bool) and v > hi:  # NaN: left to the env's own checks
            raise InputError(f"config {key!r}: bad value {v!r}; allowed: at most {_fmt(hi)} ({unit})")


def check_out(text: str, kind: str) -> None:
    """``--out``: a run directory (``kind="dir"``) or a file (``"file"``) that can be written, checked before
    anything is: not empty, not a file where a directory goes (or the reverse), and under a directory this
    process can create entries in (tried with a temporary directory, removed at once)."""
    if not text.strip():
        what = "a run directory" if kind == "dir" else "a file path"
        raise InputError(f"argument --out: empty path {text!r}; allowed: {what}")
    p = Path(text).absolute()
    if kind == "dir" and p.exists() and not p.is_dir():
        raise InputError(f"argument --out: {text!r} is a file; allowed: a run directory")
    if kind == "file" and p.is_dir():
        raise InputError(f"argument --out: {text!r} is a directory; allowed: a file path")
    start = p if kind == "dir" else p.parent
    existing = next(a for a in [start, *start.parents] if a.exists())
    if not existing.is_dir():
        raise InputError(f"argument --out: {text!r}: {str(existing)!r} is not a directory")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".sirl-probe-", dir=existing))
    except OSError as e:
        raise InputError(f"argument --out: {text!r}: cannot write in {str(existing)!r} ({e.strerror})") from None


def check_args(args) -> None:
    """What the command line's types cannot check alone, before the command runs (:class:`InputError`)."""
    command = getattr(args, "command", None)
    episodes = getattr(args, "episodes", 1)
    if getattr(args, "seed", None) is not None and args.seed + episodes - 1 > SEED_MAX:
        raise InputError(
            f"argument --seed: {args.seed} with --episodes {episodes} uses seeds up to {args.seed + episodes - 1}; "
            f"allowed: seed + episodes - 1 <= {SEED_MAX}"
        )
    if command == "export":
        check_out(args.out, "dir")
    if command == "train":
        check_out(args.out, "dir")
        from sirl.envs.config import validate_config

        validate_config({"route": args.route, "traffic": args.traffic, **(args.env_config or {})})
    elif command == "render":
        check_out(args.out, "file")
