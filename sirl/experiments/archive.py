"""The runs' results kept in the repository, so that a grid computed over several sessions survives the loss of
its runs cache (a fresh machine, a fresh clone).

The runs cache (``runs/PROFILE/NAME/``) holds each finished run's model, checkpoints and TensorBoard logs beside
the small files the tables are made of. :func:`save` copies those small files (:data:`FILES`, gzipped) to
``data/PROFILE/runs/NAME/``; :func:`restore` copies them back into a cache that lacks the run, which makes the run
finished there (its ``result.json``) without its model. A run's name carries the hash of its spec and of the code
behind it (:func:`sirl.common.spec.key_of`), so an archived run is only ever restored for the same configuration at the
same run code (:func:`rekey` renames the runs of an older key scheme). What needs the model (renders,
:func:`~sirl.experiments.probes.ensemble_spread`, a new
``rl_only_evals``, ``penalised_where_runs`` or ``fresh_evals`` length) skips a restored run.

Every file archived is listed with its SHA-256 in the archive's manifest (:mod:`sirl.experiments.manifest`,
``data/PROFILE/runs/SHA256SUMS``); :func:`restore` checks the whole archive against it before it copies anything.
"""

from __future__ import annotations

import gzip
import io
import shutil
import tempfile
import zlib
from pathlib import Path

from sirl.common.atomic import DIR_MODE, write_bytes_atomic
from sirl.errors import InputError
from sirl.experiments import manifest

# what the tables read of a run (``result.json`` last: it marks the run finished)
FILES = (
    "run.json",
    "eval.csv",
    "episodes.csv",
    "first_episode_actions.csv",
    "eval_rl_only_*.csv",
    "penalised_where_*.csv",
    "eval_fresh_*.csv",
    "policy.pt",  # the actor weights, of the runs a study keeps them of (its ``weights``: :func:`save`)
    "result.json",
)
DONE = "result.json"


def _files(run_dir: Path) -> list[Path]:
    """The run's files of :data:`FILES` that exist, in that order."""
    out = []
    for pattern in FILES:
        out += sorted(run_dir.glob(pattern)) if "*" in pattern else [run_dir / pattern]
    return [f for f in out if f.is_file()]


def _gzip(f: Path) -> bytes:
    """``f`` as the bytes of ``FILE.gz``, with time stamp 0: the same run gives the same bytes."""
    return _gzip_bytes(f.name, f.read_bytes())


def _gzip_bytes(name: str, data: bytes) -> bytes:
    """``data`` as the bytes of ``NAME.gz``, with time stamp 0."""
    buf = io.BytesIO()
    with gzip.GzipFile(f"{name}.gz", "wb", fileobj=buf, mtime=0) as out:
        out.write(data)
    return buf.getvalue()


def _listed(archive: Path, src: Path, dst: Path) -> list[str]:
    """The files of the archived run ``dst`` that the manifest lacks and that are what :func:`save` writes from the
    finished run ``src`` (the same bytes): a save stopped between a run's folder and its manifest lines."""
    sums, out = manifest.read(archive), []
    for f in sorted(dst.glob("*.gz")):
        origin = src / f.name[: -len(".gz")]
        if f"{dst.name}/{f.name}" not in sums and origin.is_file() and f.read_bytes() == _gzip(origin):
            out.append(f.name)
    return out


