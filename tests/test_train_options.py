"""``sirl train``'s options in the habits of stable-baselines3 and rl-baselines3-zoo (docs/agents.md, "sirl train"):

- ``--hyper KEY=VALUE`` and ``--hyper-file FILE.yaml``: the agent section's hyper-parameters, checked (exit 2, one
  line naming the key, the bad value and what is allowed), recorded in run.json, keyed only where they differ from
  the defaults; a flag and ``--hyper`` naming the same field are refused.
- ``--eval-every N --eval-episodes K``: a periodic evaluation on seeds of its own, in ``eval_periodic.csv`` and
  TensorBoard, that leaves training bit for bit as it was and appends (not duplicates) on resume; the training
  scalars reach TensorBoard every ``--log-every`` env steps, not only at episode ends.
- ``sirl train --help``: three groups, no ``(default: None)``, every flag name of before.
"""

from __future__ import annotations

import filecmp
import glob
import json

import pytest

from sirl.cli import main
from sirl.config import EVAL_SEED
from tests.helpers import Crash, assert_same_run, train, train_args, train_kwargs

ARGS = ["train", "--out", "unused", "--steps", "10"]


@pytest.fixture
def specs(monkeypatch):
    """The specs ``sirl train`` would train (nothing is trained): a list, one per call of :func:`main`."""
    import sirl.training

    got = []
    monkeypatch.setattr(sirl.training, "train", lambda spec, out, **kw: got.append(spec) or (None, []))
    return got


def test_hyper_values_are_recorded_and_keyed_only_where_they_differ(specs, tmp_path):
    assert main([*ARGS, "--out", str(tmp_path / "a")]) == 0
    at_default = ["gamma=0.99", "agent.tau=0.005", "batch_size=100", "agent.hyper.learning_rate=1e-3"]
    assert main([*ARGS, "--out", str(tmp_path / "b"), *[f"--hyper={h}" for h in at_default]]) == 0
    assert main([*ARGS, "--out", str(tmp_path / "c"), "--hyper", "gamma=0.98", "--hyper", "batch-size=64",
                 "--hyper", "net_arch=64,64", "--hyper", "sigma_psi=0.05"]) == 0  # fmt: skip
    default, same, changed = specs
    assert same == default and same.key() == default.key()
    assert changed.key() != default.key()
    agent = changed.to_json()["agent"]
    assert agent["sigma_psi"] == 0.05 and agent["hyper"]["gamma"] == 0.98
    assert agent["hyper"]["batch_size"] == 64 and isinstance(agent["hyper"]["batch_size"], int)
    assert agent["hyper"]["net_arch"] == [64, 64] and agent["hyper"]["n_agents"] == 3


def test_hyper_file_is_read_and_hyper_wins_over_it(specs, tmp_path):
    f = tmp_path / "sirl.yaml"
    f.write_text("learning_rate: 3e-4\ngamma: 0.95\nnet_arch: [64, 64]\nagent.tau: 0.01\n")
    assert main([*ARGS, "--hyper-file", str(f), "--hyper", "gamma=0.9"]) == 0
    (file_in_section := tmp_path / "agent.yaml").write_text("agent:\n  batch_size: 32\n")
    assert main([*ARGS, "--method", "sac", "--hyper-file", str(file_in_section)]) == 0
    hyper = specs[0].agent.hyper
    assert hyper["learning_rate"] == 3e-4 and hyper["gamma"] == 0.9 and hyper["tau"] == 0.01
    assert hyper["net_arch"] == [64, 64] and specs[1].agent.hyper["batch_size"] == 32


