"""Cost of the experts (``sirl.experts``) per env step, against the env step itself.

Usage::

    python bench/expert_cost.py [--steps N] [--repeats R] [--routes A,B] [--profile-steps P] [--json OUT]

Target (issue "the experts"): the expert's cost per step is at most 20% of an env step with
Monte Carlo sampling on, i.e. ``SparseExpert(interval_m=5, mode="hold", n_samples=8)``.

Env: ``gym.make("sirl/Town-v0", config={"traffic": "dense", "route": R})`` (30 NPC cars and the
default pedestrians, obstacles and red-light runners). The expert under test drives, so the episode
goes through the junctions; after ``terminated``/``truncated`` the env is reset with the next seed
(0, 1, 2, ...) and a sparse expert is reset with it.

Experts (one run each):

* ``dense``: ``DenseExpert(env).act()`` every step (a full plan every step).
* ``sparse-N``: ``SparseExpert(env, interval_m=5.0, mode="hold", n_samples=N, seed=0).act()`` every
  step: a Monte Carlo query (N noisy plans; one noise-free plan for N=1) every 5 m of driving and once
  per second while standing still, a held command in between. Its cost is amortised over all steps.

Every run is a fresh spawned subprocess and the runs are interleaved (route x expert, repeated R
times) so machine noise hits all of them alike. Inside a run, the time in ``env.step`` and the time in
``expert.act()`` are summed separately; the ratio expert/env-step is taken per run (both timed side by
side in the same process) and the median and range over the repeats are reported. Env construction
and resets are not timed. Finally one dense run is profiled (cProfile around ``act()`` only).
"""

from __future__ import annotations

import argparse
import cProfile
import statistics
import sys
import time
import traceback
import warnings

import common

ROUTES = ("route00", "test")
EXPERTS = ("dense", "sparse-8", "sparse-16", "sparse-1")
TARGET = 0.20  # expert time per step / env step time, for sparse-8
TARGET_EXPERT = "sparse-8"
INTERVAL_M = 5.0
STANDSTILL_V = 0.3  # [m/s] below this the ego counts as standing (the sparse expert's own threshold)
STUCK_S = 20.0  # [s] a standstill this long is reported as "stuck"


def _make_expert(kind: str, env):
    from sirl.experts import DenseExpert, SparseExpert

    if kind == "dense":
        return DenseExpert(env)
    n = int(kind.split("-")[1])
    return SparseExpert(env, interval_m=INTERVAL_M, mode="hold", n_samples=n, seed=0)


def _end_reason(info: dict, terminated: bool, truncated: bool, deviation_limit: float) -> str:
    m = info["metrics"]
    if truncated:
        return "truncated (time limit)"
    if not terminated:
        return "running"
    if m["route_completion"] >= 100.0 - 1e-6:
        return "arrived"
    if abs(info["lateral_error_m"]) > deviation_limit:
        return "deviation > 5 m"
    return "terminated (other)"


