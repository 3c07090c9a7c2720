"""KL-regularised SAC: the analytic KL, the prior replay buffer, training, the pull toward the prior, save/load."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import SAC

from sirl.agents.kl import KLSAC, PriorReplayBuffer, gaussian_kl
from sirl.wrappers import PriorInfoWrapper

PRIOR_MEAN = np.array([1.6], dtype=np.float32)  # Pendulum torque in [-2, 2]: normalised 0.8
NET = {"net_arch": [16, 16]}
HYPER = {
    "seed": 0,
    "learning_rate": 1e-3,
    "learning_starts": 50,
    "batch_size": 32,
    "policy_kwargs": NET,
    "device": "cpu",
}


def constant_prior(std=1.0):
    return lambda: {"mean": PRIOR_MEAN.copy(), "std": np.array([std], dtype=np.float32), "fresh": True}


class RecordingPrior:
    """A prior whose mean changes every call (and is absent every 4th call); records what it returned."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, float, bool]] = []  # (kind, mean, present)
        self._kind = "reset"

    def reset(self, seed=None) -> None:
        self._kind = "reset"

    def __call__(self) -> dict:
        c = len(self.calls)
        mean, present = -2.0 + (c % 9) * 0.5, c % 4 != 3
        # PriorInfoWrapper calls reset() after env.reset and before this call; the next calls are steps
        self.calls.append((self._kind, mean, present))
        self._kind = "step"
        std = 0.3 if present else np.inf
        return {"mean": np.array([mean], dtype=np.float32), "std": np.array([std]), "fresh": present}


def pendulum(prior=None, max_episode_steps=None):
    env = gym.make("Pendulum-v1", max_episode_steps=max_episode_steps)
    return PriorInfoWrapper(env, prior if prior is not None else constant_prior())


def small_kl(env, **kw):
    return KLSAC("MlpPolicy", env, **{**HYPER, **kw})


def test_gaussian_kl_hand_values():
    assert gaussian_kl([0.0], [1.0], [0.0], [1.0]) == pytest.approx(0.0)
    assert gaussian_kl([1.0], [1.0], [0.0], [1.0]) == pytest.approx(0.5)
    assert gaussian_kl([0.0], [1.0], [0.0], [2.0]) == pytest.approx(math.log(2) + 1 / 8 - 1 / 2)
    # summed over the last axis, batched over the others; torch gives the same
    two = gaussian_kl([[1.0, 0.0]], [[1.0, 1.0]], [[0.0, 0.0]], [[1.0, 2.0]])
    assert two.shape == (1,) and two[0] == pytest.approx(0.5 + math.log(2) + 1 / 8 - 1 / 2)
    t = gaussian_kl(torch.tensor([[1.0, 0.0]]), torch.tensor([[1.0, 1.0]]), torch.zeros(1, 2), torch.tensor([1.0, 2.0]))
    assert t.item() == pytest.approx(float(two[0]), rel=1e-6)


def test_gaussian_kl_is_non_negative_and_zero_only_at_equality():
    rng = np.random.default_rng(0)
    mu1, mu2 = rng.normal(0, 3, (2, 2000, 3))
    s1, s2 = np.exp(rng.normal(0, 1.5, (2, 2000, 3)))
    kl = gaussian_kl(mu1, s1, mu2, s2)
    assert kl.shape == (2000,) and np.all(kl >= 0)
    np.testing.assert_allclose(gaussian_kl(mu1, s1, mu1, s1), 0.0, atol=1e-12)
    assert np.all(gaussian_kl(mu1, s1, mu1 + 0.1, s1) > 0)


