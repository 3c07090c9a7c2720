"""A checkpoint's state as data: JSON and ``.npy`` arrays, and an env pickle read with an allowlist (no code).

A run directory is data: opening one never runs code from it. Two formats carry a checkpoint's state
(:mod:`sirl.common.checkpoint`):

- :func:`dump` / :func:`load`: nested values (``None``, bools, ints, floats, strings, lists, tuples, dicts,
  deques, numpy arrays and scalars, torch tensors) as one JSON document, every array beside it in an ``.npz``
  read with ``allow_pickle=False`` (an object array is refused when written and when read). JSON floats are
  written as ``repr`` writes them, so every value comes back bit for bit, with its type and dtype.
- :func:`dump_env` / :func:`load_env`: the vectorised env mid-episode (the town, its traffic, the prior wrapper,
  the sparse expert and its random stream, SB3's ``Monitor``) is an object graph too large to write field by
  field, so it is pickled and read back by :class:`AllowlistUnpickler`, in the spirit of torch's
  ``weights_only`` loader: a global is only ever one of :data:`OBJECTS` (classes whose instances are made by
  ``cls.__new__`` and filled with their saved attributes, never by calling them) or :data:`CALLABLES` (numpy's
  and the standard library's reconstructors of plain data, the only things it calls); anything else (``eval``,
  ``os.system``, ``getattr``, any function, a class outside the lists) is refused, naming it, before it is
  looked up. A file refused here was not written by :func:`dump_env`.
"""

from __future__ import annotations

import collections
import importlib
import io
import json
import pickle
from pathlib import Path
from typing import Any

import numpy as np
import torch

