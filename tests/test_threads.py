"""Torch threads (:mod:`sirl.common.threads`): the runner shares the cores out, a grid's last run gets the spare
ones, ``$SIRL_TORCH_THREADS`` wins."""

from __future__ import annotations

import json

import pytest

from sirl import runner
from sirl.common import precision, threads
from sirl.errors import InputError

SHORT = {"time_limit_s": 6.0}


def test_spare_threads_share_the_cores_out():
    assert threads.spare_threads(1, 2) == 2
    assert threads.spare_threads(2, 2) == 1
    assert threads.spare_threads(3, 2) == 1
    assert threads.spare_threads(3, 16) == 5
    for bad in (0, -1, 1.5, True):
        with pytest.raises(InputError, match="concurrent: bad value"):
            threads.spare_threads(bad, 2)


def test_threads_env_restores_the_variable(monkeypatch):
    monkeypatch.setenv(threads.ENV, "3")
    with threads.threads_env(1):
        assert threads.training_threads() == 1
    assert threads.training_threads() == 3
    with threads.threads_env(None):
        assert threads.training_threads() == 3


def test_a_grid_of_one_run_gets_every_core_unless_the_variable_says_otherwise(tmp_path, monkeypatch):
    specs = [runner.spec("sparse-expert", "route00", 0, env_config=SHORT)]
    monkeypatch.delenv(threads.ENV, raising=False)
    [result] = runner.run_grid(specs, tmp_path / "a", workers=1, progress=False)
    assert result["torch_threads"] == threads.spare_threads(1)
    assert result["cpu"] == precision.cpu_model()
    monkeypatch.setenv(threads.ENV, "1")
    [result] = runner.run_grid(specs, tmp_path / "b", workers=1, progress=False)
    assert result["torch_threads"] == 1
    assert json.loads((tmp_path / "b" / specs[0].name() / "result.json").read_text())["torch_threads"] == 1
