"""sirl.fusion against hand-derived values and properties, numpy and torch alike."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from sirl.fusion import (
    PRETANH_DERIVATIVE_FLOOR,
    action_std_to_pretanh,
    fuse,
    fusion_weight,
    mixture,
    prior_to_pretanh,
    squash_moments,
)

means = st.floats(-5, 5, allow_nan=False)
stds = st.floats(1e-3, 10, allow_nan=False)


def test_fuse_hand_values():
    # N(0, 1) x N(2, 1): mean 1, var 1/2
    mu, sigma = fuse(0.0, 1.0, 2.0, 1.0)
    assert mu == pytest.approx(1.0) and sigma == pytest.approx(np.sqrt(0.5))
    # N(1, 2^2) x N(4, 1^2): mu = (1*1 + 4*4)/(1+4) = 17/5, var = 4*1/5
    mu, sigma = fuse(1.0, 2.0, 4.0, 1.0)
    assert mu == pytest.approx(3.4) and sigma == pytest.approx(np.sqrt(0.8))
    assert fusion_weight(2.0, 1.0) == pytest.approx(0.2)


@given(means, stds, means, stds)
def test_fused_variance_below_both_and_mean_between(mu_pi, s_pi, mu_psi, s_psi):
    mu, sigma = fuse(mu_pi, s_pi, mu_psi, s_psi)
    assert sigma <= min(s_pi, s_psi) * (1 + 1e-12)
    assert min(mu_pi, mu_psi) - 1e-9 <= mu <= max(mu_pi, mu_psi) + 1e-9


@given(means, stds, means)
def test_limits_of_the_prior_std(mu_pi, s_pi, mu_psi):
    mu0, sig0 = fuse(mu_pi, s_pi, mu_psi, 1e-9)
    assert mu0 == pytest.approx(mu_psi, abs=1e-6) and sig0 < 1e-8  # sigma_psi -> 0: the prior
    mu_inf, sig_inf = fuse(mu_pi, s_pi, mu_psi, 1e9)
    assert mu_inf == pytest.approx(mu_pi, abs=1e-6) and sig_inf == pytest.approx(s_pi)  # -> inf: RL
    mu_i, sig_i = fuse(mu_pi, s_pi, mu_psi, np.inf)  # exactly inf (gap mode): exactly the RL policy
    assert mu_i == mu_pi and sig_i == pytest.approx(s_pi, rel=1e-15)
    mu_z, sig_z = fuse(mu_pi, s_pi, mu_psi, 0.0)
    assert mu_z == mu_psi and sig_z == 0.0


def test_fuse_broadcasts():
    mu, sigma = fuse(np.zeros((4, 2)), np.ones((4, 2)), np.array([1.0, -1.0]), 1.0)
    assert mu.shape == (4, 2) and sigma.shape == (4, 2)
    np.testing.assert_allclose(mu, np.tile([0.5, -0.5], (4, 1)))


@given(arrays(float, (3, 2), elements=means), arrays(float, (2,), elements=stds))
def test_mixture_of_identical_gaussians_is_that_gaussian(mu, s):
    mus = np.broadcast_to(mu[0], (5, 2))
    m, sd = mixture(mus, np.broadcast_to(s, (5, 2)))
    np.testing.assert_allclose(m, mu[0])
    np.testing.assert_allclose(sd, s, rtol=1e-9)


@given(arrays(float, (3, 2), elements=means), arrays(float, (3, 2), elements=stds))
def test_mixture_variance_at_least_mean_variance(mus, sigmas):
    m, sd = mixture(mus, sigmas)
    np.testing.assert_allclose(m, mus.mean(0))
    assert np.all(sd**2 >= np.square(sigmas).mean(0) - 1e-9)
    # the textbook form of the moment match
    np.testing.assert_allclose(sd**2, (np.square(sigmas) + np.square(mus)).mean(0) - m**2, atol=1e-9)


def test_mixture_hand_values():
    # N(-1, 1) and N(1, 1): mean 0, var 1 + 1 = 2
    m, sd = mixture(np.array([[-1.0], [1.0]]), np.array([[1.0], [1.0]]))
    assert m[0] == 0.0 and sd[0] == pytest.approx(np.sqrt(2.0))


@settings(max_examples=30)
@given(arrays(float, (3, 4, 2), elements=means), arrays(float, (3, 4, 2), elements=stds),
       arrays(float, (4, 2), elements=means), st.floats(1e-3, 1.0))  # fmt: skip
def test_numpy_and_torch_agree(mus, sigmas, mu_psi, s_psi):
    m_np, s_np = mixture(mus, sigmas)
    m_t, s_t = mixture(torch.tensor(mus), torch.tensor(sigmas))
    np.testing.assert_allclose(m_t.numpy(), m_np, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(s_t.numpy(), s_np, rtol=1e-12, atol=1e-12)
    f_np = fuse(m_np, s_np, mu_psi, s_psi)
    f_t = fuse(m_t, s_t, torch.tensor(mu_psi), torch.tensor(s_psi, dtype=torch.float64))
    for a, b in zip(f_np, f_t, strict=True):
        np.testing.assert_allclose(b.numpy(), a, rtol=1e-12, atol=1e-12)
    w_inf = fusion_weight(torch.tensor([1.0]), torch.tensor([float("inf")]))
    assert w_inf.item() == 1.0


def test_fusion_is_differentiable_in_torch():
    mu = torch.zeros(2, requires_grad=True)
    sigma = torch.ones(2, requires_grad=True)
    m, s = fuse(mu, sigma, torch.ones(2), torch.full((2,), 0.5))
    (m.sum() + s.sum()).backward()
    assert torch.all(torch.isfinite(mu.grad)) and torch.all(mu.grad > 0)


def test_prior_to_pretanh_is_finite_and_inverts_tanh():
    a = np.array([-1.0, -0.5, 0.0, 0.5, 1.0])
    u = prior_to_pretanh(a)
    assert np.all(np.isfinite(u))
    np.testing.assert_allclose(np.tanh(u[1:4]), a[1:4])
    np.testing.assert_allclose(prior_to_pretanh(torch.tensor(a)).numpy(), u)


def test_epistemic_mixture_hand_values_and_identical_members():
    # means -1 and 1 with std 1: total var 1 + 1 = 2, the spread of the means alone 1
    m, sd = mixture(np.array([[-1.0], [1.0]]), np.array([[1.0], [1.0]]), epistemic=True)
    assert m[0] == pytest.approx(0.0) and sd[0] == pytest.approx(1.0)
    m, sd = mixture(np.full((3, 2), 0.7), np.full((3, 2), 2.0), epistemic=True)  # agreeing members: no spread
    np.testing.assert_allclose(sd, 0.0, atol=1e-12)
    mus, sigmas = np.array([[0.1, -2.0], [0.5, 1.0], [0.3, 0.0]]), np.array([[0.2, 1.0], [0.1, 0.5], [0.3, 2.0]])
    _, s_epi = mixture(torch.tensor(mus), torch.tensor(sigmas), epistemic=True)
    _, s_np = mixture(mus, sigmas, epistemic=True)
    np.testing.assert_allclose(s_epi.numpy(), s_np)
    np.testing.assert_allclose(s_np, mus.std(axis=0))  # population std of the means


@given(arrays(float, (4, 3), elements=means), arrays(float, (4, 3), elements=stds))
def test_total_spread_at_least_epistemic(mus, sigmas):
    _, total = mixture(mus, sigmas)
    _, epi = mixture(mus, sigmas, epistemic=True)
    assert np.all(total >= epi)


def test_squash_moments_hand_values():
    m, s = squash_moments(0.0, 0.3)  # tanh'(0) = 1: unchanged
    assert m == pytest.approx(0.0) and s == pytest.approx(0.3)
    t = np.tanh(2.0)  # tanh'(2) = 1 - tanh(2)^2 = 0.0706508...
    m, s = squash_moments(2.0, 0.5)
    assert m == pytest.approx(t) and s == pytest.approx(0.5 * (1 - t**2))
    assert s == pytest.approx(0.0353254, rel=1e-5)
    m_t, s_t = squash_moments(torch.tensor([2.0, -1.0]), torch.tensor([0.5, 0.1]))
    m_n, s_n = squash_moments(np.array([2.0, -1.0]), np.array([0.5, 0.1]))
    np.testing.assert_allclose(m_t.numpy(), m_n, rtol=1e-6)
    np.testing.assert_allclose(s_t.numpy(), s_n, rtol=1e-6)


@given(means, st.floats(1e-4, 1e-2))
def test_squash_moments_match_sampled_tanh_for_narrow_gaussians(mu, sigma):
    """Delta method vs Monte Carlo: for small sigma the sampled mean and std of tanh(X) agree."""
    x = mu + sigma * np.random.default_rng(0).standard_normal(20_000)
    m, s = squash_moments(mu, sigma)
    y = np.tanh(x)
    assert m == pytest.approx(y.mean(), abs=1e-4)
    assert s == pytest.approx(y.std(), rel=0.05, abs=1e-9)
    assert 0 <= s <= sigma  # tanh is 1-Lipschitz: it never widens the Gaussian


def test_action_std_to_pretanh_hand_values():
    """sigma_pre = sigma_action / max(1 - tanh(u)^2, floor), u = atanh of the clipped action (tanh' at u)."""
    assert action_std_to_pretanh(0.0, 0.1) == pytest.approx(0.1)  # tanh'(0) = 1: unchanged
    assert action_std_to_pretanh(0.5, 0.1) == pytest.approx(0.1 / 0.75)  # 1 - 0.5^2
    # a brake (or full-throttle) prior sits at the clip |a| = 1 - 1e-3: tanh' = 1 - 0.999^2 = 1.999e-3, finite
    assert action_std_to_pretanh(-1.0, 0.01) == pytest.approx(0.01 / 1.999e-3) == pytest.approx(5.0025, rel=1e-4)
    assert action_std_to_pretanh(1.0, 0.1) == pytest.approx(50.025, rel=1e-4)
    assert PRETANH_DERIVATIVE_FLOOR == pytest.approx(1.999e-3)
    assert action_std_to_pretanh(0.9, 0.1, floor=0.5) == pytest.approx(0.2)  # 1 - 0.81 = 0.19 < floor 0.5
    assert action_std_to_pretanh(0.9, 0.1, floor=0.1) == pytest.approx(0.1 / 0.19)  # the floor does not bind
    assert np.isinf(action_std_to_pretanh(0.3, np.inf))  # no prior (gap mode) stays no prior
    a, s = np.array([-1.0, -0.5, 0.0, 0.7, 1.0]), np.array([0.01, 0.1, 0.05, 0.2, np.inf])
    np.testing.assert_allclose(
        action_std_to_pretanh(torch.tensor(a), torch.tensor(s)).numpy(), action_std_to_pretanh(a, s)
    )


@given(st.floats(-1.0, 1.0), st.floats(1e-4, 1.0))
def test_action_std_to_pretanh_inverts_the_delta_method(a, s):
    """Carried into pre-tanh space and back by :func:`squash_moments`: the action-space mean and std come back."""
    m, s_back = squash_moments(prior_to_pretanh(a), action_std_to_pretanh(a, s))
    assert m == pytest.approx(np.clip(a, -1 + 1e-3, 1 - 1e-3), abs=1e-9)
    assert s_back == pytest.approx(s, rel=1e-6)


def test_action_std_to_pretanh_rejects_a_bad_floor():
    for floor in (0.0, -1.0, 1.5, float("nan")):
        with pytest.raises(ValueError, match="floor"):
            action_std_to_pretanh(0.0, 0.1, floor=floor)
