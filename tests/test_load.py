"""``sirl.load`` and the method classes' ``load``: a shipped model (a policy-only run), a full run, and what
``sirl export`` writes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.helpers import QUICK_KW, train

MODELS = Path(__file__).resolve().parents[1] / "models"


@pytest.mark.parametrize("path", ["route00_sirl_s0", "route00_sac_s0", "route00_sirl_s0/policy.pt"])
def test_sirl_load_gives_a_shipped_model_ready_to_drive(path):
    import sirl
    from sirl.training import load

    model = sirl.load(MODELS / path)
    reference, spec = load((MODELS / path) if (MODELS / path).is_dir() else (MODELS / path).parent)
    assert type(model).__name__ == {"sirl": "SIRL", "sac": "SAC"}[spec.agent.method] and model.policy_only
    obs = np.zeros(model.observation_space.shape, dtype=np.float32)
    a, b = model.policy.actor.state_dict(), reference.policy.actor.state_dict()
    assert all(np.array_equal(a[k].numpy(), b[k].numpy()) for k in a)
    mode = {"mode": "rl-only"} if spec.agent.method == "sirl" else {}  # no prior here: the ensemble alone
    assert model.predict(obs, deterministic=True, **mode)[0].shape == (2,)


def test_sirl_load_gives_a_full_run(runs):
    import sirl

    run = runs / "sac"
    model = sirl.load(run)
    assert type(model).__name__ == "SAC" and not getattr(model, "policy_only", False)
    assert sirl.load(run / "model.zip").num_timesteps == 30


def test_the_method_classes_load_what_export_writes(tmp_path):
    from sirl.agents import SIRL, ResidualSAC
    from sirl.errors import InputError

    model = SIRL.load(MODELS / "route00_sirl_s0" / "policy.pt")
    assert isinstance(model, SIRL) and model.policy_only
    assert isinstance(SIRL.load(MODELS / "route00_sirl_s0"), SIRL)
    with pytest.raises(InputError, match="'sac'"):
        ResidualSAC.load(MODELS / "route00_sac_s0")
    run = tmp_path / "sirl"
    train("sirl", "route03", 30, 1, run, n_agents=2, **QUICK_KW)
    assert SIRL.load(run / "model.zip").num_timesteps == 30, "a zip: stable-baselines3's own load"
