"""The archive proves its integrity (RELIABILITY.md, part three, A): every archived file is listed with its SHA-256
in ``data/PROFILE/runs/SHA256SUMS``, written by the code that archives, and every read of the archive checks it.
A file changed, missing, not listed or truncated is an ``InputError`` naming the run and the file (exit 2 from the
command line), never used or dropped silently."""

from __future__ import annotations

import gzip
import hashlib
import shutil
from pathlib import Path
from types import SimpleNamespace

import pytest

from sirl.errors import InputError
from sirl.experiments import StudyRun, archive

ROOT = Path(__file__).resolve().parents[1]
RUN = "sirl_route00_s1_0123456789ab"


def _spec(name: str):
    return SimpleNamespace(name=lambda: name)


@pytest.fixture
def store(tmp_path):
    """Two finished runs (seeds 0 and 1, ten evaluation episodes each) archived by :func:`archive.save`."""
    runs, specs = tmp_path / "runs", []
    for seed in (0, 1):
        d = runs / f"sirl_route00_s{seed}_0123456789ab"
        d.mkdir(parents=True)
        (d / "eval.csv").write_text("seed,total_reward\n" + "".join(f"{seed},{i}\n" for i in range(10)))
        (d / "result.json").write_text('{"eval_episodes": 10}')
        specs.append(_spec(d.name))
    assert archive.save(specs, runs, tmp_path / "archive") == [s.name() for s in specs]
    return SimpleNamespace(specs=specs, runs=runs, archive=tmp_path / "archive", fresh=tmp_path / "fresh")


def _tabulate(store):
    """What ``make tables`` does: every run from the archive alone (``StudyRun.compute("archive")``)."""
    tiny = SimpleNamespace(name="tiny", profile=SimpleNamespace(name="smoke"))
    return StudyRun(tiny, store.specs, store.fresh, store.fresh, store.fresh, store.archive).compute("archive")


def _refused(store, what: str) -> str:
    with pytest.raises(InputError) as e:
        _tabulate(store)
    assert e.value.args[0].count("\n") == 0 and RUN in str(e.value) and what in str(e.value), str(e.value)
    return str(e.value)


def test_a_rewritten_archived_file_is_refused_naming_the_run_and_the_file(store):
    """Before: the study's numbers changed silently."""
    eval_gz = store.archive / RUN / "eval.csv.gz"
    eval_gz.write_bytes(gzip.compress(b"seed,total_reward\n1,1000\n"))
    msg = _refused(store, "'eval.csv.gz' does not match its sha256 in SHA256SUMS")
    assert str(store.archive) in msg
    assert not (store.fresh / RUN / "eval.csv").exists(), "nothing of the archive restored"


def test_a_deleted_archived_file_is_refused_not_dropped(store):
    """Before: the run was restored without its episodes (720 rows became 700)."""
    (store.archive / RUN / "eval.csv.gz").unlink()
    _refused(store, "'eval.csv.gz' is listed in SHA256SUMS but missing")


def test_a_file_the_manifest_does_not_list_is_refused(store):
    (store.archive / RUN / "eval_rl_only_5.csv.gz").write_bytes(gzip.compress(b"seed\n1\n"))
    _refused(store, "'eval_rl_only_5.csv.gz' is not listed in SHA256SUMS")
    (store.archive / RUN / "eval_rl_only_5.csv.gz").unlink()
    shutil.copytree(store.archive / RUN, store.archive / "sirl_route00_s9_planted")  # a run nobody archived
    with pytest.raises(InputError, match=r"run 'sirl_route00_s9_planted': file 'eval\.csv\.gz' is not listed"):
        _tabulate(store)


def test_a_truncated_gzip_is_an_input_error_naming_the_file(store):
    """Before: an EOFError naming no file stopped the tabulation."""
    gz = store.archive / RUN / "eval.csv.gz"
    gz.write_bytes(gz.read_bytes()[:-12])
    _refused(store, "'eval.csv.gz' does not match its sha256")
    from sirl.experiments import manifest

    manifest.update(store.archive, RUN, ["eval.csv.gz"])  # listed as it is: archived truncated
    _refused(store, "'eval.csv.gz' is not a readable gzip (EOFError")