def save(specs, runs: str | Path, archive: str | Path, weights: set[str] | frozenset = frozenset()) -> list[str]:
    """Copy each finished run of ``specs`` in ``runs`` to ``archive/NAME/`` (every file of :data:`FILES` it has,
    as ``FILE.gz``), listing each file in the archive's manifest (:mod:`sirl.experiments.manifest`). Of a run
    already archived, only the files the archive lacks are added (the ensemble-alone episodes driven after the run
    was archived); the archived ones are left as they are. The runs named in ``weights`` keep their actor weights
    too (``policy.pt``, :func:`sirl.training.export_policy`, where the run's model is there), so that a restored
    run drives (``sirl evaluate``) without retraining. Returns the names of the runs archived or added to now."""
    runs, archive, saved = Path(runs), Path(archive), []
    for s in specs:
        src, dst = runs / s.name(), archive / s.name()
        if not (src / DONE).is_file():
            continue
        if s.name() in weights and (not (dst / f"{DONE}.gz").is_file()  # the weights of the very run archived
                                    or (dst / f"{DONE}.gz").read_bytes() == _gzip(src / DONE)):  # fmt: skip
            _export_weights(src)
        if (dst / f"{DONE}.gz").is_file():
            new = [f for f in _files(src) if not (dst / f"{f.name}.gz").is_file()]
            for f in new:
                write_bytes_atomic(dst / f"{f.name}.gz", _gzip(f))
            unlisted = _listed(archive, src, dst)
            if unlisted:
                manifest.update(archive, dst.name, unlisted)
            saved += [s.name()] if new else []
            continue
        archive.mkdir(parents=True, exist_ok=True)
        for stale in archive.glob(f".{dst.name}.*{manifest.PARTIAL}"):  # left by a save that was stopped
            shutil.rmtree(stale, ignore_errors=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{dst.name}.", suffix=manifest.PARTIAL, dir=archive))
        tmp.chmod(DIR_MODE)
        for f in _files(src):
            write_bytes_atomic(tmp / f"{f.name}.gz", _gzip(f))
        shutil.rmtree(dst, ignore_errors=True)
        tmp.rename(dst)
        manifest.update(archive, dst.name, sorted(f.name for f in dst.iterdir()), fresh=True)
        saved.append(s.name())
    return saved


def _export_weights(run: Path) -> None:
    """``run/policy.pt``, the actor weights of its ``model.zip`` (nothing where it has none, or has them already)."""
    import sys

    from sirl.common.atomic import atomic_path
    from sirl.training import POLICY_FILE, export_policy

    if (run / POLICY_FILE).is_file() or not (run / "model.zip").is_file():
        return
    try:
        with tempfile.TemporaryDirectory() as tmp:
            export_policy(run, tmp)
            with atomic_path(run / POLICY_FILE) as out:
                shutil.copyfile(Path(tmp) / POLICY_FILE, out)
    except Exception as e:  # a run's results are archived without its weights, never lost with them
        print(f"sirl: archive: run {run.name!r}: its weights are not kept ({type(e).__name__}: {e})", file=sys.stderr)


def _unzipped(path: Path) -> bytes:
    """An archived file's bytes, decompressed; an :class:`InputError` naming the run and the file when it is not
    a whole gzip."""
    try:
        return gzip.decompress(path.read_bytes())
    except (OSError, EOFError, zlib.error) as e:
        raise InputError(f"archive {str(path.parent.parent)!r}: run {path.parent.name!r}: file {path.name!r} is not "
                         f"a readable gzip ({type(e).__name__}: {e})") from None  # fmt: skip


def restore(specs, runs: str | Path, archive: str | Path) -> list[str]:
    """Copy each run of ``specs`` that ``archive`` holds and ``runs`` has not finished into ``runs/NAME/``
    (``result.json`` last, so an interrupted restore leaves the run unfinished). A file the cache already has is
    kept. The whole archive is checked against its manifest first (:func:`sirl.experiments.manifest.verify`: an
    :class:`InputError` naming the run and the file that changed, is missing or is not listed). Returns the names
    of the runs restored."""
    runs, archive, restored = Path(runs), Path(archive), []
    manifest.verify(archive)
    for s in specs:
        src, dst = archive / s.name(), runs / s.name()
        if not (src / f"{DONE}.gz").is_file() or (dst / DONE).is_file():
            continue
        dst.mkdir(parents=True, exist_ok=True)
        names = [f.name[: -len(".gz")] for f in sorted(src.glob("*.gz"))]
        for name in sorted(names, key=lambda n: n == DONE):
            if not (dst / name).exists():
                write_bytes_atomic(dst / name, _unzipped(src / f"{name}.gz"))
        restored.append(s.name())
    return restored


RENAMED = "RENAMED.csv"  # the archive's renames (old name, new name), kept beside its runs


def _read_result(run: Path) -> tuple[dict, bool]:
    """A run's ``result.json`` (archived: gzipped) and whether it was gzipped."""
    import json

    if (run / f"{DONE}.gz").is_file():
        return json.loads(_unzipped(run / f"{DONE}.gz")), True
    return json.loads((run / DONE).read_text()), False


def rekey(root: str | Path) -> list[tuple[str, str]]:
    """Rename every finished run in ``root`` (an archive, ``data/PROFILE/runs``, or a runs cache) whose name is not
    the one its configuration gives now (:meth:`sirl.runner.RunSpec.name`), rewriting its ``result.json`` in this
    schema (``config``, ``schema``, ``run_code_version``, ``key``, ``name``). Only a run whose recorded key is the
    one its own key scheme gives at this :data:`~sirl.common.runcode.RUN_CODE_VERSION` is renamed (anything else was
    computed by other run code, and keeps its name); a name already taken is an error. The renames are appended
    to ``root/RENAMED.csv``; returns them. An archive with a manifest is checked against it first, and its lines
    follow the runs renamed (the rewritten ``result.json.gz`` hashed again)."""
    import json

    from sirl.common import runcode
    from sirl.runner import from_result

    root, renames = Path(root), []
    sums = manifest.read(root)
    if sums:
        manifest.verify(root)
    for run in sorted(p for p in root.iterdir() if p.is_dir() and not p.name.endswith(".partial")):
        if not ((run / DONE).is_file() or (run / f"{DONE}.gz").is_file()):
            continue
        done, zipped = _read_result(run)
        s = from_result(done)
        if s.name() == run.name:
            continue
        if (
            "config" not in done
            and runcode.key_of({k: v for k, v in done["spec"].items() if k != "tags"}) != done["key"]
        ):
            continue  # computed at another run code version: not this code's run
        target = run.with_name(s.name())
        if target.exists():
            raise InputError(f"rekey: {run.name} would be renamed {target.name}, which {str(root)!r} already holds")
        new = {"schema": 1, "run_code_version": runcode.code_version(), "config": s.config.to_dict(),
               "tags": dict(s.tags), **{k: v for k, v in done.items() if k not in ("spec", "tags")},
               "key": s.key(), "name": s.name()}  # fmt: skip
        blob = json.dumps(new, indent=2).encode()
        if zipped:
            write_bytes_atomic(run / f"{DONE}.gz", _gzip_bytes(DONE, blob))
        else:
            write_bytes_atomic(run / DONE, blob)
        run.rename(target)
        renames.append((run.name, target.name))
        if sums:
            manifest.rename(root, run.name, target.name, [f"{DONE}.gz"] if zipped else [])
    if renames:  # appended: the file written afresh and renamed over the old (never written through a link)
        log = root / RENAMED
        old = log.read_bytes() if log.is_file() else b"old,new\r\n"  # csv's line ends, as written before
        write_bytes_atomic(log, old + "".join(f"{a},{b}\r\n" for a, b in renames).encode())
    return renames


def archived_result(archive: str | Path, spec) -> dict | None:
    """The archived ``result.json`` of ``spec``'s run, or None where the archive does not hold it."""
    import json

    done = Path(archive) / spec.name() / f"{DONE}.gz"
    return json.loads(_unzipped(done)) if done.is_file() else None


PAPER_TABLES = ("table1", "table2", "table3", "table4", "fig5", "fig6")  # the studies of the paper's elements
CELL_COLUMNS = ("table", "method", "variant", "route", "n_seeds", "eval_episodes", "train_steps",
                "min_train_episodes")  # fmt: skip


def cell_coverage(studies: dict, archive: str | Path):
    """What the archive holds of each table cell (``data/PROFILE/coverage.csv``): one row per study of ``studies``
    (``{name: its run specs}``) and method, variant and training route; ``n_seeds`` the seeds archived,
    ``eval_episodes`` the episodes per run and route its configuration drives, ``train_steps`` its budget, and
    ``min_train_episodes`` the fewest training episodes of its archived runs (empty for the experts)."""

    import pandas as pd

    rows = []
    for name, specs in studies.items():
        for s in specs:
            result = archived_result(archive, s)
            variant = dict(s.tags).get("variant") or (f"sigma_psi={s.sigma_psi:g}" if s.sigma_psi is not None else "")
            rows.append({"table": name, "method": s.method, "variant": variant,
                         "route": s.route, "seed": s.seed, "archived": result is not None,
                         "eval_episodes": s.eval_episodes, "train_steps": s.steps,
                         "train_episodes": (result or {}).get("training_episodes") if s.steps else None})  # fmt: skip
    if not rows:
        return pd.DataFrame(columns=list(CELL_COLUMNS))
    runs = pd.DataFrame(rows)
    runs["train_episodes"] = pd.to_numeric(runs["train_episodes"]).where(runs["archived"])
    cells = runs.groupby(["table", "method", "variant", "route"], sort=False).agg(
        n_seeds=("archived", "sum"), eval_episodes=("eval_episodes", "min"), train_steps=("train_steps", "max"),
        min_train_episodes=("train_episodes", "min")).reset_index()  # fmt: skip
    return cells[list(CELL_COLUMNS)]


def main(argv: list[str] | None = None) -> int:
    """``python -m sirl.experiments.archive rekey DIR...``: rename the runs of an older key scheme in each DIR.
    ``manifest DIR...``: list in each archive's manifest the files it lacks (runs archived by code older than the
    manifest), as they are now; a listed file that changed or is missing is an error (exit 2)."""
    import argparse
    import sys

    ap = argparse.ArgumentParser(prog="python -m sirl.experiments.archive", description=main.__doc__)
    ap.add_argument("command", choices=["rekey", "manifest"])
    ap.add_argument("dirs", nargs="+", help="archives (data/PROFILE/runs) or runs caches (runs/PROFILE)")
    args = ap.parse_args(argv)
    try:
        for d in args.dirs:
            if args.command == "rekey":
                print(f"{d}: {len(rekey(d))} runs renamed")
            else:
                print(f"{d}: {len(manifest.bless(d))} files listed in {manifest.SUMS}")
    except InputError as e:
        print(f"python -m sirl.experiments.archive: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


def coverage(specs, archive: str | Path):
    """What of ``specs`` the archive holds: a row per run (its name, method, variant, route, seed, env steps,
    evaluation routes and episodes, whether it is archived, and where it is, the CPU, wall time, commit and precision
    it ran with; the commit is recorded by runs finished since 2026-12-25, the archive's git log has the others')."""

    import pandas as pd

    rows = []
    for s in specs:
        found = archived_result(archive, s)
        result = found or {}
        rows.append({"run": s.name(), "method": s.method, "variant": dict(s.tags).get("variant"), "route": s.route,
                     "seed": s.seed, "steps": s.steps, "eval_routes": " ".join(s.routes),
                     "eval_episodes": s.eval_episodes, "archived": found is not None, "cpu": result.get("cpu"),
                     "wall_s": result.get("wall_s"), "commit": result.get("commit"),
                     "precision": result.get("precision")})  # fmt: skip
    return pd.DataFrame(rows)
