"""Every stable-baselines3 callback of the package: the episode log, checkpoints and a progress bar."""

from __future__ import annotations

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
