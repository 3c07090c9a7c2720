"""``python -m sirl.experiments.ship STUDY --route R [--variant LABEL] [--profile P] [--out models]``: the actor
weights of a study's learning runs on one training route, exported from the runs cache (``sirl export``) as
``OUT/ROUTE_NAME_sSEED/`` (``policy.pt``, ``run.json``, ``episodes.csv``), so that ``sirl evaluate`` and
``sirl render --run`` drive them without training; with ``--gif``, the first of them beside the sparse expert on
one episode (``sirl render --beside``).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from sirl.errors import InputError


def slug(text: str) -> str:
    """A label as a folder name: lower case, runs of anything but letters and digits as one ``_``."""
    return re.sub(r"[^a-z0-9]+", "_", text.lower()).strip("_")


def ship(specs: list, runs: str | Path, route: str, out: str | Path, variant: str | None = None) -> list[Path]:
    """Export every learning run of ``specs`` trained on ``route`` (of ``variant``, a label of the study, where
    given) from ``runs`` into ``out/ROUTE_NAME_sSEED/``, NAME the variant's label (or the method); returns the
    folders. An :class:`InputError` naming the runs whose model is not in ``runs`` (none is exported then)."""
    from sirl.training import export_policy

    chosen = [s for s in specs if s.learns and s.route == route
              and (variant is None or dict(s.tags).get("variant") == variant)]  # fmt: skip
    if not chosen:
        labels = sorted({str(dict(s.tags).get("variant")) for s in specs if s.learns})
        raise InputError(f"route, variant: bad value {(route, variant)!r}; allowed: a training route and a "
                         f"variant of the study's learning runs ({', '.join(labels)})")  # fmt: skip
    missing = [s.name() for s in chosen if not (Path(runs) / s.name() / "model.zip").is_file()]
    if missing:
        raise InputError(f"{len(missing)} of {len(chosen)} runs have no model.zip in {runs}: {', '.join(missing)}; "
                         "allowed: runs computed here (the archive keeps no model)")  # fmt: skip
    done = []
    for s in chosen:
        name = slug(dict(s.tags).get("variant") or s.method)
        done.append(export_policy(Path(runs) / s.name(), Path(out) / f"{route}_{name}_s{s.seed}").parent)
    return done


def main(argv: list[str] | None = None) -> int:
    """Export a study's runs on one route (see the module's docstring); exit 2 for bad input or missing models."""
    from sirl.cli import main as sirl_main
    from sirl.experiments import study
    from sirl.experiments.config import DEFAULT_PROFILE

    ap = argparse.ArgumentParser(prog="python -m sirl.experiments.ship", description=main.__doc__)
    ap.add_argument("study", help="a study name (configs/studies/NAME.yaml)")
    ap.add_argument("--route", required=True, help="the training route of the runs to ship")
    ap.add_argument("--variant", default=None, help="a variant label of the study (default: every learning run)")
    ap.add_argument("--profile", default=DEFAULT_PROFILE, help="configs/profiles.yaml (default: %(default)s)")
    ap.add_argument("--runs-dir", default="runs", help="the runs cache (default: %(default)s)")
    ap.add_argument("--out", default="models", help="where the exports go (default: %(default)s)")
    ap.add_argument("--gif", default=None, help="also this GIF: the first export beside the sparse expert")
    ap.add_argument("--seed", type=int, default=0, help="the GIF's episode seed (default: %(default)s)")
    args = ap.parse_args(argv)
    try:
        st = study(args.study, args.profile, args.runs_dir)
        done = ship(st.specs, st.runs, args.route, args.out, args.variant)
    except InputError as e:
        print(f"python -m sirl.experiments.ship: error: {e}", file=sys.stderr)
        return 2
    print("\n".join(f"wrote {d}" for d in done))
    if args.gif:
        from sirl import registry

        return sirl_main(["render", "--run", str(done[0]), "--beside", registry.role("prior"), "--seed",
                          str(args.seed), "--out", args.gif])  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
