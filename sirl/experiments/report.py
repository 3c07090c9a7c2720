"""The generated blocks of the README and the docs, made from ``data/`` so that they cannot drift from the CSVs.

Each block sits between ``<!-- BEGIN generated: NAME -->`` and ``<!-- END generated: NAME -->``:

- ``results``: Table 1 of a profile (``data/PROFILE/table1_driving_performance.csv``), ours beside the paper's;
- ``claims``: the paper's claims against that profile's tables (:func:`sirl.experiments.claims.claims`);
- ``experts``: the experts table (``data/experts/summary.csv``);
- ``ablation``: the ablation on route00 (``ablation_route00.csv``);
- ``safe_sirl``, ``safe_sirl_heldout``, ``safe_sirl_fresh``, ``safe_sirl_routes``: the safe-SIRL study
  (``safe_sirl*.csv``);
- ``safe_sirl_pooled``: its designs over the training routes together (``safe_sirl_pooled.csv``);
- ``safe_sirl_penalised``: where its penalised steps fall (``safe_sirl_penalised.csv``);
- ``safe_sirl_mechanisms``: what each of its mechanisms brings (``safe_sirl_mechanisms.csv``);
- ``safe_sirl_gaps``: its designs less the sparse expert, with CIs, on every route (``safe_sirl_gaps.csv``).

``python -m sirl.experiments.report README.md docs/...`` rewrites them (``make readme``); ``--check`` exits 1 if
any is stale, naming it. A file holds any of the blocks; the README all of the first three.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import numpy as np

from sirl import registry
from sirl.experiments.stats import SAFETY_LABELS, markdown_table

BLOCK = re.compile(r"(<!-- BEGIN generated: (\w+) -->\n)(.*?)(<!-- END generated: \2 -->)", re.S)


def _cell(mean: float, half: float, paper, digits: int) -> str:
    ours = "-" if not np.isfinite(mean) else f"{mean:.{digits}f}" + ("" if not np.isfinite(half) else
                                                                      f" ± {half:.{digits}f}")  # fmt: skip
    paper = "-" if paper is None or (isinstance(paper, float) and np.isnan(paper)) else f"{paper:g}"
    return f"{ours} ({paper})"


def results_block(data_dir: str | Path) -> str:
    """Table 1 of the profile whose tables are in ``data_dir``: TR and RC per route, ours (the paper's)."""
    import pandas as pd

    path = Path(data_dir) / "table1_driving_performance.csv"
    t1 = pd.read_csv(path)
    routes = list(dict.fromkeys(t1["route"]))
    header = ["method", *[f"{r} {m}" for r in routes for m in ("TR", "RC %")]]
    shown = Path(*path.parts[-3:]).as_posix()  # data/PROFILE/table1_driving_performance.csv
    lines = [f"**Table 1** (`{shown}`)", "", "| " + " | ".join(header) + " |",
             "|---|" + "---:|" * (len(header) - 1)]  # fmt: skip
    labels = registry.labels()
    for method, g in t1.groupby("method", sort=False):
        row = g.set_index(["route", "metric"])
        cells = []
        for r in routes:
            for metric, digits in (("total_reward", 1), ("route_completion", 0)):
                x = row.loc[(r, metric)] if (r, metric) in row.index else None
                paper = None if x is None or pd.isna(x["paper"]) else float(x["paper"])
                cells.append("-" if x is None else _cell(x["mean"], x["ci95"], paper, digits))
        lines.append(f"| {labels.get(method, method)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def claims_block(data_dir: str | Path) -> str:
    from sirl.experiments.claims import claims

    return markdown_table(claims(data_dir))


def experts_table(summary) -> str:
    """The README's experts table: mean ± std over seeds."""
    header = "| route | driver | episodes | TR | RC [%] | collisions | red lights | outside lanes [%] | driving score |"
    lines = [header + " steps |", "| --- " * 10 + "|"]
    for _, r in summary.sort_values(["route_group", "driver"]).iterrows():

        def cell(c: str, f: str = ".2f", r=r) -> str:
            return f"{r[c + '_mean']:{f}} ± {r[c + '_std']:{f}}"

        lines.append(
            f"| {r['route_group']} | {r['driver']} | {r['episodes']} | {cell('total_reward')} | "
            f"{cell('route_completion', '.1f')} | {cell('collisions')} | {cell('red_lights')} | "
            f"{cell('outside_route_lanes')} | {cell('driving_score', '.1f')} | {cell('steps', '.0f')} |"
        )
    return "\n".join(lines)


def experts_block(experts_dir: str | Path) -> str:
    import pandas as pd

    return experts_table(pd.read_csv(Path(experts_dir) / "summary.csv"))


def _num(x, digits: int = 2, signed: bool = False) -> str:
    """``x`` with ``digits`` decimals (``-`` where missing); small magnitudes (a fusion weight) in e-notation."""
    if x is None or not np.isfinite(x):
        return "-"
    if 0 < abs(x) < 10**-digits:
        return f"{x:.1e}"
    return f"{x:+.{digits}f}" if signed else f"{x:.{digits}f}"


def _ci(low, high, digits: int) -> str:
    """`` [low, high]``, or nothing where there is no interval (one seed)."""
    return "" if not np.isfinite(low) else f" [{_num(low, digits)}, {_num(high, digits)}]"


def _gain(r, prefix: str = "tr_gain") -> str:
    """TR's gain with its 95% CI, where there is one: over the sparse expert (``tr_gain_*``) or over the policy's own
    prior (``own_prior_gain_*``; '-' for an expert, or a table made before it was)."""
    nan = float("nan")
    return _num(r.get(f"{prefix}_pct", nan), 1, signed=True) + _ci(r.get(f"{prefix}_ci_low", nan),
                                                                   r.get(f"{prefix}_ci_high", nan), 1)  # fmt: skip


def _policy(name: str) -> str:
    return registry.labels().get(name, name) if name in registry.experts() else name


def _penalised(r) -> str:
    """An episode's penalised steps and their share of its steps (a table made before they were: '-')."""
    steps, share = r.get("penalised_steps", np.nan), r.get("penalised_share", np.nan)
    return "-" if not np.isfinite(steps) else f"{steps:.0f} ({100 * share:.1f}%)"


def _read(path: Path):
    """The table at ``path`` (a CSV of ``data/``), or, where it is not made yet, the line that says so."""
    import pandas as pd

    return pd.read_csv(path) if path.exists() else f"(`{Path(*path.parts[-3:]).as_posix()}` is not made yet)"


def safe_sirl_block(data_dir: str | Path, name: str = "safe_sirl") -> str:
    """A safe-SIRL table (``data_dir/NAME.csv``): per policy its seeds, TR, the gain over the sparse expert and over
    its own prior, the safety columns, the penalised steps per episode (where TR goes) and the training episodes'
    collisions and red lights beside the expert's in as many."""
    table = _read(Path(data_dir) / f"{name}.csv")
    if isinstance(table, str):
        return table
    rows = []
    for _, r in table.iterrows():
        n, c, red = r["train_episodes"], r["train_collisions"], r["train_red_lights"]
        train = "-" if not np.isfinite(c) else f"{c:.1f} in {n:.0f} ({r['expert_train_collisions']:.1f})"
        reds = "-" if not np.isfinite(red) else f"{red:.1f} ({r['expert_train_red_lights']:.1f})"
        route = f"{r['train_route']}, {r['eval_route']}"
        rows.append({"policy": _policy(r["policy"]), "route (trained, driven)": route,
                     "seeds": int(r["n_seeds"]), "TR": _num(r["tr_mean"]), "TR gain over sparse % [95% CI]": _gain(r),
                     "over its own prior %": _gain(r, "own_prior_gain"), "P(better)": _num(r["prob_improvement"]),
                     "driving score": _num(r["driving_score"], 1),
                     "collisions": _num(r["collisions"]), "vehicles": _num(r["collisions_vehicle"]),
                     "pedestrians": _num(r["collisions_pedestrian"]), "static": _num(r["collisions_static"]),
                     "red lights": _num(r["red_lights"]), "steps": _num(r["steps"], 0),
                     "penalised steps (share)": _penalised(r), "w": _num(r["w"]),
                     "training collisions (the expert in as many)": train,
                     "training red lights (the expert)": reds})  # fmt: skip
    return markdown_table(rows)


def _share(x) -> str:
    return "-" if x is None or not np.isfinite(x) else f"{100 * x:.1f}%"


def penalised_block(data_dir: str | Path) -> str:
    """Where the safe-SIRL study's penalised steps fall (``data_dir/safe_sirl_penalised.csv``): per policy and
    route its runs and episodes, TR, the penalised steps, the flagged steps' share, the penalised steps' shares on
    flagged steps and at a standstill, the penalised rates per flagged and unflagged step, w there, and the TR
    ceiling without a penalised unflagged step."""
    table = _read(Path(data_dir) / "safe_sirl_penalised.csv")
    if isinstance(table, str):
        return table
    rows = []
    for _, r in table.iterrows():
        ceiling = f"{_num(r['ceiling_tr'])} ({_num(r['ceiling_gain_pct'], 1, signed=True)}%)"
        rows.append({"policy": _policy(r["policy"]), "route": r["train_route"],
                     "seeds x episodes": f"{r['n_seeds']:.0f} x {r['episodes'] / r['n_seeds']:.0f}",
                     "TR": _num(r["tr_mean"]), "steps": _num(r["steps"], 0), "penalised": _num(r["penalised"], 0),
                     "flagged steps": _share(r["flagged_share"]),
                     "penalised on flagged": _share(r["penalised_flagged_share"]),
                     "penalised at a standstill": _share(r["penalised_stopped_share"]),
                     "penalised rate, flagged": _num(r["penalised_rate_flagged"], 3),
                     "penalised rate, unflagged": _num(r["penalised_rate_unflagged"], 3),
                     "w, unflagged": _num(r["w_unflagged"]),
                     "TR without a penalised unflagged step (gain)": ceiling})  # fmt: skip
    return markdown_table(rows)


def _signed(mean: float, half: float, digits: int) -> str:
    """A difference with its 95% CI (``half``, a half-width) where there is one, in fixed decimals: a difference
    near 0 is a 0, not a fusion weight's e-notation."""
    if not np.isfinite(mean):
        return "-"
    ci = "" if not np.isfinite(half) else f" [{mean - half:.{digits}f}, {mean + half:.{digits}f}]"
    return f"{mean:+.{digits}f}{ci}"


def _diff(r, metric: str, digits: int = 2) -> str:
    """A paired difference ``METRIC_diff`` with its 95% CI (``METRIC_ci95``)."""
    return _signed(r[f"{metric}_diff"], r[f"{metric}_ci95"], digits)


def pooled_block(data_dir: str | Path) -> str:
    """The safe-SIRL designs over the training routes together (``data_dir/safe_sirl_pooled.csv``): per policy the
    paper's statistic (TR's gain over the sparse expert, sums over the routes) with its 95% CI, whether it meets
    the TR goal, the safety counts per episode (three decimals: a few hits in 400 episodes) and the training
    collisions beside the sparse expert's, and the verdicts: worse than the expert by means, shown worse with the
    CIs, worse while learning. Beside the gain over the sparse expert, the same over the policy's own prior."""
    table = _read(Path(data_dir) / "safe_sirl_pooled.csv")
    if isinstance(table, str):
        return table

    def beside(r, m: str, digits: int = 2) -> str:
        return f"{_num(r[m], digits)} ({_num(r[f'expert_{m}'], digits)})"

    rows = []
    for _, r in table.iterrows():
        rows.append({"policy": r["policy"], "seeds": int(r["n_seeds"]), "TR gain over sparse % [95% CI]": _gain(r),
                     "over its own prior %": _gain(r, "own_prior_gain"), "TR goal met": "yes" if r["tr_goal"] else "no",
                     "driving score (sparse expert)": beside(r, "driving_score", 1),
                     "collisions (sparse expert)": beside(r, "collisions"),
                     "pedestrians": beside(r, "collisions_pedestrian", 3),
                     "static": beside(r, "collisions_static", 3), "red lights": beside(r, "red_lights", 3),
                     "training collisions": beside(r, "train_collisions", 1),
                     "worse than the expert on (means)": _names(r["worse_than_the_expert_on"]),
                     "CI wholly worse on": _names(r["shown_worse_on"]),
                     "worse while learning on": _names(r["worse_while_learning_on"])})  # fmt: skip
    return markdown_table(rows)


def mechanisms_block(data_dir: str | Path) -> str:
    """What each safe-SIRL mechanism brings (``data_dir/safe_sirl_mechanisms.csv``): per contrast the two policies,
    their paired seeds, TR's difference in points of the gain over the sparse expert, the seeds better and worse,
    and the paired differences of the safety metrics and the training infractions, each with its 95% CI."""
    table = _read(Path(data_dir) / "safe_sirl_mechanisms.csv")
    if isinstance(table, str):
        return table
    rows = []
    for _, r in table.iterrows():
        gain = _signed(r["tr_gain_pts"], r["tr_gain_pts_ci_high"] - r["tr_gain_pts"], 1)
        seeds = "-" if not r["n_seeds"] else f"{r['seeds_better']:.0f} / {r['seeds_worse']:.0f}"
        rows.append({"mechanism": r["mechanism"], "with": _policy(r["with"]), "without": _policy(r["without"]),
                     "seeds": int(r["n_seeds"]), "TR gain, points [95% CI]": gain, "seeds better / worse": seeds,
                     "driving score": _diff(r, "driving_score", 1), "collisions": _diff(r, "collisions"),
                     "vehicles": _diff(r, "collisions_vehicle"), "pedestrians": _diff(r, "collisions_pedestrian"),
                     "static": _diff(r, "collisions_static"), "red lights": _diff(r, "red_lights"),
                     "training collisions": _diff(r, "train_collisions", 1),
                     "training red lights": _diff(r, "train_red_lights", 1)})  # fmt: skip
    return markdown_table(rows)


def gaps_block(data_dir: str | Path) -> str:
    """The safe-SIRL designs less the sparse expert on the same episodes, every route
    (``data_dir/safe_sirl_gaps.csv``): per policy and route its paired seeds, the safety metrics' differences with
    their 95% CIs, and the two readings of "no less safe" with the CIs (:func:`sirl.experiments.safety_ci_verdicts`)."""
    table = _read(Path(data_dir) / "safe_sirl_gaps.csv")
    if isinstance(table, str):
        return table
    rows = []
    for _, r in table.iterrows():
        rows.append({"policy": r["policy"], "route (trained, driven)": f"{r['train_route']}, {r['eval_route']}",
                     "seeds": int(r["n_seeds"]), "driving score": _diff(r, "driving_score", 1),
                     "vehicles": _diff(r, "collisions_vehicle"), "pedestrians": _diff(r, "collisions_pedestrian"),
                     "static": _diff(r, "collisions_static"), "red lights": _diff(r, "red_lights"),
                     "CI wholly worse on": _names(r["shown_worse_on"]),
                     "CI reaches worse on": _names(r["not_shown_at_most_on"])})  # fmt: skip
    return markdown_table(rows)


def _names(metrics) -> str:
    """A verdict's metrics (``collisions_pedestrian, red_lights``) as the tables' column names; ``-`` where there
    is no verdict (NaN: too few seeds)."""
    if not isinstance(metrics, str):
        return "-"
    words = {**SAFETY_LABELS, "driving_score": "driving score"}
    return ", ".join(words.get(m, m) for m in metrics.split(", "))


def ablation_block(data_dir: str | Path) -> str:
    """The ablation table (``data_dir/ablation_route00.csv``): per configuration and deployment its seeds, TR,
    the gain over the sparse expert, rliable's IQM and probability of improvement, safety, the penalised steps,
    w and sigma_pi."""
    import pandas as pd

    path = Path(data_dir) / "ablation_route00.csv"
    rows = []
    for _, r in pd.read_csv(path).iterrows():
        iqm = _num(r["tr_iqm"]) + _ci(r["tr_iqm_ci_low"], r["tr_iqm_ci_high"], 2)
        rows.append({"configuration": _policy(r["config"]), "seeds": int(r["n_seeds"]), "TR": _num(r["tr_mean"]),
                     "TR gain over sparse % [95% CI]": _gain(r), "TR IQM [95% CI]": iqm,
                     "P(better)": _num(r["prob_improvement"]), "driving score": _num(r["driving_score"], 1),
                     "collisions": _num(r["collisions"]), "pedestrians": _num(r["collisions_pedestrian"]),
                     "static": _num(r["collisions_static"]), "red lights": _num(r["red_lights"]),
                     "RC %": _num(r["route_completion"], 1), "steps": _num(r["steps"], 0),
                     "penalised steps (share)": _penalised(r), "w": _num(r["w"]),
                     "sigma_pi": _num(r["sigma_pi"])})  # fmt: skip
    return markdown_table(rows)


def blocks(data_dir: str | Path = "data/quick", experts_dir: str | Path = "data/experts",
           beyond_dir: str | Path | None = None) -> dict[str, str]:  # fmt: skip
    """Every generated block's text: the paper's tables (results, claims) from ``data_dir``, the studies beyond
    the paper (the ablation, safe SIRL) from ``beyond_dir`` (default ``data_dir``: their profile can differ)."""
    b = data_dir if beyond_dir is None else beyond_dir
    return {"results": results_block(data_dir), "claims": claims_block(data_dir), "experts": experts_block(experts_dir),
            "ablation": ablation_block(b), "safe_sirl": safe_sirl_block(b),
            "safe_sirl_heldout": safe_sirl_block(b, "safe_sirl_heldout"),
            "safe_sirl_fresh": safe_sirl_block(b, "safe_sirl_fresh"),
            "safe_sirl_routes": safe_sirl_block(b, "safe_sirl_routes"),
            "safe_sirl_pooled": pooled_block(b),
            "safe_sirl_penalised": penalised_block(b),
            "safe_sirl_mechanisms": mechanisms_block(b),
            "safe_sirl_gaps": gaps_block(b)}  # fmt: skip


README_BLOCKS = ("results", "claims", "experts")


def render(text: str, made: dict[str, str]) -> str:
    """``text`` with each generated block replaced by ``made``'s; ``ValueError`` for an unknown block."""

    def sub(m: re.Match) -> str:
        if m.group(2) not in made:
            raise ValueError(f"generated block {m.group(2)!r}: bad value; allowed: {sorted(made)}")
        return m.group(1) + made[m.group(2)].rstrip("\n") + "\n" + m.group(4)

    return BLOCK.sub(sub, text)


def stale(text: str, made: dict[str, str]) -> list[str]:
    """The names of the blocks in ``text`` whose content differs from ``made``'s."""
    return [m.group(2) for m in BLOCK.finditer(text) if m.group(3) != made[m.group(2)].rstrip("\n") + "\n"]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sirl.experiments.report", description=__doc__.splitlines()[0])
    p.add_argument("files", nargs="*", default=["README.md"], help="files with generated blocks (default: README.md)")
    p.add_argument("--data", default="data/quick", help="the profile's tables (default: data/quick)")
    p.add_argument("--experts", default="data/experts", help="the experts table (default: data/experts)")
    p.add_argument("--beyond", default=None, help="the studies beyond the paper's tables (default: --data's)")
    p.add_argument("--check", action="store_true", help="exit 1 if a block is stale; write nothing")
    args = p.parse_args(argv)
    made, rc = blocks(args.data, args.experts, args.beyond), 0
    for path in map(Path, args.files):
        text = path.read_text()
        found = {m.group(2) for m in BLOCK.finditer(text)}
        missing = set(README_BLOCKS) - found if path.name == "README.md" else set()
        if not found or found - set(made) or missing:
            print(f"{path}: generated blocks {sorted(found)}; allowed: {sorted(made)}"
                  + (f", the README's all of {list(README_BLOCKS)}" if path.name == "README.md" else ""),
                  file=sys.stderr)  # fmt: skip
            rc = 1
        elif args.check:
            if old := stale(text, made):
                print(f"{path}: stale generated blocks {old}: run `make readme`", file=sys.stderr)
                rc = 1
        else:
            path.write_text(render(text, made))
            print(f"wrote {path}: blocks {sorted(found)}")
    return rc


if __name__ == "__main__":
    raise SystemExit(main())
