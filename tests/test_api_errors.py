"""Bad values in Python (the env, the experts, the agents, ``train`` and ``load``): a ``ValueError``
(:class:`sirl.errors.InputError`) naming the key and the bad value, raised before any work, and no directory left."""

from __future__ import annotations

import math

import gymnasium as gym
import pytest

from sirl.training import load
from tests.helpers import train


def _town(**config):
    import sirl  # noqa: F401

    return gym.make("sirl/Town-v0", config=config)


def _sparse(**kw):
    from sirl.experts import SparseExpert

    return SparseExpert(_town(traffic="none"), **kw)


def _agent(name, **kw):
    from sirl.agents import SIRL
    from sirl.agents.kl import KLSAC
    from sirl.training import make_env

    return {"sirl": SIRL, "kl": KLSAC}[name]("MlpPolicy", make_env("route03", "none"), **kw)


def _train(tmp, **kw):
    return train(**{"method": "sac", "route": "route03", "steps": 10, "seed": 0, "out": tmp / "run", **kw})


def _step(action):
    env = _town(traffic="none")
    env.reset(seed=0)
    env.step(action)


BAD_API = [
    (lambda tmp: _town(fog=1), ["fog", "allowed keys"]),
    (lambda tmp: _town(traffic="jam"), ["traffic", "'jam'", "dense"]),
    (lambda tmp: _town(weather="snow"), ["weather", "'snow'"]),
    (lambda tmp: _town(route="route99"), ["route", "'route99'"]),
    (lambda tmp: _town(route=["A1"]), ["route", "['A1']"]),
    (lambda tmp: _town(pedestrians=-1), ["pedestrians", "-1"]),
    (lambda tmp: _town(red_light_runners="some"), ["red_light_runners", "'some'"]),
    (lambda tmp: _town(terminate_on_collision=1), ["terminate_on_collision", "1"]),
    (lambda tmp: _town(time_limit_s=0), ["time_limit_s", "0"]),
    (lambda tmp: _town(time_limit_s=math.nan), ["time_limit_s", "nan"]),
    (lambda tmp: _step([math.nan, 0.5]), ["action", "finite", "nan"]),
    (lambda tmp: _step([0.0, math.inf]), ["action", "finite", "inf"]),
    (lambda tmp: _step([0.0, 0.5, 1.0]), ["action", "shape"]),
    (lambda tmp: _sparse(interval_m=0), ["interval_m", "0"]),
    (lambda tmp: _sparse(interval_m=-5.0), ["interval_m", "-5.0"]),
    (lambda tmp: _sparse(interval_m=math.nan), ["interval_m", "nan"]),
    (lambda tmp: _sparse(interval_m=True), ["interval_m", "True"]),
    (lambda tmp: _sparse(n_samples=0), ["n_samples", "0"]),
    (lambda tmp: _sparse(n_samples=2.5), ["n_samples", "2.5"]),
    (lambda tmp: _sparse(n_samples=True), ["n_samples", "True"]),
    (lambda tmp: _sparse(mode="sometimes"), ["mode", "'sometimes'", "hold"]),
    (lambda tmp: _sparse(sigma=0.0), ["sigma", "0.0"]),
    (lambda tmp: _agent("sirl", sigma_psi=0.0), ["sigma_psi", "0.0"]),
    (lambda tmp: _agent("sirl", sigma_psi=-1.0), ["sigma_psi", "-1.0"]),
    (lambda tmp: _agent("sirl", sigma_psi=math.nan), ["sigma_psi", "nan"]),
    (lambda tmp: _agent("sirl", sigma_psi="0.1"), ["sigma_psi", "'0.1'"]),
    (lambda tmp: _agent("sirl", n_agents=0), ["n_agents", "0"]),
    (lambda tmp: _agent("sirl", n_agents=2.5), ["n_agents", "2.5"]),
    (lambda tmp: _agent("sirl", n_agents=True), ["n_agents", "True"]),
    (lambda tmp: _agent("kl", sigma_psi=0.0), ["sigma_psi", "0.0"]),
    (lambda tmp: _agent("kl", sigma_psi=math.inf), ["sigma_psi", "inf"]),
    (lambda tmp: _agent("kl", target_kl=0.0), ["target_kl", "0.0"]),
    (lambda tmp: _agent("kl", ent_coef=-1.0), ["ent_coef", "-1.0"]),
    (lambda tmp: _train(tmp, method="ppo"), ["method", "'ppo'", "sirl"]),
    (lambda tmp: _train(tmp, steps=0), ["steps", "0"]),
    (lambda tmp: _train(tmp, steps=-5), ["steps", "-5"]),
    (lambda tmp: _train(tmp, steps=2.5), ["steps", "2.5"]),
    (lambda tmp: _train(tmp, steps=True), ["steps", "True"]),
    (lambda tmp: _train(tmp, checkpoint_every=0), ["checkpoint_every", "0"]),
    (lambda tmp: _train(tmp, checkpoint_every=1.5), ["checkpoint_every", "1.5"]),
    (lambda tmp: load("/nonexistent/run"), ["/nonexistent/run"]),
]


@pytest.mark.parametrize(("call", "names"), BAD_API, ids=[" ".join(n[:2]) for _, n in BAD_API])
def test_bad_values_raise_value_error_naming_them(call, names, tmp_path):
    with pytest.raises(ValueError) as e:
        call(tmp_path)
    for name in names:
        assert name in str(e.value), f"{name!r} not in {str(e.value)!r}"


def test_a_rejected_env_config_leaves_no_directory_from_python_either(tmp_path):
    with pytest.raises(ValueError, match="fog"):
        train("sac", "route03", 10, 0, tmp_path / "a" / "b", env_config={"fog": 1}, traffic="none")
    assert list(tmp_path.iterdir()) == []
