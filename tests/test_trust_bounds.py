"""The command line's bounds hold wherever a value enters (RELIABILITY.md, part three, C): a profile or a study
(``configs/*.yaml``) and a ``run.json``, with errors naming the file, the key, the value and the bound."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest
import yaml

from sirl.cli import main
from sirl.errors import InputError
from sirl.registry import CONFIGS

# -- C. bounds wherever a value enters -------------------------------------------------------------


@pytest.fixture
def configs(tmp_path):
    """A copy of ``configs/`` to edit."""
    shutil.copytree(CONFIGS, tmp_path / "configs")
    return tmp_path / "configs"


def _edit(path: Path, change) -> None:
    raw = yaml.safe_load(path.read_text())
    change(raw)
    path.write_text(yaml.safe_dump(raw))


PROFILE_CASES = [
    ("steps", 10**12, "quick.steps: bad value 1000000000000; allowed: at most 1000000000 (the bound of --steps)"),
    ("eval_episodes", 10**11, "quick.eval_episodes: bad value 100000000000; allowed: at most 1000000 (the bound "),
    ("seeds", [0, 2**40], "quick.seeds: bad value [0, 1099511627776]; allowed: at most 4294967295"),
    ("env_config", {"obstacles": 10**20}, "quick.env_config.obstacles: bad value 100000000000000000000; allowed: "
     "at most 100 (parked cars"),
    ("hyper", {"net_arch": [100000, 100000]}, "quick.hyper.net_arch: bad value [100000, 100000]; allowed: at most 16 "
     "layers, each of width at most 4096"),
]  # fmt: skip


@pytest.mark.parametrize(("key", "value", "message"), PROFILE_CASES, ids=[c[0] for c in PROFILE_CASES])
def test_a_profile_value_above_its_bound_is_refused_naming_file_key_value_and_bound(configs, key, value, message):
    from sirl.experiments.config import profile

    _edit(configs / "profiles.yaml", lambda raw: raw["quick"].update({key: value}))
    with pytest.raises(InputError, match=re.escape(f"profiles.yaml: {message}")):
        profile("quick", configs)


STUDY_CASES = [
    ({"budget": 10**12}, "runs[0].budget: bad value 1000000000000; allowed: at most 1000000000"),
    ({"eval_episodes": 10**11}, "runs[0].eval_episodes: bad value 100000000000; allowed: at most 1000000"),
    ({"variants": {"big": {"env_config": {"obstacles": 10**20}}}}, "runs[0].variants['big'].env_config.obstacles: "
     "bad value 100000000000000000000; allowed: at most 100"),
    ({"variants": {"wide": {"net_arch": [100000, 100000]}}}, "runs[0].variants['wide'].net_arch: bad value "
     "[100000, 100000]; allowed: at most 16 layers"),
    ({"variants": {"many": {"n_agents": 10**6}}}, "runs[0].variants['many'].n_agents: bad value 1000000; allowed: "
     "at most 64 (the bound of --n-agents)"),
]  # fmt: skip


@pytest.mark.parametrize(("group", "message"), STUDY_CASES, ids=["budget", "eval_episodes", "obstacles", "net_arch",
                                                                 "n_agents"])  # fmt: skip
def test_a_study_value_above_its_bound_is_refused_naming_file_key_value_and_bound(configs, group, message):
    from sirl.experiments.config import load_study
    from sirl.experiments.grids import study_specs

    study = {"description": "d", "notebook": "n", "runs": [{"methods": ["sirl"], "routes": "first", **group}]}
    (configs / "studies" / "huge.yaml").write_text(yaml.safe_dump(study))
    with pytest.raises(InputError, match=re.escape(f"huge.yaml: {message}")):
        study_specs(load_study("huge", "quick", configs), configs)
    overrides = {**study, "profiles": {"quick": {"steps": 10**12}}}  # a study's own override of its profile
    (configs / "studies" / "huge.yaml").write_text(yaml.safe_dump(overrides))
    with pytest.raises(InputError, match=r"huge.yaml: profiles.quick.steps: bad value 1000000000000; allowed: at"):
        load_study("huge", "quick", configs)


RUN_JSON_CASES = [
    ("agent", "hyper", {"net_arch": [100000, 100000]}, "run.json.agent.hyper.net_arch: bad value [100000, 100000]"),
    ("env", "options", {"obstacles": 10**20}, "run.json.env.options.obstacles: bad value 100000000000000000000"),
    ("agent", "steps", 10**12, "run.json.agent.steps: bad value 1000000000000; allowed: at most 1000000000"),
    ("evaluation", "episodes", 10**11, "run.json.evaluation.episodes: bad value 100000000000; allowed: at most"),
]


@pytest.mark.parametrize(
    ("section", "key", "value", "message"), RUN_JSON_CASES, ids=[c[3][9:30] for c in RUN_JSON_CASES]
)
def test_a_run_json_value_above_its_bound_is_refused_before_anything_is_built(tmp_path, capsys, section, key, value,
                                                                               message):  # fmt: skip
    """Before: ``net_arch [100000, 100000]`` had ``sirl evaluate`` allocate 40 GB."""
    from sirl.common.spec import train_spec
    from sirl.training import read_config

    d = train_spec("sirl", "route03", 0, 30, traffic="none").to_json()
    if isinstance(d[section].get(key), dict):
        d[section][key] = {**d[section][key], **value}
    else:
        d[section][key] = value
    (tmp_path / "D").mkdir()
    (tmp_path / "D" / "run.json").write_text(json.dumps(d))
    with pytest.raises(InputError, match=re.escape(message)):
        read_config(tmp_path / "D")
    assert main(["evaluate", str(tmp_path / "D"), "--episodes", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err and "run.json" in err, err
