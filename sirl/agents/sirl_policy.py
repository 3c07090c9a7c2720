"""The policy of :class:`sirl.agents.sirl.SIRL`: the ensemble's actor, critics and target critics, and the
target critics' update (:func:`polyak`).

One batched network each (:mod:`sirl.agents.networks`); the behaviour policy phi, the fusion with the prior, is
the algorithm's (:meth:`sirl.agents.sirl.SIRL.composite`). Both are importable from :mod:`sirl.agents.sirl` too,
where they were defined until they moved here: models saved then name ``sirl.agents.sirl.SIRLPolicy``, and load.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy

from sirl.agents.networks import EnsembleActor, EnsembleCritic
from sirl.fusion import mixture


class SIRLPolicy(BasePolicy):
    """The ensemble's actor and critics (and target critics) for :class:`~sirl.agents.sirl.SIRL`."""

    def __init__(self, observation_space: spaces.Box, action_space: spaces.Box, lr_schedule, n_agents: int = 3,
                 net_arch: tuple[int, ...] = (256, 256), n_critics: int = 2, **kwargs) -> None:  # fmt: skip
        kwargs.pop("use_sde", None)  # passed by OffPolicyAlgorithm; SIRL has no gSDE
        super().__init__(observation_space, action_space, squash_output=True, **kwargs)
        obs_dim, act_dim = int(np.prod(observation_space.shape)), int(np.prod(action_space.shape))
        self.n_agents, self.net_arch, self.n_critics = n_agents, tuple(net_arch), n_critics
        self.actor = EnsembleActor(n_agents, obs_dim, act_dim, self.net_arch)
        self.critic = EnsembleCritic(n_agents, obs_dim, act_dim, n_critics, self.net_arch)
        self.critic_target = EnsembleCritic(n_agents, obs_dim, act_dim, n_critics, self.net_arch)
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)
        self.actor.optimizer = self.optimizer_class(self.actor.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)
        self.critic.optimizer = self.optimizer_class(
            self.critic.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
        )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(n_agents=self.n_agents, net_arch=self.net_arch, n_critics=self.n_critics)
        return data

    def rl_distribution(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The ensemble moment matched into one pre-tanh Gaussian: ``(mu_pi, sigma_pi)``, shape ``(B, A)``.

        The policy's own view (SB3's ``policy.predict``); :meth:`SIRL.predict` follows the model's options."""
        mu, sigma = self.actor(obs.float())
        return mixture(mu, sigma)

    def _predict(self, observation: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        mu, sigma = self.rl_distribution(observation)
        return torch.tanh(mu) if deterministic else torch.tanh(mu + sigma * torch.randn_like(mu))

    def set_training_mode(self, mode: bool) -> None:
        self.actor.train(mode)
        self.critic.train(mode)
        self.training = mode


@torch.no_grad()
def polyak(params: list[torch.Tensor], target_params: list[torch.Tensor], tau: float) -> None:
    """stable-baselines3's ``polyak_update`` (``target = (1 - tau) target + tau param``, in place) with the same two
    operations per tensor, the same bits, as two foreach kernels instead of a Python loop over the tensors."""
    torch._foreach_mul_(target_params, 1 - tau)
    torch._foreach_add_(target_params, params, alpha=tau)
