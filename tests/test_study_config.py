"""A study's YAML: variants that extend others, groups with their own seeds, and anchors (sirl.experiments.grids)."""

import shutil
from pathlib import Path

import pytest

from sirl.errors import InputError
from sirl.experiments.config import load_study
from sirl.experiments.grids import study_specs
from sirl.registry import CONFIGS

STUDY = """
description: "a study"
notebook: none
_group: &g {methods: [sirl], routes: first, budget: steps, eval_routes: train}
runs:
  - <<: *g
    variants:
      "base": {bc_weight: 0.4, env_config: {lane_reward: 0.1}}
      "base + hold": {extends: "base", env_config: {stop_line_hold: true}}
  - <<: *g
    seeds: [1]
    variants:
      "base + hold + sigma": {extends: "base + hold", sigma_psi: 0.1, bc_weight: 0.2}
"""


def _specs(tmp_path: Path, text: str, profile: str = "quick"):
    configs = tmp_path / "configs"
    (configs / "studies").mkdir(parents=True)
    shutil.copy(CONFIGS / "profiles.yaml", configs / "profiles.yaml")
    (configs / "studies" / "s.yaml").write_text(text)
    return study_specs(load_study("s", profile, configs), configs)


def test_a_variant_extends_another_and_a_group_names_its_seeds(tmp_path):
    specs = _specs(tmp_path, STUDY)
    by = {}
    for s in specs:
        by.setdefault(dict(s.tags)["variant"], []).append(s)
    assert [s.seed for s in by["base"]] == [0, 1, 2] and [s.seed for s in by["base + hold + sigma"]] == [1]
    child = by["base + hold + sigma"][0]
    assert dict(child.env_config) == {"lane_reward": 0.1, "stop_line_hold": True}, "env configs merge key by key"
    assert dict(child.hyper)["bc_weight"] == 0.2 and child.sigma_psi == 0.1, "the child's own values win"
    spelled = _specs(tmp_path / "b", STUDY.replace('{extends: "base", env_config: {stop_line_hold: true}}',
                                                   "{bc_weight: 0.4, env_config: {lane_reward: 0.1, "
                                                   "stop_line_hold: true}}"))  # fmt: skip
    assert [s.name() for s in spelled] == [s.name() for s in specs], "extends is the same run as spelling it out"


@pytest.mark.parametrize(
    ("change", "names"),
    [
        (('extends: "base",', 'extends: "nope",'), "nope"),
        (('"base": {bc_weight', '"base": {extends: "base + hold", bc_weight'), "extends"),
        (("seeds: [1]", "seeds: one"), "seeds"),
    ],
)
def test_a_bad_extends_or_seeds_is_named(tmp_path, change, names):
    with pytest.raises(InputError, match=names):
        _specs(tmp_path, STUDY.replace(*change))
