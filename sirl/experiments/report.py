"""The README's generated blocks, made from ``data/`` so that they cannot drift from the CSVs.

Each block sits between ``<!-- BEGIN generated: NAME -->`` and ``<!-- END generated: NAME -->``:

- ``results``: Table 1 of a profile (``data/PROFILE/table1_driving_performance.csv``), ours beside the paper's;
- ``claims``: the paper's claims against that profile's tables (:func:`sirl.experiments.claims.claims`);
- ``experts``: the experts table (``data/experts/summary.csv``).

``python -m sirl.experiments.report README.md`` rewrites them (``make readme``); ``--check`` exits 1 if any is
stale, naming it.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import numpy as np

from sirl import registry

BLOCK = re.compile(r"(<!-- BEGIN generated: (\w+) -->\n)(.*?)(<!-- END generated: \2 -->)", re.S)


def markdown_table(rows: list[dict]) -> str:
    """``rows`` (dicts with the same keys) as a GitHub markdown table."""
    keys = list(rows[0]) if rows else []
    cell = [[str(r[k]).replace("|", "/") for k in keys] for r in rows]
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    return "\n".join(lines + ["| " + " | ".join(c) + " |" for c in cell])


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


def blocks(data_dir: str | Path = "data/quick", experts_dir: str | Path = "data/experts") -> dict[str, str]:
    """Every generated block's text."""
    return {"results": results_block(data_dir), "claims": claims_block(data_dir), "experts": experts_block(experts_dir)}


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
    p.add_argument("readme", nargs="?", default="README.md")
    p.add_argument("--data", default="data/quick", help="the profile's tables (default: data/quick)")
    p.add_argument("--experts", default="data/experts", help="the experts table (default: data/experts)")
    p.add_argument("--check", action="store_true", help="exit 1 if a block is stale; write nothing")
    args = p.parse_args(argv)
    path = Path(args.readme)
    text, made = path.read_text(), blocks(args.data, args.experts)
    found = {m.group(2) for m in BLOCK.finditer(text)}
    if found != set(made):
        print(f"{path}: generated blocks {sorted(found)}; expected {sorted(made)}", file=sys.stderr)
        return 1
    if args.check:
        old = stale(text, made)
        if old:
            print(f"{path}: stale generated blocks {old}: run `make readme`", file=sys.stderr)
            return 1
        return 0
    path.write_text(render(text, made))
    print(f"wrote {path}: blocks {sorted(made)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
