"""Every stable-baselines3 callback of the package: the episode log, checkpoints, a progress bar, the training
scalars' cadence and the periodic evaluation."""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from sirl.common.atomic import write_csv_atomic
from sirl.envs import METRIC_KEYS


class EpisodeLog(BaseCallback):
    """A row per finished training episode in ``episodes.csv``, and its metrics in the SB3 logger (``episode/*``),
    written out at once so that TensorBoard shows every episode from the first on (stable-baselines3 itself
    writes only every ``log_interval`` episodes)."""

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
            self.logger.dump(self.num_timesteps)
            write_csv_atomic(self.path, self.rows)
        return True


class Checkpointer(BaseCallback):
    """Saves a checkpoint of the run in ``out`` every ``every`` env steps, with the rows of ``log``
    (:mod:`sirl.common.checkpoint`)."""

    def __init__(self, out: str | Path, every: int, log: EpisodeLog) -> None:
        super().__init__()
        self.out, self.every, self.log = Path(out), every, log
        self._saved_at = -1

    def _on_training_start(self) -> None:  # a resumed run does not save the checkpoint it starts from again
        self._saved_at = self.num_timesteps

    def _on_rollout_start(self) -> None:  # between two steps: the last transition is stored and trained on
        from sirl.common import checkpoint

        n = self.num_timesteps
        if n > 0 and n % self.every == 0 and n != self._saved_at:
            checkpoint.save(self.out, self.model, self.log.rows)
            self._saved_at = n

    def _on_step(self) -> bool:
        return True


class RunBar(BaseCallback):
    """A tqdm bar of one run's env steps at line ``position``."""

    def __init__(self, total: int, position: int, desc: str) -> None:
        super().__init__()
        self.total, self.position, self.desc = total, position, desc

    def _on_training_start(self) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=self.total, initial=self.num_timesteps, position=self.position, leave=False,
                        desc=self.desc, unit="step", mininterval=2.0)  # fmt: skip

    def _on_step(self) -> bool:
        self.bar.update(self.training_env.num_envs)
        return True

    def _on_training_end(self) -> None:
        self.bar.close()


class ScalarLog(BaseCallback):
    """Writes the SB3 logger out every ``every`` env steps (:data:`sirl.config.LOG_EVERY` by default), so that
    TensorBoard shows the training scalars (SAC's losses and entropy coefficient, SIRL's mean ``w`` and
    ``sigma_pi`` over the episode so far) before the first episode ends. Reads the model, changes nothing."""

    def __init__(self, every: int) -> None:
        super().__init__()
        self.every = every

    def _on_step(self) -> bool:
        n = self.num_timesteps
        if n % self.every == 0:
            for k, v in getattr(self.model, "peek_episode_stats", dict)().items():
                if v == v:  # no steps since the episode's end: nan, left out
                    self.logger.record(f"rollout/{k}", v)
            self.logger.dump(n)
        return True


class PeriodicEval(BaseCallback):
    """Every ``every`` env steps, ``episodes`` episodes of the deterministic policy (deployed as trained,
    :class:`sirl.episode.ModelDriver`) on an env of its own, with the seeds :func:`periodic_seeds` gives; a row
    per evaluation in ``path`` (``eval_periodic.csv``: ``timesteps``, ``episodes`` and each metric's mean) and
    ``eval/*`` in TensorBoard, like stable-baselines3's ``EvalCallback``.

    It leaves the run's numbers as they are: it steps no env of training, and the random streams it might draw on
    (python's, numpy's global, torch's) are put back as they were, as is the policy's training mode. A resumed run
    keeps the rows up to its checkpoint's step and appends from there."""

    def __init__(self, path: Path, every: int, episodes: int, make_env, method: str, seed: int) -> None:
        super().__init__()
        self.path, self.every, self.episodes = Path(path), every, episodes
        self.make_env, self.method, self.seeds = make_env, method, periodic_seeds(seed, episodes)
        self.rows: list[dict] = []
        self.env = None

    def _on_training_start(self) -> None:
        import pandas as pd

        n = self.num_timesteps
        if n and self.path.exists():  # resumed: the rows of its past, not those written after its checkpoint
            self.rows = [r for r in pd.read_csv(self.path).to_dict("records") if r["timesteps"] <= n]
        self._done_at = {r["timesteps"] for r in self.rows}

    def _on_rollout_start(self) -> None:  # between two steps, as the checkpoints
        n = self.num_timesteps
        if n > 0 and n % self.every == 0 and n not in self._done_at:
            self._evaluate(n)

    def _evaluate(self, n: int) -> None:
        import numpy as np

        from sirl.episode import ModelDriver, run_episode

        with _streams_kept(), _mode_kept(self.model.policy):
            self.env = self.env or self.make_env()
            driver = ModelDriver(self.model, self.method, "fused", deterministic=True)
            metrics = [run_episode(self.env, driver, s).info["metrics"] for s in self.seeds]
        row: dict[str, Any] = {"timesteps": n, "episodes": len(metrics)}
        row.update({k: float(np.mean([m[k] for m in metrics])) for k in METRIC_KEYS})
        self.rows.append(row)
        self._done_at.add(n)
        for k in METRIC_KEYS:
            self.logger.record(f"eval/{k}", row[k])
        self.logger.dump(n)
        write_csv_atomic(self.path, self.rows)

    def _on_training_end(self) -> None:  # the last step's evaluation, where it falls on one
        n = self.num_timesteps
        if n % self.every == 0 and n not in self._done_at:
            self._evaluate(n)
        if self.env is not None:
            self.env.close()
            self.env = None

    def _on_step(self) -> bool:
        return True


def periodic_seeds(seed: int, episodes: int) -> list[int]:
    """The episode seeds of a run's periodic evaluation (the same at every evaluation):
    :data:`sirl.config.PERIODIC_EVAL_SEED` + 10**6 ``seed`` + i, disjoint from training's and from the final
    evaluation's."""
    from sirl.config import PERIODIC_EVAL_SEED

    return [PERIODIC_EVAL_SEED + 10**6 * seed + i for i in range(episodes)]


@contextmanager
def _streams_kept():
    """Python's, numpy's global and torch's random states as they were on entry, whatever the body draws."""
    import random

    import numpy as np
    import torch

    states = random.getstate(), np.random.get_state(), torch.get_rng_state()  # noqa: NPY002
    cuda = torch.cuda.get_rng_state_all() if torch.cuda.is_initialized() else None
    try:
        yield
    finally:
        random.setstate(states[0])
        np.random.set_state(states[1])  # noqa: NPY002
        torch.set_rng_state(states[2])
        if cuda is not None:
            torch.cuda.set_rng_state_all(cuda)


@contextmanager
def _mode_kept(policy):
    training = policy.training
    try:
        yield
    finally:
        policy.set_training_mode(training)
