"""Training the methods on the town: the glue behind ``sirl train``.

Every method drives the same env with the sparse expert's prior in ``info["prior"]``; the SAC baseline just
ignores it. A run is one :class:`sirl.config.RunConfig`: :func:`train` writes it as ``DIR/run.json`` first, then
``DIR/episodes.csv`` (a row per training episode: ``episode``, ``timesteps``, every metric of
``info["metrics"]``, and for SIRL the mean fusion weight ``w`` and ``sigma_pi``; rewritten atomically after
each episode) and last ``DIR/model.zip``. With ``checkpoint_every`` a run killed at any moment resumes to the
same numbers (:mod:`sirl.common.checkpoint`).

Threads: :func:`train` sets torch's threads for the run by :func:`sirl.common.threads.set_training_threads` (one
thread unless ``$SIRL_TORCH_THREADS`` says otherwise), as every agent's ``learn`` does.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import gymnasium as gym
from stable_baselines3.common.callbacks import BaseCallback

from sirl import registry
from sirl.common.atomic import atomic_path, write_bytes_atomic, write_csv_atomic, write_json_atomic
from sirl.common.interrupts import deferred
from sirl.common.runcheck import check_model
from sirl.common.rundir import POLICY_FILE, check_train_out, clear_run
from sirl.common.runlock import check_free, locked
from sirl.common.spec import TRAFFIC_DEFAULT, read_run_json
from sirl.common.threads import set_training_threads
from sirl.config import LOG_EVERY, PriorConfig, RunConfig, ShapingConfig, split_options
from sirl.errors import InputError


def make_env(route: str | list[str] = "route00", traffic: str = TRAFFIC_DEFAULT, seed: int = 0,
             record_to: str | Path | None = None, render_mode: str | None = None, **config) -> gym.Env:  # fmt: skip
    """``sirl/Town-v0`` with the sparse expert's prior in ``info["prior"]``.

    ``config``: town config keys, the prior's options (:class:`sirl.config.PriorConfig`: ``interval_m``, ``mode``,
    ``n_samples``, ...) and the shaping's (:class:`sirl.config.ShapingConfig`: ``training_reward``,
    ``lane_reward``, ``pose_features``), split by :func:`sirl.config.split_options`; an option not given takes
    its section's default.

    ``record_to``: a CSV path for the executed actions and the prior of the first episode
    (:class:`sirl.wrappers.FirstEpisodeRecorder`). ``training_reward``: ``"tr"`` (the paper's reward) or
    ``"infraction"`` (beyond the paper: less a penalty per collision and red light,
    :class:`sirl.wrappers.InfractionPenaltyWrapper`; the metrics stay the env's). ``lane_reward``: ``None`` (off,
    the paper's) or the per-step bound of a dense lane-keeping term taken from the learner's reward, with a
    penalty for leaving the road (beyond the paper: :class:`sirl.wrappers.LaneKeepingRewardWrapper`).
    ``pose_features``: ``False`` (the paper's observation) or ``True``: 2 entries more, the pose error TR charges
    at TR's scale (beyond the paper: :class:`sirl.wrappers.PoseFeaturesWrapper`). ``flagged_interval_m`` and
    ``flagged_keys``: the prior queried more often while it flags a swerve or a pedestrian (beyond the paper;
    ``None`` is off: :class:`sirl.experts.SparseExpert`). ``requery_on_light_change``: the prior queried also
    where the next light changes its state (beyond the paper; ``False`` is off). ``stop_line_hold``: the prior
    brakes where the car stands at a stop line on amber or red, whatever its noisy samples say (beyond the paper;
    ``False`` is off).
    """
    import sirl.register  # noqa: F401  (the env's id)
    from sirl.experts import SparseExpert
    from sirl.wrappers import (
        TRAINING_REWARDS,
        FirstEpisodeRecorder,
        InfractionPenaltyWrapper,
        LaneKeepingRewardWrapper,
        PoseFeaturesWrapper,
        PriorInfoWrapper,
    )

    config, prior_options, shaping = split_options(config)
    s = ShapingConfig(**shaping)
    training_reward, lane_reward, pose_features = s.training_reward, s.lane_reward, s.pose_features
    if training_reward not in TRAINING_REWARDS:
        raise InputError(f"training_reward: bad value {training_reward!r}; allowed: {list(TRAINING_REWARDS)}")
    if not isinstance(pose_features, bool):
        raise InputError(f"pose_features: bad value {pose_features!r}; allowed: true or false")
    env = gym.make("sirl/Town-v0", config={"route": route, "traffic": traffic, **config}, render_mode=render_mode)
    if training_reward == "infraction":
        env = InfractionPenaltyWrapper(env)
    if lane_reward is not None:
        env = LaneKeepingRewardWrapper(env, lane_reward)
    if pose_features:
        env = PoseFeaturesWrapper(env)
    prior = SparseExpert(env, seed=seed, **asdict(PriorConfig(**prior_options)))
    env = PriorInfoWrapper(env, prior)
    if record_to is not None:
        env = FirstEpisodeRecorder(env, record_to)
    return env


def make_model(config: RunConfig, env: gym.Env, tensorboard_log: str | None = None):
    """A fresh model of the configuration's method on ``env``, with its seed, sigma_psi and hyper-parameters."""
    a = config.agent
    return registry.get(a.method).build(env, config.seed, a.sigma_psi, dict(a.hyper), tensorboard_log)


def train(config: RunConfig, out: str | Path, progress_bar: bool = False, record_first_episode: bool = False,
          callbacks: list[BaseCallback] | tuple = (), checkpoint_every: int | None = None,
          resume: bool = False, eval_every: int | None = None, eval_episodes: int = 1,
          log_every: int | None = LOG_EVERY, force: bool = False):  # fmt: skip
    """Train the run ``config`` (:func:`sirl.common.spec.train_spec`, or a grid's :class:`sirl.runner.RunSpec`'s,
    with its evaluation section) for its steps; writes ``out/run.json`` (:meth:`RunConfig.to_json`),
    ``out/episodes.csv`` and ``out/model.zip``.

    ``record_first_episode``: also ``out/first_episode_actions.csv`` (executed actions and the prior, per step).
    ``callbacks``: more stable-baselines3 callbacks, run after the episode log.
    ``checkpoint_every``: a checkpoint every this many env steps in ``out/checkpoints/`` (:mod:`sirl.common.checkpoint`;
    removed once ``model.zip`` is written). ``out``: a new or empty directory, or a run directory (one holding
    ``run.json``) with ``resume`` or ``force``; anything else is refused before anything is written
    (:mod:`sirl.common.rundir`, as ``sirl train --out``). ``resume``: go on from the last complete checkpoint in
    ``out``, to the same numbers as an uninterrupted run; a finished run is loaded, not trained again;
    ``ValueError`` when ``out/run.json`` (written at the start) records another run (see
    :func:`sirl.common.checkpoint.resume_point`). ``force``: replace the run in ``out``: its own files
    (``model.zip``, ``episodes.csv``, checkpoints, ``eval.csv``, ...: :func:`sirl.common.rundir.clear_run`) are
    removed first, anything else in it stays. Returns ``(model, rows of episodes.csv)``.

    Run control beside the run (none changes the run's numbers, none is part of its key): ``eval_every``: every
    this many env steps, ``eval_episodes`` episodes of the deterministic policy on seeds of their own
    (:class:`sirl.callbacks.PeriodicEval`), in ``out/eval_periodic.csv`` and TensorBoard; ``log_every``: the
    training scalars written to TensorBoard every this many env steps (:class:`sirl.callbacks.ScalarLog`; None:
    at episode ends only).
    """
    if not isinstance(config, RunConfig) or not registry.get(config.agent.method).learns or config.agent.steps < 1:
        raise InputError(f"config: bad value {config!r}; allowed: a learning method's sirl.config.RunConfig "
                         "(see sirl.common.spec.train_spec)")  # fmt: skip
    cadences = {"checkpoint_every": checkpoint_every, "eval_every": eval_every, "log_every": log_every}
    for name, every in {**cadences, "eval_episodes": eval_episodes}.items():
        if (every is not None or name == "eval_episodes") and not (
            isinstance(every, int) and not isinstance(every, bool) and every >= 1
        ):
            allowed = "an integer >= 1 (episodes)" if name == "eval_episodes" else "None or an integer >= 1 (env steps)"
            raise InputError(f"{name}: bad value {every!r}; allowed: {allowed}")
    every = checkpoint_every
    check_free(out)  # a busy directory says so first
    check_train_out(out, resume, force)  # before the lock: a refused directory gets nothing, not even a lock file
    return _train(config, out, progress_bar, record_first_episode, callbacks, every, resume, force,
                  eval_every, eval_episodes, log_every)  # fmt: skip


@locked("out")  # one writer per run directory (sirl.common.runlock)
def _train(config: RunConfig, out: str | Path, progress_bar: bool, record_first_episode: bool, callbacks,
           every: int | None, resume: bool, force: bool, eval_every: int | None, eval_episodes: int,
           log_every: int | None):  # fmt: skip
    from sirl.callbacks import Checkpointer, EpisodeLog
    from sirl.common import checkpoint

    check_train_out(out, resume, force)  # again under the lock: another writer may have been first
    set_training_threads()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    start = checkpoint.resume_point(out, config.to_json()) if resume else None
    if start == "complete":
        import pandas as pd

        episodes = out / "episodes.csv"
        return load(out)[0], pd.read_csv(episodes).to_dict("records") if episodes.exists() else []
    record_to = out / "first_episode_actions.csv" if record_first_episode else None
    env = make_env(seed=config.seed, record_to=record_to, **config.env_args())
    model = make_model(config, env, tensorboard_log=str(out / "tb"))
    if start is None:  # a fresh run with valid arguments: nothing an earlier run of its own left may mix with it
        clear_run(out)
        write_json_atomic(out / "run.json", config.to_json())
    log = EpisodeLog(out / "episodes.csv")
    if start is not None:  # the env and model above only checked the spec; the checkpoint's own go on
        env.close()
        model, log.rows = checkpoint.restore(start, model)  # the fresh model: what the configuration rebuilds
        env = model.get_env()
        _own_paths(env, record_to)
        if log.rows:
            write_csv_atomic(log.path, log.rows)  # drop rows the killed run wrote after its checkpoint
        else:
            log.path.unlink(missing_ok=True)
    saver = [Checkpointer(out, every, log)] if every else []
    saver += _run_control(config, out, eval_every, eval_episodes, log_every)
    steps = config.agent.steps
    if model.num_timesteps < steps:
        model.learn(steps - model.num_timesteps, callback=[log, *saver, *callbacks], progress_bar=progress_bar,
                    tb_log_name=config.agent.method, reset_num_timesteps=start is None)  # fmt: skip
    with deferred(), atomic_path(out / "model.zip", ".zip") as tmp:  # Ctrl-C waits for the save to finish
        model.save(tmp)
    checkpoint.clear(out)
    env.close()
    return model, log.rows


def _run_control(config: RunConfig, out: Path, eval_every: int | None, episodes: int, log_every: int | None) -> list:
    """The callbacks of :func:`train`'s run control: the training scalars' cadence, the periodic evaluation."""
    from sirl.callbacks import PeriodicEval, ScalarLog, periodic_seeds

    found = [ScalarLog(log_every)] if log_every else []
    if eval_every:
        seed = periodic_seeds(config.seed, 1)[0]
        found.append(PeriodicEval(out / "eval_periodic.csv", eval_every, episodes,
                                  lambda: make_env(seed=seed, **config.env_args()), config.agent.method,
                                  config.seed))  # fmt: skip
    return found


def read_config(run_dir: str | Path) -> RunConfig:
    """The configuration of the run in ``run_dir`` (its ``run.json``: :func:`sirl.common.spec.read_run_json`);
    ``ValueError`` when it is missing or unreadable."""
    path = Path(run_dir) / "run.json"
    try:
        return read_run_json(json.loads(path.read_text()))
    except (OSError, ValueError, TypeError) as e:
        raise InputError(f"run directory {str(run_dir)!r}: no readable run.json (a run of sirl train has run.json and "
                         f"model.zip; {type(e).__name__}: {e})") from e  # fmt: skip


def load(run_dir: str | Path, env: gym.Env | None = None):
    """``(model, config)``: the model in ``run_dir/model.zip``, of the method its ``run.json`` names; a run of
    :func:`export_policy` (``policy.pt``, no ``model.zip``) loads as a model that drives but cannot train.
    Sets torch's threads as training does (:func:`sirl.common.threads.set_training_threads`): a saved run's small
    networks drive fastest on one thread too, and beside a busy core far faster (``bench/deploy_threads.py``)."""
    set_training_threads()
    config = read_config(run_dir)
    if not (Path(run_dir) / "model.zip").exists() and (Path(run_dir) / POLICY_FILE).exists():
        return _load_policy(Path(run_dir), config, env), config
    from sirl.common import safezip

    cls = registry.get(config.agent.method).cls()
    path = Path(run_dir) / "model.zip"
    check_model(path, config.agent.method)  # a zip of another class loads silently otherwise
    try:
        keys = safezip.serialized_keys(path)
    except ValueError as e:  # missing, truncated or foreign zip: "not a readable run"
        raise InputError(f"run directory {str(run_dir)!r}: no readable model.zip ({e})") from e
    values = safezip.rebuilt(_template(config, env)) if keys else {}  # its pickles, rebuilt from run.json
    try:
        return safezip.load(cls, path, values, env=env, device="cpu"), config
    except InputError:
        raise
    except Exception as e:  # a zip whose parts do not load: "not a readable run"
        raise InputError(f"run directory {str(run_dir)!r}: no readable model.zip ({safezip.describe(e)})") from e


def _template(config: RunConfig, env: gym.Env | None):
    """A model of ``config`` made afresh (a one-transition replay buffer, on the CPU): what the run's configuration
    alone determines."""
    from dataclasses import replace

    hyper = {**config.agent.hyper, "buffer_size": 1, "device": "cpu"}
    small = replace(config, agent=replace(config.agent, hyper=hyper))
    return make_model(small, env if env is not None else make_env(seed=config.seed, **config.env_args()))


def _own_paths(env, record_to: Path | None) -> None:
    """Where a restored env writes is the run's own, not what its checkpoint says: a checkpoint is data from the run
    directory, and its first-episode recorder's path could name any file. Each :class:`FirstEpisodeRecorder` in
    ``env`` (a vectorised env's, through its wrappers) writes ``record_to``, or nothing where the run records none."""
    from sirl.wrappers import FirstEpisodeRecorder

    for e in getattr(env, "envs", [env]):
        while e is not None:
            if isinstance(e, FirstEpisodeRecorder):
                if record_to is None:
                    e.done = True
                else:
                    e.path = Path(record_to)
            e = getattr(e, "env", None)


def export_policy(run_dir: str | Path, out: str | Path) -> Path:
    """Write the actor weights of the run in ``run_dir`` to ``out/policy.pt``, with its ``run.json`` and
    ``episodes.csv``: a small run that :func:`load` (``sirl evaluate``, ``sirl render --run``) can drive, without
    the critics, the optimisers or the replay buffer (SIRL route00: about 1 MB against its 12 MB model.zip).

    Holds ``run_dir``'s writer lock (:mod:`sirl.common.runlock`; a directory this process cannot write in is read
    without it) while it reads. ``out``: a new or empty directory, or an earlier export of the same run (the same
    ``run.json``); never ``run_dir`` itself nor another run's directory (:func:`sirl.common.rundir.check_export_out`).
    """
    import contextlib
    import os

    import torch

    from sirl.common.rundir import check_export_out
    from sirl.common.runlock import hold

    read_config(run_dir)  # a run directory, before any lock is taken in it
    check_export_out(run_dir, out)
    src, out = Path(run_dir), Path(out)
    with hold(src) if os.access(src, os.W_OK) else contextlib.nullcontext():
        model, _ = load(src)
        out.mkdir(parents=True, exist_ok=True)
        weights = {k: v.detach().cpu().clone() for k, v in model.policy.actor.state_dict().items()}
        with atomic_path(out / POLICY_FILE) as tmp:  # a unique temp file beside it: no fixed name to follow
            torch.save(weights, tmp)
        for name in ("run.json", "episodes.csv"):
            if (src / name).exists():
                write_bytes_atomic(out / name, (src / name).read_bytes())
    return out / POLICY_FILE


def _load_policy(run_dir: Path, config: RunConfig, env: gym.Env | None):
    """A model of ``config`` whose actor holds ``run_dir/policy.pt``; its critics are untrained, so ``learn`` is
    refused."""
    import torch

    model = _template(config, env)
    try:
        weights = torch.load(run_dir / POLICY_FILE, map_location="cpu", weights_only=True)
        model.policy.actor.load_state_dict(weights)
    except Exception as e:  # truncated file, another method's or another network's weights
        raise InputError(f"run directory {str(run_dir)!r}: {POLICY_FILE} does not fit {config.agent.method!r} "
                         f"({type(e).__name__}: {e})") from e  # fmt: skip

    def no_training(*args, **kwargs):
        raise InputError(f"run directory {str(run_dir)!r} holds the policy alone ({POLICY_FILE}: no critics, "
                         "optimisers or replay buffer): it drives, but cannot train; use sirl train")  # fmt: skip

    model.learn = no_training
    model.policy_only = True
    return model
