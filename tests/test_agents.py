"""SIRL and the baselines: the composite policy, first actions, save/load, determinism, training glue."""

from __future__ import annotations

import csv
import json

import gymnasium as gym
import numpy as np
import pytest
import torch

from sirl.agents import SIRL
from sirl.agents.networks import BatchedMLP
from sirl.agents.residual import ResidualSAC, residual_action
from sirl.envs import METRIC_KEYS
from sirl.wrappers import PriorInfoWrapper, ResidualActionWrapper

PRIOR_MEAN = np.array([0.8], dtype=np.float32)  # Pendulum torque in [-2, 2]: normalised 0.4


def constant_prior(std=1.0):
    return lambda: {"mean": PRIOR_MEAN.copy(), "std": np.array([std], dtype=np.float32), "fresh": True}


def pendulum(prior_std=1.0):
    return PriorInfoWrapper(gym.make("Pendulum-v1"), constant_prior(prior_std))


def small_sirl(env, **kw):
    kw = {"seed": 0, "learning_starts": 50, "batch_size": 32, "policy_kwargs": {"net_arch": (32, 32)}, **kw}
    return SIRL("MlpPolicy", env, **kw)


def test_batched_mlp_members_are_independent_networks():
    torch.manual_seed(0)
    net = BatchedMLP(3, 4, 2, (8,))
    x = torch.randn(5, 4)
    out = net(x)
    assert out.shape == (3, 5, 2)
    w0, b0 = net.net[0].weight[1], net.net[0].bias[1]
    w1, b1 = net.net[2].weight[1], net.net[2].bias[1]
    manual = torch.relu(x @ w0 + b0) @ w1 + b1  # member 1 as a plain MLP
    torch.testing.assert_close(out[1], manual)
    assert not torch.allclose(out[0], out[1]), "members are initialised differently"


def test_first_actions_follow_the_prior_not_uniform_noise():
    model = small_sirl(pendulum(), sigma_psi=0.01)
    model.learn(60)
    first = model.replay_buffer.actions[:50, 0, 0]  # normalised actions of the warm-up steps
    np.testing.assert_allclose(first, 0.4, atol=0.05)  # uniform warm-up would spread over [-1, 1]


def test_sigma_psi_limits_and_gap_mode():
    model = small_sirl(pendulum())
    obs = np.zeros(3, dtype=np.float32)
    prior = {"mean": PRIOR_MEAN, "std": np.array([1.0]), "fresh": True}
    a_prior, _ = model.predict(obs, prior=prior, deterministic=True)
    assert a_prior[0] == pytest.approx(0.8, abs=1e-3)  # sigma_psi = 0.01: phi sits on the prior
    a_rl, _ = model.predict(obs, deterministic=True, mode="rl-only")
    no_prior = {"mean": PRIOR_MEAN, "std": np.array([np.inf]), "fresh": False}  # gap mode between queries
    a_gap, _ = model.predict(obs, prior=no_prior, deterministic=True)
    np.testing.assert_allclose(a_gap, a_rl, atol=1e-6)
    weak = small_sirl(pendulum(), sigma_psi=1e6)
    a_weak, _ = weak.predict(obs, prior=prior, deterministic=True)
    np.testing.assert_allclose(a_weak, weak.predict(obs, deterministic=True, mode="rl-only")[0], atol=1e-4)


def test_predict_rejects_bad_mode_and_missing_prior():
    model = small_sirl(pendulum())
    obs = np.zeros(3, dtype=np.float32)
    with pytest.raises(ValueError, match="needs the prior"):
        model.predict(obs, mode="fused")
    with pytest.raises(ValueError, match="mode"):
        model.predict(obs, mode="blended")


class FixedActor(torch.nn.Module):
    """Every learner's pre-tanh Gaussian given: ``mus``, ``sigmas`` of shape (n_agents, A)."""

    def __init__(self, mus, sigmas) -> None:
        super().__init__()
        self.mus, self.sigmas = torch.tensor(mus, dtype=torch.float32), torch.tensor(sigmas, dtype=torch.float32)

    def forward(self, obs):
        n = obs.shape[0]
        return self.mus[:, None].expand(-1, n, -1), self.sigmas[:, None].expand(-1, n, -1)


