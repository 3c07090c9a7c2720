"""The figures, from small hand-made tables: what each draws (per-seed lines that never join two seeds, shared
axes, one figure legend, the prior under every method, a log axis that stops at half a step's share)."""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pytest

from sirl import registry
from sirl.experiments.figures import action_distributions, explained_labels, learning_curves, variant_curves
from sirl.plots import deviation_figure

ROUTES = ("route00", "route01")
BUDGET = 1000  # env steps per run: 10 bins of 100 steps
# per (learner, seed): the env steps at which its training episodes end. The first learner's seed 1 has a gap
# (150, then 900): only bin [100, 200) holds both its seeds; the second learner's seeds share bin [500, 600).
EPISODES = {(0, 0): [100, 200, 300, 400], (0, 1): [150, 900, 950], (1, 0): [500], (1, 1): [550, 700]}


def _learners():
    return registry.learners()[:2]


def _train() -> pd.DataFrame:
    rows = []
    for r, route in enumerate(ROUTES):
        for (m, seed), steps in EPISODES.items():
            for k, t in enumerate(steps):
                rows.append({"method": _learners()[m], "train_route": route, "train_seed": seed, "episode": k,
                             "timesteps": t, "total_reward": 10.0 * r + 3.0 * k - 4.0 * seed - 2.0 * m,
                             "route_completion": 100.0})  # fmt: skip
    return pd.DataFrame(rows)


def _evals() -> pd.DataFrame:
    rows = []
    for r, route in enumerate(ROUTES):
        for m in (*_learners(), registry.role("prior"), registry.role("reference")):
            for seed in (0, 1):
                rows.append({"method": m, "train_route": route, "eval_route": route, "train_seed": seed,
                             "budget": BUDGET if registry.get(m).learns else np.nan,
                             "total_reward": 5.0 + r + seed + (m == registry.role("reference"))})  # fmt: skip
    return pd.DataFrame(rows)


def _is_expert_level(line) -> bool:
    return str(line.get_gid()).startswith("expert|")


def _is_mean(line) -> bool:
    return str(line.get_gid()).startswith("mean|")


@pytest.fixture
def fig5(tmp_path):
    fig = learning_curves(_train(), _evals(), ROUTES, tmp_path / "fig5.png")
    assert (tmp_path / "fig5.png").stat().st_size > 0
    return fig


def test_figure5_no_line_joins_two_seeds(fig5):
    train = _train()
    axes = fig5.axes
    assert [ax.get_title() for ax in axes] == list(ROUTES)
    for ax, route in zip(axes, ROUTES, strict=True):
        t = train[train["train_route"] == route]
        seeds = {(m, s): set(zip(g["timesteps"], g["total_reward"], strict=True))
                 for (m, s), g in t.groupby(["method", "train_seed"])}  # fmt: skip
        traces = [ln for ln in ax.lines if not _is_expert_level(ln) and not _is_mean(ln)]
        assert len(traces) == len(seeds)  # one line per seed and learner, none for a pair of seeds
        for ln in traces:
            points = list(zip(ln.get_xdata(), ln.get_ydata(), strict=True))
            owners = [k for k, eps in seeds.items() if set(points) == eps and len(points) == len(eps)]
            assert len(owners) == 1, f"{route}: a line through {points} is no single seed's episodes"


def test_figure5_mean_only_over_bins_with_two_seeds(fig5):
    train = _train()
    edges = np.linspace(0, BUDGET, 11)
    for ax, route in zip(fig5.axes, ROUTES, strict=True):
        means = [ln for ln in ax.lines if _is_mean(ln)]
        assert {ln.get_gid() for ln in means} == {f"mean|{m}" for m in _learners()}
        for ln in means:
            m = ln.get_gid().split("|", 1)[1]
            t = train[(train["train_route"] == route) & (train["method"] == m)]
            x = ln.get_xdata()
            for lo, hi in itertools.pairwise(x):  # each step of the mean spans one bin
                assert np.isclose(hi - lo, edges[1] - edges[0])
                inside = t[(t["timesteps"] >= lo) & (t["timesteps"] < hi)]
                assert inside["train_seed"].nunique() >= 2, f"{route}, {m}: a mean over bin [{lo}, {hi})"
        first = next(ln for ln in means if ln.get_gid() == f"mean|{_learners()[0]}")
        assert list(first.get_xdata()) == [100, 200]  # the bin its two seeds share, not across the gap


def test_figure5_shared_y_one_figure_legend_and_a_title(fig5):
    assert len({ax.get_ylim() for ax in fig5.axes}) == 1
    assert len(fig5.legends) == 1 and all(ax.get_legend() is None for ax in fig5.axes)
    fig5.canvas.draw()
    legend = fig5.legends[0].get_window_extent()
    assert all(legend.y1 <= ax.get_window_extent().y0 for ax in fig5.axes)  # below the panels, covering none
    texts = [t.get_text() for t in fig5.legends[0].get_texts()]
    for m in (*_learners(), registry.role("prior"), registry.role("reference")):
        assert sum(registry.get(m).label in t for t in texts) == 1  # every method and expert level once
    levels = [ln for ax in fig5.axes for ln in ax.lines if _is_expert_level(ln)]
    assert len(levels) == 2 * len(ROUTES)
    title = fig5._suptitle.get_text()
    assert f"{BUDGET:,} env steps per run" in title and "seeds 0-1" in title
    assert fig5.axes[0].get_xlabel() == "env steps"
    assert fig5.axes[0].get_ylabel() == "total reward per training episode"


