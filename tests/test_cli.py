"""The command line: drivers, JSON output, GIFs, and exit code 2 with a one-line message for bad arguments."""

from __future__ import annotations

import json

import pytest

from sirl.cli import main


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
