"""What a user touches around run directories: one test (or a parametrised set) per numbered defect.

1. ``sirl train --out`` never overwrites nor removes what is not its own (``--resume``, ``--force``), and says only
what it wrote; 2. ``sirl export`` holds the run's writer lock and refuses its own run directory and another run's;
3. ``sirl drive`` and ``sirl evaluate`` end with a summary (mean, 95% Student-t interval), their JSON rounded;
4. ``sirl.load`` and the method classes' ``load`` take what ``sirl export`` writes (the shipped ``models/`` too).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sirl.cli import main
from tests.helpers import train

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
QUICK = ["--route", "route03", "--steps", "30", "--seed", "1", "--traffic", "none", "--env-config",
         '{"time_limit_s": 2}', "--net-arch", "16,16", "--no-progress"]  # fmt: skip
KW = {"traffic": "none", "env_config": {"time_limit_s": 2}, "net_arch": [16, 16]}


def quick(out, *extra: str, method: str = "sac") -> list[str]:
    """``sirl train`` of a 30-step run (one 20-step episode) into ``out``, ``extra`` options appended."""
    return ["train", "--method", method, *QUICK, "--out", str(out), *extra]


def one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


def tree(d: Path) -> dict[str, bytes]:
    """Every file under ``d`` (lock files aside) with its bytes."""
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file() and
            p.name != ".writer.lock"}  # fmt: skip


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    """A finished quick SAC run."""
    out = tmp_path_factory.mktemp("runs") / "sac"
    assert main(quick(out)) == 0
    return out


def thesis(d: Path) -> Path:
    """A directory that is no run but has the names of a run's files in it."""
    (d / "checkpoints" / "thesis").mkdir(parents=True)
    (d / "checkpoints" / "thesis" / "chapter1.tex").write_text("\\chapter{One}")
    (d / "model.zip").write_bytes(b"my own zip")
    (d / "episodes.csv").write_text("mine\n")
    return d


# -- 1. sirl train --out: never overwrites, never removes what is not its own ----------------------------------
@pytest.mark.parametrize("flags", [[], ["--force"], ["--resume"]])
def test_1_a_directory_without_run_json_is_refused_and_nothing_in_it_removed(flags, tmp_path, capsys):
    d = thesis(tmp_path / "d")
    before = tree(d)
    assert main(quick(d, *flags)) == 2
    err = one_line(capsys)
    assert "holds no run" in err and "--resume" in err and "--force" in err, err
    assert tree(d) == before and sorted(p.name for p in d.iterdir()) == ["checkpoints", "episodes.csv", "model.zip"]


def test_1_the_python_api_refuses_it_too(tmp_path):
    from sirl.errors import InputError

    d = thesis(tmp_path / "d")
    before = tree(d)
    with pytest.raises(InputError, match=r"holds no run .*resume=True.*force=True"):
        train("sac", "route03", 30, 1, d, **KW)
    assert tree(d) == before


def test_1_a_run_is_replaced_only_with_force_and_only_its_own_files_go(run, tmp_path, capsys):
    import shutil

    d = tmp_path / "d"
    shutil.copytree(run, d)
    (d / "notes.txt").write_text("mine")
    (d / "checkpoints" / "mine").mkdir(parents=True)
    (d / "checkpoints" / "mine" / "x.txt").write_text("mine")
    (d / "eval.csv").write_text("an old evaluation\n")
    before = tree(d)
    capsys.readouterr()
    assert main(quick(d, "--seed", "2")) == 2
    err = one_line(capsys)
    assert "holds a run" in err and "--resume" in err and "--force" in err, err
    assert tree(d) == before, "refused: nothing changed"
    assert main(quick(d, "--seed", "2", "--force")) == 0
    assert json.loads((d / "run.json").read_text())["seed"] == 2
    assert (d / "notes.txt").read_text() == "mine" and (d / "checkpoints" / "mine" / "x.txt").read_text() == "mine"
    assert not (d / "eval.csv").exists(), "the old run's evaluation went with it"
    assert [p.name for p in (d / "tb").iterdir()] == ["sac_1"], "its TensorBoard run replaced, not added to"


def test_1_the_python_api_takes_force_as_the_command_line(run, tmp_path):
    import shutil

    from sirl.errors import InputError

    d = tmp_path / "d"
    shutil.copytree(run, d)
    with pytest.raises(InputError, match=r"holds a run .*resume=True.*force=True"):
        train("sac", "route03", 30, 2, d, **KW)
    with pytest.raises(InputError, match="one of them"):
        train("sac", "route03", 30, 2, d, resume=True, force=True, **KW)
    train("sac", "route03", 30, 2, d, force=True, **KW)
    assert json.loads((d / "run.json").read_text())["seed"] == 2