def fused_action(mus, sigmas, **kw):
    model = small_sirl(pendulum(), **kw)
    model.policy.actor = FixedActor(mus, sigmas)
    prior = {"mean": PRIOR_MEAN, "std": np.array([1.0]), "fresh": True}  # normalised 0.4, sigma_psi 0.01
    return model.predict(np.zeros(3, dtype=np.float32), prior=prior, deterministic=True)[0][0] / 2.0  # normalised


def test_fusion_spaces_hand_values():
    """Three learners agreeing on a saturated mean (pre-tanh 2, std 0.5) against the prior's 0.4."""
    mus, sigmas = [[2.0]] * 3, [[0.5]] * 3
    # pre-tanh: w = 0.01^2 / (0.5^2 + 0.01^2) = 3.998e-4; mean = w*2 + (1-w)*atanh(0.4) = 0.42432; tanh -> 0.40052
    assert fused_action(mus, sigmas) == pytest.approx(
        np.tanh(3.998e-4 * 2 + (1 - 3.998e-4) * np.arctanh(0.4)), abs=1e-5
    )
    assert fused_action(mus, sigmas) == pytest.approx(0.40052, abs=1e-4)
    # action space: tanh(2) = 0.96403, std 0.5 (1 - 0.96403^2) = 0.035325; w = 1e-4 / (1e-4 + 0.0012479) = 0.074190
    # mean = 0.074190 * 0.96403 + 0.925810 * 0.4 = 0.44184
    assert fused_action(mus, sigmas, fusion_space="action") == pytest.approx(0.44184, abs=1e-4)
    # epistemic: agreeing learners have no spread, w = 1, phi is the RL mean
    assert fused_action(mus, sigmas, rl_uncertainty="epistemic") == pytest.approx(np.tanh(2.0), abs=1e-6)
    # epistemic in action space, means -1 and 1 (pre-tanh): spread tanh(1) = 0.76159 -> w = 1.7e-4, phi near the prior
    spread = fused_action([[-1.0], [1.0]], [[0.5]] * 2, rl_uncertainty="epistemic", fusion_space="action", n_agents=2)
    assert spread == pytest.approx(0.4 * (1 - 1e-4 / (1e-4 + np.tanh(1.0) ** 2)), abs=1e-6)


def test_action_space_samples_are_clipped_not_squashed():
    model = small_sirl(pendulum(), fusion_space="action", sigma_psi=1e6)  # phi is the RL policy
    model.policy.actor = FixedActor([[0.0]] * 3, [[3.0]] * 3)  # action std 3: most samples beyond [-1, 1]
    obs = np.zeros((2000, 3), dtype=np.float32)
    prior = [{"mean": PRIOR_MEAN, "std": np.array([1.0]), "fresh": True}] * len(obs)
    a = model.predict(obs, prior=prior)[0][:, 0] / 2.0
    assert np.all(np.abs(a) <= 1.0)
    assert np.mean(np.abs(a) == 1.0) == pytest.approx(2 * 0.3694, abs=0.05)  # P(|N(0, 9)| > 1) = 0.739


def test_behaviour_cloning_keeps_the_learners_at_the_buffers_actions():
    """The prior drives (sigma_psi 0.01, normalised 0.4): with TD3+BC's term the learners' means go to it."""
    far = []
    for bc in (0.0, 5.0):
        model = small_sirl(pendulum(), bc_weight=bc, learning_starts=20)
        model.learn(400)
        obs = np.random.default_rng(1).uniform(-1, 1, size=(64, 3)).astype(np.float32)
        far.append(np.abs(model.predict(obs, deterministic=True, mode="rl-only")[0] / 2.0 - 0.4).mean())
    assert far[1] < 0.1 < far[0], far


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [({"sigma_psi": 0.0}, "sigma_psi"), ({"n_agents": 0}, "n_agents"), ({"fusion_space": "tanh"}, "fusion_space"),
     ({"rl_uncertainty": "aleatoric"}, "rl_uncertainty"), ({"bc_weight": -1.0}, "bc_weight"),
     ({"bc_weight": float("nan")}, "bc_weight"), ({"rl_uncertainty": "epistemic", "n_agents": 1}, "epistemic"),
     ({"sigma_psi_space": "variance"}, r"sigma_psi_space: bad value 'variance'; allowed: \['pretanh', 'action'\]")],
)  # fmt: skip
def test_sirl_rejects_bad_parameters(kwargs, name):
    with pytest.raises(ValueError, match=name):
        small_sirl(pendulum(), **kwargs)