def _run(route: str, kind: str, steps: int, profile: bool = False) -> dict:
    warnings.filterwarnings("ignore")
    import gymnasium as gym
    import numpy as np

    import sirl  # noqa: F401  (registers sirl/Town-v0)

    gym.logger.min_level = gym.logger.ERROR
    env = gym.make("sirl/Town-v0", config={"traffic": "dense", "route": route})
    u = env.unwrapped
    seed = 0
    env.reset(seed=seed)
    expert = _make_expert(kind, env)
    sparse = kind != "dense"
    n_plans_per_query = 1 if not sparse else expert.n_samples
    t_env = t_act = t_query = 0.0
    n_query = n_dist = n_stand = 0
    query_gaps: list[float] = []  # distance [m] between consecutive distance-triggered queries
    episodes: list[dict] = []
    errors, first_error = 0, None
    stand_steps = longest_stand = 0
    stuck_reason = ""
    reasons: dict[str, int] = {}
    dense_reason = expert.dense if sparse else expert
    prof = cProfile.Profile() if profile else None
    ep_steps = 0
    deviation_limit = float(u.config["termination_deviation_m"])

    def close_episode(info, terminated, truncated, error=None):
        m = info["metrics"] if info else {}
        rec = {
            "seed": seed,
            "steps": ep_steps,
            "end": "exception" if error else _end_reason(info, terminated, truncated, deviation_limit),
            "route_completion": m.get("route_completion", float("nan")),
            "collisions_vehicle": m.get("collisions_vehicle", 0),
            "collisions_pedestrian": m.get("collisions_pedestrian", 0),
            "collisions_static": m.get("collisions_static", 0),
            "red_lights": m.get("red_lights", 0),
            "driving_score": m.get("driving_score", float("nan")),
        }
        if sparse:
            rec["mean_query_interval_m"] = expert.mean_query_interval()
            rec["distance_queries"] = len(expert.query_odometer)
            rec["standstill_queries"] = expert.standstill_queries
            query_gaps.extend(np.diff(expert.query_odometer).tolist())
        episodes.append(rec)

    info, terminated, truncated = None, False, False
    for _ in range(steps):
        try:
            if prof:
                prof.enable()
            t0 = time.perf_counter()
            action = expert.act()
            t1 = time.perf_counter()
            if prof:
                prof.disable()
            if sparse and expert.fresh:
                n_query += 1
                t_query += t1 - t0
            _, _, terminated, truncated, info = env.step(action)
            t2 = time.perf_counter()
        except Exception:  # record it, start a new episode and go on
            if prof:
                prof.disable()
            errors += 1
            first_error = first_error or traceback.format_exc()
            close_episode(info, False, False, error=True)
            seed += 1
            env.reset(seed=seed)
            if sparse:
                expert.reset(seed)
            ep_steps, stand_steps, info = 0, 0, None
            continue
        t_act += t1 - t0
        t_env += t2 - t1
        ep_steps += 1
        reasons[dense_reason.reason] = reasons.get(dense_reason.reason, 0) + 1
        if u.ego[3] < STANDSTILL_V:
            stand_steps += 1
            if stand_steps > longest_stand:
                longest_stand = stand_steps
                stuck_reason = f"seed {seed}, step {ep_steps}, s={u.route_s:.1f} m, reason {dense_reason.reason!r}"
        else:
            stand_steps = 0
        if terminated or truncated:
            close_episode(info, terminated, truncated)
            seed += 1
            env.reset(seed=seed)
            if sparse:
                expert.reset(seed)
            ep_steps, stand_steps = 0, 0
    if ep_steps:
        close_episode(info, terminated, truncated)
    pol_dt = 1.0 / u.config["policy_frequency"]
    env.close()
    if sparse:
        n_dist = sum(e["distance_queries"] for e in episodes)
        n_stand = sum(e["standstill_queries"] for e in episodes)
    done = steps - errors
    out = {
        "route": route,
        "expert": kind,
        "steps": done,
        "env_us_per_step": 1e6 * t_env / done,
        "expert_us_per_step": 1e6 * t_act / done,
        "ratio": t_act / t_env,
        "plans_per_query": n_plans_per_query,
        "queries": n_query if sparse else done,
        "distance_queries": n_dist if sparse else None,
        "standstill_queries": n_stand if sparse else None,
        "queries_per_step": (n_query if sparse else done) / done,
        "plans_per_step": (n_query if sparse else done) * n_plans_per_query / done,
        "us_per_query": 1e6 * (t_query / n_query if sparse else t_act / done) if (n_query or not sparse) else None,
        "hold_us_per_call": 1e6 * (t_act - t_query) / max(done - n_query, 1) if sparse else None,
        "mean_query_interval_m": float(np.mean(query_gaps)) if query_gaps else None,
        "longest_standstill_s": longest_stand * pol_dt,
        "longest_standstill_at": stuck_reason,
        "speed_reasons": reasons,
        "episodes": episodes,
        "errors": errors,
        "first_error": first_error,
    }
    if prof:
        out["profile"] = common.profile_tables(prof, top=12)
    return out


