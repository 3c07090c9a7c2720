"""Nothing lost, nothing silent, part two (issue #15): one test (or a parametrised set) per numbered defect.

1. two writers into one run directory; 2. ``--out ""`` and other unusable ``--out``; 3. Ctrl-C during a
checkpoint save; 4. internal errors reported as usage errors; 5. bounds and wrongly answered values;
6. the Python API; 7. checkpoint checksums.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from sirl.cli import main
from sirl.common import checkpoint
from tests.helpers import Crash, train

QUICK = ["--route", "route03", "--steps", "30", "--seed", "1", "--traffic", "none", "--env-config",
         '{"time_limit_s": 2}', "--net-arch", "16,16", "--no-progress"]  # fmt: skip
KW = {"traffic": "none", "env_config": {"time_limit_s": 2}, "net_arch": [16, 16]}


def quick(out, method: str = "sac", *extra: str) -> list[str]:
    """``sirl train`` of a 30-step run of ``method`` into ``out``, ``extra`` options appended (later ones win)."""
    return ["train", "--method", method, *QUICK, "--out", str(out), *extra]


def one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Finished quick SAC and SIRL runs, and a SAC run interrupted after its checkpoint of step 20."""
    root = tmp_path_factory.mktemp("runs")
    assert main(quick(root / "sac")) == 0
    assert main(quick(root / "sirl", "sirl", "--n-agents", "2")) == 0
    with pytest.raises(RuntimeError):
        train("sac", "route03", 30, 1, root / "crashed", checkpoint_every=10, callbacks=[Crash(25)], **KW)
    return root


def _copy(runs: Path, name: str, to: Path) -> Path:
    shutil.copytree(runs / name, to)
    return to


def _sirl(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "sirl", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)  # fmt: skip


# -- 1. one writer per run directory -------------------------------------------------------------
def test_1_a_second_writer_is_refused_naming_the_directory_and_the_holders_pid(tmp_path, capsys):
    out = tmp_path / "D"
    first = _sirl(*quick(out, "sac", "--steps", "5000"))  # long enough to be running still
    try:
        deadline = time.time() + 120
        while time.time() < deadline and not (out / "run.json").exists():
            time.sleep(0.1)
        assert first.poll() is None, first.communicate()
        assert main(quick(out, "sac", "--seed", "0", "--steps", "10")) == 2
        err = one_line(capsys)
        assert str(out) in err and f"pid {first.pid}" in err and "--out" in err, err
        assert json.loads((out / "run.json").read_text())["seed"] == 1, "the first run's run.json stays"
    finally:
        first.kill()
        first.communicate()


def test_1_a_stale_lock_of_a_killed_process_is_taken_over(tmp_path, capsys):
    out = tmp_path / "D"
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time\nfrom sirl.common.runlock import hold\n"
         "with hold(sys.argv[1]):\n    print('held', flush=True)\n    time.sleep(600)", str(out)],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert holder.stdout.readline().strip() == "held"
    assert main(quick(out, "sac", "--steps", "10")) == 2, "held: refused"
    assert f"pid {holder.pid}" in one_line(capsys)
    holder.send_signal(signal.SIGKILL)
    holder.wait()
    assert main(quick(out, "sac", "--steps", "10")) == 0
    err = capsys.readouterr().err
    assert f"stale lock of pid {holder.pid}" in err, err
    assert (out / "model.zip").exists()