def test_save_load_gives_the_same_actions(tmp_path):
    model = small_sirl(pendulum())
    model.learn(120)
    obs = np.random.default_rng(0).normal(size=(6, 3)).astype(np.float32)
    prior = [{"mean": PRIOR_MEAN, "std": np.array([1.0]), "fresh": True}] * 6
    before = model.predict(obs, deterministic=True, prior=prior, mode="fused")[0]
    before_rl = model.predict(obs, deterministic=True, mode="rl-only")[0]
    model.save(tmp_path / "m.zip")
    loaded = SIRL.load(tmp_path / "m.zip", env=pendulum())
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True, prior=prior, mode="fused")[0], before)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True, mode="rl-only")[0], before_rl)
    assert loaded.n_agents == 3 and loaded.sigma_psi == 0.01 and loaded.fusion_space == "pretanh"
    torch.testing.assert_close(loaded.log_ent_coef, model.log_ent_coef)


def test_same_seed_same_training():
    runs = []
    for _ in range(2):
        model = small_sirl(pendulum())
        model.learn(150)
        runs.append((model.replay_buffer.actions[:150].copy(), model.actor.body.net[0].weight.detach().clone()))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    torch.testing.assert_close(runs[0][1], runs[1][1])


def test_every_learner_trains_on_its_own_batch():
    model = small_sirl(pendulum(), n_agents=2, learning_starts=20)
    w_init = model.actor.body.net[0].weight.detach().clone()
    model.learn(80)
    delta = (model.actor.body.net[0].weight.detach() - w_init).abs().sum(dim=(1, 2))
    assert torch.all(delta > 0), "both learners were updated"
    assert model.log_ent_coef.shape == (2,) and not torch.allclose(*model.log_ent_coef.detach().exp().unbind())


def _one_update(data, batch_size):
    """A 2-learner SIRL after the same 60 steps, trained one step on ``data`` whatever it asks for."""
    model = small_sirl(pendulum(), n_agents=2, learning_starts=20)
    model.learn(60)
    asked = []

    def sample(n, env=None):
        asked.append(n)
        return data

    model.replay_buffer.sample = sample
    torch.manual_seed(0)
    model.train(1, batch_size=batch_size)
    return model, asked


def test_the_learners_batches_differ_and_each_learner_sees_only_its_own():
    """One draw of n * B transitions, split in n batches: learner k's update depends on batch k alone."""
    b = 32
    model = small_sirl(pendulum(), n_agents=2, learning_starts=20)
    model.learn(60)
    data = model.replay_buffer.sample(2 * b)
    obs = data.observations.view(2, b, -1)
    assert not torch.equal(obs[0], obs[1]), "the two learners' batches differ"
    other = model.replay_buffer.sample(2 * b)  # a second draw: only learner 1's half of it is used
    fields = ("observations", "actions", "next_observations", "dones", "rewards")
    mixed = data._replace(**{f: torch.cat([getattr(data, f)[:b], getattr(other, f)[b:]]) for f in fields})
    (m_a, asked), (m_b, _) = _one_update(data, b), _one_update(mixed, b)
    assert asked == [2 * b], "one draw of n_agents * batch_size transitions per gradient step"
    for net in ("actor", "critic"):
        w_a = getattr(m_a, net).state_dict()
        w_b = getattr(m_b, net).state_dict()
        # every parameter of the batched networks has the learners on axis 0 (the critic: n_critics rows each)
        p_a, p_b = ({k: w[k].reshape(2, -1) for k in w_a} for w in (w_a, w_b))
        for k in p_a:
            torch.testing.assert_close(p_a[k][0], p_b[k][0], rtol=0, atol=0, msg=f"learner 0's {net} {k}")
        assert any(not torch.equal(p_a[k][1], p_b[k][1]) for k in p_a), f"learner 1's {net} saw its own batch"
    assert m_a.log_ent_coef[0] == m_b.log_ent_coef[0] and m_a.log_ent_coef[1] != m_b.log_ent_coef[1]


