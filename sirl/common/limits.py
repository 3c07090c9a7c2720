"""Bounds of every numeric command-line flag, and the command line's checks, made before anything runs.

The upper bounds make a huge value refused with a message naming it instead of ending in a C++ error
(``--net-arch 99999999999999999999``) or running for ever; each is documented next to it, far above anything
useful. The env config's bounds (``{"obstacles": 10**20}`` would hang a reset) are the env's own:
:data:`sirl.envs.config.ENV_MAX`, checked by :func:`sirl.envs.config.validate_config`, which :func:`check_args`
calls for ``train``.

The same bounds hold wherever else a value enters (:func:`check_bounds`): a profile or a study
(``configs/*.yaml``, :mod:`sirl.experiments.config` and :mod:`sirl.experiments.grids`) and a run's ``run.json``
(:meth:`sirl.config.RunConfig.from_dict`); :data:`KEY_FLAG` says which flag's bound each of their keys takes.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from sirl.errors import InputError, number_text

SEED_MAX = 2**32 - 1  # numpy's and gymnasium's seeds

#: command-line flag -> largest allowed value
FLAG_MAX: dict[str, float] = {
    "--seed": SEED_MAX,
    "--steps": 10**9,
    "--episodes": 10**6,
    "--checkpoint-every": 10**9,
    "--eval-every": 10**9,
    "--eval-episodes": 10**6,
    "--log-every": 10**9,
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


#: a key of a profile, a study or a run configuration -> the flag whose bound (:data:`FLAG_MAX`) it takes
KEY_FLAG: dict[str, str] = {
    "seed": "--seed",
    "seeds": "--seed",
    "steps": "--steps",
    "long_steps": "--steps",
    "budget": "--steps",
    "eval_episodes": "--episodes",
    "episodes": "--episodes",
    "checkpoint_every": "--checkpoint-every",
    "n_agents": "--n-agents",
    "n_samples": "--n-samples",
    "interval_m": "--interval-m",
    "flagged_interval_m": "--interval-m",
    "sigma_psi": "--sigma-psi",
    "target_entropy": "--target-entropy",
    "bc_weight": "--bc-weight",
}
NESTED = ("hyper", "env_config", "options")  # mappings of keys checked in turn (hyper-parameters, env config)


def _above(value, hi: float) -> bool:
    """Whether ``value`` (a number, or a list of them) has a number above ``hi``."""
    values = value if isinstance(value, list | tuple) else [value]
    return any(isinstance(v, int | float) and not isinstance(v, bool) and v > hi for v in values)


def _net_arch_bad(value) -> bool:
    """Whether a ``net_arch`` (widths, or SB3's ``{pi: widths, qf: widths}``) is above :data:`NET_ARCH_MAX`."""
    layers, width = NET_ARCH_MAX
    lists = list(value.values()) if isinstance(value, dict) else [value]
    return any(isinstance(w, list | tuple) and (len(w) > layers or _above(w, width)) for w in lists)


def check_bounds(where: str, values: dict) -> None:
    """Raise :class:`InputError` naming ``where``, the key, the value and the bound when a value of ``values`` (a
    profile's or a study's keys, a section of ``run.json``) is above the bound of its flag (:data:`KEY_FLAG`), its
    env config key (:data:`sirl.envs.config.ENV_MAX`) or :data:`NET_ARCH_MAX`; the mappings :data:`NESTED` are
    checked key by key. Only the bounds: every other check stays where it was."""
    from sirl.envs.config import ENV_MAX

    for key, v in values.items():
        if key in NESTED and isinstance(v, dict):
            check_bounds(f"{where}.{key}", v)
            continue
        if key == "net_arch" and _net_arch_bad(v):
            layers, width = NET_ARCH_MAX
            bound = f"at most {layers} layers, each of width at most {width} (the bound of --net-arch)"
        elif key in KEY_FLAG and _above(v, FLAG_MAX[KEY_FLAG[key]]):
            bound = f"at most {number_text(FLAG_MAX[KEY_FLAG[key]])} (the bound of {KEY_FLAG[key]})"
        elif key in ENV_MAX and _above(v, ENV_MAX[key][0]):
            bound = f"at most {number_text(ENV_MAX[key][0])} ({ENV_MAX[key][1]})"
        else:
            continue
        raise InputError(f"{where}.{key}: bad value {v!r}; allowed: {bound}")


def flag_error(name: str, value: float) -> str | None:
    """The message for a flag's value above its bound, or ``None``."""
    hi = FLAG_MAX.get(name)
    if hi is None or value <= hi:
        return None
    return f"{name} must be at most {number_text(hi)}, got {value!r}"


def net_arch_error(widths: list[int], text: str) -> str | None:
    layers, width = NET_ARCH_MAX
    if len(widths) > layers or max(widths) > width:
        return f"invalid value {text!r}; allowed: at most {layers} comma-separated widths, each 1..{width}"
    return None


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
