"""Ensembles as one batched network: ``n`` members evaluated with one batched matmul per layer.

Member ``i`` of a :class:`BatchedMLP` is an ordinary MLP with its own weights; feeding
``x`` of shape ``(n, B, d)`` evaluates every member on its own batch in one call (each SAC
learner of SIRL trains on its own minibatch), and ``(B, d)`` is broadcast to all members.
"""

from __future__ import annotations

import itertools
import math

import torch
from torch import nn

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0  # as stable-baselines3's SAC actor
EPS = 1e-6
LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))  # as torch.distributions.Normal computes it


class BatchedLinear(nn.Module):
    """``n`` independent linear layers; initialised as ``nn.Linear`` (Kaiming uniform) member by member."""

    def __init__(self, n: int, d_in: int, d_out: int) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.empty(n, d_in, d_out))
        self.bias = nn.Parameter(torch.empty(n, 1, d_out))
        bound = 1.0 / math.sqrt(d_in)
        for i in range(n):
            w = torch.empty(d_out, d_in)
            nn.init.kaiming_uniform_(w, a=math.sqrt(5))
            self.weight.data[i] = w.t()
        nn.init.uniform_(self.bias, -bound, bound)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.dim() == 2:
            x = x.unsqueeze(0).expand(self.weight.shape[0], -1, -1)
        return torch.baddbmm(self.bias, x, self.weight)


class BatchedMLP(nn.Module):
    """``n`` MLPs ``d_in -> hidden... -> d_out`` with ReLU, batched."""

    def __init__(self, n: int, d_in: int, d_out: int, hidden: tuple[int, ...] = (256, 256)) -> None:
        super().__init__()
        dims = (d_in, *hidden)
        layers: list[nn.Module] = []
        for a, b in itertools.pairwise(dims):
            layers += [BatchedLinear(n, a, b), nn.ReLU(inplace=True)]  # in place: baddbmm's output is not needed
        layers.append(BatchedLinear(n, dims[-1], d_out))
        self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class EnsembleActor(nn.Module):
    """``n`` SAC actors: pre-tanh Gaussian ``N(mu, sigma)`` per member, shape ``(n, B, act_dim)``."""

    def __init__(self, n: int, obs_dim: int, act_dim: int, hidden: tuple[int, ...] = (256, 256)) -> None:
        super().__init__()
        self.n, self.act_dim = n, act_dim
        self.body = BatchedMLP(n, obs_dim, 2 * act_dim, hidden)

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        out = self.body(obs).float()  # fp32 from here (a no-op in fp32; under bf16 autocast the head's output)
        mu, log_std = out[..., : self.act_dim], out[..., self.act_dim :]
        return mu, torch.clamp(log_std, LOG_STD_MIN, LOG_STD_MAX).exp()


class EnsembleCritic(nn.Module):
    """``n`` members x ``n_critics`` Q-networks; ``forward(obs, act)`` gives ``(n, n_critics, B, 1)``."""

    def __init__(self, n: int, obs_dim: int, act_dim: int, n_critics: int = 2, hidden=(256, 256)) -> None:
        super().__init__()
        self.n, self.n_critics = n, n_critics
        self.q = BatchedMLP(n * n_critics, obs_dim + act_dim, 1, hidden)

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        x = torch.cat([obs, act], dim=-1)  # (n, B, d)
        x = x.repeat_interleave(self.n_critics, dim=0)  # member i's batch to its n_critics Q-nets
        return self.q(x).float().view(self.n, self.n_critics, x.shape[1], 1)  # fp32, as the actor's


def gaussian_log_prob(u: torch.Tensor, mu: torch.Tensor, sigma: torch.Tensor) -> torch.Tensor:
    """Elementwise log-density of ``N(mu, sigma)`` at ``u``: ``torch.distributions.Normal(mu, sigma).log_prob(u)``
    operation for operation (the same bits), without building the distribution and checking its arguments,
    which cost more than the arithmetic at these sizes."""
    return -((u - mu) ** 2) / (2 * sigma**2) - sigma.log() - LOG_SQRT_2PI


def squashed_sample(mu: torch.Tensor, sigma: torch.Tensor, deterministic: bool = False):
    """Reparameterised sample of ``tanh(u)``, ``u ~ N(mu, sigma)``, and its log-density (summed over actions)."""
    u = mu if deterministic else mu + sigma * torch.randn_like(mu)
    a = torch.tanh(u)
    log_prob = gaussian_log_prob(u, mu, sigma).sum(-1)
    log_prob = log_prob - torch.log(1.0 - a.pow(2) + EPS).sum(-1)  # change of variables through tanh
    return a, log_prob
