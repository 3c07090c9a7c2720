"""Every gym wrapper of the package.

- :class:`PriorInfoWrapper` puts any prior's output (e.g. :class:`sirl.experts.SparseExpert`) in
  ``info["prior"]`` on reset and every step.
- :class:`ResidualActionWrapper` executes ``clip(prior + residual)`` (:func:`residual_action`) for Residual RL
  (:class:`sirl.agents.residual.ResidualSAC`).
- :class:`InfractionPenaltyWrapper` (beyond the paper) makes collisions and red lights cost reward in training;
  the env's own metrics, TR included, are left as they are.
- :class:`LaneKeepingRewardWrapper` (beyond the paper) takes a dense, bounded lane-keeping term
  (:func:`lane_penalty`) and a penalty for leaving the road from the reward in training; the metrics stay too.
- :class:`FirstEpisodeRecorder` records what a policy does in its first episode (the paper's Figure 6). It
  sits between the env with the prior (:class:`PriorInfoWrapper`) and the learner, so it sees the action the
  env executes (for Residual RL: prior + residual) and the prior that was in force when the action was
  chosen. At the end of the first episode it writes one row per step to a CSV (atomically) and then stays
  out of the way.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

if TYPE_CHECKING:
    from sirl.experts import ControlPrior

ACTION_NAMES = ("steer", "throttle")  # the town's action: steer in [-1, 1], throttle in [0, 1]


class PriorInfoWrapper(gym.Wrapper):
    """Puts ``prior()`` into ``info["prior"]`` on reset and on every step, for any env and any prior.

    ``prior`` is a callable returning a dict with at least ``mean`` (the env's action units), ``std``
    (normalised action units, [-1, 1] spanning the action space; ``inf`` for no prior) and ``fresh``
    (bool) for the env's current state; if it has ``reset(seed)``, that is called
    after each ``env.reset``. The prior is evaluated after the env moved, so ``info["prior"]`` is the
    prior for the *next* action.

    Seeds: ``reset(seed=s)`` reseeds a :class:`~sirl.experts.SparseExpert` prior with ``s`` too, so every
    episode driven with a seed (``sirl evaluate``, :func:`sirl.evaluation.evaluation_rows`, any
    :func:`sirl.episode.run_episode`) sees the perception noise the sparse expert driving alone sees on that
    seed (the experts table builds one per episode with it): at a fusion weight ~0 an evaluation episode
    replays the expert's (tests/test_evaluation.py). ``reset()`` without a seed keeps the expert's stream
    going, as the env keeps its ``np_random``: in training stable-baselines3 resets with the run's seed only
    the first time, so the prior's noise is the stream of ``spec.seed`` (the seed :func:`sirl.training.make_env`
    gives it too) across all training episodes (and a checkpoint saves it).
    """

    def __init__(self, env: gym.Env, prior: ControlPrior | Callable[[], dict[str, Any]]) -> None:
        super().__init__(env)
        self.prior = prior

    def _prior(self) -> dict[str, Any]:
        out = dict(self.prior())
        for key in ("mean", "std", "fresh"):
            if key not in out:
                raise ValueError(f"prior output: missing key {key!r}; a prior returns mean, std and fresh")
        return out

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        if hasattr(self.prior, "reset"):
            self.prior.reset(seed)
        info["prior"] = self._prior()
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["prior"] = self._prior()
        return obs, reward, terminated, truncated, info


TRAINING_REWARDS = ("tr", "infraction")  # the learner's reward: the paper's TR, or TR less infraction penalties


class InfractionPenaltyWrapper(gym.Wrapper):
    """The reward less a penalty for each collision and red light of the step (``info["events"]``).

    An infraction of kind k costs ``scale * (1 - f_k)``, with f_k the CARLA leaderboard's coefficient for it
    (:data:`sirl.envs.dynamics.INFRACTION_FACTORS`: pedestrian 0.5, vehicle 0.6, static 0.65, red light 0.7) and
    ``scale`` the env's completion bonus (20): what the driving score's factor would take from a completed
    route's reward (a pedestrian 10, a vehicle 8, a static object 7, a red light 6). Only the reward the
    learner sees changes: ``info["metrics"]`` (TR, the paper's metric, included) stays the env's.
    """

    def __init__(self, env: gym.Env, scale: float | None = None) -> None:
        super().__init__(env)
        ok = isinstance(scale, int | float) and not isinstance(scale, bool) and np.isfinite(scale) and scale >= 0
        if scale is not None and not ok:
            raise ValueError(f"scale: bad value {scale!r}; allowed: None (the completion bonus) or a number >= 0")
        self.scale = scale

    @property
    def penalties(self) -> dict[str, float]:
        """The penalty of one infraction of each kind (read at each step: a reset may change the bonus)."""
        from sirl.envs.dynamics import INFRACTION_FACTORS

        scale = self.env.unwrapped.config["completion_bonus"] if self.scale is None else self.scale
        return {k: float(scale) * (1.0 - f) for k, f in INFRACTION_FACTORS.items()}

    def penalty(self, events: dict) -> float:
        """The penalty for one step's ``info["events"]``."""
        return float(sum(c * events.get(k, 0) for k, c in self.penalties.items()))

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward - self.penalty(info.get("events", {})), terminated, truncated, info


OFF_ROAD_FACTOR = 200.0  # the penalty for leaving the road, in units of the lane term's per-step maximum


def lane_penalty(lateral: float, heading_error: float, deviation_m: float, heading_rad: float,
                 weight: float) -> float:  # fmt: skip
    """The lane-keeping term of one step: ``weight * min(e, 2) / 2``, with ``e`` TR's own pose error
    ``max(|lateral| / deviation_m, |heading_error| / heading_rad)`` (TR charges its 0.01 where ``e > 1``).

    Dense where TR's penalty is a step: 0 on the centre line, ``weight / 2`` at TR's threshold, ``weight`` (its
    bound) from twice the threshold on."""
    e = max(abs(lateral) / deviation_m, abs(heading_error) / heading_rad)
    return weight * min(e, 2.0) / 2.0


class LaneKeepingRewardWrapper(gym.Wrapper):
    """The reward less a dense, bounded lane-keeping term each step (:func:`lane_penalty`, TR's pose error made
    dense: TR's thresholds are the env's ``deviation_threshold_m`` and ``heading_threshold_rad``), and less
    ``OFF_ROAD_FACTOR * weight`` on a step that ends the episode off the road (past ``termination_deviation_m``).

    The off-road penalty is twice what the lane term can cost over the rest of an episode at the learners'
    discount of 0.99 (``weight / (1 - 0.99)``), so ending an episode is never a way out of the term. A Roach-style
    lateral and heading term (Zhang et al. 2021), bounded. Only the reward the learner sees changes:
    ``info["metrics"]`` (TR included) stays the env's.
    """

    def __init__(self, env: gym.Env, weight: float) -> None:
        super().__init__(env)
        ok = isinstance(weight, int | float) and not isinstance(weight, bool) and np.isfinite(weight) and weight > 0
        if not ok:
            raise ValueError(f"lane_reward: bad value {weight!r}; allowed: a number > 0 (the term's per-step bound)")
        self.weight = float(weight)

    def penalty(self, terminated: bool) -> float:
        """The step's lane term, and the off-road penalty where the episode ended off the road."""
        u, c = self.env.unwrapped, self.env.unwrapped.config
        p = lane_penalty(u.lateral, u.heading_error, c["deviation_threshold_m"], c["heading_threshold_rad"],
                         self.weight)  # fmt: skip
        off_road = terminated and abs(u.lateral) > c["termination_deviation_m"]
        return p + (OFF_ROAD_FACTOR * self.weight if off_road else 0.0)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward - self.penalty(terminated), terminated, truncated, info


def pose_features(lateral: float, heading_error: float, deviation_m: float, heading_rad: float) -> np.ndarray:
    """The ego's pose error at TR's scale: ``clip(lateral / (2 deviation_m))`` and
    ``clip(heading_error / (2 heading_rad))`` in [-1, 1], signs as the observation's (right of the centre line,
    ego heading minus route heading, positive).

    0.5 at TR's threshold (where TR charges its 0.01) and 1 from twice it on, where :func:`lane_penalty` reaches
    its bound. The observation's own entries (``lateral_offset`` / 5 m, ``heading_error`` / pi) are 0.06 and
    0.03 at the threshold."""
    lat, head = lateral / (2.0 * deviation_m), heading_error / (2.0 * heading_rad)
    return np.clip(np.array([lat, head], dtype=np.float32), -1.0, 1.0)


class PoseFeaturesWrapper(gym.ObservationWrapper):
    """Appends :func:`pose_features` to the observation (2 entries more): the pose error TR charges, at TR's
    scale, taken from the env's ``lateral`` and ``heading_error`` (what TR and the observation's entries 1 and 2
    are made of), with TR's thresholds the env's ``deviation_threshold_m`` and ``heading_threshold_rad``.

    The same information the observation holds, scaled so that TR's threshold is an input of 0.5 rather than
    0.06 / 0.03. Rewards, metrics and the prior are unchanged."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        box = env.observation_space
        if not isinstance(box, gym.spaces.Box) or len(box.shape) != 1:
            raise ValueError(f"PoseFeaturesWrapper needs a flat Box observation space, got {box}")
        low, high = np.append(box.low, [-1.0, -1.0]), np.append(box.high, [1.0, 1.0])
        self.observation_space = gym.spaces.Box(low.astype(box.dtype), high.astype(box.dtype), dtype=box.dtype)

    def observation(self, observation):
        u, c = self.env.unwrapped, self.env.unwrapped.config
        extra = pose_features(u.lateral, u.heading_error, c["deviation_threshold_m"], c["heading_threshold_rad"])
        return np.concatenate([np.asarray(observation), extra]).astype(self.observation_space.dtype)


def residual_action(prior_mean, residual, low, high) -> np.ndarray:
    """``clip(prior + residual)`` in normalised units, returned in the env's units ``[low, high]``."""
    low, high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
    prior = 2.0 * (np.asarray(prior_mean, dtype=float) - low) / (high - low) - 1.0
    a = np.clip(prior + np.asarray(residual, dtype=float), -1.0, 1.0)
    return low + (a + 1.0) * 0.5 * (high - low)


class ResidualActionWrapper(gym.Wrapper):
    """Executes ``clip(prior_mean + residual)``; the action space is the residual's, in [-1, 1]^n.

    Needs an env that puts the prior into ``info["prior"]`` (see :class:`PriorInfoWrapper`).
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        if not isinstance(env.action_space, gym.spaces.Box):
            raise ValueError(f"ResidualActionWrapper needs a Box action space, got {env.action_space}")
        self._low, self._high = env.action_space.low.astype(float), env.action_space.high.astype(float)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=env.action_space.shape, dtype=np.float32)
        self._prior: np.ndarray | None = None

    def _take_prior(self, info: dict) -> None:
        if "prior" not in info:
            raise ValueError("ResidualActionWrapper: info has no 'prior'; wrap the env in PriorInfoWrapper first")
        self._prior = np.asarray(info["prior"]["mean"], dtype=float)

    def executed(self, residual: np.ndarray) -> np.ndarray:
        """The env action for a residual, in the env's units."""
        return residual_action(self._prior, residual, self._low, self._high)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._take_prior(info)
        return obs, info

    def step(self, residual):
        obs, reward, terminated, truncated, info = self.env.step(self.executed(residual))
        self._take_prior(info)
        return obs, reward, terminated, truncated, info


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
        from sirl.common.atomic import write_csv_atomic

        write_csv_atomic(self.path, self.rows)
        self.rows, self.done = [], True
