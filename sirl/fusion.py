"""The maths of SIRL: moment matching of the ensemble and the normalised product of Gaussians.

Every function takes numpy arrays or torch tensors (not mixed) and broadcasts; all are pure.

- :func:`mixture`: a uniformly weighted mixture of the ensemble's Gaussians (ensemble on axis 0),
  moment matched to one Gaussian, per action dimension (the paper, Section III-C; BCF's ``main.py``):
  ``mu = mean_i mu_i``, ``sigma^2 = mean_i (sigma_i^2 + mu_i^2) - mu^2``.
- :func:`fuse`: the normalised product of the RL policy ``N(mu_pi, sigma_pi^2)`` and the control prior
  ``N(mu_psi, sigma_psi^2)`` (the paper's Eq. 5 and 6):
  ``mu_phi = (mu_pi sigma_psi^2 + mu_psi sigma_pi^2) / (sigma_psi^2 + sigma_pi^2)``,
  ``sigma_phi^2 = sigma_psi^2 sigma_pi^2 / (sigma_psi^2 + sigma_pi^2)``.
  An infinite ``sigma_psi`` (no prior, e.g. between the sparse expert's queries in ``gap`` mode)
  gives the RL policy; ``sigma_psi = 0`` gives the prior.
- :func:`fusion_weight`: ``w = sigma_psi^2 / (sigma_pi^2 + sigma_psi^2)``, the weight of the RL
  policy's mean in the fused mean (how much the RL policy steers).
- :func:`prior_to_pretanh`: maps the prior's action, in the agent's normalised units [-1, 1], into the
  pre-tanh space where SAC's Gaussians live (atanh of the clipped action), for fusing there.
- :func:`squash_moments`: the delta-method mean and std of ``tanh(X)``, ``X ~ N(mu, sigma^2)``:
  ``(tanh mu, sigma (1 - tanh^2 mu))``, for fusing in action space instead. A mean deep in tanh's
  saturation then reads as a confident action, where in pre-tanh space it keeps its full std.
- :func:`action_std_to_pretanh`: the inverse of that std map for the prior: an action-space std
  ``sigma_a`` at the prior's action ``a`` carried into pre-tanh space,
  ``sigma_a / max(1 - tanh(u)^2, floor)`` with ``u = prior_to_pretanh(a)`` (so ``tanh(u)`` is the
  clipped action). It lets the prior's ``sigma_psi`` mean an action-space std (its documented unit)
  when fusing in pre-tanh space (``sigma_psi_space="action"`` of SIRL and KL-SAC).
"""

from __future__ import annotations

from typing import Any

import numpy as np

PRIOR_CLIP_EPS = 1e-3  # prior_to_pretanh clips the prior's action to [-1 + eps, 1 - eps]
# The clip alone keeps phi at w ~ 0 from replaying the sparse expert's episodes: the expert's full throttle (1)
# comes out as 0.9995 and a full steer as 0.999 (a brake, 0, as 0.0005, still below the brake threshold), and
# that much moves the traffic's timing. Driving tanh(atanh(clip(prior))) on route00, seeds 0-2 (dense), gave TR
# 15.97, 15.41, 7.59 against the expert's own 12.75, 15.51, 12.96 (the prior's mean unclipped: those exactly).
# tanh' at the clip: 1 - (1 - 1e-3)^2 = 1.999e-3. The default floor of action_std_to_pretanh: it never binds on a
# clipped action (whose tanh' is at least this), so the map is the exact inverse of squash_moments' std on the
# whole clipped range, and a brake or full-throttle prior (|a| -> 1 - 1e-3) gets a finite pre-tanh std of
# sigma_a / 1.999e-3 = 500 sigma_a instead of an infinite one.
PRETANH_DERIVATIVE_FLOOR = 1.0 - (1.0 - PRIOR_CLIP_EPS) ** 2
SIGMA_PSI_SPACES = ("pretanh", "action")  # the unit of sigma_psi: a pre-tanh std (today's default), an action std

try:  # torch is a dependency of the package, but the maths does not need it
    import torch
except ImportError:  # pragma: no cover
    torch = None


def _is_torch(*xs: Any) -> bool:
    return torch is not None and any(isinstance(x, torch.Tensor) for x in xs)


