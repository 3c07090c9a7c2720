"""Training and evaluating the methods on the town: the glue behind ``sirl train`` and ``sirl evaluate``.

Every method drives the same env with the sparse expert's prior in ``info["prior"]``; the SAC
baseline just ignores it. ``DIR/episodes.csv`` gets a row per training episode (``episode``,
``timesteps``, every metric of ``info["metrics"]``, and for SIRL the mean fusion weight ``w`` and
``sigma_pi``), rewritten atomically after each episode; ``DIR/model.zip`` is the final model.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path
from typing import Any

import gymnasium as gym
from stable_baselines3.common.callbacks import BaseCallback

from sirl.envs import METRIC_KEYS

METHODS = ("sirl", "sac", "residual", "kl")
HYPER = {"learning_rate": 1e-3, "gamma": 0.99, "batch_size": 100, "learning_starts": 100}  # paper + BCF
NET = (256, 256)


def make_env(route: str | list[str] = "route00", traffic: str = "dense", seed: int = 0, mode: str = "hold",
             interval_m: float = 5.0, n_samples: int = 8, **config) -> gym.Env:  # fmt: skip
    """``sirl/Town-v0`` with the sparse expert's prior in ``info["prior"]``."""
    import sirl  # noqa: F401
    from sirl.experts import PriorInfoWrapper, SparseExpert

    env = gym.make("sirl/Town-v0", config={"route": route, "traffic": traffic, **config})
    prior = SparseExpert(env, interval_m=interval_m, mode=mode, n_samples=n_samples, seed=seed)
    return PriorInfoWrapper(env, prior)


def make_model(method: str, env: gym.Env, seed: int, sigma_prior: float | None = None, n_agents: int = 3,
               tensorboard_log: str | None = None, **kwargs):  # fmt: skip
    """A model of ``method`` with the shared networks and hyper-parameters.

    ``sigma_prior`` (the prior's std in normalised units) applies to SIRL and KL-SAC; ``None`` keeps each
    method's default (SIRL 0.01, KL-SAC 0.1). SAC and Residual RL have no such parameter.
    """
    from stable_baselines3 import SAC

    from sirl.agents import SIRL
    from sirl.agents.residual import ResidualSAC

    if method not in METHODS:
        raise ValueError(f"method: bad value {method!r}; allowed: {list(METHODS)}")
    common = {**HYPER, "seed": seed, "tensorboard_log": tensorboard_log, **kwargs}
    prior_kw = {} if sigma_prior is None else {"sigma_prior": sigma_prior}
    if method == "sirl":
        return SIRL("MlpPolicy", env, n_agents=n_agents, policy_kwargs={"net_arch": NET}, **prior_kw, **common)
    if method == "kl":
        from sirl.agents.kl import KLSAC

        return KLSAC("MlpPolicy", env, policy_kwargs={"net_arch": list(NET)}, device="cpu", **prior_kw, **common)
    cls = SAC if method == "sac" else ResidualSAC
    return cls("MlpPolicy", env, policy_kwargs={"net_arch": list(NET)}, device="cpu", **common)


def _one_thread_unless_set() -> None:
    """Small networks on CPU: one torch thread per run is faster, and runs in parallel do not fight over cores.

    ``SIRL_TORCH_THREADS`` overrides it.
    """
    import torch

    torch.set_num_threads(int(os.environ.get("SIRL_TORCH_THREADS", "1")))


