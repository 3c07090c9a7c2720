"""Recording what a policy does in its first episode (the paper's Figure 6).

:class:`FirstEpisodeRecorder` sits between the env with the prior (:class:`sirl.experts.PriorInfoWrapper`)
and the learner, so it sees the action the env executes (for Residual RL: prior + residual) and the
prior that was in force when the action was chosen. At the end of the first episode it writes one row
per step to a CSV (atomically) and then stays out of the way.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

ACTION_NAMES = ("steer", "throttle")  # the town's action: steer in [-1, 1], throttle in [0, 1]


class FirstEpisodeRecorder(gym.Wrapper):
    """Writes ``path`` (CSV) with the executed action and the prior of every step of the first episode.

    Columns: ``step``, ``<name>`` (executed action), ``prior_<name>`` (prior mean, env units, NaN where
    the prior gives none) and ``prior_fresh`` (1 at the expert's query points).
    """

    def __init__(self, env: gym.Env, path: str | Path) -> None:
        super().__init__(env)
        self.path, self.rows, self.done = Path(path), [], False
        self._prior: dict | None = None

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        if self.rows and not self.done:  # an episode ended without terminated/truncated (a reset mid-episode)
            self._write()
        self._prior = info.get("prior")
        return obs, info

    def step(self, action):
        if not self.done:
            a = np.asarray(action, dtype=float).ravel()
            prior = self._prior or {}
            mean = np.asarray(prior.get("mean", np.full(a.shape, np.nan)), dtype=float).ravel()
            std = np.asarray(prior.get("std", np.full(a.shape, np.inf)), dtype=float).ravel()
            mean = np.where(np.isfinite(std), mean, np.nan)  # gap mode between queries: no prior
            row = {"step": len(self.rows)}
            names = ACTION_NAMES if a.size == len(ACTION_NAMES) else [f"a{i}" for i in range(a.size)]
            row.update({n: float(v) for n, v in zip(names, a, strict=True)})
            row.update({f"prior_{n}": float(v) for n, v in zip(names, mean, strict=True)})
            row["prior_fresh"] = int(bool(prior.get("fresh", False)))
            self.rows.append(row)
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._prior = info.get("prior")
        if (terminated or truncated) and not self.done:
            self._write()
        return obs, reward, terminated, truncated, info

    def _write(self) -> None:
        from sirl.atomic import write_csv_atomic

        write_csv_atomic(self.path, self.rows)
        self.rows, self.done = [], True
