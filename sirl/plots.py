"""Shared figure style and the town map figure (``python -m sirl.plots town-map --out FILE``)."""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from sirl.envs.town import CONNECTOR, NAMED_ROUTES, TURN_NAMES, TownMap, default_town

ROUTE_COLORS = {"route00": "#1f77b4", "route01": "#ff7f0e", "route02": "#2ca02c", "route03": "#d62728",
                "test": "#9467bd"}  # fmt: skip


def town_map_figure(town: TownMap | None = None, routes: tuple[str, ...] = tuple(NAMED_ROUTES)) -> plt.Figure:
    """The town's lanes, junctions and the named routes (start marked with a dot, end with an arrow)."""
    town = town or default_town()
    fig, ax = plt.subplots(figsize=(11, 5.6), layout="constrained")
    for lane in town.lanes:
        p = lane.polyline.points
        ax.plot(p[:, 0], p[:, 1], color="0.55" if lane.kind != CONNECTOR else "0.75", lw=1.0, zorder=1)
    for j in town.junctions:
        x, y = town.layout.nodes[j]
        ax.add_patch(plt.Circle((x, y), 6, color="#444", zorder=2))
    for n, (x, y) in town.layout.nodes.items():
        ax.annotate(n, (x, y), xytext=(7, -9), textcoords="offset points", fontsize=9, color="#222", zorder=5)
    for k, name in enumerate(routes):
        r = town.named_route(name)
        off = (k - 2) * 1.4  # draw the routes side by side where they share a road
        pts = r.polyline.points
        h = r.polyline.heading
        pts = pts + off * np.stack([-np.sin(h), np.cos(h)], axis=1)
        turns = ", ".join(TURN_NAMES[t][0].upper() for t in r.turns)
        label = f"{name}: {r.length:.0f} m, {len(r.junctions)} junctions, turns {turns}"
        ax.plot(pts[:, 0], pts[:, 1], color=ROUTE_COLORS.get(name, "k"), lw=2.2, label=label, zorder=3)
        ax.plot(*pts[0], "o", color=ROUTE_COLORS.get(name, "k"), ms=6, zorder=4)
        ax.annotate(
            "",
            xy=pts[-1],
            xytext=pts[-12],
            zorder=4,
            arrowprops={"arrowstyle": "-|>", "color": ROUTE_COLORS.get(name, "k"), "lw": 2},
        )
    ax.set_aspect("equal")
    ax.invert_yaxis()  # highway-env's y axis points down on screen
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("sirl town: one lane each way, T-junctions with traffic lights (dark), curved corners")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2, fontsize=8, frameon=False)
    return fig


def save_figure(fig: plt.Figure, out: str | Path, dpi: int = 120) -> Path:
    """Save atomically (temp file, then rename)."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.stem + ".tmp" + out.suffix)
    fig.savefig(tmp, dpi=dpi)
    tmp.replace(out)
    plt.close(fig)
    return out


def shown(path: str | Path):
    """A saved figure as a notebook output (an ``IPython.display.Image``): shown inline in an executed notebook,
    whatever matplotlib backend drew it."""
    from IPython.display import Image

    return Image(filename=str(path))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sirl.plots")
    p.add_argument("figure", choices=["town-map"])
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    print(f"wrote {save_figure(town_map_figure(), args.out)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


def deviation_figure(hist_csv) -> plt.Figure:
    """Per-step |lateral deviation| and |heading error| distributions of the experts, with the reward's thresholds."""
    import pandas as pd

    from sirl.envs.config import default_config

    df = pd.read_csv(hist_csv)
    c = default_config()
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), layout="constrained")
    for ax, kind, thr, unit in ((axes[0], "lateral_m", c["deviation_threshold_m"], "m"),
                                (axes[1], "heading_rad", c["heading_threshold_rad"], "rad")):  # fmt: skip
        for driver, g in df[df["kind"] == kind].groupby("driver"):
            share = g["steps"].to_numpy() / max(g["steps"].sum(), 1)
            ax.step(g["bin_lo"], 1.0 - np.cumsum(share) + share, where="post", label=driver)
        ax.axvline(thr, color="k", ls="--", lw=1, label=f"threshold {thr} {unit}")
        ax.set_yscale("log")
        ax.set_xlabel(f"|{kind.split('_')[0]} deviation| [{unit}]")
        ax.set_ylabel("share of steps at or above")
        ax.set_xlim(0, 2.0 if kind == "lateral_m" else 0.5)
        ax.legend(fontsize=8)
    fig.suptitle("Per-step deviation from the route's desired pose (all named routes, dense traffic)")
    return fig
