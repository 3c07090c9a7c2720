"""Policy-only runs (``sirl.training.export_policy``) and the trained models shipped under ``models/``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sirl.cli import main
from sirl.common.spec import train_spec
from sirl.errors import InputError
from sirl.evaluation import evaluation_rows
from sirl.training import POLICY_FILE, export_policy, load, read_config, train

MODELS = Path(__file__).resolve().parent.parent / "models"
SHIPPED = ("route00_sirl_s0", "route00_sac_s0")
SHORT = {"time_limit_s": 6.0}


@pytest.mark.parametrize("method", ["sirl", "sac", "residual"])
def test_an_exported_policy_drives_as_the_full_model(tmp_path, method):
    spec = train_spec(method, "route00", 0, 120, env_config=SHORT, hyper={"learning_starts": 40, "net_arch": [32, 32]})
    train(spec, tmp_path / "full")
    export_policy(tmp_path / "full", tmp_path / "small")
    assert sorted(p.name for p in (tmp_path / "small").iterdir()) == ["episodes.csv", POLICY_FILE, "run.json"]
    assert read_config(tmp_path / "small") == spec
    full = evaluation_rows(tmp_path / "full", episodes=2, seed=1000)
    small = evaluation_rows(tmp_path / "small", episodes=2, seed=1000)
    assert small == full  # the same actions, so the same episodes
    model, _ = load(tmp_path / "small")
    assert model.policy_only
    with pytest.raises(InputError, match=r"holds the policy alone .* cannot train"):
        model.learn(10)


def test_a_policy_of_another_network_is_refused(tmp_path):
    spec = train_spec("sac", "route00", 0, 60, env_config=SHORT, hyper={"learning_starts": 30, "net_arch": [32, 32]})
    train(spec, tmp_path / "full")
    export_policy(tmp_path / "full", tmp_path / "small")
    run = json.loads((tmp_path / "small" / "run.json").read_text())
    run["agent"]["hyper"]["net_arch"] = [16, 16]
    (tmp_path / "small" / "run.json").write_text(json.dumps(run))
    with pytest.raises(InputError, match=f"{POLICY_FILE} does not fit 'sac'"):
        load(tmp_path / "small")


@pytest.mark.parametrize("name", SHIPPED)
def test_the_shipped_models_are_small_and_drive(name, capsys):
    run = MODELS / name
    assert (run / POLICY_FILE).stat().st_size < 1.5e6
    assert not (run / "model.zip").exists()
    config = read_config(run)
    assert config.env.route == "route00" and config.seed == 0 and config.agent.method == name.split("_")[1]
    assert main(["evaluate", str(run), "--episodes", "1", "--env-config", json.dumps(SHORT), "--json"]) == 0
    row = json.loads(capsys.readouterr().out.splitlines()[0])  # the episode; then its summary
    assert row["route"] == "route00" and row["time_limit_s"] == SHORT["time_limit_s"]
    assert row["route_completion"] > 0  # it drives off