def write_csv_atomic(path: Path, rows: list[dict]) -> None:
    """All ``rows`` to ``path`` through a temp file and a rename: readers never see half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    tmp.replace(path)


class EpisodeLog(BaseCallback):
    """A row per finished training episode in ``episodes.csv`` (and the metrics in the SB3 logger)."""

    def __init__(self, path: Path, rows: list[dict] | None = None) -> None:
        super().__init__()
        self.path, self.rows = Path(path), list(rows or [])

    def _on_step(self) -> bool:
        for i, done in enumerate(self.locals["dones"]):
            if not done:
                continue
            info = self.locals["infos"][i]
            row: dict[str, Any] = {"episode": len(self.rows), "timesteps": self.num_timesteps}
            row.update({k: info["metrics"][k] for k in METRIC_KEYS})
            if hasattr(self.model, "pop_episode_stats"):
                row.update(self.model.pop_episode_stats())
            self.rows.append(row)
            for k, v in row.items():
                if k not in ("episode", "timesteps"):
                    self.logger.record(f"episode/{k}", v)
            write_csv_atomic(self.path, self.rows)
        return True


def train(method: str, route, steps: int, seed: int, out: str | Path, sigma_prior: float | None = None,
          traffic: str = "dense", progress_bar: bool = False, env_config: dict | None = None, **kwargs):  # fmt: skip
    """Train ``method`` for ``steps`` env steps; writes ``out/episodes.csv``, ``out/model.zip``, ``out/run.json``."""
    if not (isinstance(steps, int) and steps >= 1):
        raise ValueError(f"steps: bad value {steps!r}; allowed: an integer >= 1")
    _one_thread_unless_set()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    spec = {"method": method, "route": route, "steps": steps, "seed": seed, "sigma_prior": sigma_prior,
            "traffic": traffic, "env_config": env_config or {}, **kwargs}  # fmt: skip
    env = make_env(route, traffic, seed, **(env_config or {}))
    model = make_model(method, env, seed, sigma_prior, tensorboard_log=str(out / "tb"), **kwargs)
    log = EpisodeLog(out / "episodes.csv")
    model.learn(steps, callback=log, progress_bar=progress_bar, tb_log_name=method)
    tmp = out / ".model.tmp.zip"
    model.save(tmp)
    tmp.replace(out / "model.zip")
    (out / "run.json").write_text(json.dumps(spec, indent=1))
    env.close()
    return model, log.rows


def load(run_dir: str | Path, env: gym.Env | None = None):
    """The model in ``run_dir/model.zip``, of the method named in ``run_dir/run.json``."""
    from stable_baselines3 import SAC

    from sirl.agents import SIRL
    from sirl.agents.residual import ResidualSAC

    run_dir = Path(run_dir)
    try:
        spec = json.loads((run_dir / "run.json").read_text())
        from sirl.agents.kl import KLSAC

        cls = {"sirl": SIRL, "sac": SAC, "residual": ResidualSAC, "kl": KLSAC}[spec["method"]]
        return cls.load(run_dir / "model.zip", env=env, device="cpu"), spec
    except (OSError, ValueError, KeyError) as e:
        raise ValueError(f"run directory {str(run_dir)!r}: no readable model.zip and run.json ({e})") from e


def evaluate(run_dir: str | Path, route, episodes: int, seed: int, mode: str = "fused",
             traffic: str | None = None, deterministic: bool = True) -> list[dict]:  # fmt: skip
    """Drive ``episodes`` episodes with the trained model.

    ``fused``: as trained (SIRL's composite policy; Residual RL's prior + residual); ``rl-only``: the
    learned part alone (SIRL's ensemble; Residual RL's residual). SAC has no prior: both are the same.
    """
    from sirl.agents.residual import residual_action

    if mode not in ("fused", "rl-only"):
        raise ValueError(f"mode: bad value {mode!r}; allowed: ['fused', 'rl-only']")
    model, spec = load(run_dir)
    env = make_env(route, traffic or spec.get("traffic", "dense"), seed, **spec.get("env_config", {}))
    low, high = env.action_space.low, env.action_space.high
    rows = []
    for ep in range(episodes):
        obs, info = env.reset(seed=seed + ep)
        done = False
        while not done:
            if spec["method"] == "sirl":
                action, _ = model.predict(obs, deterministic=deterministic, prior=info["prior"], mode=mode)
            elif spec["method"] == "residual":
                r, _ = model.predict(obs, deterministic=deterministic)
                prior = info["prior"]["mean"] if mode == "fused" else (low + high) / 2  # rl-only: no prior
                action = residual_action(prior, r, low, high)
            else:
                action, _ = model.predict(obs, deterministic=deterministic)
            obs, _, term, trunc, info = env.step(action)
            done = term or trunc
        rows.append({"episode": ep, "seed": seed + ep, "mode": mode, **info["metrics"]})
    env.close()
    return rows


def first_episode_table(runs_dir: str | Path):
    """The first training episode of every run below ``runs_dir`` (the paper's Table 3), one row per run."""
    import pandas as pd

    rows = []
    for spec_file in sorted(Path(runs_dir).glob("*/run.json")):
        spec = json.loads(spec_file.read_text())
        episodes = spec_file.parent / "episodes.csv"
        first = pd.read_csv(episodes).iloc[0].to_dict() if episodes.exists() and episodes.stat().st_size else {}
        rows.append({"method": spec["method"], "seed": spec["seed"], "route": spec["route"], **first})
    return pd.DataFrame(rows)


def main(argv: list[str] | None = None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m sirl.training")
    sub = p.add_subparsers(dest="command", required=True)
    f = sub.add_parser("first-episode", help="collect the first training episode of each run into a CSV")
    f.add_argument("runs_dir")
    f.add_argument("--out", required=True)
    args = p.parse_args(argv)
    table = first_episode_table(args.runs_dir)
    write_csv_atomic(Path(args.out), table.to_dict("records"))
    cols = ["method", "seed", "timesteps", "route_completion", "outside_route_lanes", "collisions", "red_lights"]
    print(table[[c for c in cols if c in table]].to_string(index=False))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
