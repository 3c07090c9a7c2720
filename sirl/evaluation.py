"""Evaluation: trained models (:func:`evaluate`, behind ``sirl evaluate`` and the runner) and the experts table.

Every episode is driven by the one episode loop (:func:`sirl.episode.run_episode`).

``python -m sirl.evaluation experts`` makes the experts table of the README (``data/experts/``):
the dense and the sparse expert on every named route over many seeds, plus the dense expert on
random routes, with every episode's metrics, the per-step deviation distribution and each collision
explained. Results are cached one JSON file per episode (written atomically), so an interrupted run
resumes where it stopped and a rerun only computes what is missing.

:func:`cached` is that cache, and the probes' (:mod:`sirl.experiments.probes`, one CSV per run): the project's one
cache of evaluations, computed in its one process pool (:func:`sirl.common.pool.worker_pool`).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from sirl import registry
from sirl.common import runcode
from sirl.common.atomic import atomic_path, write_csv_atomic, write_json_atomic
from sirl.common.pool import worker_pool
from sirl.config import PriorConfig
from sirl.episode import ExpertDriver, ModelDriver
from sirl.episode import run_episode as drive_episode
from sirl.errors import InputError

LAT_BINS = np.round(np.arange(0.0, 5.05, 0.05), 2)  # [m] |lateral deviation| histogram edges
HEAD_BINS = np.round(np.arange(0.0, 0.505, 0.005), 3)  # [rad] |heading error| histogram edges
THRESHOLD_GRID = ((0.3, 0.1), (0.5, 0.15), (1.0, 0.3))  # (lateral m, heading rad) alternatives reported


@dataclass(frozen=True)
class EpisodeSpec:
    """One evaluation episode: who drives where, with which seed and env config."""

    driver: str  # an expert of the registry (sirl.registry.experts())
    route: str | tuple[str, ...]
    seed: int
    config: dict = field(default_factory=dict)
    expert: dict = field(default_factory=dict)  # SparseExpert keyword arguments

    def key(self) -> str:
        """Names the cached result: the spec and the code that drives an episode (the env, the experts, the loop)."""
        route = self.route if isinstance(self.route, str) else "custom"
        return f"{self.driver}_{route}_{self.seed}_{runcode.key_of(asdict(self), runcode.EPISODE_CODE)[:10]}"


def expert_episode(spec: EpisodeSpec) -> dict[str, Any]:
    """Drive one expert episode and return its metrics, deviation histograms and collision log."""
    import gymnasium as gym

    import sirl  # noqa: F401

    env = gym.make("sirl/Town-v0", config={"route": spec.route, **spec.config})
    driver = ExpertDriver(spec.driver, **spec.expert)
    lat, head, reasons = [], [], {}

    def record(k, obs, info, done):
        if k == 0:
            return
        expert = driver.expert
        why = getattr(expert, "reason", None) or getattr(getattr(expert, "dense", None), "reason", "")
        lat.append(abs(info["lateral_error_m"]))
        head.append(abs(info["heading_error_rad"]))
        reasons[why] = reasons.get(why, 0) + 1

    ep = drive_episode(env, driver, spec.seed, on_step=record)
    u, info = env.unwrapped, ep.info
    lat, head = np.asarray(lat), np.asarray(head)
    out = {
        "driver": spec.driver, "route": u.route.name if isinstance(spec.route, str) else "custom",
        "route_nodes": list(u.route.nodes), "route_length_m": u.route.length, "seed": spec.seed,
        "weather": u.weather_name, "terminated": ep.terminated, "truncated": ep.truncated, **info["metrics"],
        "lat_hist": np.histogram(np.minimum(lat, LAT_BINS[-1]), LAT_BINS)[0].tolist(),
        "head_hist": np.histogram(np.minimum(head, HEAD_BINS[-1]), HEAD_BINS)[0].tolist(),
        "collision_log": u.collision_log, "speed_limited_by": reasons,
    }  # fmt: skip
    for lt, ht in THRESHOLD_GRID:
        out[f"deviating_steps_{lt}m_{ht}rad"] = int(np.sum((lat > lt) | (head > ht)))
    if spec.driver == registry.role("prior"):  # the sparse expert's queries
        expert = driver.expert
        out["mean_query_interval_m"] = expert.mean_query_interval()
        out.update(_queries(expert))
    env.close()
    return out


def evaluate(run_dir: str | Path, route=None, episodes: int = 1, seed: int = 0, mode: str = "fused",
             traffic: str | None = None, env_config: dict | None = None, deterministic: bool = True,
             model=None) -> list[dict]:  # fmt: skip
    """Drive ``episodes`` episodes (seeds ``seed``, ``seed + 1``, ...) with the model trained in ``run_dir``.

    ``route``, ``traffic`` and ``env_config``: default the run's own (``run.json``); ``env_config`` replaces the
    run's. ``mode``: ``fused`` (as trained: SIRL's composite policy, Residual RL's prior + residual) or
    ``rl-only`` (the learned part alone); see :class:`sirl.episode.ModelDriver`. A row per episode: ``episode``,
    ``seed``, ``mode`` and every metric (:func:`evaluation_rows` adds what the episodes were driven on).
    ``model``: the run's model, where the caller holds it (the runner, right after training): not loaded again.
    """
    return [{k: v for k, v in r.items() if k not in CONDITIONS} for r in evaluation_rows(
        run_dir, route, episodes, seed, mode, traffic, env_config, deterministic, model)]  # fmt: skip


CONDITIONS = ("route", "traffic", "weather", "time_limit_s")  # what an evaluation episode was driven on


def evaluation_rows(run_dir: str | Path, route=None, episodes: int = 1, seed: int = 0, mode: str = "fused",
                    traffic: str | None = None, env_config: dict | None = None, deterministic: bool = True,
                    model=None) -> list[dict]:  # fmt: skip
    """:func:`evaluate`'s rows with :data:`CONDITIONS` after ``mode``: the route, traffic, weather and time
    limit [s] each episode was driven on (``sirl evaluate`` prints them)."""
    from sirl.training import load, make_env, read_config

    model, config = load(run_dir) if model is None else (model, read_config(run_dir))
    driver = ModelDriver(model, config.agent.method, mode, deterministic)  # checks mode before any env is made
    args = config.env_args()
    if env_config is not None:
        args = {"route": args["route"], "traffic": args["traffic"], **env_config}
    args.update({k: v for k, v in (("route", route), ("traffic", traffic)) if v is not None})
    env = make_env(seed=seed, **args)
    rows = []
    for ep in range(episodes):
        info = drive_episode(env, driver, seed + ep).info
        town = env.unwrapped
        conditions = {"route": info["route"], "traffic": args["traffic"], "weather": info["weather"],
                      "time_limit_s": round(float(town.time_limit), 3)}  # fmt: skip
        rows.append({"episode": ep, "seed": seed + ep, "mode": mode, **conditions, **info["metrics"],
                     **_queries(env.get_wrapper_attr("prior"))})  # fmt: skip
    env.close()
    return rows


def _queries(prior) -> dict[str, int]:
    """The prior's queries of the episode just driven (a :class:`~sirl.experts.SparseExpert`'s; none for another
    prior): ``distance_queries`` and ``standstill_queries``, ``light_queries`` where it re-queries on a light's
    change and ``stop_line_holds`` where it holds at a stop line, as an expert's episode reports them."""
    if not hasattr(prior, "query_odometer"):
        return {}
    light = {"light_queries": prior.light_queries} if prior.requery_on_light_change else {}
    hold = {"stop_line_holds": prior.stop_line_holds} if prior.stop_line_hold else {}
    return {"distance_queries": len(prior.query_odometer), "standstill_queries": prior.standstill_queries, **light,
            **hold}  # fmt: skip


