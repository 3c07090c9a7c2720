"""The run configuration (:mod:`sirl.config`): one typed object per run, its dump, its defaults and its key."""

import inspect
import json
from dataclasses import fields, replace

import pytest

from sirl.config import EVAL_SEED, SCHEMA, PriorConfig, RunConfig, ShapingConfig, split_options
from sirl.errors import InputError
from sirl.runner import RunSpec, from_result, spec


def _sirl(**env_config) -> RunSpec:
    return spec("sirl", "route00", 0, 30_000, eval_routes=("route00", "test"), eval_episodes=20,
                env_config=env_config)  # fmt: skip


def test_the_dump_loads_back_to_an_equal_configuration_and_spec():
    s = _sirl(stop_line_hold=True, lane_reward=0.1, time_limit_s=60)
    c = s.config
    d = json.loads(json.dumps(c.to_dict()))
    assert RunConfig.from_dict(d) == c
    assert RunSpec.from_config(RunConfig.from_dict(d)) == s
    assert c.prior.stop_line_hold and c.shaping.lane_reward == 0.1 and c.env.options == {"time_limit_s": 60}
    assert set(d) == {"seed", "env", "prior", "shaping", "agent", "evaluation"}
    assert c.canonical()["schema"] == SCHEMA


def test_the_prior_options_are_prior_fields_not_env_keys():
    town, prior, shaping = split_options({"interval_m": 2.0, "pose_features": True, "obstacles": 3})
    assert (town, prior, shaping) == ({"obstacles": 3}, {"interval_m": 2.0}, {"pose_features": True})
    assert _sirl(interval_m=2.0).config.prior.interval_m == 2.0


def test_a_default_is_set_in_one_place():
    # The prior's defaults are PriorConfig's: every function that takes an option takes that very object as its
    # default, and make_env restates none (it fills the section from the dataclass), so changing a default in
    # sirl/config.py changes it everywhere.
    from sirl.cli import build_parser
    from sirl.experts import SparseExpert
    from sirl.training import make_env

    params = inspect.signature(SparseExpert.__init__).parameters
    for f in fields(PriorConfig):
        assert params[f.name].default is f.default, f"SparseExpert restates the default of {f.name}"
    assert not set(inspect.signature(make_env).parameters) & {f.name for f in (*fields(PriorConfig),
                                                                               *fields(ShapingConfig))}  # fmt: skip
    drive = build_parser().parse_args(["drive"])
    assert drive.interval_m is PriorConfig.interval_m and drive.n_samples is PriorConfig.n_samples
    assert drive.mode is PriorConfig.mode


def test_a_run_asked_for_with_a_default_spelled_out_is_the_same_run():
    assert _sirl(interval_m=5.0, stop_line_hold=False).name() == _sirl().name()
    assert _sirl().train_spec() == _sirl(interval_m=5.0).train_spec()


def test_the_key_follows_the_configuration_not_its_layout():
    base = _sirl().config
    assert base.key() == RunConfig.from_dict(json.loads(json.dumps(base.to_dict()))).key()
    changed = replace(base, prior=replace(base.prior, interval_m=4.0))
    assert changed.key() != base.key(), "a changed value (a changed default too) is another run"
    assert "stop_line_hold" not in base.canonical()["prior"], "an option off since before it existed is not keyed"
    assert "interval_m" in base.canonical()["prior"], "every other default is filled in"
    on = replace(base, prior=replace(base.prior, stop_line_hold=True))
    assert on.canonical()["prior"]["stop_line_hold"] is True and on.key() != base.key()
    assert base.key("another version") != base.key(), "the run code's version is part of the key"


def test_the_evaluation_seeds_are_part_of_the_configuration():
    s = spec("sparse-expert", "route00", 3, eval_episodes=20, eval_seed_base=50_000)
    assert s.eval_seed() == 50_300 and s.config.evaluation.seed_base == 50_000
    assert s.name() != spec("sparse-expert", "route00", 3, eval_episodes=20).name()
    assert spec("sparse-expert", "route00", 3).eval_seed() == EVAL_SEED + 300
    with pytest.raises(InputError, match="eval_seed_base"):
        spec("sparse-expert", "route00", 3, eval_seed_base=-1)


def test_no_evaluation_routes_are_the_training_route():
    a = spec("dense-expert", "route01", 0, eval_episodes=2)
    b = spec("dense-expert", "route01", 0, eval_episodes=2, eval_routes=("route01",))
    assert a.key() == b.key()


