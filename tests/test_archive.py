"""The runs' results kept in the repository: a grid's finished runs survive the loss of the runs cache, and the
tables made from the restored runs are those of the originals."""

from __future__ import annotations

import gzip
import json
import shutil
from types import SimpleNamespace

import pandas as pd
import pytest

from sirl.errors import InputError
from sirl.experiments import archive, manifest, probes
from sirl.runner import eval_episodes, is_done, run_grid, spec, training_episodes

SHORT = {"time_limit_s": 6.0}  # 60-step episodes
SMALL = {"learning_starts": 40, "net_arch": [32, 32], "n_agents": 2}


@pytest.fixture(scope="module")
def grid(tmp_path_factory):
    """A finished SIRL run and a finished expert run in one cache, and a SIRL run that never started."""
    root = tmp_path_factory.mktemp("runs")
    done = [spec("sirl", "route00", 0, 130, env_config=SHORT, hyper=SMALL, eval_episodes=1, traffic="light"),
            spec("sparse-expert", "route00", 0, env_config=SHORT, eval_episodes=1, traffic="light")]  # fmt: skip
    run_grid(done, root, workers=1, progress=False)
    probes.rl_only_evals(done, root, 1)  # the ensemble-alone episodes, cached beside eval.csv
    probes.penalised_where_runs(done, root, 1)  # where the penalised steps fall, cached beside eval.csv
    never = spec("sirl", "route00", 1, 130, env_config=SHORT, hyper=SMALL, eval_episodes=1, traffic="light")
    return root, done, never


def test_save_keeps_the_small_files_of_finished_runs_only(grid, tmp_path):
    root, done, never = grid
    saved = archive.save([*done, never], root, tmp_path)
    assert saved == [s.name() for s in done], "the run that never started is not archived"
    files = sorted(f.name for f in (tmp_path / done[0].name()).iterdir())
    small = ("run.json", "eval.csv", "episodes.csv", "first_episode_actions.csv", "eval_rl_only_1.csv",
             "penalised_where_1.csv", "result.json")  # fmt: skip
    assert files == sorted(f"{n}.gz" for n in small)
    assert not (tmp_path / done[0].name() / "model.zip.gz").exists(), "no models, checkpoints or logs"
    for f in (tmp_path / done[0].name()).iterdir():
        assert gzip.decompress(f.read_bytes()) == (root / done[0].name() / f.name[:-3]).read_bytes(), f.name
    again = {f: f.read_bytes() for f in tmp_path.rglob("*.gz")}
    assert archive.save(done, root, tmp_path) == [], "an archived run is left as it is"
    assert {f: f.read_bytes() for f in tmp_path.rglob("*.gz")} == again


def test_save_adds_the_ensemble_episodes_driven_after_the_run_was_archived(grid, tmp_path):
    root, done, _ = grid
    cache = tmp_path / "cache"
    shutil.copytree(root / done[0].name(), cache / done[0].name())
    archive.save(done[:1], cache, tmp_path / "archive")
    kept = {f.name: f.read_bytes() for f in (tmp_path / "archive" / done[0].name()).iterdir()}
    probes.rl_only_evals(done[:1], cache, 2)  # a longer rl-only evaluation, driven later from the model
    assert archive.save(done[:1], cache, tmp_path / "archive") == [done[0].name()]
    now = {f.name: f.read_bytes() for f in (tmp_path / "archive" / done[0].name()).iterdir()}
    assert set(now) - set(kept) == {"eval_rl_only_2.csv.gz"}
    assert {k: now[k] for k in kept} == kept, "the files archived before are left as they were"
    assert gzip.decompress(now["eval_rl_only_2.csv.gz"]) == (cache / done[0].name() / "eval_rl_only_2.csv").read_bytes()
    fresh = tmp_path / "fresh"
    archive.restore(done[:1], fresh, tmp_path / "archive")
    pd.testing.assert_frame_equal(probes.rl_only_evals(done[:1], fresh, 2), probes.rl_only_evals(done[:1], cache, 2))
    assert archive.save(done[:1], cache, tmp_path / "archive") == [], "nothing new: nothing added"


