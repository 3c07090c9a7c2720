"""Residual RL (Johannink et al. 2019) on stable-baselines3's SAC.

The policy outputs a residual ``r`` in normalised action units; the env executes
``clip(prior + r)`` where ``prior`` is the control prior's mean (``info["prior"]``), and the
replay buffer stores the residual (the agent's own action). Same networks and hyper-parameters
as the other methods; stable-baselines3's usual random warm-up applies to the residual.
The env wrapper that executes it, :class:`~sirl.wrappers.ResidualActionWrapper`, and the action it executes,
:func:`~sirl.wrappers.residual_action`, live in :mod:`sirl.wrappers` (the env side) and are re-exported here.
"""

from __future__ import annotations

import gymnasium as gym
from stable_baselines3 import SAC

from sirl.agents.loading import LoadsRuns
from sirl.common.threads import set_training_threads
from sirl.wrappers import ResidualActionWrapper, residual_action

__all__ = ["ResidualActionWrapper", "ResidualSAC", "residual_action"]


class ResidualSAC(LoadsRuns, SAC):
    """SAC that learns a residual on top of the control prior; wraps ``env`` in :class:`ResidualActionWrapper`."""

    def __init__(self, policy, env, **kwargs) -> None:
        if env is not None and not isinstance(env, gym.Env):  # None: stable-baselines3's load
            raise ValueError(f"ResidualSAC: env must be a gymnasium.Env (to wrap it), got {type(env).__name__}")
        if env is not None and not _has_wrapper(env, ResidualActionWrapper):
            env = ResidualActionWrapper(env)
        super().__init__(policy, env, **kwargs)

    def _setup_learn(self, *args, **kwargs):
        set_training_threads()
        return super()._setup_learn(*args, **kwargs)


def _has_wrapper(env: gym.Env, cls: type) -> bool:
    while isinstance(env, gym.Wrapper):
        if isinstance(env, cls):
            return True
        env = env.env
    return False
