"""The command line: drivers, JSON output, GIFs; bad input (bounds too) exits 2 with a one-line message naming the
argument or key and the bad value, before anything is written; a failed run exits 1 with one line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sirl.cli import main
from sirl.common import checkpoint
from tests.helpers import copy_run, one_line, quick_args, quick_run


def episodes(out: str) -> list[dict]:
    """The episodes' rows of ``--json`` output (its last line is their summary)."""
    *rows, last = [json.loads(line) for line in out.splitlines()]
    assert set(last) == {"summary"}, last
    return rows


def test_drive_json_gives_one_object_of_metrics_per_episode(capsys):
    rc = main(["drive", "--route", "route03", "--driver", "random", "--episodes", "2", "--seed", "5", "--json"])
    assert rc == 0
    rows = episodes(capsys.readouterr().out)
    assert [r["seed"] for r in rows] == [5, 6]
    from sirl.envs import METRIC_KEYS

    assert all(set(METRIC_KEYS) <= set(r) for r in rows)


def test_drive_table_and_same_seed_same_numbers(capsys):
    args = ["drive", "--route", "route00", "--driver", "random", "--episodes", "1", "--seed", "3"]
    assert main(args) == 0
    first = capsys.readouterr().out
    assert main(args) == 0
    assert capsys.readouterr().out == first
    assert "route_completion" in first


def test_render_writes_a_gif(tmp_path, capsys):
    out = tmp_path / "clip.gif"
    rc = main(["render", "--route", "test", "--driver", "dense-expert", "--seconds", "2", "--out", str(out)])
    assert rc == 0 and out.stat().st_size > 1000
    import imageio.v2 as imageio

    frames = imageio.mimread(out)
    assert len(frames) == 21 and frames[0].std() > 0, "frames are drawn, not blank"


