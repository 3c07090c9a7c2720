"""Training and evaluating the methods on the town: the glue behind ``sirl train`` and ``sirl evaluate``.

Every method drives the same env with the sparse expert's prior in ``info["prior"]``; the SAC
baseline just ignores it. ``DIR/episodes.csv`` gets a row per training episode (``episode``,
``timesteps``, every metric of ``info["metrics"]``, and for SIRL the mean fusion weight ``w`` and
``sigma_pi``), rewritten atomically after each episode; ``DIR/model.zip`` is the final model. With
``checkpoint_every`` a run killed at any moment resumes to the same numbers (:mod:`sirl.checkpoint`).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import gymnasium as gym
from stable_baselines3.common.callbacks import BaseCallback

from sirl.atomic import write_csv_atomic, write_json_atomic
from sirl.envs import METRIC_KEYS
from sirl.errors import InputError
from sirl.interrupts import deferred
from sirl.runcheck import check_model
from sirl.runlock import locked

METHODS = ("sirl", "sac", "residual", "kl")
HYPER = {"learning_rate": 1e-3, "gamma": 0.99, "batch_size": 100, "learning_starts": 100}  # paper + BCF
NET = (256, 256)


def make_env(route: str | list[str] = "route00", traffic: str = "dense", seed: int = 0, mode: str = "hold",
             interval_m: float = 5.0, n_samples: int = 8, record_to: str | Path | None = None,
             **config) -> gym.Env:  # fmt: skip
    """``sirl/Town-v0`` with the sparse expert's prior in ``info["prior"]``.

    ``record_to``: a CSV path for the executed actions and the prior of the first episode
    (:class:`sirl.recording.FirstEpisodeRecorder`).
    """
    import sirl  # noqa: F401
    from sirl.experts import PriorInfoWrapper, SparseExpert

    env = gym.make("sirl/Town-v0", config={"route": route, "traffic": traffic, **config})
    prior = SparseExpert(env, interval_m=interval_m, mode=mode, n_samples=n_samples, seed=seed)
    env = PriorInfoWrapper(env, prior)
    if record_to is not None:
        from sirl.recording import FirstEpisodeRecorder

        env = FirstEpisodeRecorder(env, record_to)
    return env


def make_model(method: str, env: gym.Env, seed: int, sigma_prior: float | None = None, n_agents: int = 3,
               tensorboard_log: str | None = None, net_arch: tuple[int, ...] | list[int] = NET, **kwargs):  # fmt: skip
    """A model of ``method`` with the shared networks and hyper-parameters.

    ``sigma_prior`` (the prior's std in normalised units) applies to SIRL and KL-SAC; ``None`` keeps each
    method's default (SIRL 0.01, KL-SAC 0.1). SAC and Residual RL have no such parameter. ``net_arch``:
    hidden layer widths of every actor and critic network (default BCF's 256x256).
    """
    from stable_baselines3 import SAC

    from sirl.agents import SIRL
    from sirl.agents.residual import ResidualSAC

    if method not in METHODS:
        raise InputError(f"method: bad value {method!r}; allowed: {list(METHODS)}")
    common = {**HYPER, "seed": seed, "tensorboard_log": tensorboard_log, **kwargs}
    prior_kw = {} if sigma_prior is None else {"sigma_prior": sigma_prior}
    if method == "sirl":
        arch = {"net_arch": tuple(net_arch)}
        return SIRL("MlpPolicy", env, n_agents=n_agents, policy_kwargs=arch, **prior_kw, **common)
    if method == "kl":
        from sirl.agents.kl import KLSAC

        return KLSAC("MlpPolicy", env, policy_kwargs={"net_arch": list(net_arch)}, device="cpu", **prior_kw, **common)
    cls = SAC if method == "sac" else ResidualSAC
    return cls("MlpPolicy", env, policy_kwargs={"net_arch": list(net_arch)}, device="cpu", **common)


def _one_thread_unless_set() -> None:
    """Small networks on CPU: one torch thread per run is faster, and runs in parallel do not fight over cores.

    ``SIRL_TORCH_THREADS`` overrides it.
    """
    import torch

    torch.set_num_threads(int(os.environ.get("SIRL_TORCH_THREADS", "1")))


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


@locked("out")  # one writer per run directory (sirl.runlock)
def train(method: str, route, steps: int, seed: int, out: str | Path, sigma_prior: float | None = None,
          traffic: str = "dense", progress_bar: bool = False, env_config: dict | None = None,
          record_first_episode: bool = False, callbacks: list[BaseCallback] | tuple = (),
          checkpoint_every: int | None = None, resume: bool = False, **kwargs):  # fmt: skip
    """Train ``method`` for ``steps`` env steps; writes ``out/episodes.csv``, ``out/model.zip``, ``out/run.json``.

    ``record_first_episode``: also ``out/first_episode_actions.csv`` (executed actions and the prior, per step).
    ``callbacks``: more stable-baselines3 callbacks, run after the episode log.
    ``checkpoint_every``: a checkpoint every this many env steps in ``out/checkpoints/`` (:mod:`sirl.checkpoint`;
    removed once ``model.zip`` is written). ``resume``: go on from the last complete checkpoint in ``out``, to
    the same numbers as an uninterrupted run; a finished run is loaded, not trained again; ``ValueError`` when
    ``out/run.json`` (written at the start) records another spec (see :func:`sirl.checkpoint.resume_point`).
    Without ``resume`` a run starts over: what an earlier run left in ``out`` (``model.zip``, ``episodes.csv``,
    checkpoints) is removed first.
    """
    from sirl import checkpoint

    if not (isinstance(steps, int) and not isinstance(steps, bool) and steps >= 1):
        raise InputError(f"steps: bad value {steps!r}; allowed: an integer >= 1")
    every = checkpoint_every
    if every is not None and not (isinstance(every, int) and not isinstance(every, bool) and every >= 1):
        raise InputError(f"checkpoint_every: bad value {every!r}; allowed: None or an integer >= 1 (env steps)")
    _one_thread_unless_set()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    spec = {"method": method, "route": route, "steps": steps, "seed": seed, "sigma_prior": sigma_prior,
            "traffic": traffic, "env_config": env_config or {}, **kwargs}  # fmt: skip
    start = checkpoint.resume_point(out, spec) if resume else None
    if start == "complete":
        import pandas as pd

        episodes = out / "episodes.csv"
        return load(out)[0], pd.read_csv(episodes).to_dict("records") if episodes.exists() else []
    record_to = out / "first_episode_actions.csv" if record_first_episode else None
    env = make_env(route, traffic, seed, record_to=record_to, **(env_config or {}))
    model = make_model(method, env, seed, sigma_prior, tensorboard_log=str(out / "tb"), **kwargs)
    if start is None:  # a fresh run with valid arguments: nothing an earlier run left may mix with it
        checkpoint.clear(out)
        for name in ("model.zip", "episodes.csv"):
            (out / name).unlink(missing_ok=True)
        write_json_atomic(out / "run.json", spec)
    log = EpisodeLog(out / "episodes.csv")
    if start is not None:  # the env and model above only checked the spec; the checkpoint's own go on
        env.close()
        model, log.rows = checkpoint.restore(start, type(model))
        env = model.get_env()
        if log.rows:
            write_csv_atomic(log.path, log.rows)  # drop rows the killed run wrote after its checkpoint
        else:
            log.path.unlink(missing_ok=True)
    saver = [checkpoint.Checkpointer(out, every, log)] if every else []
    if model.num_timesteps < steps:
        model.learn(steps - model.num_timesteps, callback=[log, *saver, *callbacks], progress_bar=progress_bar,
                    tb_log_name=method, reset_num_timesteps=start is None)  # fmt: skip
    tmp = out / ".model.tmp.zip"
    with deferred():  # Ctrl-C waits for the save to finish
        model.save(tmp)
        tmp.replace(out / "model.zip")
    checkpoint.clear(out)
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
        check_model(run_dir / "model.zip", spec["method"])  # a zip of another class loads silently otherwise
        return cls.load(run_dir / "model.zip", env=env, device="cpu"), spec
    except Exception as e:  # missing files, bad JSON, a truncated or foreign zip: all "not a readable run"
        raise InputError(
            f"run directory {str(run_dir)!r}: no readable model.zip and run.json ({type(e).__name__}: {e})"
        ) from e


def evaluate(run_dir: str | Path, route, episodes: int, seed: int, mode: str = "fused",
             traffic: str | None = None, deterministic: bool = True) -> list[dict]:  # fmt: skip
    """Drive ``episodes`` episodes with the trained model.

    ``fused``: as trained (SIRL's composite policy; Residual RL's prior + residual); ``rl-only``: the
    learned part alone (SIRL's ensemble; Residual RL's residual). SAC has no prior: both are the same.
    """
    from sirl.agents.residual import residual_action

    if mode not in ("fused", "rl-only"):
        raise InputError(f"mode: bad value {mode!r}; allowed: ['fused', 'rl-only']")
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
