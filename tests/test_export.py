"""``sirl export``: it holds the run's writer lock and refuses the run's own directory and another run's."""

from __future__ import annotations

from sirl.cli import main
from tests.helpers import one_line, quick_run, thesis, tree


def test_export_into_its_own_run_directory_exits_2_saying_so(runs, capsys):
    run = runs / "sac"
    before = tree(run)
    assert main(["export", str(run), "--out", str(run)]) == 2
    err = one_line(capsys)
    assert "the run directory itself" in err and "run failed" not in err, err
    assert tree(run) == before


def test_export_refuses_another_runs_directory(runs, tmp_path, capsys):
    run = runs / "sac"
    other = tmp_path / "other"
    assert main(quick_run(other, "sac", "--seed", "3")) == 0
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


def test_export_holds_the_runs_writer_lock(runs, tmp_path, capsys):
    from sirl.common.runlock import hold

    run = runs / "sac"
    with hold(run):  # as a training into it would
        assert main(["export", str(run), "--out", str(tmp_path / "small")]) == 2
        assert "in use by another process" in one_line(capsys)
    assert not (tmp_path / "small").exists()