def test_penalised_where_runs_drive_the_runs_own_evaluation_episodes(grid):
    """The probe's episodes are each run's evaluation episodes (the sparse expert's driven by its prior's held
    command): the same TR and steps as its eval.csv; a run that never started is skipped."""
    root, done, never = grid
    where = probes.penalised_where_runs([*done, never], root, 1)
    evals = eval_episodes(done, root)
    assert sorted(where["method"]) == ["sirl", "sparse-expert"]
    merged = where.merge(evals, on=["method", "seed"], suffixes=("", "_eval"))
    assert len(merged) == 2
    assert merged["total_reward"].tolist() == pytest.approx(merged["total_reward_eval"].tolist())
    assert merged["steps"].tolist() == merged["steps_eval"].tolist()
    with pytest.raises(ValueError, match=r"episodes: bad value 0; allowed: an integer >= 1"):
        probes.penalised_where_runs(done, root, 0)


def test_fresh_evals_drive_episodes_no_evaluation_drives_paired_and_cached(grid, tmp_path):
    """Each run drives the episodes from its eval_seed() + offset on, the learner deployed as in eval.csv (same
    columns), the expert on the same seeds; cached beside eval.csv; a run that never started is skipped."""
    from sirl.evaluation import evaluate
    from sirl.runner import drive_expert

    cache, done, never = grid
    root = tmp_path / "runs"  # a copy: the module's runs keep their files as the other tests expect them
    for s in done:
        shutil.copytree(cache / s.name(), root / s.name())
    first = done[0].eval_seed() + 50
    fresh = probes.fresh_evals([*done, never], root, 2, offset=50)
    evals = eval_episodes(done, root)
    assert sorted(fresh["method"]) == ["sirl", "sirl", "sparse-expert", "sparse-expert"]
    for _, rows in fresh.groupby("method"):
        assert rows["seed"].tolist() == [first, first + 1] and rows["episode"].tolist() == [0, 1]
    assert not set(fresh["seed"]) & set(evals["seed"]), "none of the runs' evaluation episodes"
    assert set(fresh.columns) == set(evals.columns)
    learner = fresh[fresh["method"] == "sirl"]
    direct = evaluate(root / done[0].name(), "route00", 2, first)
    assert learner["total_reward"].tolist() == pytest.approx([r["total_reward"] for r in direct])
    expert = pd.read_csv(root / done[1].name() / "eval.csv")
    pd.testing.assert_frame_equal(pd.DataFrame(drive_expert(done[1])), expert, check_dtype=False,
                                  obj="the expert's eval.csv: drive_expert at the spec's seeds")  # fmt: skip
    cached = root / done[0].name() / "eval_fresh_50_2.csv"
    stamp = cached.stat().st_mtime_ns
    pd.testing.assert_frame_equal(probes.fresh_evals(done, root, 2, offset=50), fresh)
    assert cached.stat().st_mtime_ns == stamp, "a cached run is read, not driven again"
    for offset, episodes in ((19, 1), (90, 11), (True, 1), (50.0, 1)):
        with pytest.raises(ValueError, match=rf"offset: bad value {offset!r} \(with episodes {episodes}\)"):
            probes.fresh_evals(done, root, episodes, offset=offset)
    for workers in (0, True, 2.0):
        with pytest.raises(ValueError, match=rf"workers: bad value {workers!r}; allowed: None \(one per core\)"):
            probes.fresh_evals(done, root, 2, offset=50, workers=workers)


