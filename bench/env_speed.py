"""Policy steps per second of ``sirl/Town-v0`` (dense traffic) against highway-env's ``intersection-v1``.

Usage::

    python bench/env_speed.py [--steps N] [--repeats R] [--profile] [--json OUT]

Every measurement runs in a fresh spawned subprocess (``IntersectionEnv`` overwrites
``IDMVehicle`` class attributes for the whole process), and the runs are interleaved
(town, intersection, intersection, town pinned to one core; repeated R times) so that
machine noise hits all of them alike. Env construction is excluded from the timing;
resets after ``terminated``/``truncated`` are included (``steps/s``), and the time
spent inside ``env.step`` alone is reported too (``step-only steps/s``).

Envs (same simulation and policy frequency, read from the town's config):

* ``town``: ``sirl/Town-v0`` with dense traffic (30 NPC cars), pedestrians, obstacles and
  red-light runners; constant action steer 0, throttle 0.5 (settles at 7.5 m/s).
* ``intersection``: ``intersection-v1`` (stock episodes), ``ContinuousAction`` with a speed
  range of [0, 7.5] m/s and the constant action (acceleration 0.1, steering 0), so its ego
  also settles at 7.5 m/s; ``initial_vehicle_count`` 40 and ``spawn_probability`` 1.0, the
  most traffic highway-env's spawn rules allow (a new car needs 15 m of free road).
* ``intersection-30``: the same env with the ego held still (acceleration -1) and episodes
  of 24 s, so that traffic builds up during the episode; the mean number of other vehicles
  over an episode is then close to the town's 30 (see the table for the measured count).
"""

from __future__ import annotations

import argparse
import cProfile
import os
import statistics
import sys
import time
import traceback
import warnings

import common

TOWN_CONFIG = {"traffic": "dense", "pedestrians": True, "obstacles": True, "red_light_runners": True}
TOWN_ACTION = (0.0, 0.5)  # steer, throttle
INTERSECTION_SPEED = 7.5  # [m/s] what the town's throttle 0.5 settles at
INTERSECTION_30_DURATION = 24  # [s] episode length of the "intersection-30" variant
DEFAULT_STEPS = {"town": 3000, "town-1core": 3000, "intersection": 300, "intersection-30": 240}
SEED = 0


def _town_freqs() -> tuple[int, int]:
    import gymnasium as gym

    import sirl  # noqa: F401  (registers sirl/Town-v0)

    env = gym.make("sirl/Town-v0", config=TOWN_CONFIG)
    c = env.unwrapped.config
    out = int(c["simulation_frequency"]), int(c["policy_frequency"])
    env.close()
    return out


def _make(kind: str, sim_hz: int, pol_hz: int):
    """(env, action, count_others) for one kind of env."""
    import gymnasium as gym
    import numpy as np

    gym.logger.min_level = gym.logger.ERROR  # intersection-v1's "out of date" notice
    if kind.startswith("town"):
        import sirl  # noqa: F401

        config = {**TOWN_CONFIG, "simulation_frequency": sim_hz, "policy_frequency": pol_hz}
        env = gym.make("sirl/Town-v0", config=config)
        action = np.array(TOWN_ACTION, dtype=np.float32)
        return env, action, lambda u: int(u.traffic.n)
    import highway_env  # noqa: F401

    # highway-env config updates are shallow: give the whole action dict
    config = {
        "simulation_frequency": sim_hz,
        "policy_frequency": pol_hz,
        "initial_vehicle_count": 40,
        "spawn_probability": 1.0,
        "action": {
            "type": "ContinuousAction",
            "steering_range": [-np.pi / 3, np.pi / 3],
            "longitudinal": True,
            "lateral": True,
            "dynamical": True,
            "speed_range": [0.0, INTERSECTION_SPEED],
        },
    }
    if kind == "intersection":
        action = np.array([0.1, 0.0], dtype=np.float32)  # acceleration, steering
    else:
        config["duration"] = INTERSECTION_30_DURATION
        action = np.array([-1.0, 0.0], dtype=np.float32)
    env = gym.make("intersection-v1", config=config)
    return env, action, lambda u: len(u.road.vehicles) - 1


def _run(kind: str, steps: int, sim_hz: int, pol_hz: int, pin: bool, profile: bool) -> dict:
    warnings.filterwarnings("ignore")
    if pin:
        os.sched_setaffinity(0, {0})
    import numpy as np

    env, action, count = _make(kind, sim_hz, pol_hz)
    u = env.unwrapped
    env.reset(seed=SEED)
    counts = np.zeros(steps, dtype=np.int64)
    episodes, resets, errors, first_error = 0, 0, 0, None
    t_step = t_reset = 0.0
    prof = cProfile.Profile() if profile else None
    if prof:
        prof.enable()
    t0 = time.perf_counter()
    for i in range(steps):
        t1 = time.perf_counter()
        try:
            _, _, terminated, truncated, _ = env.step(action)
        except Exception:  # record it, start a new episode and go on
            errors += 1
            first_error = first_error or traceback.format_exc()
            terminated, truncated = True, False
        t2 = time.perf_counter()
        t_step += t2 - t1
        counts[i] = count(u)
        if terminated or truncated:
            episodes += 1
            env.reset()
            resets += 1
            t_reset += time.perf_counter() - t2
    wall = time.perf_counter() - t0
    if prof:
        prof.disable()
    env.close()
    out = {
        "kind": kind,
        "steps": steps,
        "pinned": pin,
        "affinity": sorted(os.sched_getaffinity(0)),
        "wall_s": wall,
        "step_s": t_step,
        "reset_s": t_reset,
        "steps_per_s": steps / wall,
        "step_only_steps_per_s": steps / t_step,
        "episodes_ended": episodes,
        "others_mean": float(counts.mean()),
        "others_min": int(counts.min()),
        "others_max": int(counts.max()),
        "errors": errors,
        "first_error": first_error,
    }
    if prof:
        out["profile"] = common.profile_tables(prof, top=18)
    return out