@pytest.mark.parametrize(
    ("extra", "names"),
    [
        (["--hyper", "gama=0.9"], ["'gama'", "did you mean 'gamma'", "allowed:", "learning_rate"]),
        (["--hyper", "gamma=1.5"], ["1.5", "gamma", "<= 1"]),
        (["--hyper", "gamma=fast"], ["'fast'", "gamma", "a number"]),
        (["--hyper", "batch_size=1.5"], ["1.5", "batch_size", "an integer"]),
        (["--hyper", "batch_size=" + "9" * 400], ["batch_size", "an integer"]),  # past a float: out of bounds
        (["--hyper", "learning_rate=0"], ["learning_rate", "> 0"]),
        (["--hyper", "gamma"], ["'gamma'", "KEY=VALUE"]),
        (["--hyper", "gamma=0.9", "--hyper", "gamma=0.8"], ["'gamma'", "twice"]),
        (["--hyper", "fusion_space=tanh"], ["'tanh'", "pretanh, action"]),
        (["--hyper", "use_prior=maybe"], ["'maybe'", "true or false"]),
        (["--hyper", "net_arch=0"], ["net_arch", "integers >= 1"]),
        (["--hyper", "steps=10"], ["'steps'", "--steps"]),
        (["--hyper", "policy_kwargs={}"], ["'policy_kwargs'", "allowed:"]),
        (["--method", "sac", "--hyper", "n_agents=2"], ["'n_agents'", "for sac", "allowed:", "ent_coef"]),
        (["--method", "sac", "--hyper", "ent_coef=auto_x"], ["'auto_x'", "ent_coef", "auto_X"]),
        (["--net-arch", "32,32", "--hyper", "net_arch=64"], ["'net_arch'", "--net-arch", "one of them"]),
        (["--sigma-psi", "0.1", "--hyper", "sigma_psi=0.2"], ["'sigma_psi'", "--sigma-psi"]),
        (["--n-agents", "2", "--hyper", "n_agents=3"], ["'n_agents'", "--n-agents"]),  # 3: the default
        (["--hyper", "hazard_keys=a,,b"], ["hazard_keys", "'a,,b'", "allowed"]),
        (["--hyper-file", "/nonexistent/h.yaml"], ["--hyper-file", "cannot read"]),
        (["--eval-episodes", "3"], ["--eval-episodes", "--eval-every"]),
        (["--eval-every", "0"], ["--eval-every", "an integer >= 1", "0"]),
    ],
)
def test_bad_hyper_and_run_control_exit_2_with_one_line(extra, names, specs, capsys):
    assert main([*ARGS, *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("sirl: error:"), err
    for n in names:
        assert n in err, (n, err)
    assert not specs, "nothing trained"


def test_a_hyper_file_that_is_no_mapping_exits_2(specs, tmp_path, capsys):
    for text in ("- gamma\n- 0.9\n", "gamma: [0.9\n", "gama: 0.9\n"):
        (f := tmp_path / "h.yaml").write_text(text)
        assert main([*ARGS, "--hyper-file", str(f)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and str(f) in err and "allowed" in err, err


# -- periodic evaluation and training scalars -----------------------------------------------------------------


def test_periodic_seeds_are_held_out():
    from sirl.callbacks import periodic_seeds

    for seed in (0, 1, 7, 2**32 - 1):
        held_out = set(periodic_seeds(seed, 1000))
        assert min(held_out) >= 2**32, "above every training seed"
        final = {EVAL_SEED + 100 * s + i for s in (0, seed, 2**32 - 1) for i in range(1000)}
        assert not held_out & final and not held_out & set(range(1000, 1000 + 10**4)), "not the final evaluation's"
        assert not held_out & set(periodic_seeds(seed + 1, 1000)), "nor another run's"


@pytest.mark.parametrize("method", ["sirl", "sac"])
def test_periodic_evaluation_leaves_training_bit_for_bit(method, tmp_path):
    """Episodes and weights of a run with ``--eval-every`` (and the training scalars every 50 steps) are those of
    the same run without (and without them)."""
    plain, evaluated = tmp_path / "plain", tmp_path / "evaluated"
    assert main(train_args(plain, method, 0, 300, "--log-every", "0")) == 0
    assert main(train_args(evaluated, method, 0, 300, "--eval-every", "100", "--eval-episodes", "2",
                           "--log-every", "50")) == 0  # fmt: skip
    assert_same_run(plain, evaluated)
    assert json.loads((plain / "run.json").read_text()) == json.loads((evaluated / "run.json").read_text())
    import pandas as pd

    rows = pd.read_csv(evaluated / "eval_periodic.csv")
    assert rows["timesteps"].tolist() == [100, 200, 300] and (rows["episodes"] == 2).all()
    assert rows["driving_score"].between(0, 100).all() and not (plain / "eval_periodic.csv").exists()
    scalars = _tensorboard(evaluated)
    assert sorted(scalars["eval/driving_score"]) == [100, 200, 300]


def _tensorboard(run) -> dict[str, list[int]]:
    """``{tag: [steps]}`` of every scalar of the run's TensorBoard files."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out: dict[str, list[int]] = {}
    for path in glob.glob(str(run / "tb" / "*" / "events.*")):
        acc = EventAccumulator(path)
        acc.Reload()
        for tag in acc.Tags()["scalars"]:
            out.setdefault(tag, []).extend(e.step for e in acc.Scalars(tag))
    return out


def test_training_scalars_reach_tensorboard_before_the_first_episode_ends(tmp_path):
    """A 30-second episode is 300 steps: the losses, w and sigma_pi are in TensorBoard every 50 steps before it
    ends (before, nothing until the first episode's end)."""
    run = tmp_path / "run"
    args = train_args(run, "sirl", 0, 250, "--log-every", "50")
    args[args.index("--env-config") + 1] = json.dumps({"time_limit_s": 30.0})
    assert main(args) == 0
    import pandas as pd

    first_end = pd.read_csv(run / "episodes.csv")["timesteps"].min() if (run / "episodes.csv").exists() else 10**9
    scalars = _tensorboard(run)
    for tag in ("train/critic_loss", "train/actor_loss", "rollout/w", "rollout/sigma_pi"):
        early = [s for s in scalars.get(tag, []) if s < first_end and s % 50 == 0]
        assert early, (tag, first_end, scalars.get(tag))


def test_a_resumed_run_appends_its_periodic_evaluation(tmp_path):
    """Killed after the evaluation of step 300 and resumed from the checkpoint of step 200: the rows of the
    uninterrupted run, byte for byte (step 300 is evaluated again, once), and the same weights."""
    kw = {**train_kwargs("kl"), "eval_every": 100, "log_every": 100}
    train("kl", "route03", 400, 0, tmp_path / "ref", **kw)
    out = tmp_path / "run"
    with pytest.raises(RuntimeError, match="crash"):
        train("kl", "route03", 400, 0, out, checkpoint_every=200, callbacks=[Crash(350)], **kw)
    import pandas as pd

    assert pd.read_csv(out / "eval_periodic.csv")["timesteps"].tolist() == [100, 200, 300]
    train("kl", "route03", 400, 0, out, checkpoint_every=200, resume=True, **kw)
    assert pd.read_csv(out / "eval_periodic.csv")["timesteps"].tolist() == [100, 200, 300, 400]
    assert filecmp.cmp(tmp_path / "ref" / "eval_periodic.csv", out / "eval_periodic.csv", shallow=False)
    assert_same_run(tmp_path / "ref", out)


# -- help -------------------------------------------------------------------------------------------------------

FLAGS_OF_BEFORE = [
    "--method", "--route", "--steps", "--seed", "--out", "--sigma-psi", "--sigma-prior", "--sigma-psi-space",
    "--sigma-psi-hazard", "--hazard-keys", "--training-reward", "--lane-reward", "--pose-features",
    "--flagged-interval-m", "--requery-on-light-change", "--stop-line-hold", "--n-agents", "--fusion-space",
    "--rl-uncertainty", "--bc-weight", "--target-entropy", "--precision", "--device", "--traffic", "--no-progress",
    "--env-config", "--net-arch", "--checkpoint-every", "--resume",
]  # fmt: skip


def test_train_help_is_grouped_without_empty_defaults(capsys):
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    text = capsys.readouterr().out
    text = text[text.index("options:") :]  # the usage line aside
    groups = ["the paper's method:", "beyond the paper:", "run control:"]
    assert all(g in text for g in groups), text
    at = [text.index(g) for g in groups]
    assert at == sorted(at)
    assert text.index("--out DIR") > at[2] and text.index("--resume") > at[2] and text.index("--hyper") < at[1]
    assert "(default: None)" not in text and "(default: off)" not in text and "(default: False)" not in text
    for flag in [*FLAGS_OF_BEFORE, "--hyper", "--hyper-file", "--eval-every", "--eval-episodes", "--log-every"]:
        assert flag in text, flag
    flat = " ".join(text.split())
    assert "--seed N seed of everything in the run (default: 0)" in flat
    assert "(default: 1000)" in flat.split("--log-every")[1], "the training scalars' cadence"