def test_cached_per_run_drives_in_worker_processes_as_in_one(grid, tmp_path):
    """workers=2 drives the uncached runs in two spawned processes: the same rows, written per run, as one."""
    cache, done, _ = grid
    roots = [tmp_path / "one", tmp_path / "two"]
    for root in roots:
        for s in done:
            shutil.copytree(cache / s.name(), root / s.name())
    one = probes.fresh_evals(done, roots[0], 1, offset=60)
    two = probes.fresh_evals(done, roots[1], 1, offset=60, workers=2)
    pd.testing.assert_frame_equal(two, one)
    assert all((roots[1] / s.name() / "eval_fresh_60_1.csv").exists() for s in done)


def test_save_gives_the_same_bytes_for_the_same_run(grid, tmp_path):
    root, done, _ = grid
    archive.save(done, root, tmp_path / "a")
    archive.save(done, root, tmp_path / "b")
    a = sorted((f.relative_to(tmp_path / "a"), f.read_bytes()) for f in (tmp_path / "a").rglob("*.gz"))
    b = sorted((f.relative_to(tmp_path / "b"), f.read_bytes()) for f in (tmp_path / "b").rglob("*.gz"))
    assert a == b and a, "gzip's time stamp is fixed, so re-archiving a run changes no committed byte"


def test_a_lost_cache_is_restored_to_the_same_tables(grid, tmp_path):
    root, done, never = grid
    archive.save(done, root, tmp_path / "archive")
    fresh = tmp_path / "fresh"
    assert archive.restore([*done, never], fresh, tmp_path / "archive") == [s.name() for s in done]
    assert all(is_done(s, fresh) for s in done) and not is_done(never, fresh)
    pd.testing.assert_frame_equal(eval_episodes(done, fresh), eval_episodes(done, root))
    pd.testing.assert_frame_equal(training_episodes(done, fresh), training_episodes(done, root))
    assert not (fresh / done[0].name() / "model.zip").exists()
    pd.testing.assert_frame_equal(probes.rl_only_evals(done, fresh, 1), probes.rl_only_evals(done, root, 1),
                                  obj="the cached ensemble-alone episodes of a run without its model")  # fmt: skip
    where = probes.penalised_where_runs
    pd.testing.assert_frame_equal(where(done, fresh, 1), where(done, root, 1), obj="the cached penalised-step split")
    assert archive.restore(done, fresh, tmp_path / "archive") == [], "a finished run is not restored again"
    # what runs next skips the restored runs: nothing is computed again
    results = [json.loads((fresh / s.name() / "result.json").read_text()) for s in done]
    assert run_grid(done, fresh, workers=1, progress=False) == results


def test_restore_keeps_the_cache_files_and_writes_result_last(grid, tmp_path):
    root, done, _ = grid
    s = done[1]
    archive.save([s], root, tmp_path / "archive")
    run = tmp_path / "cache" / s.name()
    run.mkdir(parents=True)
    (run / "eval.csv").write_text("kept\n")  # a file the cache has wins
    (tmp_path / "archive" / s.name() / "result.json.gz").unlink()  # an archive that lost its last file
    with pytest.raises(InputError, match=rf"run '{s.name()}': file 'result.json.gz' is listed in SHA256SUMS but "):
        archive.restore([s], tmp_path / "cache", tmp_path / "archive")
    assert not (run / "result.json").exists()
    archive.save([s], root, tmp_path / "archive2")
    assert archive.restore([s], tmp_path / "cache", tmp_path / "archive2") == [s.name()]
    assert (run / "eval.csv").read_text() == "kept\n" and (run / "result.json").exists()
    assert not list(run.glob(".*")), "no temporary file is left behind"