@pytest.mark.parametrize("where", ["/", "home", "repo", "models", "models/route00_sirl_s0", "models/new"])
def test_1_protected_directories_are_refused_before_anything(where, monkeypatch, tmp_path):
    from sirl.common.rundir import check_train_out
    from sirl.errors import InputError

    home = tmp_path / "home"
    (home / "x").mkdir(parents=True)
    monkeypatch.setenv("HOME", str(home))
    out = {"/": Path("/"), "home": home, "repo": ROOT}.get(where, ROOT / where)
    with pytest.raises(InputError, match=r"filesystem root|home directory|repository root|shipped models"):
        check_train_out(out, cli=True)
    if where.startswith("models/"):  # a shipped model, or a new one beside them: with --force only
        check_train_out(out, force=True, cli=True)
    else:
        with pytest.raises(InputError, match="--force"):
            check_train_out(out, force=True, cli=True)


def test_1_a_protected_directory_on_the_command_line_writes_nothing(monkeypatch, tmp_path, capsys):
    home = tmp_path / "home"
    (home / "x").mkdir(parents=True)
    monkeypatch.setenv("HOME", str(home))
    assert main(quick(home)) == 2
    assert "home directory" in one_line(capsys)
    assert sorted(p.name for p in home.iterdir()) == ["x"]
    new = MODELS / "new_run_of_the_front_door_test"
    assert main(quick(new)) == 2
    assert "shipped models" in one_line(capsys) and not new.exists()


def test_1_a_short_run_says_only_what_it_wrote(tmp_path, capsys):
    d = tmp_path / "d"
    assert main(quick(d, "--steps", "5")) == 0
    out = capsys.readouterr().out
    assert not (d / "episodes.csv").exists()
    assert "no episodes.csv" in out and "episodes.csv (" not in out, out
    assert main(quick(d, "--steps", "5", "--resume")) == 0
    out = capsys.readouterr().out
    assert "already complete" in out and "no episodes.csv" in out, out


def test_1_what_a_killed_write_of_a_run_file_left_is_the_runs_own(tmp_path):
    d = tmp_path / "d"
    d.mkdir()
    (d / ".run.json.999.tmp").write_text("{")  # a grid killed while it wrote run.json (sirl.common.atomic)
    (d / ".lock").touch()  # the runner's own lock
    train("sac", "route03", 30, 1, d, **KW)
    assert not (d / ".run.json.999.tmp").exists() and (d / "model.zip").exists()


def test_1_resume_and_an_empty_directory_still_work(run, tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert main(quick(tmp_path / "empty")) == 0
    assert main(quick(run, "--resume")) == 0
    assert "already complete" in capsys.readouterr().out


# -- 2. sirl export --------------------------------------------------------------------------------------------
def test_2_export_into_its_own_run_directory_exits_2_saying_so(run, capsys):
    before = tree(run)
    assert main(["export", str(run), "--out", str(run)]) == 2
    err = one_line(capsys)
    assert "the run directory itself" in err and "run failed" not in err, err
    assert tree(run) == before


def test_2_export_refuses_another_runs_directory(run, tmp_path, capsys):
    other = tmp_path / "other"
    assert main(quick(other, "--seed", "3")) == 0
    before = tree(other)
    capsys.readouterr()
    assert main(["export", str(run), "--out", str(other)]) == 2
    assert "holds another run" in one_line(capsys)
    assert tree(other) == before
    assert main(["export", str(run), "--out", str(thesis(tmp_path / "t"))]) == 2
    assert "holds no run" in one_line(capsys)
    small = tmp_path / "small"
    assert main(["export", str(run), "--out", str(small)]) == 0
    assert main(["export", str(run), "--out", str(small)]) == 0, "an earlier export of the same run: written again"


def test_2_export_holds_the_runs_writer_lock(run, tmp_path, capsys):
    from sirl.common.runlock import hold

    with hold(run):  # as a training into it would
        assert main(["export", str(run), "--out", str(tmp_path / "small")]) == 2
        assert "in use by another process" in one_line(capsys)
    assert not (tmp_path / "small").exists()


# -- 3. the summary of drive and evaluate ----------------------------------------------------------------------
def significant(x: float) -> int:
    return len(f"{x:.15g}".replace("-", "").replace(".", "").lstrip("0").split("e")[0].rstrip("0"))


def test_3_drive_json_ends_with_the_summary_and_rounds_its_floats(capsys):
    from scipy import stats

    assert main(["drive", "--route", "route03", "--driver", "random", "--episodes", "3", "--seed", "5", "--json"]) == 0
    *rows, last = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["seed"] for r in rows] == [5, 6, 7]
    s = last["summary"]
    assert s["episodes"] == 3 and s["confidence"] == 0.95
    assert set(s["metrics"]) == {"total_reward", "route_completion", "collisions", "red_lights", "driving_score"}
    floats = [v for r in rows for v in r.values() if isinstance(v, float)]
    floats += [x for m in s["metrics"].values() for x in [m["mean"], *m["ci95"]]]
    assert floats and max(significant(x) for x in floats) <= 4
    rc = np.array([r["route_completion"] for r in rows])
    half = stats.t.ppf(0.975, 2) * rc.std(ddof=1) / math.sqrt(3)
    got = s["metrics"]["route_completion"]
    assert got["mean"] == pytest.approx(rc.mean(), rel=1e-3)
    assert got["ci95"] == pytest.approx([rc.mean() - half, rc.mean() + half], rel=1e-3, abs=1e-3)


