"""``python -m sirl.experiments.verify STUDY [--profile P] [--runs METHOD:ROUTE:SEED ...]``: recompute some runs of a
study from scratch on this machine and say, number by number, whether each lies within the spread of the study's
archived seeds (``make verify``; the check of ``make reproduce``).

A learner's numbers are the same for the same seed on one machine only (other CPUs give other floating-point
sums), so a recomputed run is judged against its cell's archived seeds as a new draw would be: inside the 95%
prediction interval for one more seed (:func:`prediction_interval`, from the archived seeds' per-run means), with
the seeds' range and the archived run of the same seed beside it. The experts are deterministic on every CPU:
theirs must equal the archived run of the same seed.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from sirl import registry
from sirl.errors import InputError

METRICS = ("total_reward", "route_completion", "collisions", "red_lights", "driving_score")  # per-run means
COUNTS = ("collisions", "red_lights")  # rare events: an exact test of their rate, not a t-interval of zeros
DEFAULT_RUNS = ("sirl:route00:0", "sac:route00:0")  # Table 1's verification subset: one SIRL and one SAC run
LEVEL = 0.95


def prediction_interval(values, level: float = LEVEL) -> tuple[float, float]:
    """The Student-t prediction interval of one more draw from the distribution of ``values`` (n >= 2):
    mean +- t(level, n - 1) * sd * sqrt(1 + 1 / n); ``(nan, nan)`` for fewer than two values."""
    from scipy import stats

    xs = [float(v) for v in values]
    n = len(xs)
    if n < 2:
        return math.nan, math.nan
    mean = sum(xs) / n
    sd = math.sqrt(sum((x - mean) ** 2 for x in xs) / (n - 1))
    half = float(stats.t.ppf(0.5 + level / 2, n - 1)) * sd * math.sqrt(1 + 1 / n)
    return mean - half, mean + half


def same_rate(events: int, episodes: int, ref_events: int, ref_episodes: int, level: float = LEVEL) -> bool:
    """Whether ``events`` in ``episodes`` could come at the rate of ``ref_events`` in ``ref_episodes``: the exact
    conditional test (given all the events, this side's share is binomial with p = episodes / all episodes; its
    Clopper-Pearson interval must hold that p). True where neither side has an event."""
    from sirl.experiments.stats import clopper_pearson

    n = events + ref_events
    if n == 0:
        return True
    low, high = clopper_pearson(events, n, level)
    return low <= episodes / (episodes + ref_episodes) <= high


def parse_pick(text: str) -> tuple[str, str, int]:
    """``METHOD:ROUTE:SEED`` (``sirl:route00:0``) as a tuple; an :class:`InputError` naming the bad value."""
    parts = text.split(":")
    if len(parts) != 3 or not parts[2].isdigit() or parts[0] not in registry.names():
        raise InputError(f"--runs: bad value {text!r}; allowed: METHOD:ROUTE:SEED with a method of "
                         f"{list(registry.names())}, e.g. {DEFAULT_RUNS[0]}")  # fmt: skip
    return parts[0], parts[1], int(parts[2])


def _cell(s) -> tuple:
    """What a run's table cell is: its method, variant, training route and configuration but its seed."""
    from dataclasses import replace

    return s.method, dict(s.tags).get("variant"), s.route, replace(s.config, seed=0).key()


def picked(specs: list, picks: list[tuple[str, str, int]]) -> list:
    """The runs of ``specs`` that ``picks`` name (the first of each, where variants share method, route and seed)."""
    out = []
    for method, route, seed in picks:
        found = [s for s in specs if (s.method, s.route, s.seed) == (method, route, seed)]
        if not found:
            have = sorted({f"{s.method}:{s.route}:{s.seed}" for s in specs})
            raise InputError(f"--runs: bad value {method}:{route}:{seed}; allowed: a run of the study "
                             f"({', '.join(have)})")  # fmt: skip
        out.append(found[0])
    return out


def per_run(evals):
    """The per-run means of :data:`METRICS` on each evaluation route, and the ``episodes`` they average: one row per
    (``run``, ``eval_route``)."""
    g = evals.groupby(["run", "train_seed", "eval_route"], sort=True)
    return g[list(METRICS)].mean().join(g.size().rename("episodes")).reset_index()