def test_the_grid_command_restores_and_archives(tmp_path, capsys, monkeypatch):
    """``python -m sirl.experiments --archive-only``: archives what another process finished, restores it into a
    lost cache, and computes nothing."""
    from sirl import experiments as X
    from sirl.experiments.__main__ import main

    dirs = {"runs_dir": str(tmp_path / "runs"), "data_dir": str(tmp_path / "data"), "figures_dir": str(tmp_path / "f")}
    s = X.study("table1", "smoke", **dirs)
    expert = next(sp for sp in s.specs if sp.method == "sparse-expert")
    run_grid([expert], s.runs, workers=1, progress=False)
    monkeypatch.chdir(tmp_path)  # the grid command's figures folder (relative) there, not in the repository
    argv = ["table1", "--profile", "smoke", "--runs-dir", dirs["runs_dir"], "--data-dir", dirs["data_dir"]]
    assert main([*argv, "--archive-only"]) == 0
    assert sorted(p.name for p in s.archive.iterdir() if p.is_dir()) == [expert.name()]
    assert (s.archive / "COVERAGE_table1.csv").is_file(), "what the study has in the archive, written at the stop"
    assert "0 restored" in capsys.readouterr().out
    (s.runs / expert.name() / "result.json").unlink()
    assert main([*argv, "--archive-only"]) == 0
    assert f"1 restored from {s.archive}" in capsys.readouterr().out and is_done(expert, s.runs)
    assert sum(is_done(sp, s.runs) for sp in s.specs) == 1, "nothing else was computed"
    assert X.study("table1", "smoke", **dirs).cached().specs == [expert]


def _drive_or_fail(s, run_dir):
    """A drive for the worker processes (module level, so it pickles): one row, or an error for the expert."""
    if not s.learns:
        raise RuntimeError(f"no episode for {s.method}")
    return [{"eval_route": s.route, "seed": 0}]


def test_cached_per_run_keeps_the_runs_that_finished_when_one_fails(grid, tmp_path):
    cache, done, _ = grid
    for s in done:
        shutil.copytree(cache / s.name(), tmp_path / s.name())
    with pytest.raises(RuntimeError, match="no episode for sparse-expert"):
        probes._cached_per_run(done, tmp_path, "probe.csv", _drive_or_fail, workers=2)
    assert (tmp_path / done[0].name() / "probe.csv").exists(), "the run that finished is kept"
    assert not (tmp_path / done[1].name() / "probe.csv").exists()


def _old_scheme(run_dir, archived: bool) -> None:
    """Rewrite a finished run's result.json as the key scheme before the run configuration wrote it: the flat
    spec (dicts as [key, value] pairs), and the name and key that scheme gave (asdict of the spec, less its tags)."""
    from sirl.common import runcode
    from sirl.runner import from_result

    path = run_dir / ("result.json.gz" if archived else "result.json")
    raw = gzip.decompress(path.read_bytes()) if archived else path.read_bytes()
    done = json.loads(raw)
    s = from_result(done)
    flat = {"method": s.method, "route": s.route, "seed": s.seed, "steps": s.steps, "sigma_psi": s.sigma_psi,
            "traffic": s.traffic, "eval_routes": list(s.routes), "eval_episodes": s.eval_episodes,
            "env_config": [[k, v] for k, v in s.config.env_args().items() if k not in ("route", "traffic")],
            "hyper": sorted([k, v] for k, v in s.config.agent.hyper.items())}  # fmt: skip
    key = runcode.key_of(flat)
    old = {k: v for k, v in done.items() if k not in ("config", "schema", "run_code_version", "tags")}
    old.update(spec={**flat, "tags": []}, key=key, name=f"{s.name().rsplit('_', 1)[0]}_{key}")
    blob = json.dumps(old).encode()
    path.write_bytes(gzip.compress(blob) if archived else blob)
    run_dir.rename(run_dir.with_name(old["name"]))


