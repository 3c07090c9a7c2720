"""SIRL on stable-baselines3: an ensemble of SAC learners fused with a control prior (Section III-C).

- ``n_agents`` SAC learners (one batched network, :mod:`sirl.agents.networks`, in the policy
  :class:`~sirl.agents.sirl_policy.SIRLPolicy`) share one replay buffer; each trains with SAC's own losses on its
  own minibatch (no fusion in the critic target, as BCF).
- The behaviour policy is the composite phi: the ensemble's pre-tanh Gaussians are moment matched
  into one (:func:`sirl.fusion.mixture`), fused with the prior's Gaussian (:func:`sirl.fusion.fuse`),
  sampled and squashed with tanh. The very first actions come from phi too, never from uniform noise.
- The prior is read from ``info["prior"]`` (``{"mean", "std", "fresh"}``, the env's action units), as
  :class:`sirl.wrappers.PriorInfoWrapper` puts it there. Its mean is mapped into pre-tanh space by
  ``atanh`` of the clipped normalised action; its std is ``sigma_psi`` (the paper's sigma_psi) wherever
  the prior gives one, and infinite where it gives none (``gap`` mode between queries), so that phi is
  then the RL policy alone. With ``sigma_psi=None`` the prior's own ``std`` is used instead (as
  :class:`sirl.experts.SparseExpert` reports it). The unit of that std is ``sigma_psi_space``:

  - ``"pretanh"`` (default, the behaviour behind every number so far): the std is used as it is, as the
    prior's pre-tanh std. For a brake or full-throttle prior (pre-tanh mean ``atanh(0.999) = 3.8``) the
    action-space std it stands for is ``(1 - 0.999^2) sigma_psi = 0.002 sigma_psi``: a far narrower prior
    at the ends of the action range than in the middle.
  - ``"action"`` (the documented meaning, normalised action units): the std is carried into pre-tanh
    space by the derivative of tanh at the prior's pre-tanh mean, :func:`sirl.fusion.action_std_to_pretanh`
    (``sigma_psi / (1 - a^2)``, a brake prior's ``500 sigma_psi``): the prior's action-space std is then
    ``sigma_psi`` to first order everywhere. At the ends of the range that makes the prior weak next to
    learners of pre-tanh std ~1 (the product follows the narrower factor).

  With ``fusion_space="action"`` the prior's std is an action-space std under both readings (the product
  is taken in action space, where the std is used as it is), so ``sigma_psi_space`` changes nothing there.

Options beyond the default (each documented in the README):

- ``fusion_space``: ``"pretanh"`` (default, above); ``"action"`` (each learner's Gaussian is carried into
  action space by the delta method, :func:`sirl.fusion.squash_moments`, then mixed and fused with the prior
  there; the sample is clipped to [-1, 1] instead of squashed). In pre-tanh space a mean deep in tanh's
  saturation keeps its full std; in action space it reads as the confident action it is.
  ``"raw-prior"`` (BCF's code: the prior's normalised action used as a pre-tanh mean without ``atanh``) was
  dropped and is refused with a ValueError: its prior is ``tanh(a)``, so a brake (normalised -1) comes out
  as ``tanh(-1) = -0.76``, throttle 0.119, above the env's brake threshold 0.005: a prior that can never
  brake (nor steer or accelerate fully). Scaling the raw action (``c a``, with ``c = atanh(0.999)`` to
  reach the ends) would make it reach them, but distort the middle (0.4 -> tanh(1.52) = 0.91): it would be
  no longer BCF's code nor the expert's action. ``atanh`` (``"pretanh"``) is the map that is exact on the
  whole range; in BCF's own task (velocities, no brake threshold) the shrink toward 0 was harmless.
- ``sigma_psi_hazard`` (beyond the paper; default None, off): the prior's std where the sparse expert flags a
  hazard (``info["prior"]["hazard"]``: its last query's speed was limited by a pedestrian, a light, a leader,
  a crossing or an obstacle, :data:`sirl.experts.sparse.HAZARDS`), in the unit of ``sigma_psi``, and
  ``sigma_psi`` elsewhere: a prior whose confidence depends on the state, tight where the expert knows best
  (with a tight ``sigma_psi_hazard`` phi is the prior there, in training and deployment alike).
  ``hazard_keys`` (default ``("hazard",)``) names the prior's flags that count: ``("hazard", "swerve")`` adds
  where the sparse expert steers around an obstacle (``info["prior"]["swerve"]``), which slows it down only
  where it squeezes past, so that ``hazard`` alone leaves most of a pass to the learners. A mapping from
  each flag to the action dimensions it holds tight (indices into the action; the town's are 0 steer, 1
  throttle) makes the prior tight on those alone: ``{"hazard": [1], "swerve": [0, 1]}`` keeps the expert's
  speed at a speed hazard and leaves the steering there to the fusion with ``sigma_psi``, while a swerve holds
  both. A list is the mapping of each of its flags to every dimension.
- ``rl_uncertainty``: ``"total"`` (default, the mixture's variance) or ``"epistemic"`` (only the spread of
  the learners' means, so that agreeing learners steer).
- ``bc_weight``: adds TD3+BC's behaviour-cloning term (Fujimoto and Gu, 2021) to each learner's actor loss,
  ``bc_weight * mean|Q| * ||a_pi - a_buffer||^2`` (``mean|Q|`` detached, so the weight is free of the
  reward's scale; TD3+BC's default alpha = 2.5 is ``bc_weight = 0.4``). It keeps the learners near the
  actions the buffer holds, which under a narrow prior are the prior's: without it their critics are never
  shown other actions and the actors follow the critics' extrapolation (see the README).
- ``precision``: ``"fp32"`` (default) or ``"bf16"``: the gradient steps' forward passes under bf16 autocast
  (:mod:`sirl.common.precision`: fp32 master weights, optimiser and losses), only where the device multiplies bf16
  natively (refused elsewhere); the behaviour policy stays in fp32.
"""