def run_isolated(route: str, kind: str, steps: int, profile: bool = False) -> dict:
    """Run one measurement in a fresh spawned process."""
    return common.run_isolated(_run, (route, kind, steps, profile), f"{route}/{kind}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=2500, help="env steps per run (default 2500)")
    ap.add_argument("--repeats", type=int, default=3, help="interleaved repeats (default 3)")
    ap.add_argument("--routes", default=",".join(ROUTES), help=f"comma-separated routes (default {','.join(ROUTES)})")
    ap.add_argument("--profile-steps", type=int, default=1000, help="steps of the profiled dense run (0: none)")
    ap.add_argument("--json", default=None, help="write all results to this JSON file")
    args = ap.parse_args(argv)
    routes = [r for r in args.routes.split(",") if r]
    code_before = common.code_hash(16, names=True)

    print(common.platform_line())
    print(f"routes={routes}, experts={list(EXPERTS)}, steps={args.steps}, repeats={args.repeats}")
    runs: list[dict] = []
    for r in range(args.repeats):
        for route in routes:
            for kind in EXPERTS:
                res = run_isolated(route, kind, args.steps)
                res["repeat"] = r
                runs.append(res)
                err = f", {res['errors']} errors" if res["errors"] else ""
                print(
                    f"  repeat {r} {route:8s} {kind:10s} env {res['env_us_per_step']:7.1f} us/step, "
                    f"expert {res['expert_us_per_step']:7.1f} us/step, ratio {100 * res['ratio']:6.1f}%, "
                    f"{res['queries_per_step']:.3f} queries/step{err}",
                    flush=True,
                )

    print()
    hdr = (
        f"{'route':8s} {'expert':10s} {'env us/step':>22s} {'expert us/step':>22s} {'ratio %':>22s} "
        f"{'us/query':>9s} {'q/step':>7s} {'plans/step':>10s} {'interval m':>10s} {'standstill q':>12s}"
    )
    print(hdr)
    summary: dict[str, dict] = {}
    rng = common.fmt_range  # "median [min, max]"
    for route in routes:
        for kind in EXPERTS:
            xs = [x for x in runs if x["route"] == route and x["expert"] == kind]
            uq = [x["us_per_query"] for x in xs if x["us_per_query"] is not None]
            iv = [x["mean_query_interval_m"] for x in xs if x["mean_query_interval_m"] is not None]
            s = {
                "env_us_per_step": [x["env_us_per_step"] for x in xs],
                "expert_us_per_step": [x["expert_us_per_step"] for x in xs],
                "ratio": [x["ratio"] for x in xs],
                "us_per_query_median": statistics.median(uq) if uq else None,
                "queries_per_step": statistics.fmean(x["queries_per_step"] for x in xs),
                "plans_per_step": statistics.fmean(x["plans_per_step"] for x in xs),
                "mean_query_interval_m": statistics.fmean(iv) if iv else None,
                "standstill_queries": sum(x["standstill_queries"] or 0 for x in xs),
                "distance_queries": sum(x["distance_queries"] or 0 for x in xs),
                "errors": sum(x["errors"] for x in xs),
            }
            s["ratio_median"] = statistics.median(s["ratio"])
            summary[f"{route}/{kind}"] = s
            iv_s = f"{s['mean_query_interval_m']:.2f}" if s["mean_query_interval_m"] is not None else "-"
            sq = str(s["standstill_queries"]) if kind != "dense" else "-"
            uq_s = f"{s['us_per_query_median']:.0f}" if s["us_per_query_median"] is not None else "-"
            print(
                f"{route:8s} {kind:10s} {rng(s['env_us_per_step']):>22s} {rng(s['expert_us_per_step']):>22s} "
                f"{rng([100 * v for v in s['ratio']]):>22s} {uq_s:>9s} {s['queries_per_step']:7.3f} "
                f"{s['plans_per_step']:10.3f} {iv_s:>10s} {sq:>12s}"
            )
    print()
    verdict = {}
    for route in routes:
        s = summary[f"{route}/{TARGET_EXPERT}"]
        ok = max(s["ratio"]) <= TARGET
        verdict[route] = {"ratio_median": s["ratio_median"], "ratio_max": max(s["ratio"]), "met": ok}
        print(
            f"{route}: {TARGET_EXPERT} costs {100 * s['ratio_median']:.1f}% of an env step (median; "
            f"{100 * min(s['ratio']):.1f}-{100 * max(s['ratio']):.1f}%) -> target <= {100 * TARGET:.0f}% "
            f"{'met' if ok else 'NOT met'}"
        )

    print("\nepisodes (all repeats):")
    for route in routes:
        for kind in EXPERTS:
            xs = [x for x in runs if x["route"] == route and x["expert"] == kind]
            eps = [e for x in xs for e in x["episodes"]]
            ends: dict[str, int] = {}
            for e in eps:
                ends[e["end"]] = ends.get(e["end"], 0) + 1
            col = [sum(e[k] for e in eps) for k in ("collisions_vehicle", "collisions_pedestrian", "collisions_static")]
            red = sum(e["red_lights"] for e in eps)
            done = ", ".join(f"{e['route_completion']:.0f}" for e in eps if e["end"] != "running") or "-"
            stuck = max(xs, key=lambda x: x["longest_standstill_s"])
            print(
                f"  {route:8s} {kind:10s} ends {ends} (completion % of ended: {done}), "
                f"collisions veh/ped/static {col}, red lights {red}, "
                f"longest standstill {stuck['longest_standstill_s']:.1f} s ({stuck['longest_standstill_at']})"
            )

    profile = None
    if args.profile_steps > 0:
        res = run_isolated(routes[0], "dense", args.profile_steps, profile=True)
        profile = res["profile"]
        print(
            f"\ncProfile of DenseExpert.act() over {args.profile_steps} {routes[0]} steps "
            f"({profile['total_s']:.2f} s profiled); top by own time:"
        )
        print(common.fmt_profile(profile, "by_tottime", 8))
        print("top by cumulative time:")
        if profile["by_cumtime"]:
            print(common.fmt_profile(profile, "by_cumtime", 12, header=False))
        profile["run"] = {k: v for k, v in res.items() if k != "profile"}

    code_after = common.code_hash(16, names=True)
    if code_after != code_before:
        print(f"\nWARNING: the sirl sources changed during the run ({code_before} -> {code_after})", file=sys.stderr)
    for x in runs:
        if x["first_error"]:
            where = f"{x['route']}/{x['expert']} repeat {x['repeat']}"
            print(f"\nfirst error in {where}:\n{x['first_error']}", file=sys.stderr)
    if args.json:
        meta = common.meta(
            command=common.command_line(),  # before the rest, as it always was
            target=TARGET,
            target_expert=TARGET_EXPERT,
            sirl_code_hash_before=code_before,
            sirl_code_hash_after=code_after,
        )
        common.write_json(args.json, meta=meta, summary=summary, verdict=verdict, runs=runs, profile=profile)
    return 0


if __name__ == "__main__":
    common.main_guard(main)
