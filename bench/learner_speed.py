"""Env steps per second while training: SIRL (3 agents, and 1) against one stable-baselines3 SAC.

Usage::

    python bench/learner_speed.py [--steps N] [--repeats R] [--threads T] [--json OUT]

Targets: SIRL with 3 agents costs at most 1.4x one SAC per env step in fp32, and at most 0.9x with
``precision="bf16"`` where the CPU multiplies bf16 natively (AMX or AVX512-BF16), at the same network size
(256x256) and batch (100), i.e. ``SIRL time/step / SAC time/step`` (the same number as ``SAC steps/s / SIRL
steps/s``). The first target of the project was 2x.

Methods, built by :func:`sirl.training.make_model` (lr 1e-3, gamma 0.99, batch 100, learning_starts
100, train_freq 1, one gradient step per env step, CPU):

* ``sac``: ``make_model(train_spec("sac", ...), env)``, stable-baselines3's ``SAC`` with ``net_arch`` [256, 256].
* ``sac-fused``: the same SAC with torch's fused Adam (``optimizer_kwargs={"fused": True}``), as SIRL
  uses it; the ratio against it is reported too, so the gain from the optimiser is not hidden.
* ``sirl-3``: ``make_model(train_spec("sirl", ...), env)``, 3 SAC learners as one batched network; each learner
  trains on its own minibatch of 100 (one buffer sample of 300 per gradient step).
* ``sirl-1``: the same with ``hyper={"n_agents": 1}``.
* ``sirl-3-bf16``: ``sirl-3`` with ``hyper={"precision": "bf16"}`` (bf16 autocast, fp32 master weights); only
  where :func:`sirl.common.precision.native_bf16` says the CPU has it (the line says so where it is skipped).

Envs:

* ``pendulum``: ``Pendulum-v1`` (obs 3, action 1) in ``sirl.wrappers.PriorInfoWrapper`` with a constant
  prior (mean 0, std 0.1): the env is nearly free, so this isolates the learners' own cost.
* ``town``: ``sirl.training.make_env("route00", "dense", seed)``, the town with the sparse expert's
  prior in ``info["prior"]``, as in training.

Every measurement is a fresh spawned subprocess with ``torch.set_num_threads(T)`` (and
``OMP_NUM_THREADS``/``MKL_NUM_THREADS`` = T); runs are interleaved (env x method, repeated R times) so
machine noise hits all of them alike. In each run: build env and model, a warm-up ``learn(200)`` (so
the buffer is past ``learning_starts`` and the first updates are done), then the timed
``learn(N, reset_num_timesteps=False)``; episode resets inside it are included. The time inside
``model.train`` is summed separately (``train ms/step``); the rest is collecting (policy, env, prior,
buffer). The SIRL/SAC ratio is taken per repeat (paired runs) and its median and range reported.
Then, once, the same with 2 torch threads (pendulum only, if ``--threads`` is 1), and a cProfile of
``SIRL.train`` alone (sirl-3 on pendulum).
"""

from __future__ import annotations

import argparse
import cProfile
import statistics
import sys
import time
import warnings

import common

ENVS = ("pendulum", "town")
METHODS = ("sac", "sac-fused", "sirl-3", "sirl-1", "sirl-3-bf16")
TARGETS = {"sirl-3": 1.4, "sirl-3-bf16": 0.9}  # SIRL time per env step / SAC time per env step
WARMUP = 200
SEED = 0


def _constant_prior():
    import numpy as np

    out = {"mean": np.zeros(1), "std": np.full(1, 0.1), "fresh": True}
    return lambda: out


def _make_env(env_name: str):
    import gymnasium as gym

    if env_name == "pendulum":
        from sirl.wrappers import PriorInfoWrapper

        return PriorInfoWrapper(gym.make("Pendulum-v1"), _constant_prior())
    from sirl.training import make_env

    return make_env("route00", "dense", SEED)


def _make_model(method: str, env):
    from sirl.common.spec import train_spec
    from sirl.training import make_model

    if method == "sac":
        return make_model(train_spec("sac", "route00", SEED, 1), env)
    if method == "sac-fused":  # the same SAC with torch's fused Adam, as SIRL uses: the fairest pairing
        hyper = {"policy_kwargs": {"optimizer_kwargs": {"fused": True}}}
        return make_model(train_spec("sac", "route00", SEED, 1, hyper=hyper), env)
    hyper = {"n_agents": int(method.split("-")[1])}
    if method.endswith("-bf16"):
        hyper["precision"] = "bf16"
    return make_model(train_spec("sirl", "route00", SEED, 1, hyper=hyper), env)