from __future__ import annotations

from numbers import Real
from typing import ClassVar

import numpy as np
import torch
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy

from sirl.agents.loading import LoadsRuns
from sirl.agents.networks import squashed_sample
from sirl.agents.sirl_policy import SIRLPolicy, polyak
from sirl.common import precision as amp
from sirl.common.precision import PRECISIONS, autocast, check_precision
from sirl.common.threads import set_training_threads
from sirl.fusion import (
    SIGMA_PSI_SPACES,
    action_std_to_pretanh,
    fuse,
    fusion_weight,
    mixture,
    prior_to_pretanh,
    squash_moments,
)

SIGMA_PSI_DEFAULT = 0.01  # the prior's std sigma_psi in normalised action units: the paper's best (Table 2)
MODES = ("fused", "rl-only")
FUSION_SPACES = ("pretanh", "action")
RAW_PRIOR_DROPPED = (
    "fusion_space: 'raw-prior' was dropped: BCF's raw prior as a pre-tanh mean can never brake (a brake, "
    "normalised -1, comes out as tanh(-1) = -0.76, throttle 0.119 > the brake threshold 0.005); use 'pretanh' "
    "(atanh of the prior's action, exact on the whole range) or 'action'"
)
UNCERTAINTIES = ("total", "epistemic")