def test_buffer_stores_prior_at_t_and_t_plus_1():
    prior = RecordingPrior()
    model = small_kl(pendulum(prior, max_episode_steps=5), learning_starts=100)  # collection only
    model.learn(13)
    model.learn(10, reset_num_timesteps=False)  # goes on mid-episode: the prior at t carries over
    buf: PriorReplayBuffer = model.replay_buffer
    calls = prior.calls
    steps = [k for k, c in enumerate(calls) if c[0] == "step"]
    assert len(steps) == 23 and buf.pos == 23
    for t, k in enumerate(steps):
        _, mean_t, present_t = calls[k - 1]  # the prior current when action t was chosen (a reset's or a step's)
        _, mean_next, present_next = calls[k]  # the prior returned with the step's observation
        assert buf.prior_present[t, 0] == present_t and buf.next_prior_present[t, 0] == present_next
        if present_t:
            assert buf.prior_means[t, 0, 0] == pytest.approx(mean_t / 2.0)  # normalised units
        if present_next:
            assert buf.next_prior_means[t, 0, 0] == pytest.approx(mean_next / 2.0)
    assert [calls[k - 1][0] for k in steps[:6]] == ["reset", "step", "step", "step", "step", "reset"]
    # SB3's time-out handling is kept: the 5-step episodes end truncated, not terminated
    np.testing.assert_array_equal(np.flatnonzero(buf.timeouts[:23, 0]), [4, 9, 14, 19])
    batch = buf.sample(8)
    assert batch.prior_means.shape == (8, 1) and batch.prior_present.shape == (8, 1)
    assert batch.next_prior_means.shape == (8, 1) and batch.next_prior_present.shape == (8, 1)
    with pytest.raises(RuntimeError, match="set_pending_priors"):
        buf.add(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 1)), np.zeros(1), np.zeros(1), [{}])


def test_divergence_is_the_kl_where_the_prior_is_present_and_uniform_kl_in_gaps():
    model = small_kl(pendulum(), sigma_psi=0.2)
    obs = torch.as_tensor(np.random.default_rng(1).normal(size=(6, 3)), dtype=torch.float32)
    means = torch.full((6, 1), 0.8)
    present = torch.tensor([[1.0], [1.0], [1.0], [0.0], [0.0], [0.0]])
    torch.manual_seed(0)
    actions, d = model.divergence(obs, means, present)
    mu, log_std, _ = model.actor.get_action_dist_params(obs)
    expected = gaussian_kl(mu, log_std.exp(), torch.full_like(mu, math.atanh(0.8)), torch.full_like(mu, 0.2))
    torch.testing.assert_close(d[:3, 0], expected[:3])
    torch.manual_seed(0)
    _, d_other = model.divergence(obs, -means, present)  # the gap rows do not depend on the stored mean
    torch.testing.assert_close(d_other[3:], d[3:])
    torch.manual_seed(0)  # the same noise: the same sample as divergence drew
    a_sac, logp = model.actor.action_log_prob(obs)
    torch.testing.assert_close(a_sac, actions)
    torch.testing.assert_close(d[3:, 0], logp[3:] + math.log(2.0))
    assert actions.shape == (6, 1) and d.shape == (6, 1)


def test_kl_gradient_moves_the_policy_toward_the_prior():
    model = small_kl(pendulum(), sigma_psi=0.1)
    obs = torch.as_tensor(np.random.default_rng(2).normal(size=(64, 3)), dtype=torch.float32)
    means, present = torch.full((64, 1), 0.8), torch.ones(64, 1)
    target = math.atanh(0.8)
    opt = torch.optim.SGD(model.actor.parameters(), lr=1e-4)
    with torch.no_grad():
        mu0, log_std0, _ = model.actor.get_action_dist_params(obs)
    for _ in range(20):
        _, kl = model.divergence(obs, means, present)
        opt.zero_grad()
        kl.mean().backward()
        opt.step()
    with torch.no_grad():
        mu1, log_std1, _ = model.actor.get_action_dist_params(obs)
    assert (mu1 - target).abs().mean() < (mu0 - target).abs().mean()
    assert (log_std1 - math.log(0.1)).abs().mean() < (log_std0 - math.log(0.1)).abs().mean()


def test_training_runs_alpha_stays_positive_and_pulls_toward_the_prior():
    obs = np.random.default_rng(3).uniform(-1, 1, size=(32, 3)).astype(np.float32)
    kl_model = small_kl(pendulum())
    kl_model.learn(300)
    alpha = kl_model.log_ent_coef.detach().exp().item()
    assert 0 < alpha < np.inf and kl_model.logger.name_to_value["train/ent_coef"] > 0
    assert np.isfinite(kl_model.logger.name_to_value["train/kl"])
    sac = SAC("MlpPolicy", pendulum(), **HYPER)
    sac.learn(300)
    a_kl = kl_model.predict(obs, deterministic=True)[0][:, 0]
    a_sac = sac.predict(obs, deterministic=True)[0][:, 0]
    err_kl, err_sac = np.abs(a_kl - PRIOR_MEAN[0]).mean(), np.abs(a_sac - PRIOR_MEAN[0]).mean()
    assert err_kl < 0.5 * err_sac and err_kl < 0.4, (err_kl, err_sac)  # seeds 0-2: 0.07-0.29 vs > 1.7


