"""``sirl train --hyper KEY=VALUE`` and ``--hyper-file FILE.yaml``: a learner's hyper-parameters from the command
line, as rl-baselines3-zoo's ``-params`` and hyperparameter files give them.

A key is a field of the run configuration's agent section (:class:`sirl.config.AgentConfig`): ``sigma_psi`` (the
methods that take one) or a hyper-parameter of ``agent.hyper``, that is a keyword argument of the method's class
(``learning_rate``, ``batch_size``, ``gamma``, ``tau``, ``net_arch``, ...; ``configs/methods.yaml`` holds the
defaults the project changes). It is given bare (``gamma``) or section-qualified (``agent.gamma``,
``agent.hyper.gamma``); ``-`` counts as ``_``. Each value is checked against its key's type (the class's default's,
or ``configs/methods.yaml``'s) and bounds; any bad key or value is an :class:`~sirl.errors.InputError` naming it
(the command line: exit 2, one line). A value equal to its default is dropped, so that it names the same run.
"""

from __future__ import annotations

import difflib
import inspect
import json
import math
from pathlib import Path
from typing import Any

from sirl import registry
from sirl.common.precision import PRECISIONS
from sirl.errors import InputError

# keys that hold objects or code, not values: not settable from the command line
OBJECT_KEYS = ("action_noise", "policy_kwargs", "replay_buffer_class", "replay_buffer_kwargs")
# agent fields given by flags of their own
OWN_FLAGS = {"method": "--method", "steps": "--steps"}
# key -> (lowest, highest, whether lowest is allowed) for numbers; bounds far above anything useful
BOUNDS: dict[str, tuple[float, float, bool]] = {
    "learning_rate": (0, 1, False),
    "gamma": (0, 1, True),
    "tau": (0, 1, False),
    "batch_size": (1, 10**6, True),
    "buffer_size": (1, 10**9, True),
    "learning_starts": (0, 10**9, True),
    "train_freq": (1, 10**6, True),
    "gradient_steps": (-1, 10**6, True),
    "target_update_interval": (1, 10**6, True),
    "n_agents": (1, 64, True),
    "bc_weight": (0, 1e6, True),
    "sigma_psi": (0, 100, False),
    "sigma_psi_hazard": (0, 100, False),
    "target_entropy": (-1e6, 1e6, False),
    "target_kl": (0, 1e6, False),
    "ent_coef": (0, 1e6, False),
    "sde_sample_freq": (-1, 10**6, True),
    "n_steps": (1, 10**6, True),
    "stats_window_size": (1, 10**6, True),
    "verbose": (0, 2, True),
}
CHOICES = {
    "precision": tuple(PRECISIONS),
    "fusion_space": ("pretanh", "action"),
    "sigma_psi_space": ("pretanh", "action"),
    "rl_uncertainty": ("total", "epistemic"),
}
AUTO = {"target_entropy": ("auto",), "ent_coef": ("auto",)}  # keys whose value may also be one of these words


def defaults(method: str) -> dict[str, Any]:
    """Every key ``--hyper`` allows for ``method``, with the value a run takes without it (``configs/methods.yaml``,
    else the class's own default; the agent's ``sigma_psi`` for a method that takes one)."""
    from sirl.common.spec import _hyper_keys

    m = registry.get(method)
    keys = (_hyper_keys(m.cls()) or set()) - set(OBJECT_KEYS)
    found: dict[str, Any] = {}
    for klass in m.cls().__mro__:
        if "__init__" in vars(klass):
            for name, p in inspect.signature(klass.__init__).parameters.items():
                if name in keys and name not in found:
                    found[name] = None if p.default is inspect.Parameter.empty else p.default
    if m.takes_sigma_psi:
        found["sigma_psi"] = m.sigma_psi_default()
    return dict(sorted({**found, **{k: v for k, v in m.hyper.items() if k in found or k == "net_arch"}}.items()))


def key_of(text: str, method: str, allowed: dict[str, Any], where: str) -> str:
    """The agent field ``text`` names (bare, ``agent.`` or ``agent.hyper.``); unknown: the closest and all."""
    key = text.strip().replace("-", "_")
    for prefix in ("agent.hyper.", "agent."):
        key = key.removeprefix(prefix)
    if key in OWN_FLAGS:
        raise InputError(f"{where}: key {text!r} has a flag of its own; allowed: {OWN_FLAGS[key]}")
    if key not in allowed:
        close = difflib.get_close_matches(key, list(allowed), n=1)
        hint = f"did you mean {close[0]!r}? " if close else ""
        raise InputError(f"{where}: unknown key {text!r} for {method}; {hint}allowed: {', '.join(allowed)}")
    return key


def _scalar(text: str) -> Any:
    """Text as the value it spells: an integer, a number, true/false, null, a JSON list or object, or the text."""
    t = text.strip()
    for cast in (int, float):
        try:
            return cast(t)
        except ValueError:
            pass
    words = {"true": True, "false": False, "null": None, "none": None}
    if t.lower() in words:
        return words[t.lower()]
    if t[:1] in "[{":
        try:
            return json.loads(t)
        except json.JSONDecodeError:
            pass
    return t