OBJECTS = frozenset({  # made by cls.__new__(cls) and filled by BUILD: what a checkpoint's training env holds
    ("gymnasium.envs.registration", "EnvSpec"), ("gymnasium.spaces.box", "Box"),
    ("gymnasium.wrappers.common", "OrderEnforcing"), ("gymnasium.wrappers.common", "PassiveEnvChecker"),
    ("gymnasium.wrappers.common", "TimeLimit"),
    ("highway_env.road.lane", "CircularLane"), ("highway_env.road.lane", "StraightLane"),
    ("highway_env.road.road", "Road"), ("highway_env.road.road", "RoadNetwork"),
    ("sirl.envs.config", "Weather"), ("sirl.envs.dynamics", "EgoParams"), ("sirl.envs.dynamics", "IDMParams"),
    ("sirl.envs.geometry", "Polyline"), ("sirl.envs.town", "Lane"), ("sirl.envs.town", "Route"),
    ("sirl.envs.town", "TownLayout"), ("sirl.envs.town", "TownMap"), ("sirl.envs.town_env", "EgoVehicle"),
    ("sirl.envs.town_env", "TownEnv"), ("sirl.envs.traffic", "Obstacles"), ("sirl.envs.traffic", "Pedestrians"),
    ("sirl.envs.traffic", "Traffic"), ("sirl.experts.dense", "DenseExpert"),
    ("sirl.experts.perception", "ExpertParams"), ("sirl.experts.sparse", "SparseExpert"),
    ("sirl.wrappers", "PriorInfoWrapper"), ("sirl.wrappers", "ResidualActionWrapper"),
    ("sirl.wrappers", "InfractionPenaltyWrapper"), ("sirl.wrappers", "LaneKeepingRewardWrapper"),
    ("sirl.wrappers", "PoseFeaturesWrapper"), ("sirl.wrappers", "FirstEpisodeRecorder"),
    ("stable_baselines3.common.monitor", "Monitor"),
    ("stable_baselines3.common.vec_env.dummy_vec_env", "DummyVecEnv"),
})  # fmt: skip
CALLABLES = frozenset({  # called with the pickle's arguments: reconstructors of plain data only
    ("collections", "OrderedDict"), ("collections", "deque"), ("pathlib", "PosixPath"),
    ("numpy", "dtype"), ("numpy", "ndarray"), ("numpy._core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "scalar"), ("numpy._core.numeric", "_frombuffer"),
    ("numpy.random._pickle", "__bit_generator_ctor"), ("numpy.random._pickle", "__generator_ctor"),
    ("numpy.random._pickle", "__randomstate_ctor"), ("numpy.random.bit_generator", "__pyx_unpickle_SeedSequence"),
    ("numpy.random.bit_generator", "SeedSequence"), ("numpy.random._pcg64", "PCG64"),
    ("numpy.random._mt19937", "MT19937"),
})  # fmt: skip


_bit_generator_ctor = getattr(importlib.import_module("numpy.random._pickle"), "__bit_generator_ctor")


def _bit_generator(a) -> bool:
    return isinstance(a, type) and issubclass(a, np.random.BitGenerator) and (a.__module__, a.__qualname__) in CALLABLES


class AllowlistUnpickler(pickle._Unpickler):  # the pure-Python unpickler: its opcodes can be checked one by one
    """Reads a pickle whose globals are all in :data:`OBJECTS` or :data:`CALLABLES`; ``pickle.UnpicklingError``
    naming the first other global (or a call of an object class) otherwise."""

    dispatch = dict(pickle._Unpickler.dispatch)

    def find_class(self, module: str, name: str):
        if (module, name) not in OBJECTS | CALLABLES:
            raise pickle.UnpicklingError(f"refused global {module}.{name} (not data a checkpoint's env holds)")
        return super().find_class(module, name)

    def _callable(self, func, args) -> None:
        key = (getattr(func, "__module__", None), getattr(func, "__qualname__", None))
        if key not in CALLABLES:
            raise pickle.UnpicklingError(f"refused call of {key[0]}.{key[1]} (only data reconstructors are called)")
        if key[0] == "numpy.random._pickle":  # they call what they are given: only a bit generator's constructor
            for a in args:
                if not (isinstance(a, str | np.random.BitGenerator) or a is _bit_generator_ctor or _bit_generator(a)):
                    raise pickle.UnpicklingError(f"refused call of {key[0]}.{key[1]} with {type(a).__name__} {a!r}")

    def load_reduce(self):
        self._callable(self.stack[-2], self.stack[-1])
        super().load_reduce()

    def load_inst(self):  # protocol 0/1 instantiation calls the class: never written by dump_env
        raise pickle.UnpicklingError("refused INST opcode (only data reconstructors are called)")

    def load_obj(self):
        raise pickle.UnpicklingError("refused OBJ opcode (only data reconstructors are called)")

    def persistent_load(self, pid):
        raise pickle.UnpicklingError("refused persistent id")

    dispatch[pickle.REDUCE[0]] = load_reduce
    dispatch[pickle.INST[0]] = load_inst
    dispatch[pickle.OBJ[0]] = load_obj


def dump_env(env, path: Path) -> None:
    """Pickle ``env`` to ``path``, checked first to read back under the allowlist (a checkpoint that could not be
    resumed is refused when written, naming the global)."""
    data = pickle.dumps(env, protocol=5)
    AllowlistUnpickler(io.BytesIO(data)).load()
    _write(path, data)


def load_env(path: Path):
    """The env pickled by :func:`dump_env` at ``path``, read by :class:`AllowlistUnpickler`."""
    with path.open("rb") as f:
        return AllowlistUnpickler(f).load()


def _write(path: Path, data: bytes) -> None:
    import os

    with path.open("wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())


def _encode(x, arrays: dict[str, np.ndarray]):
    if x is None or type(x) in (bool, int, str):
        return x
    if type(x) is float:
        return {"float": repr(x)}  # nan and inf too, exactly
    if isinstance(x, np.ndarray | torch.Tensor):
        kind = "tensor" if isinstance(x, torch.Tensor) else "array"
        a = x.numpy() if kind == "tensor" else x
        if a.dtype.hasobject:
            raise TypeError(f"an object array cannot be saved as data ({a.dtype})")
        name = f"a{len(arrays)}"
        arrays[name] = a
        return {kind: name}
    if isinstance(x, np.generic):
        return {"scalar": x.dtype.str, "value": _encode(x.item(), arrays)}
    if isinstance(x, collections.deque):
        return {"deque": [_encode(v, arrays) for v in x], "maxlen": x.maxlen}
    if type(x) in (list, tuple):
        return {type(x).__name__: [_encode(v, arrays) for v in x]}
    if type(x) is dict:
        return {"dict": [[_encode(k, arrays), _encode(v, arrays)] for k, v in x.items()]}
    raise TypeError(f"{type(x).__module__}.{type(x).__qualname__} cannot be saved as data")


def _decode(x, arrays):
    if not isinstance(x, dict):
        if x is None or type(x) in (bool, int, str):
            return x
        raise ValueError(f"bad value {x!r}")
    (kind, value), *rest = x.items()
    if kind == "float" and not rest:
        return float(value)
    if kind in ("array", "tensor") and not rest:
        a = arrays[value]
        return torch.from_numpy(a.copy()) if kind == "tensor" else a
    if kind == "scalar" and [k for k, _ in rest] == ["value"]:
        return np.dtype(value).type(_decode(x["value"], arrays))
    if kind == "deque" and [k for k, _ in rest] == ["maxlen"]:
        return collections.deque((_decode(v, arrays) for v in value), maxlen=x["maxlen"])
    if kind in ("list", "tuple") and not rest:
        items = [_decode(v, arrays) for v in value]
        return items if kind == "list" else tuple(items)
    if kind == "dict" and not rest:
        return {_decode(k, arrays): _decode(v, arrays) for k, v in value}
    raise ValueError(f"bad value {x!r}")


def dump(value: Any, folder: Path, name: str) -> tuple[str, str]:
    """Write ``value`` as ``folder/NAME.json`` and ``folder/NAME.npz`` (its arrays); returns the two file names.
    ``TypeError`` for a value that is not plain data."""
    arrays: dict[str, np.ndarray] = {}
    text = json.dumps(_encode(value, arrays), allow_nan=False)
    buf = io.BytesIO()
    np.savez(buf, allow_pickle=False, **arrays)
    _write(folder / f"{name}.json", text.encode())
    _write(folder / f"{name}.npz", buf.getvalue())
    return f"{name}.json", f"{name}.npz"


def load(folder: Path, name: str) -> Any:
    """The value :func:`dump` wrote as ``NAME.json`` and ``NAME.npz`` in ``folder`` (``ValueError`` naming the file
    that is not such data)."""
    try:
        with np.load(folder / f"{name}.npz", allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, KeyError) as e:
        raise ValueError(f"{name}.npz: {e}") from e
    try:
        return _decode(json.loads((folder / f"{name}.json").read_text()), _Arrays(arrays))
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ValueError(f"{name}.json: {e}") from e


class _Arrays(dict):
    def __missing__(self, key):
        raise ValueError(f"no array {key!r} in the .npz")