def test_residual_executes_clipped_prior_plus_residual():
    np.testing.assert_allclose(residual_action([0.8], [0.3], [-2.0], [2.0]), [1.4])  # 0.4 + 0.3 -> 0.7 -> 1.4
    np.testing.assert_allclose(residual_action([1.8], [0.5], [-2.0], [2.0]), [2.0])  # clipped
    env = ResidualActionWrapper(pendulum())
    env.reset(seed=0)
    assert env.executed(np.zeros(1))[0] == pytest.approx(0.8)
    model = ResidualSAC("MlpPolicy", pendulum(), seed=0, learning_starts=20, batch_size=16,
                        policy_kwargs={"net_arch": [16, 16]})  # fmt: skip
    model.learn(40)
    with pytest.raises(ValueError, match="prior"):
        ResidualActionWrapper(gym.make("Pendulum-v1")).reset(seed=0)


@pytest.mark.parametrize("method", ["sirl", "sac", "residual", "kl"])
def test_train_writes_episodes_csv_and_model_and_evaluate_reads_them(method, tmp_path):
    from sirl.common.spec import read_run_json, train_spec
    from sirl.evaluation import evaluate
    from sirl.training import train

    env_config = {"time_limit_s": 6.0, "pedestrians": False, "obstacles": False}
    hyper = {"learning_starts": 40, "batch_size": 16, **({"n_agents": 2} if method == "sirl" else {})}
    spec = train_spec(method, "route03", 0, 130, traffic="none", env_config=env_config, hyper=hyper)
    _, rows = train(spec, tmp_path)
    assert (tmp_path / "model.zip").exists()
    assert read_run_json(json.loads((tmp_path / "run.json").read_text())) == spec, "run.json is the configuration"
    with (tmp_path / "episodes.csv").open() as f:
        table = list(csv.DictReader(f))
    assert len(table) == len(rows) == 2  # 60 steps per episode
    assert {"episode", "timesteps", *METRIC_KEYS} <= set(table[0])
    assert [int(r["timesteps"]) for r in table] == [60, 120]
    if method == "sirl":
        assert 0.0 <= float(table[0]["w"]) <= 1.0 and float(table[0]["sigma_pi"]) > 0
    for mode in ("fused", "rl-only"):
        out = evaluate(tmp_path, "route03", 1, 5, mode)
        assert out[0]["mode"] == mode and 0 <= out[0]["route_completion"] <= 100


def test_continued_learning_keeps_the_current_prior():
    calls = []

    def prior():
        calls.append(len(calls))
        return {"mean": np.array([len(calls) / 1000.0]), "std": np.array([1.0]), "fresh": True}

    model = small_sirl(PriorInfoWrapper(gym.make("Pendulum-v1"), prior))
    model.learn(30)
    current = model._last_prior[0]["mean"].copy()
    np.testing.assert_allclose(current, [len(calls) / 1000.0])  # the prior of the latest step
    model._setup_learn(10, reset_num_timesteps=False)  # no env reset: the current prior stays
    np.testing.assert_array_equal(model._last_prior[0]["mean"], current)


def test_sirl_refuses_an_env_without_a_prior():
    model = small_sirl(gym.make("Pendulum-v1"))
    with pytest.raises(ValueError, match="PriorInfoWrapper"):
        model.learn(10)
    small_sirl(gym.make("Pendulum-v1"), use_prior=False).learn(10)  # the ensemble alone is fine


