"""No write at a fixed name follows a link (RELIABILITY.md, part three, B): the lock files are opened with
``O_NOFOLLOW``, temp files have unique names and are renamed onto the final one, a linked ``checkpoints`` is
refused."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from sirl.cli import main
from sirl.errors import InputError
from tests.helpers import train

KW = {"traffic": "none", "env_config": {"time_limit_s": 2}, "net_arch": [16, 16]}
PRECIOUS = b"precious\n"


def _victim(tmp_path: Path) -> Path:
    """A file outside the run that a planted link points to."""
    v = tmp_path / "victim.txt"
    v.write_bytes(PRECIOUS)
    return v


def _plant(link: Path, target: Path) -> Path:
    link.parent.mkdir(parents=True, exist_ok=True)
    link.symlink_to(target)
    return link


# -- B. links at fixed names -----------------------------------------------------------------------


def test_a_planted_writer_lock_link_is_refused_and_its_target_untouched(tmp_path):
    from sirl.common.runlock import hold

    victim = _victim(tmp_path)
    _plant(tmp_path / "D" / ".writer.lock", victim)
    with (
        pytest.raises(InputError, match=r"\.writer\.lock' \(the run's writer lock\): cannot be opened"),
        hold(tmp_path / "D"),
    ):
        pass
    assert victim.read_bytes() == PRECIOUS, "before: truncated, the pid written into it"
    (tmp_path / "D" / ".writer.lock").unlink()
    os.link(victim, tmp_path / "D" / ".writer.lock")  # a hard link: the same file under the lock's name
    with pytest.raises(InputError, match="not a plain file of its own"), hold(tmp_path / "D"):
        pass
    assert victim.read_bytes() == PRECIOUS


def test_the_stale_lock_is_still_taken_over(tmp_path, capsys):
    from sirl.common.runlock import hold

    (tmp_path / "D").mkdir()
    (tmp_path / "D" / ".writer.lock").write_text("999999999\n")  # left by a killed writer (the flock is gone)
    with hold(tmp_path / "D") as lock:
        assert lock.read_text() == f"{os.getpid()}\n"
    assert "stale lock of pid 999999999 (no longer running) taken over" in capsys.readouterr().err


def test_a_planted_runner_lock_link_is_refused(tmp_path):
    from sirl.runner import execute, spec

    victim = _victim(tmp_path)
    s = spec("sparse-expert", "route03", 0, traffic="none", env_config={"time_limit_s": 1.0}, eval_episodes=1)
    _plant(tmp_path / "runs" / s.name() / ".lock", victim)
    with pytest.raises(InputError, match=r"\.lock' \(the runner's lock of the run\)"):
        execute(s, tmp_path / "runs")
    assert victim.read_bytes() == PRECIOUS, "before: truncated"


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A 30-step SAC run trained with ``.model.tmp.zip`` (the old fixed temp name) planted as a link."""
    root = tmp_path_factory.mktemp("linked")
    victim = _victim(root)
    _plant(root / "D" / ".model.tmp.zip", victim)
    train("sac", "route03", 30, 1, root / "D", **KW)
    return root / "D", victim


def test_the_model_is_saved_through_a_fresh_temp_file_not_a_planted_link(trained):
    out, victim = trained
    assert victim.read_bytes() == PRECIOUS, "before: the model was written into the link's target"
    assert not (out / "model.zip").is_symlink() and (out / "model.zip").stat().st_size > 1000
    assert not [p.name for p in out.iterdir() if p.name.startswith(".model.zip.")], "no temp file left"


def test_a_linked_checkpoints_folder_is_refused(tmp_path):
    """A fresh directory holding only the link is not a run's (refused before anything), and in a run directory
    replaced with ``force`` the link is refused too: its target keeps what it holds, even entries named like
    checkpoints."""
    elsewhere = tmp_path / "elsewhere"
    (elsewhere / "step_000000010").mkdir(parents=True)
    _plant(tmp_path / "D" / "checkpoints", elsewhere)
    with pytest.raises(InputError, match=r"checkpoints|holds no run"):
        train("sac", "route03", 30, 1, tmp_path / "D", checkpoint_every=10, **KW)
    assert [p.name for p in elsewhere.iterdir()] == ["step_000000010"], "before: checkpoints written there"
    train("sac", "route03", 30, 1, tmp_path / "R", **KW)  # a run directory, then its checkpoints/ a link
    _plant(tmp_path / "R" / "checkpoints", elsewhere)
    with pytest.raises(InputError, match=r"checkpoints' is a link; allowed: a directory of the run's own"):
        train("sac", "route03", 30, 1, tmp_path / "R", checkpoint_every=10, force=True, **KW)
    assert [p.name for p in elsewhere.iterdir()] == ["step_000000010"], "its target is not the run's to clear"


def test_export_writes_no_file_through_a_planted_link(trained, tmp_path):
    from sirl.training import export_policy

    out, _ = trained
    victim = _victim(tmp_path)
    _plant(tmp_path / "E" / ".policy.pt.tmp", victim)  # the fixed temp name of before: a killed export's leftover
    export_policy(out, tmp_path / "E")
    assert victim.read_bytes() == PRECIOUS, "before: the weights written into the target"
    assert not any((tmp_path / "E" / n).is_symlink() for n in ("policy.pt", "run.json", "episodes.csv"))
    assert (tmp_path / "E" / "run.json").read_bytes() == (out / "run.json").read_bytes()
    for name in ("run.json", "episodes.csv"):  # a planted run.json is another run's: refused, nothing written
        _plant(tmp_path / "F" / name, victim)
    with pytest.raises(InputError, match="holds another run"):
        export_policy(out, tmp_path / "F")
    assert victim.read_bytes() == PRECIOUS


def test_render_writes_no_gif_through_a_planted_link(tmp_path, capsys):
    victim = _victim(tmp_path)
    _plant(tmp_path / "X.tmp.gif", victim)
    args = ["render", "--route", "route03", "--traffic", "none", "--seconds", "1", "--size", "64"]
    assert main([*args, "--out", str(tmp_path / "X.gif")]) == 0
    assert victim.read_bytes() == PRECIOUS, "before: the GIF written into the target"
    assert (tmp_path / "X.gif").read_bytes()[:6] == b"GIF89a" and not (tmp_path / "X.gif").is_symlink()


def test_atomic_writes_figures_and_adopted_files_follow_no_link(tmp_path):
    import matplotlib.pyplot as plt

    from sirl.common.atomic import write_json_atomic
    from sirl.plots import save_figure
    from sirl.runner import adopt_training

    victim = _victim(tmp_path)
    _plant(tmp_path / f".r.json.{os.getpid()}.tmp", victim)  # the temp name atomic writes used (pid: predictable)
    write_json_atomic(tmp_path / "r.json", {"a": 1})
    _plant(tmp_path / "fig.tmp.png", victim)
    save_figure(plt.figure(), tmp_path / "fig.png")
    donor, run = tmp_path / "donor", tmp_path / "run"
    donor.mkdir()
    (donor / "run.json").write_text("{}")
    _plant(run / ".run.json.adopt", victim)
    adopt_training(donor, run)
    assert victim.read_bytes() == PRECIOUS
    assert json.loads((tmp_path / "r.json").read_text()) == {"a": 1} and not (tmp_path / "r.json").is_symlink()
    assert not (tmp_path / "fig.png").is_symlink() and (run / "run.json").read_text() == "{}"
