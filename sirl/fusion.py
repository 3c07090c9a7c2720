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
"""

from __future__ import annotations

from typing import Any

import numpy as np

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


def prior_to_pretanh(action, eps: float = 1e-3):
    """``atanh`` of the prior's normalised action, clipped to ``[-1 + eps, 1 - eps]`` (finite)."""
    if _is_torch(action):
        return torch.atanh(action.clamp(-1.0 + eps, 1.0 - eps))
    return np.arctanh(np.clip(action, -1.0 + eps, 1.0 - eps))