def test_every_agents_learn_trains_on_one_torch_thread_unless_told(monkeypatch):
    """The Python API runs at the command line's speed: learn() sets torch's threads as `sirl train` does."""
    from sirl.agents import KLSAC

    for make in (lambda: small_sirl(pendulum()), lambda: ResidualSAC("MlpPolicy", pendulum(), learning_starts=5),
                 lambda: KLSAC("MlpPolicy", pendulum(), learning_starts=5)):  # fmt: skip
        torch.set_num_threads(2)
        make().learn(10)
        assert torch.get_num_threads() == 1
    monkeypatch.setenv("SIRL_TORCH_THREADS", "torch")
    torch.set_num_threads(2)
    small_sirl(pendulum()).learn(10)
    assert torch.get_num_threads() == 2, "'torch' leaves torch's own setting"
    monkeypatch.setenv("SIRL_TORCH_THREADS", "zero")
    with pytest.raises(ValueError, match="SIRL_TORCH_THREADS: bad value 'zero'"):
        small_sirl(pendulum()).learn(10)
    torch.set_num_threads(1)


def test_predict_without_a_prior_warns_once_and_acts_with_the_ensemble():
    model = small_sirl(pendulum())
    obs = model.env.reset()
    with pytest.warns(UserWarning, match="ensemble alone"):
        a, _ = model.predict(obs[0], deterministic=True)
    np.testing.assert_array_equal(a, model.predict(obs[0], deterministic=True, mode="rl-only")[0])
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model.predict(obs[0], deterministic=True)  # once per model
    with pytest.raises(ValueError, match="needs the prior"):
        model.predict(obs[0], mode="fused")


class RecordExecuted(gym.Wrapper):
    """Records the action the env below it executes."""

    def __init__(self, env) -> None:
        super().__init__(env)
        self.executed: list[np.ndarray] = []

    def step(self, action):
        self.executed.append(np.asarray(action, dtype=float).copy())
        return self.env.step(action)


def test_residual_buffer_stores_the_residual_not_the_executed_action():
    inner = RecordExecuted(gym.make("Pendulum-v1"))
    model = ResidualSAC("MlpPolicy", PriorInfoWrapper(inner, constant_prior()), seed=0, learning_starts=20,
                        batch_size=16, policy_kwargs={"net_arch": [16, 16]})  # fmt: skip
    model.learn(60)  # 20 random warm-up steps, then the policy's own residuals
    stored = model.replay_buffer.actions[:60, 0]  # the residual's space is [-1, 1]: stored as chosen
    executed = np.array(inner.executed)
    assert executed.shape == (60, 1)
    # executed = clip(prior + residual) with the prior 0.8 (normalised 0.4): the buffer holds the residual
    np.testing.assert_allclose(executed, residual_action(PRIOR_MEAN, stored, [-2.0], [2.0]), atol=1e-5)
    assert not np.allclose(stored, executed / 2.0, atol=1e-2), "not the executed action, normalised"
    assert not np.allclose(stored, executed, atol=1e-2), "nor the executed action in the env's units"


# -- the unit of sigma_psi (issue 17, item 1) and raw-prior (item 3) -------------------------------------------


def test_raw_prior_is_refused_it_could_never_brake():
    """BCF's raw prior as a pre-tanh mean: a brake (normalised -1) comes out as tanh(-1) = -0.76, throttle 0.119,
    above the env's brake threshold 0.005; the option is dropped with a ValueError that says why."""
    from sirl.envs.dynamics import BRAKE_THRESHOLD

    throttle = (1.0 + np.tanh(-1.0)) / 2.0  # the claim, by hand: normalised tanh(-1) in the throttle's [0, 1]
    assert throttle == pytest.approx(0.1192, abs=1e-4) and throttle > BRAKE_THRESHOLD
    with pytest.raises(ValueError, match=r"fusion_space: 'raw-prior' .*never brake.*'pretanh'"):
        small_sirl(pendulum(), fusion_space="raw-prior")
    assert "raw-prior" not in __import__("sirl.agents.sirl", fromlist=["FUSION_SPACES"]).FUSION_SPACES


def test_a_saved_raw_prior_model_is_refused_on_load(tmp_path):
    model = small_sirl(pendulum())
    model.fusion_space = "raw-prior"  # as a model saved before the option was dropped
    model.save(tmp_path / "old.zip")
    with pytest.raises(ValueError, match="raw-prior"):
        SIRL.load(tmp_path / "old.zip", env=pendulum())