def _run(env_name: str, method: str, steps: int, threads: int, profile: bool) -> dict:
    warnings.filterwarnings("ignore")
    import torch

    torch.set_num_threads(threads)
    env = _make_env(env_name)
    model = _make_model(method, env)
    model.learn(WARMUP)
    timer = {"train_s": 0.0, "calls": 0, "gradient_steps": 0}
    prof = cProfile.Profile() if profile else None
    orig_train = model.train

    def timed_train(gradient_steps: int, batch_size: int = 100) -> None:
        if prof:
            prof.enable()
        t = time.perf_counter()
        orig_train(gradient_steps, batch_size)
        timer["train_s"] += time.perf_counter() - t
        if prof:
            prof.disable()
        timer["calls"] += 1
        timer["gradient_steps"] += gradient_steps

    model.train = timed_train  # learn() calls self.train(...): the instance attribute wins
    n0, ep0 = model.num_timesteps, model._episode_num
    t0 = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    wall = time.perf_counter() - t0
    done = model.num_timesteps - n0
    env.close()
    out = {
        "env": env_name,
        "method": method,
        "threads": threads,
        "torch_threads": torch.get_num_threads(),
        "steps": done,
        "wall_s": wall,
        "steps_per_s": done / wall,
        "ms_per_step": 1e3 * wall / done,
        "train_s": timer["train_s"],
        "train_ms_per_step": 1e3 * timer["train_s"] / done,
        "collect_ms_per_step": 1e3 * (wall - timer["train_s"]) / done,
        "gradient_steps": timer["gradient_steps"],
        "episodes": model._episode_num - ep0,  # episodes ended inside the timed learn()
        "n_updates": int(getattr(model, "_n_updates", -1)),
    }
    if prof:
        out["profile"] = common.profile_tables(prof, top=15)
    return out


def run_isolated(env_name: str, method: str, steps: int, threads: int, profile: bool = False) -> dict:
    """Run one measurement in a fresh spawned process with ``threads`` torch/BLAS threads."""
    args = (env_name, method, steps, threads, profile)
    return common.run_isolated(_run, args, f"{env_name}/{method}", env=common.thread_env(threads))


def _summary(runs: list[dict]) -> dict:
    out = {}
    for key in dict.fromkeys((x["env"], x["method"], x["threads"]) for x in runs):
        xs = [x for x in runs if (x["env"], x["method"], x["threads"]) == key]
        sps = [x["steps_per_s"] for x in xs]
        out["/".join(map(str, key))] = {
            "env": key[0],
            "method": key[1],
            "threads": key[2],
            "n": len(xs),
            **{f"{stat}_steps_per_s": v for stat, v in common.spread(sps).items()},
            "median_ms_per_step": statistics.median(x["ms_per_step"] for x in xs),
            "median_train_ms_per_step": statistics.median(x["train_ms_per_step"] for x in xs),
            "median_collect_ms_per_step": statistics.median(x["collect_ms_per_step"] for x in xs),
            "episodes_in_timed": sum(x["episodes"] for x in xs),
        }
    return out


