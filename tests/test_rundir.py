"""What ``sirl train --out`` may write into and remove (:mod:`sirl.common.rundir`): it never overwrites nor removes
what is not its own (``--resume``, ``--force``; the Python API alike), refuses protected directories before
anything, and says only what it wrote."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sirl.cli import main
from tests.helpers import QUICK_KW, one_line, quick_run, thesis, train, tree

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"


@pytest.mark.parametrize("flags", [[], ["--force"], ["--resume"]])
def test_a_directory_without_run_json_is_refused_and_nothing_in_it_removed(flags, tmp_path, capsys):
    d = thesis(tmp_path / "d")
    before = tree(d)
    assert main(quick_run(d, "sac", *flags)) == 2
    err = one_line(capsys)
    assert "holds no run" in err and "--resume" in err and "--force" in err, err
    assert tree(d) == before and sorted(p.name for p in d.iterdir()) == ["checkpoints", "episodes.csv", "model.zip"]


def test_the_python_api_refuses_a_directory_without_run_json_too(tmp_path):
    from sirl.errors import InputError

    d = thesis(tmp_path / "d")
    before = tree(d)
    with pytest.raises(InputError, match=r"holds no run .*resume=True.*force=True"):
        train("sac", "route03", 30, 1, d, **QUICK_KW)
    assert tree(d) == before


def test_a_run_is_replaced_only_with_force_and_only_its_own_files_go(runs, tmp_path, capsys):
    import shutil

    run = runs / "sac"
    d = tmp_path / "d"
    shutil.copytree(run, d)
    (d / "notes.txt").write_text("mine")
    (d / "checkpoints" / "mine").mkdir(parents=True)
    (d / "checkpoints" / "mine" / "x.txt").write_text("mine")
    (d / "eval.csv").write_text("an old evaluation\n")
    before = tree(d)
    capsys.readouterr()
    assert main(quick_run(d, "sac", "--seed", "2")) == 2
    err = one_line(capsys)
    assert "holds a run" in err and "--resume" in err and "--force" in err, err
    assert tree(d) == before, "refused: nothing changed"
    assert main(quick_run(d, "sac", "--seed", "2", "--force")) == 0
    assert json.loads((d / "run.json").read_text())["seed"] == 2
    assert (d / "notes.txt").read_text() == "mine" and (d / "checkpoints" / "mine" / "x.txt").read_text() == "mine"
    assert not (d / "eval.csv").exists(), "the old run's evaluation went with it"
    assert [p.name for p in (d / "tb").iterdir()] == ["sac_1"], "its TensorBoard run replaced, not added to"


def test_the_python_api_takes_force_as_the_command_line(runs, tmp_path):
    import shutil

    from sirl.errors import InputError

    run = runs / "sac"
    d = tmp_path / "d"
    shutil.copytree(run, d)
    with pytest.raises(InputError, match=r"holds a run .*resume=True.*force=True"):
        train("sac", "route03", 30, 2, d, **QUICK_KW)
    with pytest.raises(InputError, match="one of them"):
        train("sac", "route03", 30, 2, d, resume=True, force=True, **QUICK_KW)
    train("sac", "route03", 30, 2, d, force=True, **QUICK_KW)
    assert json.loads((d / "run.json").read_text())["seed"] == 2


@pytest.mark.parametrize("where", ["/", "home", "repo", "models", "models/route00_sirl_s0", "models/new"])
def test_protected_directories_are_refused_before_anything(where, monkeypatch, tmp_path):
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


def test_a_protected_directory_on_the_command_line_writes_nothing(monkeypatch, tmp_path, capsys):
    home = tmp_path / "home"
    (home / "x").mkdir(parents=True)
    monkeypatch.setenv("HOME", str(home))
    assert main(quick_run(home, "sac")) == 2
    assert "home directory" in one_line(capsys)
    assert sorted(p.name for p in home.iterdir()) == ["x"]
    new = MODELS / "new_run_of_the_front_door_test"
    assert main(quick_run(new, "sac")) == 2
    assert "shipped models" in one_line(capsys) and not new.exists()


def test_a_short_run_says_only_what_it_wrote(tmp_path, capsys):
    d = tmp_path / "d"
    assert main(quick_run(d, "sac", "--steps", "5")) == 0
    out = capsys.readouterr().out
    assert not (d / "episodes.csv").exists()
    assert "no episodes.csv" in out and "episodes.csv (" not in out, out
    assert main(quick_run(d, "sac", "--steps", "5", "--resume")) == 0
    out = capsys.readouterr().out
    assert "already complete" in out and "no episodes.csv" in out, out


def test_what_a_killed_write_of_a_run_file_left_is_the_runs_own(tmp_path):
    d = tmp_path / "d"
    d.mkdir()
    (d / ".run.json.999.tmp").write_text("{")  # a grid killed while it wrote run.json (sirl.common.atomic)
    (d / ".lock").touch()  # the runner's own lock
    train("sac", "route03", 30, 1, d, **QUICK_KW)
    assert not (d / ".run.json.999.tmp").exists() and (d / "model.zip").exists()


def test_resume_and_an_empty_directory_still_work(runs, tmp_path, capsys):
    run = runs / "sac"
    (tmp_path / "empty").mkdir()
    assert main(quick_run(tmp_path / "empty", "sac")) == 0
    assert main(quick_run(run, "sac", "--resume")) == 0
    assert "already complete" in capsys.readouterr().out