def _number(key: str, value: Any, default: Any, where: str) -> float | int:
    integer = isinstance(default, int) and not isinstance(default, bool) and key not in ("learning_rate", "gamma")
    try:  # an integer too large for a float (hundreds of digits) is out of every bound
        ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
        if ok and integer and not float(value).is_integer():
            ok = False
    except OverflowError:
        ok = False
    lo, hi, closed = BOUNDS.get(key, (0 if integer else -math.inf, math.inf, True))
    if ok and not ((value >= lo if closed else value > lo) and value <= hi):
        ok = False
    if not ok:
        what = "an integer" if integer else "a number"
        span = f" {'>=' if closed else '>'} {lo:g}" + (f" and <= {hi:g}" if math.isfinite(hi) else "")
        words = f" or {' or '.join(AUTO[key])}" if key in AUTO else ""
        raise InputError(f"{where}: bad value {value!r} for {key}; allowed: {what}{span if math.isfinite(lo) else ''}"
                         f"{words}")  # fmt: skip
    return int(value) if integer else float(value)


def value_of(key: str, value: Any, default: Any, where: str) -> Any:
    """``value`` (text, or what YAML read) as ``key``'s type, checked; an :class:`InputError` naming it."""
    from argparse import ArgumentTypeError

    from sirl.cli.parser import UsageError, _device, _keys, _net_arch

    text = value if isinstance(value, str) else None
    parsed = _scalar(value) if text is not None else value
    try:
        if key == "net_arch":
            return _net_arch(",".join(map(str, parsed)) if isinstance(parsed, list) else str(value).strip("[] "))
        if key == "hazard_keys":
            if isinstance(parsed, dict):
                return parsed  # keys with their action dimensions: the agent checks them
            listed = isinstance(parsed, list) and all(isinstance(k, str) for k in parsed)
            return _keys(text if text is not None else ",".join(parsed) if listed else "")
        if key == "device":
            return _device(str(value))
    except (ArgumentTypeError, UsageError) as e:
        raise InputError(f"{where}: {key}: {e}") from None
    if key in CHOICES or (key in AUTO and isinstance(parsed, str)):
        allowed = CHOICES.get(key) or AUTO[key]
        ok = parsed in allowed or (key == "ent_coef" and str(parsed).startswith("auto_") and _positive(parsed[5:]))
        if not ok:
            raise InputError(f"{where}: bad value {value!r} for {key}; allowed: {', '.join(allowed)}"
                             + (", auto_X (X > 0) or a number > 0" if key == "ent_coef" else ""))  # fmt: skip
        return parsed
    if key == "ent_coef":
        return _number(key, parsed, 0.1, where)
    if isinstance(default, bool) or (default is None and key not in BOUNDS):
        if not isinstance(parsed, bool):
            raise InputError(f"{where}: bad value {value!r} for {key}; allowed: true or false")
        return parsed
    if isinstance(default, str) and key not in AUTO:
        return str(parsed)
    if parsed is None and key == "sigma_psi_hazard":
        return None
    return _number(key, parsed, default if default is not None else 0.0, where)


def _positive(text: str) -> bool:
    try:
        return float(text) > 0 and math.isfinite(float(text))
    except ValueError:
        return False


def read_file(path: str) -> dict[str, Any]:
    """``--hyper-file``: a YAML mapping of keys to values (a flat one, as the section ``agent:`` of one)."""
    import yaml

    where = f"argument --hyper-file {path!r}"
    try:
        raw = yaml.safe_load(Path(path).read_text())
    except OSError as e:
        raise InputError(f"{where}: cannot read it ({e.strerror}); allowed: a readable YAML file") from None
    except yaml.YAMLError as e:
        line = str(e).replace("\n", " ")
        raise InputError(f"{where}: not YAML ({line}); allowed: a mapping of hyper-parameters") from None
    if isinstance(raw, dict) and set(raw) == {"agent"}:
        raw = raw["agent"]
    if not isinstance(raw, dict) or not all(isinstance(k, str) for k in raw):
        raise InputError(f"{where}: bad value {type(raw).__name__}; allowed: a mapping such as 'gamma: 0.98'")
    return raw


def hyper_options(method: str, pairs: list[str], file: str | None) -> dict[str, Any]:
    """The agent fields ``--hyper-file`` (first) and then ``--hyper KEY=VALUE`` (each key at most once) set, checked
    and typed: ``{key: value}`` (:func:`changed` drops those at their default)."""
    allowed = defaults(method)
    given: dict[str, Any] = {}
    for key, value in (read_file(file) if file else {}).items():
        k = key_of(key, method, allowed, f"argument --hyper-file {file!r}")
        given[k] = value_of(k, value, allowed[k], f"argument --hyper-file {file!r}")
    seen: set[str] = set()
    for pair in pairs:
        text, sep, value = pair.partition("=")
        if not sep or not text.strip():
            raise InputError(f"argument --hyper: bad value {pair!r}; allowed: KEY=VALUE, e.g. gamma=0.98")
        k = key_of(text, method, allowed, "argument --hyper")
        if k in seen:
            raise InputError(f"argument --hyper: key {k!r} given twice; allowed: each key once")
        seen.add(k)
        given[k] = value_of(k, value, allowed[k], "argument --hyper")
    return given


def changed(method: str, given: dict[str, Any]) -> dict[str, Any]:
    """``given`` less the values at their default (:func:`defaults`): those name the run without them."""
    allowed = defaults(method)
    return {k: v for k, v in given.items() if _plain(v) != _plain(allowed[k])}


def _plain(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value