def run_isolated(kind: str, steps: int, sim_hz: int, pol_hz: int, pin: bool = False, profile: bool = False) -> dict:
    """Run one measurement in a fresh spawned process (with one BLAS thread when pinned)."""
    env = common.thread_env(1) if pin else None
    return common.run_isolated(_run, (kind, steps, sim_hz, pol_hz, pin, profile), kind, env=env)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=None, help="policy steps per run for every env (default: per env)")
    ap.add_argument("--repeats", type=int, default=3, help="interleaved repeats (default 3)")
    ap.add_argument("--profile", action="store_true", help="also cProfile 2000 town steps")
    ap.add_argument("--json", default=None, help="write all results to this JSON file")
    args = ap.parse_args(argv)

    sim_hz, pol_hz = _town_freqs()
    kinds = ["town", "intersection", "intersection-30", "town-1core"]
    steps = {k: args.steps or DEFAULT_STEPS[k] for k in kinds}
    print(common.platform_line())
    print(f"simulation_frequency={sim_hz} Hz, policy_frequency={pol_hz} Hz, repeats={args.repeats}, steps={steps}")
    runs: list[dict] = []
    for r in range(args.repeats):
        for k in kinds:
            res = run_isolated(k, steps[k], sim_hz, pol_hz, pin=k == "town-1core")
            res["repeat"] = r
            runs.append(res)
            err = f", {res['errors']} errors" if res["errors"] else ""
            print(
                f"  repeat {r} {k:16s} {res['steps_per_s']:8.1f} steps/s (others mean {res['others_mean']:.1f}{err})",
                flush=True,
            )

    def med(kind: str, key: str) -> float:
        return statistics.median(x[key] for x in runs if x["kind"] == kind)

    print()
    hdr = (
        f"{'env':16s} {'steps/s':>9s} {'min':>8s} {'max':>8s} {'step-only':>10s} "
        f"{'others mean [min,max]':>22s} {'episodes':>9s} {'errors':>7s}"
    )
    print(hdr)
    summary = {}
    for k in kinds:
        xs = [x for x in runs if x["kind"] == k]
        sps = [x["steps_per_s"] for x in xs]
        summary[k] = {
            **{f"{stat}_steps_per_s": v for stat, v in common.spread(sps).items()},
            "median_step_only_steps_per_s": med(k, "step_only_steps_per_s"),
            "others_mean": statistics.fmean(x["others_mean"] for x in xs),
            "others_min": min(x["others_min"] for x in xs),
            "others_max": max(x["others_max"] for x in xs),
            "episodes_ended": sum(x["episodes_ended"] for x in xs),
            "errors": sum(x["errors"] for x in xs),
        }
        s = summary[k]
        cnt = f"{s['others_mean']:.1f} [{s['others_min']},{s['others_max']}]"
        print(
            f"{k:16s} {s['median_steps_per_s']:9.1f} {s['min_steps_per_s']:8.1f} {s['max_steps_per_s']:8.1f} "
            f"{s['median_step_only_steps_per_s']:10.1f} {cnt:>22s} {s['episodes_ended']:9d} {s['errors']:7d}"
        )
    print()
    ratios = {}
    for ref in ("intersection", "intersection-30"):
        per = []
        for r in range(args.repeats):
            t = next(x for x in runs if x["kind"] == "town" and x["repeat"] == r)
            i = next(x for x in runs if x["kind"] == ref and x["repeat"] == r)
            per.append(t["steps_per_s"] / i["steps_per_s"])
        ratios[ref] = {**common.spread(per), "per_repeat": per}
        ok = "meets" if ratios[ref]["median"] >= 10 else "MISSES"
        print(
            f"town / {ref:16s} ratio: median {ratios[ref]['median']:.1f}x "
            f"(repeats {', '.join(f'{v:.1f}' for v in per)}) -> {ok} the >= 10x target"
        )
    print(f"town on one core (pinned to CPU 0): median {summary['town-1core']['median_steps_per_s']:.1f} steps/s")

    profile = None
    if args.profile:
        res = run_isolated("town", 2000, sim_hz, pol_hz, profile=True)
        profile = res["profile"]
        print(f"\ncProfile of 2000 town steps (dense), {profile['total_s']:.2f} s profiled; top by own time:")
        print(common.fmt_profile(profile, "by_tottime", 12))
        print("\ntop by cumulative time:")
        print(common.fmt_profile(profile, "by_cumtime", 12))
        # keep the profiled run's counts in the output too
        profile["run"] = {k: v for k, v in res.items() if k != "profile"}

    for x in runs:
        if x["first_error"]:
            print(f"\nfirst error in {x['kind']} repeat {x['repeat']}:\n{x['first_error']}", file=sys.stderr)
    if args.json:
        meta = common.meta(simulation_frequency=sim_hz, policy_frequency=pol_hz)
        common.write_json(args.json, meta=meta, summary=summary, ratios=ratios, runs=runs, profile=profile)
    return 0


if __name__ == "__main__":
    common.main_guard(main)