def test_the_grid_command_exits_2_with_one_line_naming_the_run_and_the_file(tmp_path, monkeypatch, capsys):
    from sirl.experiments.__main__ import main

    store = tmp_path / "data" / "smoke" / "runs"
    shutil.copytree(ROOT / "data" / "paper" / "runs", store)
    run = sorted(p for p in store.iterdir() if p.is_dir())[0]
    (run / "eval.csv.gz").write_bytes(gzip.compress(b"changed\n"))
    monkeypatch.chdir(tmp_path)  # the figures folder the command makes (relative) there
    argv = ["table1", "--profile", "smoke", "--archive-only", "--runs-dir", str(tmp_path / "runs")]
    assert main([*argv, "--data-dir", str(tmp_path / "data")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"run {run.name!r}: file 'eval.csv.gz' does not match" in err, err


def _listed(root: Path) -> dict[str, str]:
    lines = (root / "SHA256SUMS").read_text().splitlines()
    return {line[66:]: line[:64] for line in lines}


@pytest.mark.parametrize("profile", ["quick", "paper"])
def test_the_committed_archives_are_listed_file_by_file(profile):
    """``data/PROFILE/runs/SHA256SUMS``: a line per archived file (``sha256sum -c`` format), each sum right."""
    root = ROOT / "data" / profile / "runs"
    files = {f.relative_to(root).as_posix() for run in root.iterdir() if run.is_dir() for f in run.iterdir()}
    sums = _listed(root)
    assert set(sums) == files
    assert all(hashlib.sha256((root / k).read_bytes()).hexdigest() == v for k, v in sums.items())


def test_archiving_writes_the_manifest_and_adds_to_it(store):
    """A run archived (now, or by the paper grid later) and a file added to it later are listed at once."""
    sums = _listed(store.archive)
    assert sorted(sums) == sorted(f"{s.name()}/{n}" for s in store.specs for n in ("eval.csv.gz", "result.json.gz"))
    (store.runs / RUN / "eval_rl_only_2.csv").write_text("seed\n1\n")  # driven after the run was archived
    assert archive.save(store.specs, store.runs, store.archive) == [RUN]
    assert f"{RUN}/eval_rl_only_2.csv.gz" in _listed(store.archive)
    assert archive.restore(store.specs, store.fresh, store.archive) == [s.name() for s in store.specs]
    assert (store.fresh / RUN / "eval_rl_only_2.csv").read_text() == "seed\n1\n"


def test_a_save_stopped_before_its_manifest_lines_is_completed_by_the_next(store):
    from sirl.experiments import manifest

    sums = manifest.read(store.archive)
    manifest.write(store.archive, {k: v for k, v in sums.items() if not k.startswith(RUN)})  # the lines not written
    _refused(store, "is not listed")
    archive.save(store.specs, store.runs, store.archive)  # what the next grid command does first
    assert manifest.read(store.archive) == sums
    (store.archive / RUN / "eval.csv.gz").write_bytes(gzip.compress(b"changed\n"))
    manifest.write(store.archive, {k: v for k, v in sums.items() if not k.startswith(RUN)})
    archive.save(store.specs, store.runs, store.archive)
    assert f"{RUN}/eval.csv.gz" not in manifest.read(store.archive), "only the bytes it would write are listed"
    (store.archive / RUN / "result.json.gz").unlink()  # a run folder without its last file: archived anew
    assert archive.save(store.specs, store.runs, store.archive) == [RUN]
    assert manifest.read(store.archive) == sums, "its lines those of the files written now"


def test_the_manifest_command_lists_an_older_archive_but_never_a_changed_file(store, capsys):
    from sirl.experiments import manifest

    (store.archive / "SHA256SUMS").unlink()  # archived by code older than the manifest
    with pytest.raises(
        InputError, match=r"\(there is no SHA256SUMS: `python -m sirl.experiments.archive manifest DIR`"
    ):
        _tabulate(store)
    assert archive.main(["manifest", str(store.archive)]) == 0
    assert not manifest.problems(store.archive)
    (store.archive / RUN / "eval.csv.gz").write_bytes(gzip.compress(b"changed\n"))
    assert archive.main(["manifest", str(store.archive)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"run {RUN!r}: file 'eval.csv.gz' does not match" in err, err