# -- 2. --out validated before anything is written ------------------------------------------------
@pytest.mark.parametrize("out", ["", "   ", "/proc/x", "/proc/x/y", "{file}", "{file}/sub"])
def test_2_unusable_out_exits_2_naming_it_and_writes_nothing(out, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "f").write_text("a file")
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(quick(out.replace("{file}", str(tmp_path / "f")))) == 2
    assert "--out" in one_line(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == before, "nothing written"


def test_2_render_onto_a_directory_fails_before_rendering(tmp_path, monkeypatch, capsys):
    import sirl.cli

    def no_env(*a, **k):
        raise AssertionError("rendered before checking --out")

    monkeypatch.setattr(sirl.cli, "_make_env", no_env)
    (tmp_path / "X.gif").mkdir()
    assert main(["render", "--route", "route03", "--out", str(tmp_path / "X.gif")]) == 2
    assert "--out" in one_line(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["X.gif"], "no X.tmp.gif"


def test_2_a_failed_render_leaves_no_temporary_gif(tmp_path, monkeypatch, capsys):
    import imageio.v2 as imageio

    def broken(path, *a, **k):
        Path(path).write_bytes(b"GIF89a half")
        raise OSError("disk full")

    monkeypatch.setattr(imageio, "mimsave", broken)
    args = ["render", "--route", "route03", "--traffic", "none", "--seconds", "1", "--size", "64"]
    assert main([*args, "--out", str(tmp_path / "X.gif")]) == 1
    assert list(tmp_path.iterdir()) == []


# -- 3. Ctrl-C during a checkpoint save -------------------------------------------------------------
SLOW_SAVE = """
import pathlib, signal, sys, time
import sirl.common.safestate as safestate
# Ctrl-C as at a terminal: a shell starts background jobs with SIGINT ignored, and Python keeps that (a test
# run started with `&` would otherwise send signals that the child never sees).
signal.signal(signal.SIGINT, signal.default_int_handler)
dump = safestate.dump
def slow(*a, **k):  # the checkpoint's state.json: tell the test, then take a while
    pathlib.Path(sys.argv[1]).write_text("saving")
    time.sleep(2.0)
    return dump(*a, **k)
safestate.dump = slow
from sirl.cli import main
sys.exit(main(sys.argv[2:]))
"""


def test_3_ctrl_c_during_a_checkpoint_save_finishes_it_and_exits_130_with_one_line(tmp_path, capsys):
    out, flag = tmp_path / "run", tmp_path / "saving"
    cmd = [sys.executable, "-c", SLOW_SAVE, str(flag), *quick(out, "sac", "--checkpoint-every", "10")]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and not flag.exists() and proc.poll() is None:
        time.sleep(0.05)
    assert flag.exists(), proc.communicate()
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)  # impatient: a second Ctrl-C
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip() == "sirl: interrupted", err
    root = checkpoint.checkpoint_dir(out)
    assert [p.name for p in root.iterdir()] == ["step_000000010"], "the save finished; no .tmp- left"
    assert main(quick(out, "sac", "--checkpoint-every", "10", "--resume")) == 0


# -- 4. internal errors are not usage errors ----------------------------------------------------------
def test_4_an_internal_value_error_exits_1_and_shows_its_traceback_with_sirl_debug(monkeypatch, tmp_path, capsys):
    import sirl.training

    def broken(*args, **kwargs):
        raise ValueError("operands could not be broadcast together")  # a bug, not bad input

    monkeypatch.setattr(sirl.training, "train", broken)
    assert main(quick(tmp_path / "run")) == 1
    assert one_line(capsys) == "sirl: run failed: ValueError: operands could not be broadcast together"
    monkeypatch.setenv("SIRL_DEBUG", "1")
    with pytest.raises(ValueError, match="broadcast"):
        main(quick(tmp_path / "run"))


@pytest.mark.parametrize("method", ["sac", "kl", "residual"])
def test_4_5_a_model_of_another_class_than_run_json_says_is_refused(method, runs, tmp_path, capsys):
    sirl_zip = _copy(runs, "sirl", tmp_path / "a")  # a SIRL model.zip under run.json saying `method`
    spec = json.loads((sirl_zip / "run.json").read_text())
    (sirl_zip / "run.json").write_text(json.dumps({**spec, "agent": {**spec["agent"], "method": method}}))
    assert main(["evaluate", str(sirl_zip), "--route", "route03"]) == 2
    err = one_line(capsys)
    assert "'sirl'" in err and repr(method) in err and "run.json" in err, err
    if method == "sac":  # and the reverse: run.json says sirl beside a SAC model.zip
        sac_zip = _copy(runs, "sac", tmp_path / "b")
        spec = json.loads((sac_zip / "run.json").read_text())
        (sac_zip / "run.json").write_text(json.dumps({**spec, "agent": {**spec["agent"], "method": "sirl"}}))
        assert main(["evaluate", str(sac_zip), "--route", "route03"]) == 2
        err = one_line(capsys)
        assert "'sac'" in err and "'sirl'" in err and "run.json" in err, err


# -- 5. bounds, checked before anything runs --------------------------------------------------------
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
def test_5_train_values_above_their_bounds_exit_2_naming_them_and_write_nothing(extra, names, tmp_path, capsys):
    out = tmp_path / "new" / "run"
    assert main(quick(out, "sac", *extra)) == 2
    err = one_line(capsys)
    for name in names:
        assert name in err, f"{name!r} not in {err!r}"
    assert not (tmp_path / "new").exists(), "a rejected run leaves no --out behind"


@pytest.mark.parametrize(("args", "names"), BAD_OTHER, ids=[" ".join(a[:2]) for a, _ in BAD_OTHER])
def test_5_other_commands_bounds_exit_2_naming_them(args, names, runs, tmp_path, capsys):
    args = [a.replace("{run}", str(runs / "sac")).replace("{tmp}", str(tmp_path)) for a in args]
    assert main(args) == 2
    err = one_line(capsys)
    for name in names:
        assert name in err, f"{name!r} not in {err!r}"
    assert list(tmp_path.iterdir()) == []


def test_5_a_rejected_env_config_leaves_no_directory_from_python_either(tmp_path):
    with pytest.raises(ValueError, match="fog"):
        train("sac", "route03", 10, 0, tmp_path / "a" / "b", env_config={"fog": 1}, traffic="none")
    assert list(tmp_path.iterdir()) == []


def test_5_resume_with_the_default_sigma_prior_given_is_the_same_run(runs, tmp_path, capsys):
    run = _copy(runs, "sirl", tmp_path / "sirl")
    assert main(quick(run, "sirl", "--n-agents", "2", "--sigma-prior", "0.01", "--resume")) == 0
    assert "already complete" in capsys.readouterr().out
    assert main(quick(run, "sirl", "--n-agents", "2", "--sigma-prior", "0.02", "--resume")) == 2
    err = one_line(capsys)
    assert "sigma_psi" in err and "0.02" in err and "0.01" in err, err


# -- 6. the Python API -------------------------------------------------------------------------------
@pytest.mark.parametrize("config", [[1, 2], "route03", ("route", "route03"), 3])
def test_6_a_config_that_is_not_a_dict_is_a_value_error_naming_config(config):
    import sirl  # noqa: F401

    with pytest.raises(ValueError, match="config"):
        gym.make("sirl/Town-v0", config=config)


@pytest.mark.parametrize("key", ["traffic", "weather", "render_view"])
def test_6_an_unhashable_name_is_a_value_error_naming_the_key(key):
    import sirl  # noqa: F401

    with pytest.raises(ValueError, match=key):
        gym.make("sirl/Town-v0", config={key: ["light"]})


def test_6_stepping_after_terminated_raises_instead_of_paying_the_bonus_again():
    import sirl  # noqa: F401

    env = gym.make("sirl/Town-v0", config={"route": "route03", "traffic": "none", "termination_deviation_m": 0.5})
    env.reset(seed=0)
    for _ in range(300):
        _, _, terminated, truncated, info = env.step(np.array([1.0, 1.0]))
        if terminated or truncated:
            break
    assert terminated, "drove off the route"
    total = info["metrics"]["total_reward"]
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.array([0.0, 0.0]))
    assert env.unwrapped.m["total_reward"] == total
    env.reset(seed=1)
    env.step(np.array([0.0, 0.5]))  # a new episode steps again