def test_rekey_renames_the_runs_of_the_older_scheme_once_and_keeps_their_files(grid, tmp_path):
    root, done, _ = grid
    archive.save(done, root, tmp_path / "a")
    expert = tmp_path / "a" / done[1].name()
    files = sorted(f.name for f in expert.iterdir())
    _old_scheme(expert, archived=True)
    other = tmp_path / "a" / done[0].name()  # a run of another run code: its key is not what this code gives
    _old_scheme(other, archived=True)
    [other] = [d for d in (tmp_path / "a").iterdir() if d.name.startswith("sirl_")]
    result = json.loads(gzip.decompress((other / "result.json.gz").read_bytes()))
    (other / "result.json.gz").write_bytes(gzip.compress(json.dumps({**result, "key": "0" * 12}).encode()))
    [old] = [d.name for d in (tmp_path / "a").iterdir() if d.name.startswith("sparse-expert_")]
    (tmp_path / "a" / manifest.SUMS).unlink()  # an archive of the older scheme, listed as it was committed
    manifest.bless(tmp_path / "a")
    assert old != done[1].name()
    assert archive.restore(done, tmp_path / "cache", tmp_path / "a") == [], "under their old names: lost"
    assert archive.rekey(tmp_path / "a") == [(old, done[1].name())]
    assert other.exists(), "another run code's run keeps its name"
    assert sorted(f.name for f in expert.iterdir()) == files
    result = json.loads(gzip.decompress((expert / "result.json.gz").read_bytes()))
    assert result["name"] == done[1].name() and result["schema"] == 1 and "spec" not in result
    assert archive.rekey(tmp_path / "a") == [], "once"
    log = (tmp_path / "a" / archive.RENAMED).read_text().splitlines()
    assert log[0] == "old,new" and log[1].endswith(f",{done[1].name()}") and len(log) == 2
    assert archive.restore(done, tmp_path / "cache2", tmp_path / "a") == [done[1].name()], "the manifest followed"
    assert not manifest.problems(tmp_path / "a")


def test_tabulating_from_the_archive_alone_names_the_runs_it_lacks(grid, tmp_path):
    from sirl.experiments import StudyRun

    root, done, never = grid
    archive.save(done, root, tmp_path / "archive")
    tiny = SimpleNamespace(name="tiny", profile=SimpleNamespace(name="smoke"))
    study = StudyRun(tiny, [*done, never], tmp_path / "cache", tmp_path, tmp_path, tmp_path / "archive")
    with pytest.raises(InputError, match=never.name()):
        study.compute("archive")
    assert not is_done(never, tmp_path / "cache"), "nothing computed"
    assert all(is_done(s, tmp_path / "cache") for s in done), "the archived runs restored"
    with pytest.raises(ValueError, match="compute"):
        study.compute("yes")


def test_coverage_lists_every_run_with_what_the_archive_holds_of_it(grid, tmp_path):
    root, done, never = grid
    archive.save(done, root, tmp_path)
    c = archive.coverage([*done, never], tmp_path)
    assert list(c["run"]) == [s.name() for s in [*done, never]] and list(c["archived"]) == [True, True, False]
    assert c["cpu"].iloc[0] and c["wall_s"].iloc[0] > 0 and c["cpu"].isna().iloc[2]
    assert list(c["eval_routes"]) == ["route00"] * 3


def test_the_cell_coverage_counts_the_archived_seeds_of_each_table_cell(tmp_path):
    """Table 2 in the smoke profile: a cell per sigma_psi run on route00 (0.1 and 0.01, and 0.01 read as a variance,
    sqrt 0.1 = 0.316; 0.01 as a variance is the run of 0.1), 2 seeds each; one seed of one cell archived (with 3
    training episodes) is counted there alone, and an expert's cell has no training episodes."""
    from sirl.experiments import study

    t2, t1 = (study(n, "smoke", tmp_path / "runs", tmp_path / "data") for n in ("table2", "table1"))
    first = t2.specs[0]
    (tmp_path / "archive" / first.name()).mkdir(parents=True)
    (tmp_path / "archive" / first.name() / "result.json.gz").write_bytes(
        gzip.compress(json.dumps({"training_episodes": 3}).encode())
    )
    cells = archive.cell_coverage({"table2": t2.specs, "table1": t1.specs}, tmp_path / "archive")
    assert list(cells.columns) == list(archive.CELL_COLUMNS)
    t2cells = cells[cells["table"] == "table2"].set_index("variant")
    assert list(t2cells.index) == ["sigma_psi=0.1", "sigma_psi=0.01", "sigma_psi=0.316228"]
    assert t2cells["n_seeds"].tolist() == [1, 0, 0] and t2cells["min_train_episodes"].iloc[0] == 3
    assert t2cells["train_steps"].eq(120).all() and t2cells["min_train_episodes"].iloc[1:].isna().all()
    expert = cells[(cells["table"] == "table1") & (cells["method"] == "sparse-expert")]
    assert len(expert) == 2 and expert["train_steps"].eq(0).all() and expert["min_train_episodes"].isna().all()