def fusion_weight(sigma_pi, sigma_psi):
    """Weight ``w`` of the RL mean in the fused mean: ``sigma_psi^2 / (sigma_pi^2 + sigma_psi^2)``.

    ``sigma_psi = inf`` gives 1 (the RL policy alone), ``sigma_psi = 0`` gives 0 (the prior alone);
    when both are 0 the two means are averaged (w = 0.5).
    """
    if _is_torch(sigma_pi, sigma_psi):
        sigma_pi, sigma_psi = torch.as_tensor(sigma_pi), torch.as_tensor(sigma_psi)
        var_pi, var_psi = sigma_pi**2, sigma_psi**2
        ratio = var_pi / var_psi  # inf where sigma_psi = 0, 0 where sigma_psi = inf
        w = 1.0 / (1.0 + ratio)
        return torch.where(torch.isnan(w), torch.full_like(w, 0.5), w)
    var_pi, var_psi = np.square(sigma_pi, dtype=float), np.square(sigma_psi, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        w = 1.0 / (1.0 + var_pi / var_psi)
    return np.where(np.isnan(w), 0.5, w)


def fuse(mu_pi, sigma_pi, mu_psi, sigma_psi):
    """Normalised product of two Gaussians (Eq. 5-6): returns ``(mu_phi, sigma_phi)``."""
    w = fusion_weight(sigma_pi, sigma_psi)
    mu = w * mu_pi + (1.0 - w) * mu_psi
    # sigma_phi^2 = sigma_pi^2 * w, which also holds for sigma_psi = inf
    sigma = sigma_pi * (w**0.5) if _is_torch(w) else np.asarray(sigma_pi) * np.sqrt(w)
    return mu, sigma


def mixture(mus, sigmas, epistemic: bool = False):
    """Moment-matched uniform Gaussian mixture over axis 0: returns ``(mu, sigma)``.

    Computed as ``var = mean(sigma_i^2) + mean((mu_i - mu)^2)``, which equals
    ``mean(sigma_i^2 + mu_i^2) - mu^2`` and cannot go negative by rounding. With ``epistemic=True``
    only the spread of the means counts, ``var = mean((mu_i - mu)^2)`` (the learners' disagreement,
    without their own, aleatoric, variances).
    """
    if _is_torch(mus, sigmas):
        mu = mus.mean(dim=0)
        between = ((mus - mu) ** 2).mean(dim=0)
        return mu, (between if epistemic else (sigmas**2).mean(dim=0) + between).sqrt()
    mus, sigmas = np.asarray(mus, dtype=float), np.asarray(sigmas, dtype=float)
    mu = mus.mean(axis=0)
    between = np.square(mus - mu).mean(axis=0)
    return mu, np.sqrt(between if epistemic else np.square(sigmas).mean(axis=0) + between)


def squash_moments(mu, sigma):
    """Delta-method moments of ``tanh(X)`` for ``X ~ N(mu, sigma^2)``: ``(tanh mu, sigma (1 - tanh^2 mu))``.

    First order in ``sigma``: exact as ``sigma -> 0``; for wide Gaussians it understates the spread.
    """
    if _is_torch(mu, sigma):
        m = torch.tanh(mu)
        return m, sigma * (1.0 - m**2)
    m = np.tanh(np.asarray(mu, dtype=float))
    return m, np.asarray(sigma, dtype=float) * (1.0 - m**2)


def prior_to_pretanh(action, eps: float = PRIOR_CLIP_EPS):
    """``atanh`` of the prior's normalised action, clipped to ``[-1 + eps, 1 - eps]`` (finite)."""
    if _is_torch(action):
        return torch.atanh(action.clamp(-1.0 + eps, 1.0 - eps))
    return np.arctanh(np.clip(action, -1.0 + eps, 1.0 - eps))


def action_std_to_pretanh(action_mean, sigma_action, floor: float = PRETANH_DERIVATIVE_FLOOR):
    """An action-space std at the prior's action, carried into pre-tanh space by the derivative of tanh there.

    ``sigma_pre = sigma_action / max(1 - tanh(u)^2, floor)`` with ``u = prior_to_pretanh(action_mean)`` the
    prior's pre-tanh mean (``tanh(u)`` is the action clipped to ``|a| <= 1 - 1e-3``): first order, so that
    :func:`squash_moments` carries ``(u, sigma_pre)`` back to ``(a, sigma_action)``. ``floor`` in ``(0, 1]``
    caps ``sigma_pre`` at ``sigma_action / floor``; the default is tanh' at the clip (1.999e-3), which never
    binds on a clipped action: a brake or full-throttle prior gets ``500 sigma_action``. An infinite
    ``sigma_action`` (no prior) stays infinite.

    Beware the first order at saturation: a pre-tanh Gaussian of std ``500 sigma_action`` around
    ``atanh(0.999) = 3.8`` is wide (for ``sigma_action = 0.01``, std 5), so fused in pre-tanh space with an
    RL policy of std ~1 the brake prior's weight is small (the product follows the narrower factor). The
    one-sided interval the prior means ("throttle within 0.01 of 0") is not a symmetric pre-tanh Gaussian.
    """
    if isinstance(floor, bool) or not (isinstance(floor, int | float) and 0.0 < floor <= 1.0):
        raise ValueError(f"floor: bad value {floor!r}; allowed: a number in (0, 1]")
    if _is_torch(action_mean, sigma_action):
        m = torch.tanh(prior_to_pretanh(torch.as_tensor(action_mean)))
        return torch.as_tensor(sigma_action) / (1.0 - m**2).clamp_min(floor)
    m = np.tanh(prior_to_pretanh(np.asarray(action_mean, dtype=float)))
    return np.asarray(sigma_action, dtype=float) / np.maximum(1.0 - m**2, floor)
