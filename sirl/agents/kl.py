"""KL-regularised RL (Pertsch et al. 2020, SPiRL; the paper's baseline, as BCF's code uses it) on SB3's SAC.

SAC with its entropy term replaced by the analytic divergence ``KL(pi(.|s) || psi(.|s))`` between the policy's
pre-tanh Gaussian ``N(mu, sigma)`` and the control prior's Gaussian ``N(mu_psi, sigma_psi)`` in pre-tanh space,
in both losses (same MlpPolicy, networks and hyper-parameters as SAC):

- actor: ``mean(alpha * KL(pi(.|s) || psi(.|s)) - min_j Q_j(s, a_pi))``;
- critic target: ``r + gamma (1 - d) (min_j Qtarget_j(s', a') - alpha * KL(pi(.|s') || psi(.|s')))``, ``a' ~ pi(.|s')``;
- ``alpha = exp(log_alpha)`` tuned toward a target divergence (as ``clvrai/spirl``, which keeps alpha > 0 where
  BCF's raw alpha can go negative): ``alpha_loss = -log_alpha * (KL - target).detach()``, with
  ``target = target_kl * action_dim``. ``ent_coef`` keeps SAC's meaning for alpha: ``"auto"`` / ``"auto_<init>"``
  tunes it (SAC's ``log_ent_coef``), a number fixes it.

KL divergences are invariant under the bijection ``tanh``, so the pre-tanh KL is also the KL between the two
squashed distributions over actions. The prior's mean is ``prior_to_pretanh(scale_action(info["prior"]["mean"]))``;
its std is ``sigma_psi``, a constructor parameter, whose unit is ``sigma_psi_space`` (as SIRL's):

- ``"pretanh"`` (default, the behaviour behind every number so far): ``sigma_psi`` is the prior's pre-tanh std. Against
  a brake prior (pre-tanh mean ``atanh(-0.999) = -3.8``) a policy at pre-tanh 0 with std 1 then pays
  ``log 0.1 + (1 + 3.8^2) / (2 * 0.1^2) - 1/2 = 769`` nats at ``sigma_psi = 0.1``: the KL swamps the reward wherever
  the expert brakes or goes full throttle.
- ``"action"``: ``sigma_psi`` is an action-space std (normalised units, the documented meaning), carried into pre-tanh
  space per sample by :func:`sirl.fusion.action_std_to_pretanh` (``sigma_psi / (1 - a^2)``; 50 at a brake prior for
  0.1): the same policy pays 3.4 nats there. In mid-range the two readings agree (``tanh'(0) = 1``).

Choices (documented defaults):

- ``sigma_psi = 0.1``: SIRL's 0.01 gives a KL of ~ 1/(2 * 0.01^2) = 5000 nats per unit deviation of the
  pre-tanh mean, which swamps the reward; 0.1 is the widest value of the paper's sigma_psi study.
- ``target_kl = 1.0`` nats per action dimension (the summed KL is driven toward ``target_kl * action_dim``): with
  ``sigma = sigma_psi`` this lets the pre-tanh mean sit ``sqrt(2) * sigma_psi`` away from the prior's.
- No prior at a step (its reported std is inf in any dimension: ``gap`` mode between the sparse expert's queries):
  that sample's KL to the prior is replaced by the (one-sample) KL to the uniform distribution on the normalised
  action box, ``log pi(a|s) + action_dim * log 2``: SAC's own entropy term up to a constant, i.e. the
  uninformative prior, which keeps the policy stochastic where the expert says nothing and keeps the two kinds
  of samples on the same nat scale (so both enter alpha's loss).
- The replay buffer (:class:`PriorReplayBuffer`) stores the prior's mean in normalised units at t (the prior that
  was current when the action was chosen) and at t+1 (``infos[i]["prior"]``, the prior at the transition's
  next observation, also on a time-out, whose next observation is the terminal one), and whether each is present.
  SB3's ``handle_timeout_termination`` is kept.
- stable-baselines3's uniform random warm-up (``learning_starts``) stays, as for the other SAC baselines.
- Deployment (``predict``) is the learned policy alone, as SAC's; the prior only shapes training.
"""

from __future__ import annotations

import math
from numbers import Real
from typing import Any, NamedTuple

import numpy as np
import torch
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.utils import polyak_update

from sirl.agents.loading import LoadsRuns
from sirl.common.threads import set_training_threads
from sirl.fusion import SIGMA_PSI_SPACES, action_std_to_pretanh, prior_to_pretanh


