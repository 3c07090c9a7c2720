"""The learners' network maths (:mod:`sirl.agents.networks`, SIRL's polyak update): the same bits as torch's and
stable-baselines3's own, where ours only removes overhead."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from stable_baselines3.common.utils import polyak_update

from sirl.agents.networks import EnsembleCritic, gaussian_log_prob, squashed_sample
from sirl.agents.sirl import polyak


def test_gaussian_log_prob_is_torch_normal_bit_for_bit():
    g = torch.Generator().manual_seed(0)
    mu = torch.randn(3, 50, 2, generator=g, dtype=torch.float32)
    sigma = torch.rand(3, 50, 2, generator=g) * 2 + 1e-3
    u = mu + sigma * torch.randn(3, 50, 2, generator=g)
    assert torch.equal(gaussian_log_prob(u, mu, sigma), torch.distributions.Normal(mu, sigma).log_prob(u))
    # and a hand value: N(0, 1) at 0 is -log(sqrt(2 pi)); N(1, 2) at 3 is -1/2 - log 2 - log(sqrt(2 pi))
    value = gaussian_log_prob(torch.tensor([0.0, 3.0]), torch.tensor([0.0, 1.0]), torch.tensor([1.0, 2.0]))
    expected = torch.tensor([-0.5 * np.log(2 * np.pi), -0.5 - np.log(2) - 0.5 * np.log(2 * np.pi)], dtype=torch.float32)
    assert torch.allclose(value, expected)


def test_squashed_sample_log_prob_includes_tanh_change_of_variables():
    mu, sigma = torch.zeros(1, 1, 2), torch.ones(1, 1, 2)
    a, logp = squashed_sample(mu, sigma, deterministic=True)
    assert torch.equal(a, torch.zeros(1, 1, 2))
    assert logp.item() == pytest.approx(2 * (-0.5 * np.log(2 * np.pi)) - 2 * np.log(1 + 1e-6), abs=1e-6)


def test_polyak_is_stable_baselines3_polyak_update_bit_for_bit():
    a, b = EnsembleCritic(3, 7, 2), EnsembleCritic(3, 7, 2)
    c = EnsembleCritic(3, 7, 2)
    c.load_state_dict(b.state_dict())
    polyak_update(a.parameters(), b.parameters(), 0.005)
    polyak(list(a.parameters()), list(c.parameters()), 0.005)
    for x, y in zip(b.parameters(), c.parameters(), strict=True):
        assert torch.equal(x, y)
    assert not torch.equal(next(a.parameters()), next(c.parameters()))  # moved by tau, not copied
