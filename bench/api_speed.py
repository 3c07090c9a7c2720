"""The Python API against the command line: env steps per second of the same SIRL run, side by side.

A user who trains ``SIRL(...)`` from Python should get ``sirl train``'s speed. Each repeat runs, in fresh
subprocesses and in alternating order (so both see the same load):

* ``cli``: ``sirl train --method sirl --route route00 --steps N ...``;
* ``api``: ``SIRL("MlpPolicy", make_env(...)).learn(N)`` from Python, as the docs show it;
* ``api, torch's threads``: the same with ``SIRL_TORCH_THREADS=torch`` (torch's own thread count: what the API
  did before it set the threads itself).

Each time is the subprocess's wall clock (imports, env, model, training, saving) for ``N`` env steps; the
table gives env steps per second and each API variant's ratio to the CLI in the same repeat.

    python bench/api_speed.py [--steps 600] [--repeats 3] [--json out.json]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import common

ENV = '{"time_limit_s": 30}'
API = """
import sys
from sirl.agents import SIRL
from sirl.training import make_env
env = make_env("route00", "dense", 0, time_limit_s=30)
SIRL("MlpPolicy", env, seed=0).learn(int(sys.argv[1]))
"""


def _wall(cmd: list[str], env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=600)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--json", default=None)
    args = p.parse_args()
    base = {**os.environ}
    base.pop("SIRL_TORCH_THREADS", None)
    sirl_bin = str(Path(sys.executable).parent / "sirl")
    rows: dict[str, list[float]] = {"cli": [], "api": [], "api, torch's threads": []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats):
            runs = {
                "cli": ([sirl_bin, "train", "--method", "sirl", "--route", "route00", "--steps", str(args.steps),
                         "--seed", "0", "--env-config", ENV, "--no-progress", "--out", f"{tmp}/cli{r}"], base),
                "api": ([sys.executable, "-c", API, str(args.steps)], base),
                "api, torch's threads": ([sys.executable, "-c", API, str(args.steps)],
                                         {**base, "SIRL_TORCH_THREADS": "torch"}),
            }  # fmt: skip
            order = list(runs) if r % 2 == 0 else list(reversed(runs))
            for name in order:
                rows[name].append(args.steps / _wall(*runs[name]))
    print(common.platform_line())
    print(f"{args.steps} env steps per run, {args.repeats} repeats, alternating order")
    print(f"{'variant':<22} {'env steps/s (median, range)':<30} ratio to cli per repeat")
    for name, xs in rows.items():
        ratios = [x / c for x, c in zip(xs, rows["cli"], strict=True)]
        print(f"{name:<22} {common.fmt_range(xs):<30} {', '.join(f'{q:.2f}' for q in ratios)}")
    if args.json:
        common.write_json(args.json, meta=common.meta(steps=args.steps, repeats=args.repeats),
                          steps_per_s=rows, median={k: statistics.median(v) for k, v in rows.items()})  # fmt: skip
    return 0


if __name__ == "__main__":
    common.main_guard(main)