def differs_from_training(run_dir: str | Path, route=None, traffic: str | None = None,
                          env_config: dict | None = None) -> list[str]:  # fmt: skip
    """What an evaluation with these arguments changes from the run's training config (``run.json``), one
    ``key: training -> evaluation`` string each; empty when it evaluates as the run was trained."""
    from sirl.training import read_config

    trained = read_config(run_dir).env_args()
    asked = {**trained, **({} if env_config is None else {"route": trained["route"], "traffic": trained["traffic"],
                                                           **env_config})}  # fmt: skip
    asked.update({k: v for k, v in (("route", route), ("traffic", traffic)) if v is not None})
    keys = [*trained, *(k for k in asked if k not in trained)]
    return [f"{k}: {trained.get(k, '(default)')!r} -> {asked.get(k, '(default)')!r}" for k in keys
            if trained.get(k) != asked.get(k)]  # fmt: skip


def explain_collision(c: dict) -> str:
    """Who hit whom, from a collision record of ``TownEnv.collision_log``."""
    if c["kind"] == "static":
        return "ego drove into a " + ("broken-down car in its lane" if c.get("blocking") else "parked car")
    if c["kind"] == "pedestrian":
        return f"ego hit a pedestrian ({c.get('scenario', 'crossing')})"
    who = "a red-light runner" if c.get("runner") else "an NPC car"
    if c["where"] == "rear":
        return f"{who} drove into the ego from behind"
    if c["other_speed"] > c["ego_speed"] + 0.5:
        return f"{who} drove into the ego ({c['where']}, ego at {c['ego_speed']:.1f} m/s)"
    return f"ego drove into {who} ({c['where']}, the other at {c['other_speed']:.1f} m/s)"


