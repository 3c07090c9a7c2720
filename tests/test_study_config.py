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
    c = child.config
    assert (c.shaping.lane_reward, c.prior.stop_line_hold, c.env.options) == (0.1, True, {}), "env configs merge"
    assert c.agent.hyper["bc_weight"] == 0.2 and child.sigma_psi == 0.1, "the child's own values win"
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


def test_the_confirmation_is_the_final_design_on_seeds_and_episodes_no_study_has_used():
    from dataclasses import replace

    from sirl import experiments as X

    final = [s for s in X.study_specs(X.load_study("safe_sirl", "quick"))
             if dict(s.tags).get("variant") == "safe sirl (final)"]  # fmt: skip
    used_seeds = {s.seed for s in final}
    used_episodes = max(s.eval_seed() + s.eval_episodes for s in final)
    for profile in ("quick", "paper"):
        confirm = X.study_specs(X.load_study("safe_sirl_confirm", profile))
        design = [s for s in confirm if s.method == "sirl"]
        assert {s.seed for s in design} == {5, 6, 7, 8, 9} and not {s.seed for s in design} & used_seeds
        assert {s.steps for s in design} == {30_000} and {s.eval_episodes for s in confirm} == {20}
        assert min(s.eval_seed() for s in confirm) > used_episodes, "episodes no earlier study has driven"
        for route in ("route00", "route01", "route02", "route03"):
            mine = next(s for s in design if s.route == route)
            theirs = next(s for s in final if s.route == route)
            assert mine.train_spec() == replace(theirs.train_spec(), seed=mine.seed), f"the final design, on {route}"
        labels = {dict(s.tags)["variant"] for s in confirm if s.method == "sparse-expert"}
        assert labels == {"sparse-expert", "own prior"}
        for s in design:  # each reference drives the design's episodes: same seed, routes, episodes, seed base
            refs = [r for r in confirm if r.method == "sparse-expert" and r.route == s.route and r.seed == s.seed]
            assert len(refs) == 2 and all(r.routes == s.routes and r.eval_seed() == s.eval_seed() for r in refs)


def test_train_in_a_list_of_evaluation_routes_is_the_training_route_and_a_bad_route_is_named(tmp_path):
    text = STUDY.replace("eval_routes: train}", "eval_routes: [train, test]}")
    specs = _specs(tmp_path, text)
    assert {s.routes for s in specs} == {("route00", "test")}
    with pytest.raises(InputError, match=r"eval_routes: bad value \['trian'\]"):
        _specs(tmp_path / "b", STUDY.replace("eval_routes: train}", "eval_routes: [trian, test]}"))


def test_the_default_profile_is_one_name_that_make_and_the_notebooks_repeat():
    """``DEFAULT_PROFILE`` is the default of ``study()`` and of ``python -m sirl.experiments``; make's ``PROFILE`` and
    each notebook's ``profile`` parameter must be literals (papermill and make read no Python), so they are checked
    here: the confirmation alone, registered in the paper profile, defaults to it."""
    import inspect
    import re

    from sirl.experiments import study
    from sirl.experiments.config import DEFAULT_PROFILE

    root = Path(__file__).parents[1]
    assert inspect.signature(study).parameters["profile_name"].default == DEFAULT_PROFILE
    assert re.search(r"^PROFILE \?= (\w+)$", (root / "Makefile").read_text(), re.M).group(1) == DEFAULT_PROFILE
    for nb in sorted((root / "notebooks").glob("*.py")):
        found = re.search(r'^profile = "(\w+)"', nb.read_text(), re.M).group(1)
        assert found == ("paper" if nb.stem == "safe_sirl_confirm" else DEFAULT_PROFILE), nb.name