def _judge(metric: str, got: float, values: list, cell, m, own: float, deterministic: bool, level: float):
    """``(test, verdict, low, high)`` of one recomputed number (see :func:`compare`)."""
    lo, hi = prediction_interval(values, level)
    if deterministic:
        return "equal", "within" if math.isclose(got, own, rel_tol=1e-9, abs_tol=1e-9) else "outside", lo, hi
    if len(values) < 2 or not math.isfinite(got):
        return "no archived seeds", "not judged", lo, hi
    if hi > lo:
        return "interval", "within" if lo <= got <= hi else "outside", lo, hi
    if metric in COUNTS:  # the seeds do not spread (none had an event): not an interval of [0, 0]
        ref = round(float((cell[metric] * cell["episodes"]).sum()))
        ok = same_rate(round(got * m.episodes), int(m.episodes), ref, int(cell["episodes"].sum()), level)
        return "exact rate", "within" if ok else "outside", lo, hi
    return "no spread", "within" if math.isclose(got, lo, rel_tol=1e-9, abs_tol=1e-9) else "not judged", lo, hi


def compare(mine, theirs, deterministic: bool, level: float = LEVEL):
    """One row per evaluation route and metric: the recomputed run's mean (``mine``: :func:`per_run` of one run)
    against the archived seeds' (``theirs``: :func:`per_run` of its cell): their ``n_seeds``, mean, range and
    prediction interval at ``level``, the archived run of the same seed, the ``test`` and its ``verdict``
    (``within``, ``outside`` or ``not judged``; ``within`` is True for the first alone):

    - ``equal`` (``deterministic``, an expert): equal to the archived run of the same seed;
    - ``interval``: inside the prediction interval, where the seeds spread;
    - ``exact rate``: a count (:data:`COUNTS`) whose seeds do not spread (none had an event): :func:`same_rate`;
    - ``no spread``: another number every archived seed gave alike (a route completion of 100 on every seed):
      within where equal, else not judged (no spread to judge it by);
    - ``no archived seeds``: fewer than two archived values on that route (or no number): not judged.
    """
    import pandas as pd

    rows = []
    for _, m in mine.iterrows():
        cell = theirs[theirs.eval_route == m.eval_route]
        same = cell[cell.train_seed == m.train_seed]
        for metric in METRICS:
            values = list(cell[metric])
            own = float(same[metric].iloc[0]) if len(same) else math.nan
            got = float(m[metric])
            test, verdict, lo, hi = _judge(metric, got, values, cell, m, own, deterministic, level)
            rows.append({"eval_route": m.eval_route, "metric": metric, "recomputed": got, "n_seeds": len(values),
                         "archived_mean": sum(values) / len(values) if values else math.nan,
                         "archived_min": min(values, default=math.nan),
                         "archived_max": max(values, default=math.nan), "interval_low": lo, "interval_high": hi,
                         "level": level, "same_seed_archived": own, "test": test, "verdict": verdict,
                         "within": verdict == "within"})  # fmt: skip
    return pd.DataFrame(rows)


def verify(specs: list, picks: list[tuple[str, str, int]], archive: str | Path, runs: str | Path,
           checkpoint_every: int | None = None):  # fmt: skip
    """Recompute each picked run of ``specs`` into ``runs`` (a cache of its own: an interrupted check resumes) and
    compare it with its cell's runs in ``archive`` (:func:`compare`); the table, a row per run, route and metric.

    The check as a whole is at :data:`LEVEL`: each of the k numbers of the learners is judged at
    ``1 - (1 - LEVEL) / k`` (Bonferroni), so that a correct reproduction fails it at most 5% of the time however
    many numbers it compares. An :class:`InputError` where a cell has fewer than two archived seeds (no spread to
    lie in), lacks the picked seed's own archived run, or a run drove no evaluation episode.
    ``checkpoint_every``: the recomputed runs' checkpoints (the profile's)."""
    import tempfile

    import pandas as pd

    from sirl.experiments import archive as store
    from sirl.runner import eval_episodes, execute, is_done

    found = []
    for s in picked(specs, picks):
        cell = [x for x in specs if _cell(x) == _cell(s)]
        with tempfile.TemporaryDirectory() as tmp:
            store.restore(cell, tmp, archive)  # checked against the manifest first
            done = [x for x in cell if is_done(x, tmp)]
            if len(done) < 2 or s not in done:
                raise InputError(f"{s.name()}: {len(done)} of its cell's {len(cell)} seeds are archived in {archive}"
                                 f"{'' if s in done else ', not its own'}; allowed: a cell with its seed and at "
                                 "least one other archived (compute the grid first)")  # fmt: skip
            theirs = per_run(eval_episodes(done, tmp))
        result = execute(s, runs, checkpoint_every=checkpoint_every)
        evals = eval_episodes([s], runs)
        if evals.empty:
            raise InputError(f"{s.name()}: no evaluation episode; allowed: a run that drives some (eval_episodes >= 1)")
        found.append((s, result, per_run(evals), theirs))
    k = sum(len(mine) * len(METRICS) for s, _, mine, _ in found if s.learns)
    level = 1 - (1 - LEVEL) / max(k, 1)
    out = []
    for s, result, mine, theirs in found:
        table = compare(mine, theirs, deterministic=not s.learns, level=level)
        front = {"method": s.method, "variant": dict(s.tags).get("variant") or "", "route": s.route, "seed": s.seed,
                 "cpu": result.get("cpu"), "wall_s": result.get("wall_s")}  # fmt: skip
        for k_, v in reversed(front.items()):
            table.insert(0, k_, v)
        out.append(table)
    return pd.concat(out, ignore_index=True)