class SIRL(LoadsRuns, OffPolicyAlgorithm):
    """Sparse Imitation RL: SAC ensemble x control prior, with stable-baselines3's interface.

    :param sigma_psi: the prior's std sigma_psi (the paper's best: 0.01); ``None`` uses the std the prior
        itself reports.
    :param sigma_psi_space: the unit of that std, one of :data:`sirl.fusion.SIGMA_PSI_SPACES`: ``"pretanh"``
        (default: a pre-tanh std) or ``"action"`` (normalised action units); see the module.
    :param sigma_psi_hazard: beyond the paper (None: off): the prior's std where it flags a hazard (see the
        module), ``sigma_psi`` elsewhere.
    :param hazard_keys: the prior's boolean keys that flag a hazard for ``sigma_psi_hazard`` (any of them true):
        a list (each holds every action dimension tight) or a mapping from each key to the action dimensions
        (indices) it holds tight.
    :param n_agents: SAC learners in the ensemble (the paper: 3).
    :param use_prior: ``False`` trains the ensemble alone (the behaviour policy is then the mixture).
    :param fusion_space: where the Gaussians are fused, one of :data:`FUSION_SPACES` (see the module).
    :param rl_uncertainty: the RL policy's std in the fusion, one of :data:`UNCERTAINTIES`.
    :param bc_weight: weight of TD3+BC's behaviour-cloning term in the actor loss (0: SAC's own loss).
    :param precision: the gradient steps' arithmetic, one of :data:`sirl.common.precision.PRECISIONS` (see the module).
    Other parameters as stable-baselines3's ``SAC`` (defaults: the paper's lr 1e-3 and gamma 0.99,
    BCF's batch of 100 and 256x256 networks). The actors' and critics' Adam is torch's fused
    implementation (``policy_kwargs={"optimizer_kwargs": {}}`` gives the default one).
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": SIRLPolicy}
    policy: SIRLPolicy

    def __init__(self, policy: str | type[SIRLPolicy], env, sigma_psi: float | None = SIGMA_PSI_DEFAULT,
                 n_agents: int = 3, use_prior: bool = True, fusion_space: str = "pretanh",
                 sigma_psi_space: str = "pretanh", sigma_psi_hazard: float | None = None,
                 hazard_keys: tuple[str, ...] | list[str] | dict[str, list[int]] = ("hazard",),
                 rl_uncertainty: str = "total", bc_weight: float = 0.0, precision: str = "fp32",
                 learning_rate: float = 1e-3,
                 buffer_size: int = 1_000_000, learning_starts: int = 100, batch_size: int = 100,
                 tau: float = 0.005, gamma: float = 0.99, train_freq: int = 1, gradient_steps: int = 1,
                 target_entropy: str | float = "auto", policy_kwargs: dict | None = None,
                 tensorboard_log: str | None = None, verbose: int = 0, seed: int | None = None, device: str = "cpu",
                 _init_setup_model: bool = True) -> None:  # fmt: skip
        if sigma_psi is not None and (
            isinstance(sigma_psi, bool)
            or not isinstance(sigma_psi, Real)
            or not (np.isfinite(sigma_psi) and sigma_psi > 0)
        ):
            raise ValueError(f"sigma_psi: bad value {sigma_psi!r}; allowed: a number > 0 or None")
        if sigma_psi_hazard is not None and (
            isinstance(sigma_psi_hazard, bool)
            or not isinstance(sigma_psi_hazard, Real)
            or not (np.isfinite(sigma_psi_hazard) and sigma_psi_hazard > 0)
        ):
            raise ValueError(f"sigma_psi_hazard: bad value {sigma_psi_hazard!r}; allowed: a number > 0 or None (off)")
        if not (isinstance(hazard_keys, tuple | list | dict) and hazard_keys
                and all(isinstance(k, str) for k in hazard_keys)):  # fmt: skip
            raise ValueError(f"hazard_keys: bad value {hazard_keys!r}; allowed: a non-empty list of the prior's keys "
                             "(the sparse expert's: 'hazard', 'swerve'), or a mapping from each to the action "
                             "dimensions it holds tight")  # fmt: skip
        if isinstance(n_agents, bool) or not (isinstance(n_agents, int) and n_agents >= 1):
            raise ValueError(f"n_agents: bad value {n_agents!r}; allowed: an integer >= 1")
        _check_fusion_space(fusion_space)
        if sigma_psi_space not in SIGMA_PSI_SPACES:
            raise ValueError(f"sigma_psi_space: bad value {sigma_psi_space!r}; allowed: {list(SIGMA_PSI_SPACES)}")
        if rl_uncertainty not in UNCERTAINTIES:
            raise ValueError(f"rl_uncertainty: bad value {rl_uncertainty!r}; allowed: {list(UNCERTAINTIES)}")
        if rl_uncertainty == "epistemic" and n_agents < 2:
            raise ValueError(f"rl_uncertainty 'epistemic' needs n_agents >= 2 (the learners' spread), got {n_agents}")
        if (
            isinstance(bc_weight, bool)
            or not isinstance(bc_weight, Real)
            or not (np.isfinite(bc_weight) and bc_weight >= 0)
        ):
            raise ValueError(f"bc_weight: bad value {bc_weight!r}; allowed: a number >= 0")
        if precision not in PRECISIONS:
            raise ValueError(f"precision: bad value {precision!r}; allowed: {list(PRECISIONS)}")
        # fused Adam: one kernel per parameter tensor instead of ~10 (same update rule; a fifth of the step on CPU)
        policy_kwargs = {"n_agents": n_agents, "optimizer_kwargs": {"fused": True}, **(policy_kwargs or {})}
        super().__init__(
            policy, env, learning_rate, buffer_size, learning_starts, batch_size, tau, gamma, train_freq,
            gradient_steps, policy_kwargs=policy_kwargs, tensorboard_log=tensorboard_log, verbose=verbose,
            device=device, seed=seed, supported_action_spaces=(spaces.Box,), support_multi_env=True,
        )  # fmt: skip
        self.sigma_psi, self.n_agents, self.use_prior = sigma_psi, n_agents, use_prior
        self.fusion_space, self.rl_uncertainty, self.bc_weight = fusion_space, rl_uncertainty, float(bc_weight)
        self.sigma_psi_space, self.precision = sigma_psi_space, precision
        self.sigma_psi_hazard = None if sigma_psi_hazard is None else float(sigma_psi_hazard)
        self.hazard_keys = dict(hazard_keys) if isinstance(hazard_keys, dict) else tuple(hazard_keys)
        check_precision(precision, str(self.device))  # bf16 only where the device multiplies it natively
        self.target_entropy = target_entropy
        self._last_prior: list[dict | None] | None = None
        self._episode_stats = {"w": [], "sigma_pi": []}
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        _check_fusion_space(self.fusion_space)  # also on load: a model saved with 'raw-prior' is refused
        if getattr(self, "precision", "fp32") == "bf16" and not amp.native_bf16(str(self.device)):
            # only on load (__init__ refused it): a model trained in bf16 elsewhere drives here in fp32 as any
            # model does, and trains on in fp32 rather than in emulated bf16
            import warnings

            warnings.warn(f"this model trained with precision 'bf16', which {amp.cpu_model()} has no native support "
                          "for: it trains on in fp32 here", UserWarning, stacklevel=2)  # fmt: skip
            self.precision = "fp32"
        super()._setup_model()
        self.actor, self.critic, self.critic_target = self.policy.actor, self.policy.critic, self.policy.critic_target
        self._critic_params = list(self.critic.parameters())
        self._target_params = list(self.critic_target.parameters())
        act_dim = int(np.prod(self.action_space.shape))
        # models saved before hazard_keys: 'hazard'; before the mapping: a list
        self._hazard_mask = hazard_dims(getattr(self, "hazard_keys", ("hazard",)), act_dim)
        if self.target_entropy == "auto":
            self.target_entropy = -float(act_dim)
        self.log_ent_coef = torch.zeros(self.n_agents, device=self.device, requires_grad=True)
        self.ent_coef_optimizer = torch.optim.Adam([self.log_ent_coef], lr=self.lr_schedule(1))

    # -- the composite policy -----------------------------------------------------------
    def _prior_tensors(self, priors: list[dict | None], n: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and std of the prior for ``n`` observations, in the fusion's space (std inf where there is none)."""
        act_dim = int(np.prod(self.action_space.shape))
        mu = np.zeros((n, act_dim))
        std = np.full((n, act_dim), np.inf)
        for i, p in enumerate(priors):
            if p is None:
                continue
            mean = np.asarray(p["mean"], dtype=float).reshape(act_dim)
            given = np.asarray(p["std"], dtype=float).reshape(act_dim)
            scaled = self.policy.scale_action(mean)
            mu[i] = prior_to_pretanh(scaled) if self.fusion_space == "pretanh" else scaled
            if np.any(np.isnan(given)) or np.any(given < 0):
                raise ValueError(f"info['prior']['std']: bad value {given.tolist()}; allowed: numbers >= 0 or inf")
            # the prior's own std, or sigma_psi where the prior gives one (sigma_psi_hazard at a hazard)
            std[i] = given if self.sigma_psi is None else np.where(np.isinf(given), np.inf, self.sigma_psi)
            if getattr(self, "sigma_psi_hazard", None) is not None:
                held = self._held(p)
                std[i] = np.where(held & ~np.isinf(given), self.sigma_psi_hazard, std[i])
            if self.fusion_space == "pretanh" and self.sigma_psi_space == "action":
                std[i] = action_std_to_pretanh(scaled, std[i])  # an action-space std, carried into pre-tanh
        return torch.as_tensor(mu, device=self.device), torch.as_tensor(std, device=self.device)

    def _held(self, prior: dict) -> np.ndarray:
        """The action dimensions the hazard prior holds tight under ``prior``'s flags (a boolean mask)."""
        missing = [k for k in self._hazard_mask if k not in prior]
        if missing:
            raise ValueError(f"sigma_psi_hazard needs info['prior'][{missing[0]!r}] (as sirl.experts."
                             f"SparseExpert reports it); this prior gives only {sorted(prior)}")  # fmt: skip
        held = np.zeros(int(np.prod(self.action_space.shape)), dtype=bool)
        for key, mask in self._hazard_mask.items():
            if prior[key]:
                held |= mask
        return held

    @torch.no_grad()
    def composite(self, obs: np.ndarray, priors: list[dict | None] | None, deterministic: bool = False):
        """Sample phi (or the RL mixture without a prior): actions in [-1, 1], fusion weight, sigma_pi."""
        obs_t, _ = self.policy.obs_to_tensor(obs)
        mus, sigmas = self.policy.actor(obs_t.float())
        if self.fusion_space == "action":
            mus, sigmas = squash_moments(mus, sigmas)
        mu_pi, sigma_pi = mixture(mus, sigmas, epistemic=self.rl_uncertainty == "epistemic")
        mu_pi, sigma_pi = mu_pi.double(), sigma_pi.double()
        if priors is not None:
            mu_psi, sigma_psi = self._prior_tensors(priors, mu_pi.shape[0])
            mu, sigma = fuse(mu_pi, sigma_pi, mu_psi, sigma_psi)
            w = fusion_weight(sigma_pi, sigma_psi)
        else:
            mu, sigma, w = mu_pi, sigma_pi, torch.ones_like(mu_pi)
        u = mu if deterministic else mu + sigma * torch.randn_like(mu)
        a = u.clamp(-1.0, 1.0) if self.fusion_space == "action" else torch.tanh(u)
        return a.float().cpu().numpy(), w.cpu().numpy(), sigma_pi.cpu().numpy()

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = False,
                prior: dict | list[dict] | None = None, mode: str | None = None):  # fmt: skip
        """Actions in the env's units. ``mode="fused"`` (the paper's composite policy; needs ``prior``,
        e.g. ``info["prior"]``), ``"rl-only"`` (the ensemble alone). By default: fused when a prior is
        given; without one, the ensemble alone with a ``UserWarning`` (once per model) saying so, so that
        stable-baselines3's tools (``evaluate_policy``) work unchanged but nobody mistakes the ensemble for phi.
        ``mode="fused"`` without a prior is a ``ValueError``; ``mode="rl-only"`` asks for the ensemble silently."""
        if mode is None:
            mode = "fused" if prior is not None else "rl-only"
            if prior is None and not getattr(self, "_warned_no_prior", False):
                import warnings

                self._warned_no_prior = True
                warnings.warn(
                    "SIRL.predict without a prior acts with the ensemble alone (rl-only), not the composite policy "
                    "phi: pass prior=info['prior'] for phi, or mode='rl-only' to ask for the ensemble",
                    UserWarning,
                    stacklevel=2,
                )
        if mode not in MODES:
            raise ValueError(f"mode: bad value {mode!r}; allowed: {list(MODES)}")
        if mode == "fused" and prior is None:
            raise ValueError("mode 'fused' needs the prior: pass prior=info['prior'] (from PriorInfoWrapper)")
        obs = np.asarray(observation)
        single = obs.shape == self.observation_space.shape
        batch = obs[None] if single else obs
        priors = None if mode == "rl-only" else ([prior] if isinstance(prior, dict) else list(prior))
        if priors is not None and len(priors) != len(batch):
            raise ValueError(f"prior: got {len(priors)} priors for {len(batch)} observations")
        scaled, _, _ = self.composite(batch, priors, deterministic)
        actions = self.policy.unscale_action(scaled)
        return (actions[0] if single else actions), state

    # -- collecting experience ----------------------------------------------------------
    def _priors_from(self, infos) -> list[dict | None]:
        return [info.get("prior") for info in infos]

    def _setup_learn(self, total_timesteps: int, callback=None, reset_num_timesteps: bool = True,
                     tb_log_name: str = "run", progress_bar: bool = False):  # fmt: skip
        set_training_threads()
        will_reset = reset_num_timesteps or self._last_obs is None  # as SB3 decides whether to reset the env
        out = super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)
        if self._last_prior is None or will_reset:  # the env was reset: its priors are in reset_infos
            self._last_prior = self._priors_from(getattr(self.env, "reset_infos", [{}] * self.n_envs))
        if self.use_prior and all(p is None for p in self._last_prior):
            raise ValueError(
                "SIRL with use_prior=True needs info['prior'] from the env: wrap it in "
                "sirl.wrappers.PriorInfoWrapper, or pass use_prior=False to train the ensemble alone"
            )
        return out

    def _sample_action(self, learning_starts: int, action_noise=None, n_envs: int = 1):
        """Always the composite policy phi: no uniform warm-up (SIRL's first actions already follow the prior)."""
        priors = self._last_prior if self.use_prior else None
        scaled, w, sigma_pi = self.composite(self._last_obs, priors)
        self._episode_stats["w"].append(float(np.mean(w)))
        self._episode_stats["sigma_pi"].append(float(np.mean(sigma_pi)))
        return self.policy.unscale_action(scaled), scaled

    def _store_transition(self, replay_buffer, buffer_action, new_obs, reward, dones, infos) -> None:
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)
        reset_infos = getattr(self.env, "reset_infos", [{}] * len(infos))
        self._last_prior = [
            reset_infos[i].get("prior") if done else info.get("prior")
            for i, (done, info) in enumerate(zip(dones, infos, strict=True))
        ]

    def peek_episode_stats(self) -> dict[str, float]:
        """Mean fusion weight w and sigma_pi over the steps since the last :meth:`pop_episode_stats`."""
        return {k: float(np.mean(v)) if v else float("nan") for k, v in self._episode_stats.items()}

    def pop_episode_stats(self) -> dict[str, float]:
        """Mean fusion weight w and sigma_pi over the steps since the last call (for per-episode logs)."""
        out = self.peek_episode_stats()
        self._episode_stats = {"w": [], "sigma_pi": []}
        return out

    # -- learning -----------------------------------------------------------------------
    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        self.policy.set_training_mode(True)
        self._update_learning_rate([self.actor.optimizer, self.critic.optimizer, self.ent_coef_optimizer])
        n = self.n_agents
        logs: dict[str, list[float]] = {"actor_loss": [], "critic_loss": [], "ent_coef": [], "ent_coef_loss": []}
        if self.bc_weight > 0:
            logs["bc_loss"] = []
        for _ in range(gradient_steps):
            data = self.replay_buffer.sample(batch_size * n, env=self._vec_normalize_env)
            obs = data.observations.float().view(n, batch_size, -1)
            nxt = data.next_observations.float().view(n, batch_size, -1)
            act = data.actions.float().view(n, batch_size, -1)
            rew = data.rewards.float().view(n, batch_size, 1)
            done = data.dones.float().view(n, batch_size, 1)
            # entropy coefficients, one per learner
            with self._autocast():
                a_pi, logp = squashed_sample(*self.actor(obs))  # (n, B, A), (n, B)
            alpha = self.log_ent_coef.detach().exp()[:, None]  # (n, 1), as SAC: the value before its update
            ent_coef_loss = -(self.log_ent_coef[:, None] * (logp + self.target_entropy).detach()).mean(1).sum()
            self.ent_coef_optimizer.zero_grad()
            ent_coef_loss.backward()
            self.ent_coef_optimizer.step()
            # critics: each learner's own SAC target
            with torch.no_grad(), self._autocast():
                a2, logp2 = squashed_sample(*self.actor(nxt))
                q_next = self.critic_target(nxt, a2).min(dim=1).values.squeeze(-1)  # (n, B)
                target = rew.squeeze(-1) + (1 - done.squeeze(-1)) * self.gamma * (q_next - alpha * logp2)
            with self._autocast():
                q = self.critic(obs, act).squeeze(-1)  # (n, n_critics, B)
            critic_loss = 0.5 * F.mse_loss(q, target[:, None, :].expand_as(q), reduction="none").mean(-1).sum()
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.critic.optimizer.step()
            # actors
            self.critic.requires_grad_(False)  # the actor loss needs no critic gradients
            with self._autocast():
                q_pi = self.critic(obs, a_pi).min(dim=1).values.squeeze(-1)
            actor_loss = (alpha * logp - q_pi).mean(1).sum()
            if self.bc_weight > 0:  # TD3+BC: the cloning term scaled by each learner's mean |Q|
                bc = (a_pi - act).pow(2).sum(-1).mean(1)  # (n,)
                actor_loss = actor_loss + (self.bc_weight * q_pi.abs().mean(1).detach() * bc).sum()
                logs["bc_loss"].append(bc.mean().item())
            self.actor.optimizer.zero_grad()
            actor_loss.backward()
            self.actor.optimizer.step()
            self.critic.requires_grad_(True)
            polyak(self._critic_params, self._target_params, self.tau)
            logs["actor_loss"].append(actor_loss.item() / n)
            logs["critic_loss"].append(critic_loss.item() / n)
            logs["ent_coef"].append(alpha.mean().item())
            logs["ent_coef_loss"].append(ent_coef_loss.item() / n)
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        for k, v in logs.items():
            self.logger.record(f"train/{k}", float(np.mean(v)))

    def _autocast(self):
        return autocast(getattr(self, "precision", "fp32"), self.device.type)

    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            "actor",
            "critic",
            "critic_target",
            "_last_prior",
            "_warned_no_prior",
            "_critic_params",
            "_target_params",
            "_hazard_mask",  # derived from hazard_keys, again on load
        ]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "actor.optimizer", "critic.optimizer", "ent_coef_optimizer"], ["log_ent_coef"]