def test_3_drive_and_evaluate_print_the_summary_after_the_table(run, capsys):
    assert main(["drive", "--route", "route03", "--driver", "random", "--episodes", "2", "--seed", "5"]) == 0
    out = capsys.readouterr().out
    assert "mean over 2 episodes with its 95% confidence interval (Student-t)" in out
    assert all(label in out for label in ("TR", "RC", "collisions", "red lights", "driving score"))
    assert main(["evaluate", str(run), "--json"]) == 0
    *rows, last = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert len(rows) == 1 and last["summary"]["episodes"] == 1
    assert last["summary"]["metrics"]["driving_score"]["ci95"] is None, "no interval from one episode"


def test_3_the_command_line_imports_no_statistics_before_it_needs_them():
    heavy = "('scipy.stats', 'sirl.experiments', 'torch')"
    code = f"import sys, sirl.cli; print(sorted(m for m in {heavy} if m in sys.modules))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]", done.stdout


# -- 4. sirl.load and the classes' load ------------------------------------------------------------------------
@pytest.mark.parametrize("path", ["route00_sirl_s0", "route00_sac_s0", "route00_sirl_s0/policy.pt"])
def test_4_sirl_load_gives_a_shipped_model_ready_to_drive(path):
    import sirl
    from sirl.training import load

    model = sirl.load(MODELS / path)
    reference, spec = load((MODELS / path) if (MODELS / path).is_dir() else (MODELS / path).parent)
    assert type(model).__name__ == {"sirl": "SIRL", "sac": "SAC"}[spec.agent.method] and model.policy_only
    obs = np.zeros(model.observation_space.shape, dtype=np.float32)
    a, b = model.policy.actor.state_dict(), reference.policy.actor.state_dict()
    assert all(np.array_equal(a[k].numpy(), b[k].numpy()) for k in a)
    mode = {"mode": "rl-only"} if spec.agent.method == "sirl" else {}  # no prior here: the ensemble alone
    assert model.predict(obs, deterministic=True, **mode)[0].shape == (2,)


def test_4_sirl_load_gives_a_full_run(run):
    import sirl

    model = sirl.load(run)
    assert type(model).__name__ == "SAC" and not getattr(model, "policy_only", False)
    assert sirl.load(run / "model.zip").num_timesteps == 30


def test_4_the_method_classes_load_what_export_writes(tmp_path):
    from sirl.agents import SIRL, ResidualSAC
    from sirl.errors import InputError

    model = SIRL.load(MODELS / "route00_sirl_s0" / "policy.pt")
    assert isinstance(model, SIRL) and model.policy_only
    assert isinstance(SIRL.load(MODELS / "route00_sirl_s0"), SIRL)
    with pytest.raises(InputError, match="'sac'"):
        ResidualSAC.load(MODELS / "route00_sac_s0")
    run = tmp_path / "sirl"
    train("sirl", "route03", 30, 1, run, n_agents=2, **KW)
    assert SIRL.load(run / "model.zip").num_timesteps == 30, "a zip: stable-baselines3's own load"


def test_4_import_sirl_stays_light():
    code = "import sys, sirl; sirl.load; print(sorted(m for m in ('torch', 'sirl.training') if m in sys.modules))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]", done.stdout