def test_gap_mode_trains_without_a_prior():
    model = small_kl(pendulum(constant_prior(std=np.inf)), learning_starts=30)
    model.learn(60)
    assert model.replay_buffer.prior_present[:60].sum() == 0
    assert np.isfinite(model.logger.name_to_value["train/actor_loss"])


def test_save_load_gives_the_same_actions(tmp_path):
    model = small_kl(pendulum(), sigma_psi=0.2, target_kl=2.0)
    model.learn(80)
    obs = np.random.default_rng(0).normal(size=(6, 3)).astype(np.float32)
    before = model.predict(obs, deterministic=True)[0]
    model.save(tmp_path / "m.zip")
    loaded = KLSAC.load(tmp_path / "m.zip", env=pendulum(), device="cpu")
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], before)
    assert loaded.sigma_psi == 0.2 and loaded.target_kl == 2.0
    torch.testing.assert_close(loaded.log_ent_coef, model.log_ent_coef)
    loaded.learn(20)  # and it trains on


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"target_kl": 0.0}, "target_kl"),
        ({"target_kl": -1.0}, "target_kl"),
        ({"target_kl": float("nan")}, "target_kl"),
        ({"sigma_psi": 0.0}, "sigma_psi"),
        ({"sigma_psi": float("inf")}, "sigma_psi"),
        ({"ent_coef": -0.1}, "ent_coef"),
        ({"sigma_psi_space": "variance"}, "sigma_psi_space"),
    ],
)
def test_rejects_bad_parameters(kwargs, name):
    bad = next(iter(kwargs.values()))
    with pytest.raises(ValueError, match=rf"{name}: bad value {bad!r}"):
        small_kl(pendulum(), **kwargs)


def test_needs_the_prior_in_info():
    model = small_kl(gym.make("Pendulum-v1"))
    with pytest.raises(ValueError, match="PriorInfoWrapper"):
        model.learn(10)


def _policy_at_zero(model):
    """The actor's pre-tanh Gaussian set to N(0, 1) for every observation."""
    with torch.no_grad():
        for layer in (model.actor.mu, model.actor.log_std):
            layer.weight.zero_()
            layer.bias.zero_()


def test_kl_to_a_brake_prior_under_both_readings_of_sigma_psi():
    """Issue 17: a pre-tanh policy N(0, 1) against a brake prior (normalised -1, atanh(-0.999) = -3.8002), sigma 0.1.

    pretanh reading: log(0.1) + (1 + 3.8002^2) / (2 * 0.01) - 1/2 = 769.27 nats, which swamps any reward;
    action reading: sigma_pre = 0.1 / (1 - 0.999^2) = 50.025, log(50.025) + (1 + 3.8002^2) / (2 * 50.025^2) - 1/2
    = 3.4156 nats."""
    obs = torch.zeros(2, 3)
    brake, present = torch.full((2, 1), -1.0), torch.ones(2, 1)
    kls = {}
    for space in ("pretanh", "action"):
        model = small_kl(pendulum(), sigma_psi=0.1, sigma_psi_space=space)
        _policy_at_zero(model)
        _, kls[space] = model.divergence(obs, brake, present)
    u = math.atanh(-0.999)
    assert kls["pretanh"][0, 0].item() == pytest.approx(math.log(0.1) + (1 + u**2) / 0.02 - 0.5, rel=1e-5)
    assert kls["pretanh"][0, 0].item() == pytest.approx(769.27, abs=0.01)
    s = 0.1 / (1 - 0.999**2)
    assert kls["action"][0, 0].item() == pytest.approx(math.log(s) + (1 + u**2) / (2 * s**2) - 0.5, rel=1e-4)
    assert kls["action"][0, 0].item() == pytest.approx(3.4156, abs=1e-3)
    # mid-range (normalised 0): tanh' = 1, both readings are the same KL
    zero = torch.zeros(2, 1)
    same = [small_kl(pendulum(), sigma_psi=0.1, sigma_psi_space=sp) for sp in ("pretanh", "action")]
    for m in same:
        _policy_at_zero(m)
    torch.testing.assert_close(same[0].divergence(obs, zero, present)[1], same[1].divergence(obs, zero, present)[1])


def test_sigma_psi_space_default_is_pretanh_and_survives_save_load(tmp_path):
    assert small_kl(pendulum()).sigma_psi_space == "pretanh"
    model = small_kl(pendulum(), sigma_psi_space="action")
    model.save(tmp_path / "m.zip")
    assert KLSAC.load(tmp_path / "m.zip", env=pendulum()).sigma_psi_space == "action"