BRAKE = {"mean": np.array([-2.0]), "std": np.array([1.0]), "fresh": True}  # Pendulum's -2: normalised -1


def test_sigma_psi_space_reads_sigma_psi_in_action_units():
    """Learners at pre-tanh 0 (std 0.9) against a brake prior (atanh(-0.999) = -3.8002), sigma_psi 0.01."""
    actor = FixedActor([[0.0]] * 3, [[0.9]] * 3)
    obs = np.zeros(3, dtype=np.float32)
    out = {}
    for space in ("pretanh", "action"):
        model = small_sirl(pendulum(), sigma_psi_space=space)
        model.policy.actor = actor
        out[space] = model.predict(obs, prior=BRAKE, deterministic=True)[0][0] / 2.0
        _, w, _ = model.composite(obs[None], [BRAKE], deterministic=True)
        out[space + " w"] = float(w[0, 0])
    # pre-tanh reading (default): w = 0.01^2 / (0.81 + 0.01^2) = 1.2344e-4; tanh((1 - w) * -3.8002) = -0.99900
    assert out["pretanh w"] == pytest.approx(1.2344e-4, rel=1e-4)
    assert out["pretanh"] == pytest.approx(-0.99900, abs=1e-5)
    # action reading: sigma_pre = 0.01 / (1 - 0.999^2) = 5.0025, w = 25.025 / (25.025 + 0.81) = 0.96865,
    # tanh((1 - w) * -3.8002) = -0.11859: the prior's action-space std is 0.01 here, and a brake is a weak pull
    assert out["action w"] == pytest.approx(0.96865, abs=1e-5)
    assert out["action"] == pytest.approx(-0.11859, abs=1e-5)
    # mid-range (normalised 0.4): tanh' = 0.84, sigma_pre = 0.011905: w = 1.7494e-4 / (0.81 + 1.7494e-4)
    model = small_sirl(pendulum(), sigma_psi_space="action")
    model.policy.actor = actor
    prior = {"mean": PRIOR_MEAN, "std": np.array([1.0]), "fresh": True}
    _, w, _ = model.composite(obs[None], [prior], deterministic=True)
    assert float(w[0, 0]) == pytest.approx((0.01 / 0.84) ** 2 / (0.81 + (0.01 / 0.84) ** 2), rel=1e-6)


def test_sigma_psi_space_applies_to_the_priors_own_std_and_keeps_gaps():
    actor = FixedActor([[0.0]] * 3, [[0.9]] * 3)
    obs = np.zeros(3, dtype=np.float32)
    model = small_sirl(pendulum(), sigma_psi=None, sigma_psi_space="action")
    model.policy.actor = actor
    own = {"mean": np.array([-2.0]), "std": np.array([0.01]), "fresh": True}  # the prior's own std, action units
    _, w, _ = model.composite(obs[None], [own], deterministic=True)
    assert float(w[0, 0]) == pytest.approx(0.96865, abs=1e-5)  # as sigma_psi 0.01 above
    gap = {"mean": np.array([-2.0]), "std": np.array([np.inf]), "fresh": False}
    _, w, _ = model.composite(obs[None], [gap], deterministic=True)
    assert float(w[0, 0]) == 1.0  # no prior: the RL policy alone, under either reading


def test_sigma_psi_space_means_nothing_under_action_space_fusion():
    """With fusion_space="action" the prior's std is an action-space std already: both readings are the same."""
    mus, sigmas = [[2.0]] * 3, [[0.5]] * 3
    a = fused_action(mus, sigmas, fusion_space="action", sigma_psi_space="action")
    assert a == fused_action(mus, sigmas, fusion_space="action", sigma_psi_space="pretanh")
    assert a == pytest.approx(0.44184, abs=1e-4)  # the hand value of test_fusion_spaces_hand_values


def test_sigma_psi_space_default_is_pretanh_and_survives_save_load(tmp_path):
    model = small_sirl(pendulum())
    assert model.sigma_psi_space == "pretanh"
    model = small_sirl(pendulum(), sigma_psi_space="action")
    model.save(tmp_path / "m.zip")
    assert SIRL.load(tmp_path / "m.zip", env=pendulum()).sigma_psi_space == "action"