@pytest.mark.parametrize(
    ("args", "names"),
    [
        (["drive", "--route", "route99"], ["--route", "route99"]),
        (["drive", "--driver", "autopilot"], ["--driver", "autopilot"]),
        (["drive", "--episodes", "0"], ["--episodes", "0"]),
        (["drive", "--seed", "-1"], ["--seed", "-1"]),
        (["drive", "--traffic", "jam"], ["--traffic", "jam"]),
        (["drive", "--interval-m", "0"], ["--interval-m", "0"]),
        (["drive", "--route", "A1,C1"], ["A1", "C1"]),
        (["render", "--out", "clip.mp4"], ["--out", "clip.mp4"]),
        (["fly"], ["fly"]),
        (["train", "--steps", "10", "--out", "r", "--fusion-space", "tanh"], ["--fusion-space", "tanh"]),
        (["train", "--steps", "10", "--out", "r", "--bc-weight", "-1"], ["--bc-weight", "-1"]),
        (["train", "--steps", "10", "--out", "r", "--method", "sac", "--bc-weight", "1"], ["--bc-weight", "sac"]),
        (["train", "--steps", "10", "--out", "r", "--sigma-psi-hazard", "0"], ["--sigma-psi-hazard", "0"]),
        (["train", "--steps", "10", "--out", "r", "--training-reward", "safe"], ["--training-reward", "safe"]),
    ],
)
def test_bad_arguments_exit_2_with_one_line(args, names, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    for n in names:
        assert n in err


def test_version_and_defaults_in_help(capsys):
    import sirl

    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.strip() == f"sirl {sirl.__version__}"
    for command in ("drive", "render", "train", "evaluate"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        text = capsys.readouterr().out
        assert "(default: " in text and "--traffic" in text, command
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--method {sirl,sac,residual,kl}" in text and "(default: sirl)" in text and "(default: dense)" in text


SMALL = ["--route", "route03", "--traffic", "light", "--env-config", '{"time_limit_s": 4}', "--net-arch", "16,16",
         "--no-progress", "--steps", "60"]  # fmt: skip


def test_a_trained_run_evaluates_on_its_own_route_and_renders(tmp_path, capsys):
    """``sirl evaluate DIR`` defaults to the run's route and env config; ``sirl render --run DIR`` draws it."""
    run = tmp_path / "run"
    assert main(["train", "--method", "sirl", "--n-agents", "2", "--out", str(run), *SMALL]) == 0
    spec = json.loads((run / "run.json").read_text())
    assert spec["env"]["route"] == "route03" and spec["agent"]["sigma_psi"] == 0.01
    assert spec["agent"]["hyper"]["n_agents"] == 2 and spec["schema"] == 1 and spec["run_code_version"]
    capsys.readouterr()
    import torch

    torch.set_num_threads(2)
    assert main(["evaluate", str(run), "--json"]) == 0
    assert torch.get_num_threads() == 1, "a saved run drives on torch's threads of training ($SIRL_TORCH_THREADS)"
    (row,) = episodes(capsys.readouterr().out)
    assert row["steps"] == 40 and row["mode"] == "fused", "the run's own 4-second episodes"
    gif = tmp_path / "run.gif"
    assert main(["render", "--run", str(run), "--seconds", "2", "--size", "120", "--out", str(gif)]) == 0
    import imageio.v2 as imageio

    frames = imageio.mimread(gif)
    assert len(frames) == 21 and frames[0].std() > 0
    assert main(["render", "--run", str(tmp_path / "nothing"), "--out", str(gif)]) == 2


def test_sigma_psi_only_where_a_method_takes_one(tmp_path, capsys):
    assert main(["train", "--method", "sac", "--sigma-psi", "0.1", "--out", str(tmp_path / "r"), *SMALL]) == 2
    assert "--sigma-psi" in capsys.readouterr().err
    assert not (tmp_path / "r" / "run.json").exists()


def test_evaluate_names_what_it_drove_on_and_what_differs_from_training(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", "--method", "sac", "--out", str(run), *SMALL]) == 0
    capsys.readouterr()
    assert main(["evaluate", str(run), "--json"]) == 0
    out = capsys.readouterr()
    (row,) = episodes(out.out)
    assert (row["route"], row["traffic"], row["weather"], row["time_limit_s"]) == ("route03", "light", "clear", 4.0)
    assert "note" not in out.err
    assert main(["evaluate", str(run), "--json", "--route", "route00", "--env-config", '{"time_limit_s": 2}']) == 0
    out = capsys.readouterr()
    (row,) = episodes(out.out)
    assert row["route"] == "route00" and row["steps"] == 20
    assert "route: 'route03' -> 'route00'" in out.err and "time_limit_s: 4 -> 2" in out.err


def test_tensorboard_has_every_episode_from_the_first(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run = tmp_path / "run"
    assert main(["train", "--method", "sac", "--out", str(run), *SMALL[:-1], "90"]) == 0
    (events,) = (run / "tb").glob("*")
    acc = EventAccumulator(str(events))
    acc.Reload()
    assert [s.step for s in acc.Scalars("episode/total_reward")] == [40, 80]


def test_sigma_psi_space_reaches_the_agent(tmp_path, capsys):
    run = tmp_path / "run"
    args = ["train", "--method", "kl", "--sigma-psi-space", "action", "--out", str(run), *SMALL]
    assert main(args) == 0
    assert json.loads((run / "run.json").read_text())["agent"]["hyper"]["sigma_psi_space"] == "action"
    from sirl.training import load

    assert load(run)[0].sigma_psi_space == "action"
    capsys.readouterr()
    assert main(["train", "--method", "sac", "--sigma-psi-space", "action", "--out", str(tmp_path / "s"), *SMALL]) == 2
    assert "--sigma-psi-space" in capsys.readouterr().err


# -- bad input: exit 2 with one line naming it, before anything is written; a failed run: exit 1 --------------------
def _corrupt(path: Path, how: str) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2] if how == "truncate" else b"not what it should be")


SETUPS = {  # name -> how to make the run directory "{dir}" from the fixture runs
    "empty": lambda runs, to: to.mkdir(),
    "file": lambda runs, to: to.write_text("a file, not a directory"),
    "done": lambda runs, to: copy_run(runs, "sac", to),
    "no-checkpoint": lambda runs, to: (copy_run(runs, "sac", to) / "model.zip").unlink(),
    "bad-zip": lambda runs, to: _corrupt(copy_run(runs, "sac", to) / "model.zip", "garbage"),
    "half-zip": lambda runs, to: _corrupt(copy_run(runs, "sac", to) / "model.zip", "truncate"),
    "bad-run-json": lambda runs, to: _corrupt(copy_run(runs, "sac", to) / "run.json", "garbage"),
    "bad-state": lambda runs, to: _corrupt(checkpoint.latest(copy_run(runs, "crashed", to)) / "env.pkl", "truncate"),
    "bad-ckpt-zip": lambda runs, to: _corrupt(
        checkpoint.latest(copy_run(runs, "crashed", to)) / "model.zip", "garbage"
    ),
}


BAD_CLI = [
    # env config
    (None, quick_args("--env-config", '{"fog": 1}'), ["fog", "allowed keys"]),
    (None, quick_args("--env-config", '{"weather": "snow"}'), ["weather", "snow", "clear"]),
    (None, quick_args("--env-config", '{"time_limit_s": -1}'), ["time_limit_s", "-1"]),
    (None, quick_args("--env-config", '{"pedestrians": -2}'), ["pedestrians", "-2"]),
    (None, quick_args("--env-config", '{"obstacles": 1.5}'), ["obstacles", "1.5"]),
    (None, quick_args("--env-config", '{"terminate_on_collision": "yes"}'), ["terminate_on_collision", "yes"]),
    (None, quick_args("--env-config", '{"policy_frequency": 3}'), ["simulation_frequency", "policy_frequency"]),
    (None, quick_args("--traffic", "jam"), ["--traffic", "jam", "dense"]),
    (None, ["drive", "--weather", "snow"], ["--weather", "snow", "fog"]),
    # --env-config itself
    (None, quick_args("--env-config", '{"time_limit_s": 2'), ["--env-config", "JSON"]),
    (None, quick_args("--env-config", "[1, 2]"), ["--env-config", "[1, 2]", "JSON object"]),
    (None, quick_args("--env-config", '{"traffic": "none"}'), ["--env-config", "traffic", "--traffic"]),
    # expert config
    (None, ["drive", "--interval-m", "-3"], ["--interval-m", "-3", "> 0"]),
    (None, ["drive", "--interval-m", "nan"], ["--interval-m", "nan"]),
    (None, ["drive", "--n-samples", "0"], ["--n-samples", "0", ">= 1"]),
    (None, ["drive", "--mode", "sometimes"], ["--mode", "sometimes", "hold"]),
    # agent config
    (None, quick_args("--sigma-psi", "0"), ["--sigma-psi", "0", "> 0"]),
    (None, quick_args("--sigma-prior", "-0.1"), ["--sigma-psi", "-0.1"]),
    (None, quick_args("--sigma-psi", "inf"), ["--sigma-psi", "inf"]),
    (None, quick_args("--method", "sirl", "--n-agents", "0"), ["--n-agents", "0", ">= 1"]),
    (None, quick_args("--steps", "0"), ["--steps", "0", ">= 1"]),
    (None, quick_args("--steps", "-5"), ["--steps", "-5"]),
    (None, quick_args("--steps", "1.5"), ["--steps", "1.5"]),
    (None, quick_args("--checkpoint-every", "0"), ["--checkpoint-every", "0", ">= 1"]),
    (None, quick_args("--net-arch", "0,64"), ["--net-arch", "0,64", ">= 1"]),
    (None, quick_args("--net-arch", "wide"), ["--net-arch", "wide"]),
    (None, quick_args("--seed", "-1"), ["--seed", "-1", ">= 0"]),
    # routes and methods
    (None, quick_args("--route", "route99"), ["--route", "route99", "route00"]),
    (None, quick_args("--route", "A1,ZZ9"), ["ZZ9", "A1"]),
    (None, quick_args("--method", "ppo"), ["--method", "ppo", "sirl"]),
    ("done", ["evaluate", "{dir}", "--route", "route99"], ["--route", "route99"]),
    ("done", ["evaluate", "{dir}", "--mode", "blended"], ["--mode", "blended", "fused"]),
    # run directories and checkpoints
    (None, ["evaluate", "/nonexistent/run"], ["/nonexistent/run", "model.zip"]),
    ("empty", ["evaluate", "{dir}"], ["{dir}", "run.json"]),
    ("bad-zip", ["evaluate", "{dir}"], ["{dir}", "model.zip", "zip-file"]),
    ("half-zip", ["evaluate", "{dir}"], ["{dir}", "model.zip"]),
    ("bad-run-json", ["evaluate", "{dir}"], ["{dir}", "run.json"]),
    ("file", quick_args("--out", "{dir}"), ["--out", "{dir}", "directory"]),
    ("bad-state", quick_args("--out", "{dir}", resume=True), ["checkpoint", "step_000000020", "unreadable"]),
    ("bad-ckpt-zip", quick_args("--out", "{dir}", resume=True), ["checkpoint", "step_000000020", "unreadable"]),
    # --resume that does not match the run in the directory
    ("done", quick_args("--out", "{dir}", "--seed", "2", resume=True), ["seed", "2", "1", "run.json"]),
    ("done", quick_args("--out", "{dir}", "--steps", "40", resume=True), ["steps", "40", "30"]),
    ("done", quick_args("--out", "{dir}", "--method", "kl", resume=True), ["method", "'kl'", "'sac'"]),
    ("done", quick_args("--out", "{dir}", "--env-config", '{"time_limit_s": 3}', resume=True), ["env.options"]),
    ("done", quick_args("--out", "{dir}", "--net-arch", "8,8", resume=True), ["net_arch", "[8, 8]", "[16, 16]"]),
    ("done", quick_args("--out", "{dir}", "--traffic", "light", resume=True), ["traffic", "light", "none"]),
    ("bad-run-json", quick_args("--out", "{dir}", resume=True), ["run.json", "unreadable"]),
    ("no-checkpoint", quick_args("--out", "{dir}", resume=True), ["episodes.csv", "checkpoint", "--resume"]),
]


@pytest.mark.parametrize(("setup", "args", "names"), BAD_CLI, ids=[f"{s or ''}:{n[0]}" for s, _, n in BAD_CLI])
def test_bad_input_exits_2_with_one_line_naming_it(setup, args, names, runs, tmp_path, capsys):
    run_dir = tmp_path / "dir"
    if setup:
        SETUPS[setup](runs, run_dir)
    args = [a.replace("{dir}", str(run_dir)) for a in args]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    for name in names:
        assert name.replace("{dir}", str(run_dir)) in err, f"{name!r} not in {err!r}"


def test_a_failed_run_exits_1_with_one_line(monkeypatch, tmp_path, capsys):
    import sirl.training

    def broken(*args, **kwargs):
        raise RuntimeError("the disk went away")

    monkeypatch.setattr(sirl.training, "train", broken)
    assert main(quick_args("--out", str(tmp_path / "run"))) == 1
    err = capsys.readouterr().err.strip()
    assert err == "sirl: run failed: RuntimeError: the disk went away"
    monkeypatch.setenv("SIRL_DEBUG", "1")
    with pytest.raises(RuntimeError, match="disk"):
        main(quick_args("--out", str(tmp_path / "run")))


def test_an_internal_value_error_exits_1_and_shows_its_traceback_with_sirl_debug(monkeypatch, tmp_path, capsys):
    import sirl.training

    def broken(*args, **kwargs):
        raise ValueError("operands could not be broadcast together")  # a bug, not bad input

    monkeypatch.setattr(sirl.training, "train", broken)
    assert main(quick_run(tmp_path / "run")) == 1
    assert one_line(capsys) == "sirl: run failed: ValueError: operands could not be broadcast together"
    monkeypatch.setenv("SIRL_DEBUG", "1")
    with pytest.raises(ValueError, match="broadcast"):
        main(quick_run(tmp_path / "run"))


@pytest.mark.parametrize("out", ["", "   ", "/proc/x", "/proc/x/y", "{file}", "{file}/sub"])
def test_unusable_out_exits_2_naming_it_and_writes_nothing(out, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "f").write_text("a file")
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(quick_run(out.replace("{file}", str(tmp_path / "f")))) == 2
    assert "--out" in one_line(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == before, "nothing written"


# -- bounds, checked before anything runs ------------------------------------------------------------------------
BAD = [  # (arguments, what the message must name)
    (["--env-config", '{"obstacles": 100000000000000000000}'], ["obstacles", "100000000000000000000", "at most"]),
    (["--env-config", '{"pedestrians": 100000000000000000000}'], ["pedestrians", "at most"]),
    (["--env-config", '{"red_light_runners": 100000}'], ["red_light_runners", "at most"]),
    (["--env-config", '{"light_green_s": 1e308}'], ["light_green_s", "1e+308", "at most"]),
    (["--env-config", '{"light_amber_s": 1e308}'], ["light_amber_s", "at most"]),
    (["--env-config", '{"deviation_penalty": 1e308}'], ["deviation_penalty", "at most"]),
    (["--env-config", '{"completion_bonus": 1e308}'], ["completion_bonus", "at most"]),
    (["--env-config", '{"time_limit_s": 1e300}'], ["time_limit_s", "at most"]),
    (["--env-config", '{"simulation_frequency": 1000000000, "policy_frequency": 10}'], ["simulation_frequency"]),
    (["--env-config", '{"heading_threshold_rad": 10}'], ["heading_threshold_rad", "at most"]),
    (["--env-config", '{"termination_deviation_m": 1e200}'], ["termination_deviation_m", "at most"]),
    (["--env-config", '{"deviation_threshold_m": 1e200}'], ["deviation_threshold_m", "at most"]),
    (["--env-config", '{"screen_width": 1000000}'], ["screen_width", "at most"]),
    (["--env-config", '{"scaling": 1e9}'], ["scaling", "at most"]),
    (["--net-arch", "99999999999999999999"], ["--net-arch", "99999999999999999999"]),
    (["--net-arch", ",".join(["8"] * 100)], ["--net-arch", "at most"]),
    (["--seed", "4294967296"], ["--seed", "4294967296", "4294967295"]),
    (["--steps", "100000000000000000000"], ["--steps", "at most"]),
    (["--checkpoint-every", "100000000000000000000"], ["--checkpoint-every", "at most"]),
    (["--sigma-prior", "1e300"], ["--sigma-prior", "at most"]),
    (["--method", "sirl", "--n-agents", "1000000"], ["--n-agents", "at most"]),
    (["--method", "sirl", "--bc-weight", "1e300"], ["--bc-weight", "at most"]),
]


BAD_OTHER = [
    (["drive", "--seed", "4294967296"], ["--seed", "4294967296"]),
    (["drive", "--seed", "4294967295", "--episodes", "2"], ["--seed", "--episodes"]),
    (["drive", "--episodes", "100000000000000000000"], ["--episodes", "at most"]),
    (["drive", "--n-samples", "100000000000"], ["--n-samples", "at most"]),
    (["drive", "--interval-m", "1e300"], ["--interval-m", "at most"]),
    (["evaluate", "{run}", "--seed", "4294967296"], ["--seed", "4294967296"]),
    (["render", "--out", "{tmp}/x.gif", "--size", "1000000"], ["--size", "at most"]),
    (["render", "--out", "{tmp}/x.gif", "--seconds", "100000000000"], ["--seconds", "at most"]),
    (["render", "--out", "{tmp}/x.gif", "--fps", "100000000000"], ["--fps", "at most"]),
]


@pytest.mark.parametrize(("extra", "names"), BAD, ids=[n[0] for _, n in BAD])
def test_train_values_above_their_bounds_exit_2_naming_them_and_write_nothing(extra, names, tmp_path, capsys):
    out = tmp_path / "new" / "run"
    assert main(quick_run(out, "sac", *extra)) == 2
    err = one_line(capsys)
    for name in names:
        assert name in err, f"{name!r} not in {err!r}"
    assert not (tmp_path / "new").exists(), "a rejected run leaves no --out behind"


@pytest.mark.parametrize(("args", "names"), BAD_OTHER, ids=[" ".join(a[:2]) for a, _ in BAD_OTHER])
def test_other_commands_values_above_their_bounds_exit_2_naming_them(args, names, runs, tmp_path, capsys):
    args = [a.replace("{run}", str(runs / "sac")).replace("{tmp}", str(tmp_path)) for a in args]
    assert main(args) == 2
    err = one_line(capsys)
    for name in names:
        assert name in err, f"{name!r} not in {err!r}"
    assert list(tmp_path.iterdir()) == []