def lines(table) -> list[str]:
    """The check, number by number, as ``make verify`` prints it."""
    out = []
    for _, r in table.iterrows():
        what = f"{r.method}{' ' + r.variant if r.variant else ''} {r.route} seed {r.seed} on {r.eval_route}"
        how = {"equal": "an expert: equal to its archived run", "exact rate": "the exact test of its rate",
               "no spread": "every archived seed alike", "no archived seeds": "too few archived seeds",
               "interval": f"{100 * r.level:.4g}% interval for a new seed [{r.interval_low:.4g}, "
                           f"{r.interval_high:.4g}]"}[r.test]  # fmt: skip
        spread = (f"archived {r.n_seeds} seeds: mean {r.archived_mean:.4g}, range [{r.archived_min:.4g}, "
                  f"{r.archived_max:.4g}], {how}")  # fmt: skip
        out.append(
            f"{r.verdict.upper() if r.verdict != 'within' else 'within'} {what}: {r.metric} "
            f"{r.recomputed:.4g} ({spread}; the archived seed {r.seed}: {r.same_seed_archived:.4g})"
        )
    return out


def main(argv: list[str] | None = None) -> int:
    """Recompute the verification subset of a study and compare it with the archive: exit 0 where every number
    lies within the archived seeds' spread, 1 where one does not, 2 for bad input or an incomplete archive."""
    from sirl.experiments import study, write_table
    from sirl.experiments.config import DEFAULT_PROFILE

    ap = argparse.ArgumentParser(prog="python -m sirl.experiments.verify", description=main.__doc__)
    ap.add_argument("study", help="a study name (configs/studies/NAME.yaml), e.g. table1")
    ap.add_argument("--profile", default=DEFAULT_PROFILE, help="configs/profiles.yaml (default: %(default)s)")
    ap.add_argument("--runs", nargs="+", default=list(DEFAULT_RUNS), metavar="METHOD:ROUTE:SEED",
                    help="the runs to recompute (default: %(default)s)")  # fmt: skip
    ap.add_argument("--runs-dir", default="runs/verify", help="where they are recomputed (default: %(default)s)")
    ap.add_argument("--out", default=None, help="also write the table as CSV here")
    args = ap.parse_args(argv)
    try:
        picks = [parse_pick(p) for p in args.runs]
        st = study(args.study, args.profile)
        table = verify(st.specs, picks, st.archive, Path(args.runs_dir) / args.profile, st.profile.checkpoint_every)
    except InputError as e:
        print(f"python -m sirl.experiments.verify: error: {e}", file=sys.stderr)
        return 2
    print("\n".join(lines(table)))
    outside, unjudged = int((table.verdict == "outside").sum()), int((table.verdict == "not judged").sum())
    level = table.level.min()
    print(f"{int(table.within.sum())} of {len(table)} recomputed numbers lie within the archived seeds' spread"
          f"{f'; {outside} do not' if outside else ''}{f'; {unjudged} not judged' if unjudged else ''} (each "
          f"learner's number at the {100 * level:.4g}% level, the check at {100 * LEVEL:g}%; recomputed on "
          f"{table.cpu.iloc[0]})")  # fmt: skip
    if args.out:
        write_table(table, Path(args.out))
    return 1 if outside else 0


if __name__ == "__main__":
    raise SystemExit(main())
