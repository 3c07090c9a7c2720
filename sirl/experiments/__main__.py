"""``python -m sirl.experiments STUDY... [--profile P] [--workers N]``: compute the runs of studies, seed-major."""

from __future__ import annotations

import argparse

from sirl.experiments import study
from sirl.experiments.grids import seed_major
from sirl.runner import run_grid


def main(argv: list[str] | None = None) -> int:
    """Compute the runs of the studies (each run once), seed-major (:func:`sirl.experiments.grids.seed_major`),
    into ``runs/PROFILE``; the notebooks then tabulate them."""
    ap = argparse.ArgumentParser(prog="python -m sirl.experiments", description=main.__doc__)
    ap.add_argument("studies", nargs="+", help="study names (configs/studies/NAME.yaml)")
    ap.add_argument("--profile", default="quick", help="the profile (configs/profiles.yaml)")
    ap.add_argument("--workers", type=int, default=None, help="processes (default: one per core)")
    ap.add_argument("--runs-dir", default="runs", help="the runs cache (relative: to the repository root)")
    args = ap.parse_args(argv)
    runs = [study(name, args.profile, args.runs_dir) for name in args.studies]
    specs = seed_major(list(dict.fromkeys(s for r in runs for s in r.specs)))
    print(f"{len(specs)} runs of {', '.join(args.studies)} ({args.profile}) in {runs[0].runs}", flush=True)
    run_grid(specs, runs[0].runs, workers=args.workers, progress=False,
             checkpoint_every=runs[0].profile.checkpoint_every)  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