def _ratios(runs: list[dict], threads: int) -> dict:
    """SIRL time per step / SAC time per step, per repeat (paired), per env."""
    out = {}
    for env_name in dict.fromkeys(x["env"] for x in runs if x["threads"] == threads):
        for m, ref in (("sirl-3", "sac"), ("sirl-1", "sac"), ("sirl-3", "sac-fused"), ("sirl-3-bf16", "sac")):
            per = []
            for r in sorted({x["repeat"] for x in runs}):
                sel = {x["method"]: x for x in runs if (x["env"], x["threads"], x["repeat"]) == (env_name, threads, r)}
                if ref in sel and m in sel:
                    per.append(sel[m]["ms_per_step"] / sel[ref]["ms_per_step"])
            if per:
                out[f"{env_name}/{m}" + ("" if ref == "sac" else f" vs {ref}")] = {**common.spread(per), "per": per}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=400, help="timed env steps per run (default 400)")
    ap.add_argument("--repeats", type=int, default=3, help="interleaved repeats (default 3)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads for the main runs (default 1)")
    ap.add_argument("--no-extra", action="store_true", help="skip the 2-thread runs and the profile")
    ap.add_argument("--json", default=None, help="write all results to this JSON file")
    args = ap.parse_args(argv)

    import stable_baselines3
    import torch

    from sirl.common.precision import NATIVE_BF16_FLAGS, cpu_flags, native_bf16

    methods = METHODS if native_bf16("cpu") else tuple(m for m in METHODS if not m.endswith("-bf16"))
    code0 = common.code_hash(12, names=False)
    print(f"{common.platform_line()} | torch {torch.__version__} | stable-baselines3 {stable_baselines3.__version__}")
    print(f"steps={args.steps} (after a {WARMUP}-step warm-up), repeats={args.repeats}, torch threads={args.threads}")
    bf16_flags = sorted(cpu_flags() & set(NATIVE_BF16_FLAGS))
    print(f"native bf16: {', '.join(bf16_flags) if bf16_flags else 'none (no ' + ' or '.join(NATIVE_BF16_FLAGS) + ')'}"
          + ("" if bf16_flags else ": sirl-3-bf16 skipped"))  # fmt: skip
    t_all = time.perf_counter()
    runs: list[dict] = []

    def one(env_name: str, method: str, threads: int, r: int) -> None:
        res = run_isolated(env_name, method, args.steps, threads)
        res["repeat"] = r
        runs.append(res)
        print(
            f"  repeat {r} {env_name:8s} {method:11s} threads {threads}: {res['steps_per_s']:7.1f} steps/s "
            f"({res['ms_per_step']:.2f} ms/step, train {res['train_ms_per_step']:.2f})",
            flush=True,
        )

    for r in range(args.repeats):
        for env_name in ENVS:
            for method in methods:
                one(env_name, method, args.threads, r)
    extra_threads = 2 if args.threads == 1 else 1
    if not args.no_extra:
        for method in ("sac", "sirl-3"):
            one("pendulum", method, extra_threads, 0)

    summary = _summary(runs)
    print(f"\n{'env':8s} {'method':11s} {'thr':>3s} {'steps/s':>8s} {'min':>7s} {'max':>7s} {'ms/step':>8s} "
          f"{'train ms':>9s} {'collect ms':>10s} {'episodes':>8s}")  # fmt: skip
    for s in summary.values():
        print(
            f"{s['env']:8s} {s['method']:11s} {s['threads']:3d} {s['median_steps_per_s']:8.1f} "
            f"{s['min_steps_per_s']:7.1f} {s['max_steps_per_s']:7.1f} {s['median_ms_per_step']:8.2f} "
            f"{s['median_train_ms_per_step']:9.2f} {s['median_collect_ms_per_step']:10.2f} {s['episodes_in_timed']:8d}"
        )
    ratios = {t: _ratios(runs, t) for t in sorted({x["threads"] for x in runs})}
    print()
    for t, rs in ratios.items():
        for k, v in rs.items():
            verdict = ""
            target = TARGETS.get(k.split("/")[1])
            if target is not None:
                verdict = " -> " + ("meets" if v["median"] <= target else "MISSES") + f" the <= {target:g}x target"
            print(
                f"SIRL/SAC time per step, {k:30s} threads {t}: median {v['median']:.2f}x "
                f"(repeats {', '.join(f'{p:.2f}' for p in v['per'])}){verdict}"
            )

    profile = None
    if not args.no_extra:
        res = run_isolated("pendulum", "sirl-3", 300, args.threads, profile=True)
        profile = res.pop("profile")
        profile["run"] = res
        print(
            f"\ncProfile of SIRL.train (sirl-3, pendulum, {res['gradient_steps']} gradient steps, "
            f"{args.threads} thread(s)): {profile['total_s']:.2f} s profiled; top by own time:"
        )
        print(common.fmt_profile(profile, "by_tottime", 8))
        print("\ntop by cumulative time:")
        print(common.fmt_profile(profile, "by_cumtime", 12))

    code1 = common.code_hash(12, names=False)
    if code1 != code0:
        print(f"\nWARNING: sirl/ changed during the run ({code0} -> {code1})", file=sys.stderr)
    print(f"\ntotal {time.perf_counter() - t_all:.0f} s")
    if args.json:
        meta = common.meta(
            torch=torch.__version__,
            stable_baselines3=stable_baselines3.__version__,
            steps=args.steps,
            warmup=WARMUP,
            native_bf16=bf16_flags,
            repeats=args.repeats,
            threads=args.threads,
            code_hash_before=code0,
            code_hash_after=code1,
        )
        common.write_json(args.json, meta=meta, summary=summary, ratios=ratios, runs=runs, profile=profile)
    return 0


if __name__ == "__main__":
    common.main_guard(main)
