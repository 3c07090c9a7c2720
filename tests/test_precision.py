"""Precision and device (:mod:`sirl.common.precision`, ``--precision``, ``--device``): bf16 only where the hardware
has it natively, with fp32 master weights; a bf16 model trains on in fp32 elsewhere; SIRL on CUDA where a GPU is
there."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from sirl.cli import main
from sirl.common import precision
from sirl.common.spec import train_spec
from sirl.errors import InputError
from sirl.training import make_env, make_model

SHORT = {"time_limit_s": 6.0}


@pytest.fixture
def no_native_bf16(monkeypatch):
    monkeypatch.setattr(precision, "cpu_flags", lambda: frozenset({"avx2", "fma"}))
    monkeypatch.setattr(precision, "cpu_model", lambda: "Test CPU 9000")


def test_native_bf16_is_read_from_the_cpu_flags(monkeypatch, no_native_bf16):
    assert not precision.native_bf16("cpu")
    for flag in precision.NATIVE_BF16_FLAGS:
        monkeypatch.setattr(precision, "cpu_flags", lambda flag=flag: frozenset({"avx2", flag}))
        assert precision.native_bf16("cpu")


def test_bf16_without_native_support_is_refused_naming_the_cpu(no_native_bf16):
    with pytest.raises(InputError, match=r"this CPU \(Test CPU 9000\) has no native bf16 .*use precision 'fp32'"):
        precision.check_precision("bf16", "cpu")
    assert precision.check_precision("fp32", "cpu") == "fp32"
    with pytest.raises(InputError, match=r"precision: bad value 'fp16'; allowed: \['fp32', 'bf16'\]"):
        precision.check_precision("fp16", "cpu")
    env = make_env("route00", "dense", 0, **SHORT)
    with pytest.raises(ValueError, match="no native bf16"):
        make_model(train_spec("sirl", "route00", 0, 1, env_config=SHORT, hyper={"precision": "bf16"}), env)


def test_cli_precision_and_device_errors(capsys, no_native_bf16, tmp_path):
    assert main(["train", "--steps", "10", "--out", str(tmp_path / "a"), "--precision", "bf16"]) == 2
    assert "no native bf16" in capsys.readouterr().err
    assert main(["train", "--steps", "10", "--out", str(tmp_path / "b"), "--method", "sac", "--precision", "bf16"]) == 2
    assert "--precision: only for --method sirl, got 'sac'" in capsys.readouterr().err
    assert main(["train", "--steps", "10", "--out", str(tmp_path / "c"), "--device", "tpu"]) == 2
    assert "--device: invalid value 'tpu'; allowed: cpu, cuda, cuda:N" in capsys.readouterr().err
    if not torch.cuda.is_available():
        assert main(["train", "--steps", "10", "--out", str(tmp_path / "d"), "--device", "cuda"]) == 2
        assert "'cuda' is not here (torch sees 0 CUDA device(s))" in capsys.readouterr().err
    assert not any((tmp_path / x).exists() for x in "abcd")  # refused before anything was written


def test_bf16_trains_with_fp32_master_weights_and_bf16_matmuls(monkeypatch):
    """Where the CPU has no native bf16 this runs emulated (slow, so few steps): it checks the arithmetic, not
    the speed (bench/learner_speed.py --precision bf16 measures that on a CPU that has it)."""
    monkeypatch.setattr(precision, "native_bf16", lambda device="cpu": True)
    env = make_env("route00", "dense", 0, **SHORT)
    model = make_model(
        train_spec("sirl", "route00", 0, 1, env_config=SHORT, hyper={"precision": "bf16", "learning_starts": 30}), env
    )
    assert model.precision == "bf16"
    before = [p.detach().clone() for p in model.critic.parameters()]
    model.learn(45)
    assert all(p.dtype == torch.float32 for p in model.policy.parameters())
    assert all(not torch.equal(a, b) for a, b in zip(before, model.critic.parameters(), strict=True))
    obs = torch.zeros(3, 4, model.observation_space.shape[0])
    with model._autocast():
        assert model.critic.q(torch.zeros(6, 4, obs.shape[-1] + 2)).dtype == torch.bfloat16  # the matmuls
        assert model.critic(obs, torch.zeros(3, 4, 2)).dtype == torch.float32  # the losses' inputs
        assert model.actor(obs)[0].dtype == torch.float32
    logged = model.logger.name_to_value
    assert np.isfinite(logged["train/critic_loss"]) and np.isfinite(logged["train/actor_loss"])
    env.close()


def test_a_bf16_model_loaded_where_bf16_is_not_native_trains_on_in_fp32(monkeypatch, tmp_path):
    from sirl.agents import SIRL

    monkeypatch.setattr(precision, "native_bf16", lambda device="cpu": True)
    env = make_env("route00", "dense", 0, **SHORT)
    model = make_model(train_spec("sirl", "route00", 0, 1, env_config=SHORT, hyper={"precision": "bf16"}), env)
    model.save(tmp_path / "m.zip")
    loaded = SIRL.load(tmp_path / "m.zip", env=env)  # where it is native: as it was
    assert loaded.precision == "bf16"
    monkeypatch.setattr(precision, "native_bf16", lambda device="cpu": False)
    with pytest.warns(UserWarning, match="trained with precision 'bf16'.*trains on in fp32 here"):
        loaded = SIRL.load(tmp_path / "m.zip", env=env)
    assert loaded.precision == "fp32"
    env.close()


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device here (CI has none)")
@pytest.mark.parametrize("prec", ["fp32", "bf16"])
def test_sirl_trains_and_drives_on_cuda(tmp_path, prec):
    if prec == "bf16" and not precision.native_bf16("cuda"):
        pytest.skip("this GPU has no bf16")
    from sirl.training import load

    spec = train_spec("sirl", "route00", 0, 150, env_config=SHORT, hyper={"device": "cuda", "precision": prec,
                                                                            "learning_starts": 50})  # fmt: skip
    from sirl.training import train

    model, rows = train(spec, tmp_path / "run", progress_bar=False)
    assert model.device.type == "cuda" and next(model.policy.parameters()).is_cuda
    assert rows
    loaded, _ = load(tmp_path / "run")
    env = make_env("route00", "dense", 1, **SHORT)
    obs, info = env.reset(seed=1)
    action, _ = loaded.predict(obs, prior=info["prior"], deterministic=True)
    assert env.action_space.contains(action.astype(env.action_space.dtype))