def test_the_grid_command_writes_the_cell_coverage_when_it_runs_a_paper_table(tmp_path):
    from sirl.experiments.__main__ import main

    assert main(["table2", "--profile", "smoke", "--archive-only", "--runs-dir", str(tmp_path / "runs"),
                 "--data-dir", str(tmp_path / "data")]) == 0  # fmt: skip
    cells = pd.read_csv(tmp_path / "data" / "smoke" / "coverage.csv")
    assert list(cells.columns) == list(archive.CELL_COLUMNS) and set(cells["table"]) == set(archive.PAPER_TABLES)
    assert cells["n_seeds"].eq(0).all(), "nothing archived"


def test_the_runs_a_study_keeps_the_weights_of_drive_once_restored(grid, tmp_path):
    from sirl.evaluation import evaluation_rows

    root, done, _ = grid
    cache = tmp_path / "cache"
    for s in done:
        shutil.copytree(root / s.name(), cache / s.name())
    learner, expert = done
    assert archive.save(done, cache, tmp_path / "archive", {learner.name(), expert.name()}) == [s.name() for s in done]
    kept = tmp_path / "archive" / learner.name() / "policy.pt.gz"
    assert kept.is_file() and f"{learner.name()}/policy.pt.gz" in manifest.read(tmp_path / "archive")
    assert not (tmp_path / "archive" / expert.name() / "policy.pt.gz").exists(), "an expert has no weights"
    assert archive.restore(done, tmp_path / "restored", tmp_path / "archive") == [s.name() for s in done]
    run = tmp_path / "restored" / learner.name()
    assert (run / "policy.pt").is_file() and not (run / "model.zip").exists()
    assert evaluation_rows(run, episodes=1, seed=5) == evaluation_rows(cache / learner.name(), episodes=1, seed=5)
    assert len(probes.rl_only_evals([learner], tmp_path / "restored", 3)) == 3, "new evaluations from the weights"


def test_a_run_whose_weights_cannot_be_exported_is_archived_without_them(grid, tmp_path, monkeypatch, capsys):
    import sirl.training

    root, done, _ = grid
    cache = tmp_path / "cache"
    shutil.copytree(root / done[0].name(), cache / done[0].name())

    def broken(*a, **k):
        raise ValueError("unreadable model.zip")

    monkeypatch.setattr(sirl.training, "export_policy", broken)
    assert archive.save(done[:1], cache, tmp_path / "archive", {done[0].name()}) == [done[0].name()]
    assert (tmp_path / "archive" / done[0].name() / "result.json.gz").is_file()
    assert not (tmp_path / "archive" / done[0].name() / "policy.pt.gz").exists()
    assert "its weights are not kept (ValueError: unreadable model.zip)" in capsys.readouterr().err


def test_a_study_keeps_weights_of_its_profiles_routes_only(tmp_path):
    from sirl.experiments import config

    shutil.copytree(config.CONFIGS, tmp_path / "configs")
    path = tmp_path / "configs" / "studies" / "table1.yaml"
    assert config.load_study("table1", "smoke", tmp_path / "configs").weights == ("route00",)
    path.write_text(path.read_text().replace("weights: first", "weights: [route09]"))
    with pytest.raises(InputError, match=r"table1.yaml: weights: bad value \['route09'\]; allowed: 'first' or a list"):
        config.load_study("table1", "smoke", tmp_path / "configs")