def hazard_dims(hazard_keys: tuple[str, ...] | list[str] | dict, act_dim: int) -> dict[str, np.ndarray]:
    """Each of the prior's hazard flags and the action dimensions it holds tight, as a boolean mask of ``act_dim``.

    A list or tuple of flags holds every dimension under each; a mapping gives each flag its own dimensions
    (indices into the action, each in ``range(act_dim)``, at least one, none twice)."""
    if not isinstance(hazard_keys, dict):
        return {k: np.ones(act_dim, dtype=bool) for k in hazard_keys}
    masks = {}
    for key, dims in hazard_keys.items():
        ints = isinstance(dims, list | tuple) and all(isinstance(d, int) and not isinstance(d, bool) for d in dims)
        if not (ints and dims and len(set(dims)) == len(dims) and all(0 <= d < act_dim for d in dims)):
            raise ValueError(f"hazard_keys[{key!r}]: bad value {dims!r}; allowed: a non-empty list of distinct "
                             f"action dimensions in 0..{act_dim - 1}")  # fmt: skip
        masks[key] = np.isin(np.arange(act_dim), dims)
    return masks


def _check_fusion_space(fusion_space: str) -> None:
    if fusion_space == "raw-prior":
        raise ValueError(RAW_PRIOR_DROPPED)
    if fusion_space not in FUSION_SPACES:
        raise ValueError(f"fusion_space: bad value {fusion_space!r}; allowed: {list(FUSION_SPACES)}")