def cached(jobs: Sequence[tuple[str | Path, Callable[[], Any]]], workers: int | None = None, progress: bool = False,
           desc: str = "jobs") -> list[Path]:  # fmt: skip
    """The project's one cache of evaluations: each job is ``(path, compute)``, a result file and the picklable
    function (a module-level function or a ``functools.partial`` of one) that computes it: a JSON object (a
    ``.json`` file, :func:`~sirl.common.atomic.write_json_atomic`) or a list of rows (a ``.csv`` file,
    :func:`~sirl.common.atomic.write_csv_atomic`). A file that exists is kept as it is; the missing ones are
    computed in the one process pool (:func:`sirl.common.pool.worker_pool`, one torch thread per process), or in
    this process where ``workers`` is 1 or one job is missing, each written atomically as soon as its job ends,
    so an interrupted call keeps what finished. A job that fails is raised (the first in ``jobs``' order) once
    the others are done and written. Returns every job's path, in ``jobs``' order.

    ``workers``: None (one per core) or an integer >= 1. ``progress``: a tqdm bar (``desc``) over the jobs
    computed."""
    from concurrent.futures import as_completed

    from tqdm import tqdm

    if workers is not None and (isinstance(workers, bool) or not (isinstance(workers, int) and workers >= 1)):
        raise InputError(f"workers: bad value {workers!r}; allowed: None (one per core) or an integer >= 1")
    paths = [Path(path) for path, _ in jobs]
    for path in paths:
        if path.suffix not in _WRITERS:
            raise InputError(f"cache file: bad value {str(path)!r}; allowed: a name ending in .json or .csv")
    todo = [(path, compute) for path, (_, compute) in zip(paths, jobs, strict=True) if not path.exists()]
    workers = min(workers or os.cpu_count() or 1, max(len(todo), 1))
    failed: dict[Path, BaseException] = {}
    with tqdm(total=len(todo), disable=not progress, desc=desc) as bar:
        if workers == 1:
            for path, compute in todo:
                try:
                    _WRITERS[path.suffix](path, compute())
                except Exception as e:  # raised once the others are written
                    failed[path] = e
                bar.update()
        else:
            with worker_pool(workers) as pool:
                running = {pool.submit(_one_thread, compute): path for path, compute in todo}
                for job in as_completed(running):
                    if job.exception() is not None:
                        failed[running[job]] = job.exception()
                    else:
                        _WRITERS[running[job].suffix](running[job], job.result())
                    bar.update()
    if failed:
        raise next(failed[path] for path, _ in todo if path in failed)
    return paths


_WRITERS = {".json": write_json_atomic, ".csv": write_csv_atomic}


def _one_thread(compute: Callable[[], Any]) -> Any:
    """``compute()`` in a pool's process, on one torch thread (the pool's processes share the cores)."""
    import torch

    torch.set_num_threads(1)
    return compute()


def expert_episodes(specs: list[EpisodeSpec], cache: Path, workers: int | None = None, progress: bool = True) -> list:
    """Drive (or load from ``cache``: one JSON file per episode, named by :meth:`EpisodeSpec.key`) every expert
    episode, ``workers`` processes at a time (default: one per core), by :func:`cached`. Each episode's record as
    its file holds it, so a table made from episodes driven now is the one made from the cache later."""
    jobs = [(Path(cache) / f"{s.key()}.json", partial(expert_episode, s)) for s in specs]
    return [json.loads(path.read_text()) for path in cached(jobs, workers, progress, desc="episodes")]