def test_a_result_of_either_scheme_gives_its_spec():
    s = _sirl(flagged_interval_m=1.0)
    new = {"config": s.config.to_dict(), "tags": {"variant": "x"}}
    assert from_result(new) == s and dict(from_result(new).tags) == {"variant": "x"}
    old = {"spec": {"method": "sirl", "route": "route00", "seed": 0, "steps": 30_000, "sigma_psi": 0.01,
                    "traffic": "dense", "eval_routes": ["route00", "test"], "eval_episodes": 20,
                    "env_config": [["flagged_interval_m", 1.0]], "hyper": sorted(s.config.agent.hyper.items()),
                    "tags": [["variant", "x"]]}}  # fmt: skip
    assert from_result(old) == s


@pytest.mark.parametrize(
    ("bad", "names"),
    [
        ({"seed": 0, "priors": {}}, "priors"),
        ({"seed": 0, "prior": {"interval": 5}}, "interval"),
        ({"seed": 0, "schema": 99}, "schema"),
        ([], "list"),
    ],
)
def test_a_bad_dump_names_the_bad_key(bad, names):
    with pytest.raises(InputError, match=names):
        RunConfig.from_dict(bad)


def test_sirls_own_defaults_are_the_methods_table():
    """``SIRL("MlpPolicy", env)`` in Python trains with what ``sirl train`` and the runner give it: the class's and its
    policy's keyword defaults equal ``configs/methods.yaml`` (``learner_hyper`` and SIRL's own ``hyper``) wherever
    both name a value, so a value changed in the table and not in the class (or the other way) fails here."""
    import inspect

    from sirl import registry
    from sirl.agents.sirl import SIRL
    from sirl.agents.sirl_policy import SIRLPolicy

    want = dict(registry.get("sirl").hyper)  # learner_hyper with SIRL's own on top
    params = [p for cls in (SIRLPolicy, SIRL) for p in inspect.signature(cls.__init__).parameters.values()]
    defaults = {p.name: p.default for p in params if p.default is not inspect.Parameter.empty}
    shared = sorted(set(want) & set(defaults))
    assert {"learning_rate", "gamma", "batch_size", "learning_starts", "net_arch", "device", "n_agents"} <= set(shared)
    assert {k: list(defaults[k]) if isinstance(defaults[k], tuple) else defaults[k] for k in shared} == {
        k: want[k] for k in shared
    }


def test_equal_configurations_hash_equal_and_a_default_given_is_the_default():
    given, left_out = _sirl(interval_m=5, stop_line_hold=False), _sirl()  # 5 (an int) is the default 5.0
    assert given.config == left_out.config and hash(given.config) == hash(left_out.config)
    assert len({given, left_out, _sirl(interval_m=2.0)}) == 2 and given.name() == left_out.name()


def test_env_args_are_the_town_and_the_options_off_their_default():
    from sirl.common.spec import run_config

    c = run_config("sparse-expert", ["a", "b"], 0, env_config={"obstacles": 2, "interval_m": 5.0, "mode": "gap",
                                                               "flagged_interval_m": 1.0})  # fmt: skip
    assert c.env_args() == {"route": ["a", "b"], "traffic": "dense", "flagged_interval_m": 1.0, "mode": "gap",
                            "obstacles": 2}  # fmt: skip
    assert c.prior.flagged_keys == ("swerve", "pedestrian") and "flagged_keys" not in c.env_args()


def test_two_runs_that_differ_in_what_they_evaluate_train_the_same():
    a, b = _sirl(), spec("sirl", "route00", 0, 30_000, eval_routes=("test",), eval_episodes=5)
    assert a.key() != b.key() and a.train_spec() == b.train_spec()
    assert a.train_spec().evaluation == type(a.config.evaluation)()


@pytest.mark.parametrize("bad", ["not a config", "expert"])
def test_train_takes_a_learners_configuration_and_names_what_it_got(bad, tmp_path):
    from sirl.common.spec import run_config
    from sirl.training import train

    value = run_config("dense-expert", "route00", 0) if bad == "expert" else bad
    with pytest.raises(InputError, match=r"config: bad value .*allowed: a learning method's sirl.config.RunConfig"):
        train(value, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_configurations_are_equal_exactly_where_their_keys_are():
    one, one_f = (spec("sirl", "route00", 0, 100, hyper={"gamma": g}) for g in (1, 1.0))
    assert one.key() != one_f.key() and one != one_f and len({one, one_f}) == 2, "1 and 1.0 are two runs' keys"
    assert spec("sirl", "route00", 0, 100, hyper={"gamma": 1}) == one
