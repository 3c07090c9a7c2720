"""Plumbing shared by the benchmark scripts in ``bench/``.

The scripts are run as ``python bench/NAME.py``, which puts ``bench/`` first on ``sys.path``, so they
``import common``; a spawned child gets the parent's ``sys.path`` (and re-imports the script), so it can
import this module too.

* :func:`run_isolated`: one measurement in a fresh spawned subprocess, the result sent back on a queue.
* :func:`profile_tables`, :func:`fmt_profile`: a cProfile run as a JSON-able dict of its top entries,
  and that dict as a text table.
* :func:`code_hash`: a hash of the ``sirl`` sources, to notice when they change during a run.
* :func:`fmt_range`, :func:`spread`: median and range of repeated measurements.
* :func:`platform_line`, :func:`meta`, :func:`command_line`, :func:`write_json`: the header line
  and the JSON output; :func:`main_guard`: the scripts' ``__main__`` block.
"""

from __future__ import annotations

import contextlib
import cProfile
import datetime as _dt
import hashlib
import json
import multiprocessing as mp
import os
import platform
import pstats
import statistics
import sys
import traceback
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

SIRL_DIR = Path(__file__).resolve().parent.parent / "sirl"
THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
PROFILE_HEADER = f"{'own s':>7} {'cum s':>7} {'calls':>8}  function"


def thread_env(threads: int) -> dict[str, str]:
    """The OpenMP/MKL/OpenBLAS thread-count variables, all set to ``threads``."""
    return dict.fromkeys(THREAD_VARS, str(threads))


def _child(q, fn: Callable[..., dict], args: tuple) -> None:
    try:
        q.put(fn(*args))
    except Exception:
        q.put({"crash": traceback.format_exc()})


def run_isolated(fn: Callable[..., dict], args: tuple, label: str, env: Mapping[str, str] | None = None) -> dict:
    """``fn(*args)`` in a fresh spawned process; its result dict.

    ``fn`` must be a module-level function (it is pickled by name; the script's own ``_run`` works, since
    the spawned child re-imports the main script). ``env`` is set in ``os.environ`` while the child starts
    (so the child inherits it) and restored afterwards. An exception in the child is re-raised here as a
    ``RuntimeError`` naming ``label``.
    """
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    env = dict(env or {})
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        p = ctx.Process(target=_child, args=(q, fn, args))
        p.start()
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    res = q.get()
    p.join()
    if "crash" in res:
        raise RuntimeError(f"{label} run crashed:\n{res['crash']}")
    return res


def profile_tables(prof: cProfile.Profile, top: int) -> dict:
    """The ``top`` functions of a profile by own and by cumulative time, with shortened file names."""
    st = pstats.Stats(prof)
    rows = []
    for (file, line, name), (_cc, nc, tt, ct, _callers) in st.stats.items():
        where = file
        for marker in ("site-packages/", "/work/main/"):
            if marker in where:
                where = where.split(marker, 1)[1]
        rows.append({"func": f"{where}:{line}({name})", "calls": nc, "tottime": tt, "cumtime": ct})
    by_tot = sorted(rows, key=lambda r: -r["tottime"])[:top]
    by_cum = sorted(rows, key=lambda r: -r["cumtime"])[:top]
    return {"total_s": st.total_tt, "by_tottime": by_tot, "by_cumtime": by_cum}


def fmt_profile(prof: dict, key: str, n: int, header: bool = True) -> str:
    """The first ``n`` rows of ``prof[key]`` (a :func:`profile_tables` dict) as a table."""
    lines = [PROFILE_HEADER] if header else []
    for r in prof[key][:n]:
        lines.append(f"{r['tottime']:7.3f} {r['cumtime']:7.3f} {r['calls']:8d}  {r['func']}")
    return "\n".join(lines)


def code_hash(length: int = 16, names: bool = True) -> str:
    """Hash of the ``sirl`` sources, to notice when they change during a run (others edit them).

    ``names``: hash each file's path (relative to ``sirl/``) along with its bytes. The scripts keep the
    form and length they have always used, so hashes in earlier JSON results stay comparable.
    """
    h = hashlib.sha256()
    for f in sorted(SIRL_DIR.rglob("*.py")):
        if names:
            h.update(str(f.relative_to(SIRL_DIR)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:length]


def spread(xs: Sequence[float]) -> dict[str, float]:
    """Median, min and max of repeated measurements."""
    return {"median": statistics.median(xs), "min": min(xs), "max": max(xs)}


def fmt_range(xs: Sequence[float], fmt: str = "{:.1f}") -> str:
    """``median [min, max]``."""
    s = spread(xs)
    return f"{fmt.format(s['median'])} [{fmt.format(s['min'])}, {fmt.format(s['max'])}]"


def cpu_model() -> str:
    """The CPU's model name (:func:`sirl.common.precision.cpu_model`): machines here differ, so every result names
    it."""
    from sirl.common.precision import cpu_model as model

    return model()


def platform_line() -> str:
    return (f"{cpu_model()} | {platform.platform()} | python {platform.python_version()} | "
            f"os.cpu_count()={os.cpu_count()}")  # fmt: skip


def meta(**extra) -> dict:
    """The JSON ``meta``: date, platform, python, cpu_count, then ``extra``, then the command line.

    The command line goes last unless ``extra`` has a ``command`` key of its own, which keeps its place.
    """
    extra.setdefault("command", command_line())
    return {
        "date": _dt.datetime.now().isoformat(timespec="seconds"),
        "cpu_model": cpu_model(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cpu_count": os.cpu_count(),
        **extra,
    }


def command_line() -> str:
    return " ".join(["python", *sys.argv])


def write_json(path: str, **sections) -> None:
    """``{"meta": ..., ...}``: the sections in the order given, indented by one."""
    with open(path, "w") as f:
        json.dump(sections, f, indent=1)


def main_guard(main: Callable[[], int]) -> None:
    """``sys.exit(main())``, quietly when stdout is a closed pipe (``... | head``)."""
    with contextlib.suppress(BrokenPipeError):
        sys.exit(main())
