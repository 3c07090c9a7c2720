"""``python -m sirl.experiments STUDY... [--profile P] [--workers N] [--archive-only]``: compute the runs of studies,
seed-major, and archive the finished ones (:mod:`sirl.experiments.archive`)."""

from __future__ import annotations

import argparse
import sys

from sirl.errors import InputError
from sirl.experiments import archive, study, write_table
from sirl.experiments.config import DEFAULT_PROFILE
from sirl.experiments.grids import seed_major
from sirl.runner import run_grid


def _workers(text: str) -> int:
    """``--workers``: an integer >= 1."""
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"bad value {text!r}; allowed: an integer >= 1")
    return n


def main(argv: list[str] | None = None) -> int:
    """Compute the runs of the studies (each run once), seed-major (:func:`sirl.experiments.grids.seed_major`),
    into ``runs/PROFILE``; the notebooks then tabulate them."""
    ap = argparse.ArgumentParser(prog="python -m sirl.experiments", description=main.__doc__)
    ap.add_argument("studies", nargs="+", help="study names (configs/studies/NAME.yaml)")
    ap.add_argument("--profile", default=DEFAULT_PROFILE, help="configs/profiles.yaml (default: %(default)s)")
    ap.add_argument("--workers", type=_workers, default=None, help="processes (default: one per core)")
    ap.add_argument("--runs-dir", default="runs", help="the runs cache (relative: to the repository root)")
    ap.add_argument("--data-dir", default="data", help="the tables' folder, with the runs' archive in PROFILE/runs/")
    ap.add_argument("--archive-only", action="store_true",
                    help="compute nothing: archive the finished runs (data/PROFILE/runs/) and stop")  # fmt: skip
    args = ap.parse_args(argv)
    # a bad study or profile, or an archive that differs from its manifest (naming the run and the file): one
    # line and exit 2, before anything runs. The finished runs are archived first (completing a save that was
    # stopped), then the archive is checked and restored.
    try:
        runs = [study(name, args.profile, args.runs_dir, args.data_dir) for name in args.studies]
        specs = seed_major(list(dict.fromkeys(s for r in runs for s in r.specs)))
        weights = set().union(*(r.weighted() for r in runs))  # the actor weights each study keeps
        early = archive.save(specs, runs[0].runs, runs[0].archive, weights)
        restored = archive.restore(specs, runs[0].runs, runs[0].archive)
    except InputError as e:
        print(f"python -m sirl.experiments: error: {e}", file=sys.stderr)
        return 2
    print(f"{len(specs)} runs of {', '.join(args.studies)} ({args.profile}) in {runs[0].runs}; "
          f"{len(restored)} restored from {runs[0].archive}", flush=True)  # fmt: skip
    try:
        if not args.archive_only:
            run_grid(specs, runs[0].runs, workers=args.workers, progress=False,
                     checkpoint_every=runs[0].profile.checkpoint_every)  # fmt: skip
    finally:
        saved = early + archive.save(specs, runs[0].runs, runs[0].archive, weights)
        print(f"{len(saved)} runs archived in {runs[0].archive}", flush=True)
        for r in runs:  # what each study has in the archive, with the CPU and wall time of each run
            write_table(archive.coverage(r.specs, r.archive), r.archive / f"COVERAGE_{r.study.name}.csv")
        if set(args.studies) & set(archive.PAPER_TABLES):  # and each cell of the paper's tables
            tables = [study(name, args.profile, args.runs_dir, args.data_dir) for name in archive.PAPER_TABLES]
            cells = archive.cell_coverage({r.study.name: r.specs for r in tables}, runs[0].archive)
            write_table(cells, runs[0].data / "coverage.csv")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