def test_6_a_bad_config_in_reset_options_leaves_the_previous_config_installed():
    import sirl  # noqa: F401

    env = gym.make("sirl/Town-v0", config={"route": "route03", "traffic": "none"})
    env.reset(seed=0)
    for bad in ({"route": ["A1", "ZZ9"]}, {"fog": 1}, {"obstacles": 10**20}, [1, 2]):
        with pytest.raises(ValueError):
            env.reset(seed=0, options={"config": bad})
        assert env.unwrapped.config["route"] == "route03"
        _, info = env.reset(seed=0)  # works again
        assert info["route"] == "route03"


# -- 7. checkpoint checksums ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["env.pkl", "state.npz", "model.zip"])
def test_7_four_overwritten_bytes_in_a_checkpoint_are_refused_naming_the_file(name, runs, tmp_path, capsys):
    run = _copy(runs, "crashed", tmp_path / "crashed")
    path = checkpoint.latest(run) / name
    data = bytearray(path.read_bytes())
    mid = len(data) // 2
    data[mid : mid + 4] = bytes(255 - b for b in data[mid : mid + 4])
    path.write_bytes(bytes(data))
    assert main(quick(run, "sac", "--checkpoint-every", "10", "--resume")) == 2
    err = one_line(capsys)
    assert name in err and "sha256" in err and "step_000000020" in err, err
    assert not (run / "model.zip").exists()


def test_7_checkpoints_carry_their_sums_and_a_clean_one_resumes(runs, tmp_path):
    run = _copy(runs, "crashed", tmp_path / "crashed")
    sums = (checkpoint.latest(run) / "SHA256SUMS").read_text()
    assert all(name in sums for name in checkpoint.FILES), sums
    assert main(quick(run, "sac", "--checkpoint-every", "10", "--resume")) == 0
    assert (run / "model.zip").exists()


def test_pid_in_lock_file_while_held(tmp_path):
    from sirl.common.runlock import LOCK_NAME, RunDirBusy, hold

    with hold(tmp_path / "r") as lock:
        assert lock.name == LOCK_NAME and lock.read_text().strip() == str(os.getpid())
        with pytest.raises(RunDirBusy, match=str(os.getpid())), hold(tmp_path / "r"):
            pass
    assert (tmp_path / "r" / LOCK_NAME).read_text() == "", "released: nothing stale"