def _actions() -> pd.DataFrame:
    rng = np.random.default_rng(0)
    rows = []
    for m, method in enumerate(_learners()):
        for seed in (0, 1):
            n = 50 + 10 * seed
            rows.append(pd.DataFrame({"method": method, "train_route": ROUTES[0], "train_seed": seed,
                                      "step": np.arange(n), "steer": rng.uniform(-1, 1, n),
                                      "throttle": rng.uniform(0, 1, n),
                                      "prior_steer": np.full(n, -0.5 + 0.6 * m + 0.1 * seed),
                                      "prior_throttle": rng.uniform(0.2 + 0.3 * m, 0.6 + 0.3 * m, n)}))  # fmt: skip
    return pd.concat(rows, ignore_index=True)


def test_figure6_prior_under_every_method(tmp_path):
    actions = _actions()
    fig = action_distributions(actions, tmp_path / "fig6.png")
    axes = np.array(fig.axes).reshape(2, -1)
    assert axes.shape == (2, len(_learners()))  # no panel of its own for the prior
    for col, m in enumerate(_learners()):
        assert registry.get(m).label in axes[0, col].get_title()
        a = actions[actions["method"] == m]
        for row, (name, lim) in enumerate((("steer", (-1, 1)), ("throttle", (0, 1)))):
            ax = axes[row, col]
            outlines = [p for p in ax.patches if not p.get_fill()]
            bars = [p for p in ax.patches if p.get_fill()]
            assert len(outlines) == 1 and len(bars) == 40
            expected, _ = np.histogram(a[f"prior_{name}"], bins=np.linspace(*lim, 41), density=True)
            heights = outlines[0].get_xy()[1:-1:2, 1]  # a step outline: two vertices per bin
            assert np.allclose(heights, expected), f"{m}, {name}: the outline is not this method's runs' prior"
            assert ax.get_xlabel() == f"{name} [{lim[0]}, {lim[1]}]"
        assert axes[0, col].get_ylim() == axes[0, 0].get_ylim()
    assert axes[0, 0].get_ylabel() == "density" and axes[1, 0].get_ylabel() == "density"
    assert len(fig.legends) == 1 and all(ax.get_legend() is None for ax in fig.axes)
    assert fig._suptitle is not None and fig._suptitle.get_text()


def test_study_labels_explained_in_order():
    labels = ["base (paper)", "variant A, x 1", "same, y 2", "same, y 3", "other"]
    assert explained_labels(labels) == {"base (paper)": "base (paper)", "variant A, x 1": "variant A, x 1",
                                        "same, y 2": "variant A, x 1, with y 2",
                                        "same, y 3": "variant A, x 1, with y 3", "other": "other"}  # fmt: skip


def test_variant_curves_per_seed_in_the_study_order(tmp_path):
    ours, prior = registry.role("ours"), registry.role("prior")
    train = _train()
    train = train[train["method"] == _learners()[0]].copy()
    order = ["variant A, x 1", "same, y 2"]  # "same" is short for the one before it, so its order is kept
    train = pd.concat([train.assign(variant=v, method=ours) for v in order], ignore_index=True)
    evals = _evals()
    fig = variant_curves(train, evals, tmp_path / "v.png", route=ROUTES[0])
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_title(loc="left").split("\n")[0] for ax in panels] == order
    assert "variant A, x 1, with y 2" in panels[1].get_title(loc="left").replace("\n", " ")
    t = train[train["train_route"] == ROUTES[0]]
    for ax, v in zip(panels, order, strict=True):
        runs = {s: set(g["timesteps"]) for s, g in t[t["variant"] == v].groupby("train_seed")}
        traces = [ln for ln in ax.lines if not _is_expert_level(ln) and not _is_mean(ln)]
        assert sorted(set(ln.get_xdata()) in runs.values() for ln in traces) == [True] * len(runs)
    assert len({ax.get_ylim() for ax in panels}) == 1
    assert len(fig.legends) == 1 and all(ax.get_legend() is None for ax in fig.axes)
    assert prior in {ln.get_gid().split("|")[1] for ax in panels for ln in ax.lines if _is_expert_level(ln)}


def test_deviation_figure_log_axis_stops_at_half_a_step(tmp_path):
    lat = np.round(np.arange(0.0, 1.0, 0.1), 2)
    head = np.round(np.arange(0.0, 0.1, 0.01), 3)
    # the reference's counts are ones where 1 - cumsum(share) leaves 1.1e-16, not 0, past its last step
    steps = {registry.role("prior"): [300, 300, 300, 60, 30, 9, 1, 0, 0, 0],
             registry.role("reference"): [347, 169, 109, 331, 103, 0, 0, 0, 0, 0]}  # fmt: skip
    rows = [{"driver": d, "kind": kind, "bin_lo": lo, "steps": n}
            for d, counts in steps.items() for kind, bins in (("lateral_m", lat), ("heading_rad", head))
            for lo, n in zip(bins, counts, strict=True)]  # fmt: skip
    pd.DataFrame(rows).to_csv(tmp_path / "hist.csv", index=False)
    fig = deviation_figure(tmp_path / "hist.csv")
    floor = 0.5 / max(sum(c) for c in steps.values())
    for ax in fig.axes:
        assert ax.get_yscale() == "log"
        lo, hi = ax.get_ylim()
        assert lo >= floor * 0.999 and lo > 1e-6 and hi >= 1.0
        for ln in ax.lines:
            y = np.asarray(ln.get_ydata(), float)
            assert (y > 0).all() and y.min() >= lo * 0.999  # no value at float noise
    assert "[m]" in fig.axes[0].get_xlabel() and "[rad]" in fig.axes[1].get_xlabel()
    assert fig.axes[0].get_ylabel()
    assert len(fig.legends) == 1 and all(ax.get_legend() is None for ax in fig.axes)