def gaussian_kl(mu1, sigma1, mu2, sigma2):
    """``KL(N(mu1, sigma1^2) || N(mu2, sigma2^2))`` of diagonal Gaussians, summed over the last axis.

    ``sum(log(sigma2 / sigma1) + (sigma1^2 + (mu1 - mu2)^2) / (2 sigma2^2) - 1/2)``; torch tensors or numpy arrays.
    """
    if any(isinstance(x, torch.Tensor) for x in (mu1, sigma1, mu2, sigma2)):
        mu1, sigma1, mu2, sigma2 = (torch.as_tensor(x) for x in (mu1, sigma1, mu2, sigma2))
        per_dim = torch.log(sigma2 / sigma1) + (sigma1**2 + (mu1 - mu2) ** 2) / (2 * sigma2**2) - 0.5
        return per_dim.sum(-1)
    mu1, sigma1, mu2, sigma2 = (np.asarray(x, dtype=float) for x in (mu1, sigma1, mu2, sigma2))
    per_dim = np.log(sigma2 / sigma1) + (sigma1**2 + (mu1 - mu2) ** 2) / (2 * sigma2**2) - 0.5
    return per_dim.sum(-1)


class PriorReplayBufferSamples(NamedTuple):
    """:class:`~stable_baselines3.common.type_aliases.ReplayBufferSamples` plus the prior at t and t+1.

    ``prior_means``/``next_prior_means``: ``(B, A)``, normalised units; ``prior_present``/``next_prior_present``:
    ``(B, 1)``, 1.0 where the prior gave a finite std at that step, 0.0 where it gave none.
    """

    observations: torch.Tensor
    actions: torch.Tensor
    next_observations: torch.Tensor
    dones: torch.Tensor
    rewards: torch.Tensor
    discounts: torch.Tensor | None
    prior_means: torch.Tensor
    prior_present: torch.Tensor
    next_prior_means: torch.Tensor
    next_prior_present: torch.Tensor


class PriorReplayBuffer(ReplayBuffer):
    """SB3's replay buffer that also stores the control prior's mean (normalised units) at t and t+1, and presence.

    Call :meth:`set_pending_priors` before each :meth:`add` (``KLSAC`` does, in ``_store_transition``).
    """

    def __init__(self, buffer_size: int, observation_space: spaces.Space, action_space: spaces.Space,
                 device: torch.device | str = "auto", n_envs: int = 1, optimize_memory_usage: bool = False,
                 handle_timeout_termination: bool = True) -> None:  # fmt: skip
        super().__init__(buffer_size, observation_space, action_space, device, n_envs, optimize_memory_usage,
                         handle_timeout_termination)  # fmt: skip
        shape = (self.buffer_size, self.n_envs, self.action_dim)
        self.prior_means = np.zeros(shape, dtype=np.float32)
        self.next_prior_means = np.zeros(shape, dtype=np.float32)
        self.prior_present = np.zeros(shape[:2], dtype=np.float32)
        self.next_prior_present = np.zeros(shape[:2], dtype=np.float32)
        self._pending: tuple[np.ndarray, ...] | None = None

    def set_pending_priors(self, means, present, next_means, next_present) -> None:
        """The priors of the next :meth:`add`: means ``(n_envs, A)`` in normalised units, presence ``(n_envs,)``."""
        m, nm = (np.asarray(x, dtype=np.float32).reshape(self.n_envs, self.action_dim) for x in (means, next_means))
        p, npr = (np.asarray(x, dtype=np.float32).reshape(self.n_envs) for x in (present, next_present))
        self._pending = (m, p, nm, npr)

    def add(self, obs, next_obs, action, reward, done, infos: list[dict[str, Any]]) -> None:
        if self._pending is None:
            raise RuntimeError("PriorReplayBuffer.add: call set_pending_priors(...) first (KLSAC does)")
        pos = self.pos
        self.prior_means[pos], self.prior_present[pos], self.next_prior_means[pos], self.next_prior_present[pos] = (
            self._pending
        )
        self._pending = None
        super().add(obs, next_obs, action, reward, done, infos)

    def _get_samples(self, batch_inds: np.ndarray, env=None) -> PriorReplayBufferSamples:
        # SB3's own sampling, on the global numpy RNG that SB3's seeding sets
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))  # noqa: NPY002
        if self.optimize_memory_usage:
            next_obs = self.observations[(batch_inds + 1) % self.buffer_size, env_indices, :]
        else:
            next_obs = self.next_observations[batch_inds, env_indices, :]
        data = (
            self._normalize_obs(self.observations[batch_inds, env_indices, :], env),
            self.actions[batch_inds, env_indices, :],
            self._normalize_obs(next_obs, env),
            (self.dones[batch_inds, env_indices] * (1 - self.timeouts[batch_inds, env_indices])).reshape(-1, 1),
            self._normalize_reward(self.rewards[batch_inds, env_indices].reshape(-1, 1), env),
        )
        extra = (
            self.prior_means[batch_inds, env_indices, :],
            self.prior_present[batch_inds, env_indices].reshape(-1, 1),
            self.next_prior_means[batch_inds, env_indices, :],
            self.next_prior_present[batch_inds, env_indices].reshape(-1, 1),
        )
        return PriorReplayBufferSamples(*map(self.to_torch, data), None, *map(self.to_torch, extra))