def expert_specs(seeds: int, random_routes: int, traffic: str = "dense",
                 n_samples: int = PriorConfig.n_samples) -> list[EpisodeSpec]:  # fmt: skip
    from sirl.envs.town import NAMED_ROUTES

    config = {"traffic": traffic, "pedestrians": True, "obstacles": True, "red_light_runners": True}
    dense, sparse = registry.role("reference"), registry.role("prior")
    options = {"interval_m": PriorConfig.interval_m, "mode": PriorConfig.mode, "n_samples": n_samples}
    specs = [
        EpisodeSpec(driver, route, seed, config, options if driver == sparse else {})
        for route in NAMED_ROUTES
        for driver in (dense, sparse)
        for seed in range(seeds)
    ]
    specs += [EpisodeSpec(dense, "random", 1000 + k, config) for k in range(random_routes)]
    return specs


def summarise(rows: list[dict]):
    """Per (driver, route): mean, std, min and max over seeds of the main metrics."""
    import pandas as pd

    df = pd.DataFrame([{k: v for k, v in r.items() if not isinstance(v, list | dict)} for r in rows])
    n_random = int((df["route"] == "random").sum() / max(df.loc[df["route"] == "random", "driver"].nunique(), 1))
    df["route_group"] = np.where(df["route"] == "random", f"random ({n_random} routes)", df["route"])
    cols = ["total_reward", "route_completion", "collisions", "red_lights", "outside_route_lanes", "driving_score",
            "steps"]  # fmt: skip
    g = df.groupby(["driver", "route_group"])[cols]
    summary = g.agg(["mean", "std", "min", "max"])
    summary.columns = [f"{a}_{b}" for a, b in summary.columns]
    summary["episodes"] = g.size()
    return df, summary.reset_index()


def experts_main(args) -> int:
    import pandas as pd

    out = Path(args.out)
    specs = expert_specs(args.seeds, args.random_routes, args.traffic, args.n_samples)
    rows = expert_episodes(specs, out / "episodes", args.workers)
    df, summary = summarise(rows)
    for name, table in (("episodes.csv", df.drop(columns=["route_group"])), ("summary.csv", summary)):
        with atomic_path(out / name) as tmp:
            table.to_csv(tmp, index=False)
    hist = []
    for driver in (registry.role("reference"), registry.role("prior")):
        sel = [r for r in rows if r["driver"] == driver and r["route"] != "random"]
        hist.append(pd.DataFrame({"driver": driver, "kind": "lateral_m", "bin_lo": LAT_BINS[:-1],
                                  "steps": np.sum([r["lat_hist"] for r in sel], 0)}))  # fmt: skip
        hist.append(pd.DataFrame({"driver": driver, "kind": "heading_rad", "bin_lo": HEAD_BINS[:-1],
                                  "steps": np.sum([r["head_hist"] for r in sel], 0)}))  # fmt: skip
    pd.concat(hist).to_csv(out / "deviation_hist.csv", index=False)
    collisions = [{"driver": r["driver"], "route": r["route"], "seed": r["seed"], **c, "cause": explain_collision(c)}
                  for r in rows for c in r["collision_log"]]  # fmt: skip
    pd.DataFrame(collisions).to_csv(out / "collisions.csv", index=False)
    if args.figure:
        from sirl.plots import deviation_figure, save_figure

        save_figure(deviation_figure(out / "deviation_hist.csv"), args.figure)
    from sirl.experiments.report import experts_table

    print(experts_table(summary))
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sirl.evaluation")
    sub = p.add_subparsers(dest="command", required=True)
    e = sub.add_parser("experts", help="the experts table (data/experts/)")
    e.add_argument("--seeds", type=int, default=20)
    e.add_argument("--random-routes", type=int, default=50)
    e.add_argument("--traffic", default="dense")
    e.add_argument("--n-samples", type=int, default=PriorConfig.n_samples)
    e.add_argument("--workers", type=int, default=None)
    e.add_argument("--out", default="data/experts")
    e.add_argument("--figure", default="figures/expert_deviation.png")
    args = p.parse_args(argv)
    if args.seeds < 1 or args.random_routes < 0:
        p.error(f"--seeds must be >= 1 and --random-routes >= 0, got {args.seeds} and {args.random_routes}")
    try:
        return experts_main(args)
    except InputError as e:  # a bad value (--workers 0): one line, exit 2
        print(f"python -m sirl.evaluation: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
