"""Torch's threads when a saved SIRL run drives: one thread against torch's default, on an idle and a busy machine.

Usage::

    python bench/deploy_threads.py [--calls N] [--repeats R] [--busy 0,1] [--nice K] [--json OUT]

What is timed: ``SIRL.predict(obs, deterministic=True, prior=info["prior"])``, the composite policy's action as
``sirl evaluate``, ``sirl render`` and the experiments' probes deploy it, on ``N`` real observations of route00 in
dense traffic (the sparse expert drives to make them, untimed). The model is the safe-SIRL designs' SIRL (an
ensemble of 3 SAC actors of 256x256, action-space fusion), untrained: its forward pass costs what a trained one's
does. Each measurement is a fresh spawned process (``common.run_isolated``) with torch's intra-op threads and the
OpenMP/MKL variables set to 1 or to torch's default (the machine's cores), the two interleaved, ``R`` times.

``--busy K``: K processes spinning in pure Python beside the measurement, for the case of a probe or a render
beside a grid that holds the other cores. The ratio (default threads / one thread, time per call) is taken per
repeat, side by side on the same machine state, and its median and range reported. ``--nice K``: the measured
process at niceness K (e.g. the niceness of a grid already running beside it, for a probe at the grid's
priority; the spinners run at the script's own).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import statistics
import time

import common


def _spin(stop) -> None:
    while not stop.is_set():
        sum(range(10_000))


def _run(threads: int, calls: int, nice: int = 0) -> dict:
    import warnings

    warnings.filterwarnings("ignore")
    os.nice(nice)
    import torch

    torch.set_num_threads(threads)
    from sirl.agents import SIRL
    from sirl.training import make_env

    env = make_env("route00", "dense", 0)
    model = SIRL("MlpPolicy", env, sigma_psi=0.1, fusion_space="action", seed=0)
    obs, info = env.reset(seed=10000)
    states = []
    for _ in range(calls):
        states.append((obs, info["prior"]))
        obs, _, term, trunc, info = env.step(info["prior"]["mean"])
        if term or trunc:
            obs, info = env.reset()
    model.predict(states[0][0], deterministic=True, prior=states[0][1])  # warm-up
    t0 = time.perf_counter()
    for o, p in states:
        model.predict(o, deterministic=True, prior=p)
    per_call = (time.perf_counter() - t0) / calls
    return {"threads": torch.get_num_threads(), "ms_per_call": 1e3 * per_call}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=500)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--busy", default="0,1", help="comma-separated numbers of spinning processes beside it")
    ap.add_argument("--nice", type=int, default=0, help="the measured process's niceness (default 0)")
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    default = os.cpu_count() or 1
    print(common.platform_line())
    print(
        f"torch's default threads here: {default}; {a.calls} calls per measurement, {a.repeats} repeats, "
        f"niceness {a.nice}"
    )
    results = {}
    for busy in (int(b) for b in a.busy.split(",")):
        stop = mp.Event()
        spinners = [mp.Process(target=_spin, args=(stop,)) for _ in range(busy)]
        for p in spinners:
            p.start()
        rows = []
        try:
            for _ in range(a.repeats):
                row = {}
                for threads in (default, 1):
                    args, label = (threads, a.calls, a.nice), f"threads {threads}"
                    row[threads] = common.run_isolated(_run, args, label, common.thread_env(threads))["ms_per_call"]
                rows.append(row)
        finally:
            stop.set()
            for p in spinners:
                p.join()
        ratios = [row[default] / row[1] for row in rows]
        one = [row[1] for row in rows]
        many = [row[default] for row in rows]
        results[f"busy_{busy}"] = {"ms_per_call_1": one, f"ms_per_call_{default}": many, "ratio": ratios}
        print(f"busy {busy}: one thread {common.fmt_range(one, '{:.2f}')} ms/call, {default} threads "
              f"{common.fmt_range(many, '{:.2f}')} ms/call; {default} threads / one: median "
              f"{statistics.median(ratios):.2f}x (repeats {', '.join(f'{x:.2f}' for x in ratios)})")  # fmt: skip
    if a.json:
        common.write_json(a.json, meta=common.meta(calls=a.calls, repeats=a.repeats, nice=a.nice), results=results)
    return 0


if __name__ == "__main__":
    common.main_guard(main)