KL_SIGMA_PSI_DEFAULT = 0.1  # the prior's std for the KL term: the widest of the paper's sigma_psi study (above)


class KLSAC(LoadsRuns, SAC):
    """SAC regularised toward the control prior by ``KL(pi || psi)`` in pre-tanh space (see the module docstring).

    :param sigma_psi: the prior's std sigma_psi (default 0.1), a number > 0.
    :param sigma_psi_space: its unit, one of :data:`sirl.fusion.SIGMA_PSI_SPACES`: ``"pretanh"`` (default, a pre-tanh
        std) or ``"action"`` (normalised action units, carried into pre-tanh space at the prior's mean).
    :param target_kl: alpha is tuned so that the KL (summed over action dims) tends to ``target_kl * action_dim``
        nats (default 1.0 per dimension), a number > 0. Unused when ``ent_coef`` is a fixed number.
    :param ent_coef: alpha: ``"auto"`` (tuned from 1.0), ``"auto_<init>"`` or a fixed number > 0.
    Other parameters as stable-baselines3's ``SAC`` (no gSDE, no n-step replay; the buffer is
    :class:`PriorReplayBuffer`). Needs ``info["prior"]`` from :class:`sirl.wrappers.PriorInfoWrapper`.
    """

    replay_buffer: PriorReplayBuffer

    def __init__(self, policy, env, sigma_psi: float = KL_SIGMA_PSI_DEFAULT, target_kl: float = 1.0,
                 ent_coef: str | float = "auto", sigma_psi_space: str = "pretanh", **kwargs) -> None:  # fmt: skip
        if (
            isinstance(sigma_psi, bool)
            or not isinstance(sigma_psi, Real)
            or not (math.isfinite(sigma_psi) and sigma_psi > 0)
        ):
            raise ValueError(f"sigma_psi: bad value {sigma_psi!r}; allowed: a finite number > 0")
        if sigma_psi_space not in SIGMA_PSI_SPACES:
            raise ValueError(f"sigma_psi_space: bad value {sigma_psi_space!r}; allowed: {list(SIGMA_PSI_SPACES)}")
        if (
            isinstance(target_kl, bool)
            or not isinstance(target_kl, (int, float))
            or not (math.isfinite(target_kl) and target_kl > 0)
        ):
            raise ValueError(f"target_kl: bad value {target_kl!r}; allowed: a finite number > 0 (nats per action dim)")
        if not isinstance(ent_coef, str) and not (math.isfinite(float(ent_coef)) and float(ent_coef) > 0):
            raise ValueError(f"ent_coef: bad value {ent_coef!r}; allowed: 'auto', 'auto_<init>' or a number > 0")
        for key, allowed in (("use_sde", False), ("n_steps", 1)):
            if kwargs.get(key, allowed) != allowed:
                raise ValueError(f"{key}: bad value {kwargs[key]!r}; KLSAC supports only {allowed!r}")
        if kwargs.get("replay_buffer_class", PriorReplayBuffer) is not PriorReplayBuffer:
            raise ValueError("replay_buffer_class: KLSAC needs its PriorReplayBuffer")
        kwargs["replay_buffer_class"] = PriorReplayBuffer
        self.sigma_psi, self.target_kl, self.sigma_psi_space = float(sigma_psi), float(target_kl), sigma_psi_space
        self._last_prior: list[dict | None] | None = None
        super().__init__(policy, env, ent_coef=ent_coef, **kwargs)

    # -- the prior ------------------------------------------------------------------------
    def _prior_arrays(self, priors: list[dict | None]) -> tuple[np.ndarray, np.ndarray]:
        """Means in normalised units ``(n, A)`` and presence ``(n,)`` (0 where no prior or an inf std)."""
        act_dim = int(np.prod(self.action_space.shape))
        means, present = np.zeros((len(priors), act_dim), dtype=np.float32), np.zeros(len(priors), dtype=np.float32)
        for i, p in enumerate(priors):
            if p is None:
                continue
            std = np.asarray(p["std"], dtype=float).reshape(act_dim)
            if np.all(np.isfinite(std)):
                means[i] = self.policy.scale_action(np.asarray(p["mean"], dtype=float).reshape(act_dim))
                present[i] = 1.0
        return means, present

    def divergence(self, obs: torch.Tensor, prior_means: torch.Tensor, present: torch.Tensor):
        """Sample ``a ~ pi(.|obs)`` (reparameterised) and its per-sample divergence ``(B, 1)`` from the prior.

        ``KL(pi || N(prior_to_pretanh(prior_means), sigma))`` where ``present`` (``(B, 1)``) is 1, with ``sigma``
        ``sigma_psi`` itself (``sigma_psi_space="pretanh"``) or carried from action space at the prior's mean;
        ``log pi(a) + A log 2`` (one-sample KL to the uniform on the action box) where it is 0.
        """
        mean, log_std, kwargs = self.actor.get_action_dist_params(obs)
        actions, log_prob = self.actor.action_dist.log_prob_from_params(mean, log_std, **kwargs)
        prior_means = prior_means.to(mean.dtype)
        mu_psi = prior_to_pretanh(prior_means)
        sigma_psi = torch.full_like(mu_psi, self.sigma_psi)
        if self.sigma_psi_space == "action":
            sigma_psi = action_std_to_pretanh(prior_means, sigma_psi)
        kl = gaussian_kl(mean, log_std.exp(), mu_psi, sigma_psi).reshape(-1, 1)
        uniform_kl = log_prob.reshape(-1, 1) + mean.shape[-1] * math.log(2.0)
        return actions, torch.where(present > 0.5, kl, uniform_kl)

    # -- collecting experience ------------------------------------------------------------
    def _setup_learn(self, total_timesteps, callback=None, reset_num_timesteps: bool = True, *args, **kwargs):
        set_training_threads()
        will_reset = reset_num_timesteps or self._last_obs is None
        out = super()._setup_learn(total_timesteps, callback, reset_num_timesteps, *args, **kwargs)
        if will_reset or self._last_prior is None:
            reset_infos = getattr(self.env, "reset_infos", [{}] * self.n_envs)
            if any("prior" not in info for info in reset_infos):
                raise ValueError("KLSAC: the env's reset info has no 'prior'; wrap the env in PriorInfoWrapper")
            self._last_prior = [info["prior"] for info in reset_infos]
        return out

    def _store_transition(self, replay_buffer, buffer_action, new_obs, reward, dones, infos) -> None:
        means, present = self._prior_arrays(self._last_prior)
        next_means, next_present = self._prior_arrays([info.get("prior") for info in infos])
        replay_buffer.set_pending_priors(means, present, next_means, next_present)
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)
        reset_infos = getattr(self.env, "reset_infos", [{}] * len(infos))
        self._last_prior = [
            reset_infos[i].get("prior") if done else info.get("prior")
            for i, (done, info) in enumerate(zip(dones, infos, strict=True))
        ]

    # -- learning -------------------------------------------------------------------------
    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        self.policy.set_training_mode(True)
        optimizers = [self.actor.optimizer, self.critic.optimizer]
        if self.ent_coef_optimizer is not None:
            optimizers.append(self.ent_coef_optimizer)
        self._update_learning_rate(optimizers)
        target = self.target_kl * int(np.prod(self.action_space.shape))
        logs: dict[str, list[float]] = {"actor_loss": [], "critic_loss": [], "ent_coef": [], "kl": []}
        if self.ent_coef_optimizer is not None:
            logs["ent_coef_loss"] = []
        for gradient_step in range(gradient_steps):
            data: PriorReplayBufferSamples = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            actions_pi, kl = self.divergence(data.observations, data.prior_means, data.prior_present)
            if self.ent_coef_optimizer is not None and self.log_ent_coef is not None:
                alpha = torch.exp(self.log_ent_coef.detach())
                alpha_loss = -(self.log_ent_coef * (kl - target).detach()).mean()
                self.ent_coef_optimizer.zero_grad()
                alpha_loss.backward()
                self.ent_coef_optimizer.step()
                logs["ent_coef_loss"].append(alpha_loss.item())
            else:
                alpha = self.ent_coef_tensor
            with torch.no_grad():
                next_actions, next_kl = self.divergence(
                    data.next_observations, data.next_prior_means, data.next_prior_present
                )
                next_q = torch.cat(self.critic_target(data.next_observations, next_actions), dim=1)
                next_q = next_q.min(dim=1, keepdim=True).values - alpha * next_kl
                target_q = data.rewards + (1 - data.dones) * self.gamma * next_q
            current_q = self.critic(data.observations, data.actions)
            critic_loss = 0.5 * sum(F.mse_loss(q, target_q) for q in current_q)
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.critic.optimizer.step()
            q_pi = torch.cat(self.critic(data.observations, actions_pi), dim=1).min(dim=1, keepdim=True).values
            actor_loss = (alpha * kl - q_pi).mean()
            self.actor.optimizer.zero_grad()
            actor_loss.backward()
            self.actor.optimizer.step()
            if gradient_step % self.target_update_interval == 0:
                polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
                polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)
            logs["actor_loss"].append(actor_loss.item())
            logs["critic_loss"].append(critic_loss.item())
            logs["ent_coef"].append(alpha.item())
            logs["kl"].append(kl.mean().item())
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        for k, v in logs.items():
            self.logger.record(f"train/{k}", float(np.mean(v)))

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_last_prior"]
