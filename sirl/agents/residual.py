"""Residual RL (Johannink et al. 2019) on stable-baselines3's SAC.

The policy outputs a residual ``r`` in normalised action units; the env executes
``clip(prior + r)`` where ``prior`` is the control prior's mean (``info["prior"]``), and the
replay buffer stores the residual (the agent's own action). Same networks and hyper-parameters
as the other methods; stable-baselines3's usual random warm-up applies to the residual.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from stable_baselines3 import SAC


def residual_action(prior_mean, residual, low, high) -> np.ndarray:
    """``clip(prior + residual)`` in normalised units, returned in the env's units ``[low, high]``."""
    low, high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
    prior = 2.0 * (np.asarray(prior_mean, dtype=float) - low) / (high - low) - 1.0
    a = np.clip(prior + np.asarray(residual, dtype=float), -1.0, 1.0)
    return low + (a + 1.0) * 0.5 * (high - low)


class ResidualActionWrapper(gym.Wrapper):
    """Executes ``clip(prior_mean + residual)``; the action space is the residual's, in [-1, 1]^n.

    Needs an env that puts the prior into ``info["prior"]`` (see :class:`sirl.experts.PriorInfoWrapper`).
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


class ResidualSAC(SAC):
    """SAC that learns a residual on top of the control prior; wraps ``env`` in :class:`ResidualActionWrapper`."""

    def __init__(self, policy, env, **kwargs) -> None:
        if env is not None and not isinstance(env, gym.Env):  # None: stable-baselines3's load
            raise ValueError(f"ResidualSAC: env must be a gymnasium.Env (to wrap it), got {type(env).__name__}")
        if env is not None and not _has_wrapper(env, ResidualActionWrapper):
            env = ResidualActionWrapper(env)
        super().__init__(policy, env, **kwargs)


def _has_wrapper(env: gym.Env, cls: type) -> bool:
    while isinstance(env, gym.Wrapper):
        if isinstance(env, cls):
            return True
        env = env.env
    return False
