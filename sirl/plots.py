"""Shared figure style (:func:`style`, :func:`save_figure`), the town map figure and the experts' deviation figure
(``python -m sirl.plots town-map --out FILE``, ``python -m sirl.plots deviation --out FILE``)."""

from __future__ import annotations

import argparse
from contextlib import contextmanager
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from sirl import registry
from sirl.common.atomic import atomic_path
from sirl.envs.town import CONNECTOR, NAMED_ROUTES, TURN_NAMES, TownMap, default_town

DPI = 180  # PNGs: sharp at print size, small enough for the README
STYLE = {  # every figure of the package: print-size fonts (figures are drawn 7 to 7.5 in wide), no chart junk
    "font.size": 8.5,
    "axes.titlesize": 8.5,
    "axes.labelsize": 8.5,
    "xtick.labelsize": 7.5,
    "ytick.labelsize": 7.5,
    "legend.fontsize": 7.5,
    "figure.titlesize": 9.5,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.grid": True,
    "axes.axisbelow": True,
    "grid.color": "0.92",
    "grid.linewidth": 0.6,
    "legend.frameon": False,
    "lines.linewidth": 1.2,
    "figure.constrained_layout.use": True,
    "savefig.dpi": DPI,
    "savefig.bbox": "tight",
    "savefig.pad_inches": 0.04,
}

ROUTE_COLORS = {"route00": "#1f77b4", "route01": "#ff7f0e", "route02": "#2ca02c", "route03": "#d62728",
                "test": "#9467bd"}  # fmt: skip


@contextmanager
def style():
    """The package's figure style (:data:`STYLE`) while the block draws: ``with style(): fig = ...``."""
    with plt.rc_context(STYLE):
        yield


def expert_line(method: str) -> dict:
    """How an expert's level is drawn in every figure: the control prior dashed black, the reference dotted grey."""
    if method == registry.role("prior"):
        return {"color": "k", "ls": "--", "lw": 1.1}
    return {"color": "0.4", "ls": (0, (1, 1.3)), "lw": 1.4}


def town_map_figure(town: TownMap | None = None, routes: tuple[str, ...] = tuple(NAMED_ROUTES)) -> plt.Figure:
    """The town's lanes, junctions and the named routes (start marked with a dot, end with an arrow)."""
    with style():
        return _town_map_figure(town, routes)


def _town_map_figure(town: TownMap | None, routes: tuple[str, ...]) -> plt.Figure:
    town = town or default_town()
    fig, ax = plt.subplots(figsize=(11, 5.6), layout="constrained")
    ax.grid(False)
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


def save_figure(fig: plt.Figure, out: str | Path, dpi: int = DPI) -> Path:
    """Save atomically (temp file, then rename), cropped to what is drawn (a legend outside the axes included)."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out, out.suffix) as tmp:  # savefig's format: the suffix
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight", pad_inches=STYLE["savefig.pad_inches"])
    plt.close(fig)
    return out


def shown(path: str | Path):
    """A saved figure as a notebook output (an ``IPython.display.Image``): shown inline in an executed notebook,
    whatever matplotlib backend drew it."""
    from IPython.display import Image

    return Image(filename=str(path))


def deviation_figure(hist_csv) -> plt.Figure:
    """Per-step |lateral deviation| and |heading error| of the experts: the share of steps at or above each value
    (a survival curve; log axis), with the reward's thresholds.

    The y axis stops at half a step's share (0.5 / the driver's step count, the smallest positive share any curve
    can take): a curve that drops to no step at all ends with a drop to that floor, not to floating-point noise.
    The histograms' last bin holds every step beyond the range (``sirl.evaluation.LAT_BINS``, ``HEAD_BINS``).
    """
    import pandas as pd

    from sirl.envs.config import default_config

    df = pd.read_csv(hist_csv)
    c = default_config()
    with style():
        fig, axes = plt.subplots(1, 2, figsize=(7.2, 2.9), layout="constrained")
        kinds = (("lateral_m", "|lateral deviation| [m]", c["deviation_threshold_m"], "m"),
                 ("heading_rad", "|heading error| [rad]", c["heading_threshold_rad"], "rad"))  # fmt: skip
        drivers = [m for m in (registry.role("prior"), registry.role("reference")) if m in set(df["driver"])]
        drivers += sorted(set(df["driver"]) - set(drivers))
        floors = []
        for ax, (kind, xlabel, thr, unit) in zip(axes, kinds, strict=True):
            d = df[df["kind"] == kind].sort_values("bin_lo")
            lo = np.sort(d["bin_lo"].unique())
            width = float(np.median(np.diff(lo))) if len(lo) > 1 else 1.0
            x_max = 0.0
            for driver in drivers:
                g = d[d["driver"] == driver]
                steps = g["steps"].to_numpy(dtype=float)
                if not steps.sum():
                    continue
                floor = 0.5 / steps.sum()
                floors.append(floor)
                at_or_above = np.cumsum(steps[::-1])[::-1] / steps.sum()  # exact: the last bins' sum, no 1 - cumsum
                last = int(np.flatnonzero(steps)[-1])
                bins = g["bin_lo"].to_numpy()
                x = np.r_[bins[: last + 1], bins[last] + width]
                if last < len(steps) - 1:  # past the largest deviation: no step (drawn down to the floor)
                    y = np.r_[at_or_above[: last + 1], floor]
                else:  # steps in the last bin, which holds everything beyond the range: the curve ends there
                    y = np.r_[at_or_above[: last + 1], at_or_above[last]]
                    ax.annotate(f"{at_or_above[last]:.1%} at or\nabove {bins[last]:g} {unit}", (x[-1], y[-1]),
                                xytext=(-2, -5), textcoords="offset points", ha="right", va="top",
                                fontsize=7)  # fmt: skip
                label = registry.get(driver).label if driver in registry.names() else driver
                ax.step(x, y, where="post", label=f"{label}: {int(steps.sum()):,} steps", **expert_line(driver))
                x_max = max(x_max, x[-1])
            x_max = max(x_max, thr) * 1.03
            ax.axvspan(thr, x_max, color="0.93", lw=0, zorder=0)
            ax.annotate(f" threshold {thr:g} {unit}", (thr, 1.0), xycoords=("data", "axes fraction"), va="top",
                        ha="left", fontsize=7, color="0.35")  # fmt: skip
            ax.set_yscale("log")
            ax.set_xlim(0, x_max)
            ax.set_xlabel(xlabel)
            ax.grid(axis="x", visible=False)
        for ax in axes:
            ax.set_ylim(min(floors, default=1e-3), 1.6)
        axes[0].set_ylabel("share of steps at or above x")
        handles, labels = axes[0].get_legend_handles_labels()
        handles.append(plt.Rectangle((0, 0), 1, 1, color="0.93"))
        labels.append("beyond the reward's threshold: a deviating step")
        fig.legend(handles, labels, loc="outside lower center", ncol=len(labels))
        fig.suptitle("Experts' per-step deviation from the route's desired pose (all named routes, dense traffic)")
    return fig


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sirl.plots")
    p.add_argument("figure", choices=["town-map", "deviation"])
    p.add_argument("--out", required=True)
    p.add_argument("--hist", default="data/experts/deviation_hist.csv", help="deviation: the experts' histograms")
    args = p.parse_args(argv)
    fig = town_map_figure() if args.figure == "town-map" else deviation_figure(args.hist)
    print(f"wrote {save_figure(fig, args.out)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
