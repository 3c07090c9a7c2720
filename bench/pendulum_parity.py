"""SIRL with one learner and no prior should learn Pendulum-v1 like stable-baselines3's SAC.

Same networks (256x256), batch 100, lr 1e-3, gamma 0.99, learning_starts 100, one gradient step per env step,
same number of steps and seeds; the mean return of 10 deterministic evaluation episodes after training, per seed.

    python bench/pendulum_parity.py [--steps 8000] [--seeds 0,1,2] [--bf16] [--json OUT]

``--bf16`` adds SIRL with ``precision="bf16"`` (``sirl-1-bf16``), where the CPU multiplies bf16 natively
(:func:`sirl.common.precision.native_bf16`; refused elsewhere, where it would be emulated and many times slower).
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np


def run(method: str, seed: int, steps: int) -> dict:
    import gymnasium as gym
    import torch
    from stable_baselines3 import SAC

    from sirl.agents import SIRL

    torch.set_num_threads(1)
    env = gym.make("Pendulum-v1")
    common = {"learning_rate": 1e-3, "gamma": 0.99, "batch_size": 100, "learning_starts": 100, "seed": seed}
    if method == "sac":
        model = SAC("MlpPolicy", env, policy_kwargs={"net_arch": [256, 256]}, device="cpu", **common)
    else:
        precision = "bf16" if method.endswith("-bf16") else "fp32"
        model = SIRL("MlpPolicy", env, n_agents=1, use_prior=False, policy_kwargs={"net_arch": (256, 256)},
                     precision=precision, **common)  # fmt: skip
    model.learn(steps)
    eval_env = gym.make("Pendulum-v1")
    returns = []
    for ep in range(10):
        obs, _ = eval_env.reset(seed=10_000 + ep)
        done, total = False, 0.0
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, r, term, trunc, _ = eval_env.step(action)
            total += float(r)
            done = term or trunc
        returns.append(total)
    return {"method": method, "seed": seed, "steps": steps, "mean_return": float(np.mean(returns))}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=8000)
    p.add_argument("--seeds", default="0,1,2")
    p.add_argument("--bf16", action="store_true", help="also SIRL in bf16 (where the CPU has it natively)")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    methods = ("sac", "sirl-1")
    if args.bf16:
        from sirl.common.precision import check_precision, cpu_model

        try:
            check_precision("bf16", "cpu")
        except ValueError as e:  # the CPU has no native bf16: say so, run nothing
            print(f"pendulum_parity: {e}", file=sys.stderr)
            return 2
        methods = (*methods, "sirl-1-bf16")
    print(f"CPU: {cpu_model()}")
    jobs = [(m, s) for s in seeds for m in methods]
    with ProcessPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(run, *zip(*jobs, strict=True), [args.steps] * len(jobs)))
    for m in methods:
        r = [x["mean_return"] for x in results if x["method"] == m]
        print(f"{m:11s} mean return over seeds {np.mean(r):8.1f} ± {np.std(r, ddof=1):6.1f}  per seed {np.round(r, 1)}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
