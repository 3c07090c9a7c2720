"""Shipping a study's trained runs (:mod:`sirl.experiments.ship`): their actor weights, ready to drive."""

from __future__ import annotations

import pytest

from sirl.errors import InputError
from sirl.evaluation import evaluation_rows
from sirl.experiments import ship as S
from sirl.runner import run_grid, spec

SHORT = {"time_limit_s": 6.0}  # 60-step episodes
SMALL = {"learning_starts": 40, "net_arch": [32, 32], "n_agents": 2}


def test_slug():
    assert S.slug("safe sirl (final)") == "safe_sirl_final" and S.slug("sirl") == "sirl"


def test_a_studys_runs_on_a_route_are_shipped_and_drive_as_the_runs(tmp_path):
    design = [spec("sirl", "route03", s, 130, env_config=SHORT, traffic="light", hyper=SMALL, eval_episodes=1,
                   tags={"variant": "safe sirl (final)"}) for s in (5, 6)]  # fmt: skip
    other = spec("sparse-expert", "route03", 5, env_config=SHORT, traffic="light", eval_episodes=1)
    with pytest.raises(InputError, match=r"2 of 2 runs have no model.zip .*allowed: runs computed here"):
        S.ship([*design, other], tmp_path / "runs", "route03", tmp_path / "models")
    run_grid(design, tmp_path / "runs", workers=1, progress=False)
    done = S.ship([*design, other], tmp_path / "runs", "route03", tmp_path / "models", "safe sirl (final)")
    assert [d.name for d in done] == ["route03_safe_sirl_final_s5", "route03_safe_sirl_final_s6"]
    assert sorted(p.name for p in done[0].iterdir()) == ["episodes.csv", "policy.pt", "run.json"]
    run = tmp_path / "runs" / design[0].name()
    assert evaluation_rows(done[0], episodes=1, seed=7) == evaluation_rows(run, episodes=1, seed=7)
    with pytest.raises(InputError, match=r"route, variant: bad value \('route03', 'nope'\)"):
        S.ship(design, tmp_path / "runs", "route03", tmp_path / "models", "nope")
