"""The paper's figures (5: training curves, 6: first-episode actions) and the studies' figures, drawn in
:func:`sirl.plots.style` and saved with :func:`sirl.plots.save_figure`.

The training-curve figures show every seed's own training episodes (a thin line with markers at each episode's
end, in env steps): a line never joins two seeds. On top, the mean over seeds in equal bins of env steps, drawn
only over bins where at least 2 seeds ended an episode (a one-seed "mean" would be that seed again).
"""

from __future__ import annotations

import textwrap

import numpy as np

from sirl import registry
from sirl.experiments.studies import policy_names

SEED_MARKERS = "os^Dv<>p"
MEAN_LW = 1.9
MIN_SEEDS = 2  # the mean over seeds is drawn in a bin only where at least this many seeds ended an episode
VARIANT_COLOURS = ("C1", "C9", "C6", "C8", "C5", "C7")  # after SIRL's own colour: none a learner's


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _seeds_text(seeds) -> str:
    seeds = sorted(int(s) for s in seeds)
    if not seeds:
        return "no seeds"
    if len(seeds) == 1:
        return f"seed {seeds[0]}"
    if seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"seeds {seeds[0]}-{seeds[-1]}"
    return "seeds " + ", ".join(map(str, seeds))


def _has(df, *columns) -> bool:
    return df is not None and len(df) > 0 and all(c in df.columns for c in columns)


def _seed_traces(ax, episodes, colour: str, markers: dict, tag: str) -> None:
    """One thin line per seed through that seed's training episodes (x: env steps at the episode's end)."""
    for seed, g in episodes.groupby("train_seed", sort=True):
        g = g.sort_values("timesteps")
        ax.plot(g["timesteps"].to_numpy(), g["total_reward"].to_numpy(), color=colour, lw=0.7, alpha=0.75,
                marker=markers.get(seed, "o"), ms=3.2, mew=0, gid=f"seed|{tag}|{seed}")  # fmt: skip


def bin_means(episodes, edges):
    """``(lo, hi, mean, n_seeds)`` of each bin of env steps where at least :data:`MIN_SEEDS` seeds ended a
    training episode: the mean over seeds of each seed's mean total reward in the bin."""
    bins = len(edges) - 1
    b = np.clip(np.digitize(episodes["timesteps"], edges[1:-1]), 0, bins - 1)
    per_seed = episodes.assign(bin=b).groupby(["bin", "train_seed"])["total_reward"].mean().groupby("bin")
    mean, n = per_seed.mean(), per_seed.size()
    keep = n.index[n >= MIN_SEEDS]
    return edges[keep], edges[keep + 1], mean[keep].to_numpy(), n[keep].to_numpy()


def _seed_mean(ax, episodes, edges, colour: str, tag: str) -> None:
    """The mean over seeds as a bold step over each bin with :data:`MIN_SEEDS` seeds; broken at other bins."""
    lo, hi, mean, _ = bin_means(episodes, edges)
    runs = np.split(np.arange(len(lo)), np.flatnonzero(~np.isclose(lo[1:], hi[:-1])) + 1) if len(lo) else []
    for run in runs:  # consecutive bins: one line; a gap (a bin with fewer seeds) breaks it
        x = np.r_[lo[run], hi[run[-1]]]
        y = np.r_[mean[run], mean[run[-1]]]
        ax.plot(x, y, drawstyle="steps-post", color=colour, lw=MEAN_LW, alpha=0.95, solid_capstyle="butt",
                gid=f"mean|{tag}")  # fmt: skip


def _legend(fig, plt, groups) -> None:
    """One legend for the whole figure, below the panels: one row per group of entries (rows of a group too long
    for the widest row wrap)."""
    ncol = max(1, min(5, max((len(g) for g in groups), default=1)))
    blank = plt.Line2D([], [], ls="none", label=" ")
    rows = []
    for g in groups:
        for k in range(0, len(g), ncol):
            chunk = list(g[k : k + ncol])
            rows.append(chunk + [blank] * (ncol - len(chunk)))
    handles = [rows[r][c] for c in range(ncol) for r in range(len(rows))]  # the legend fills column by column
    fig.legend(handles=handles, loc="outside lower center", ncol=ncol, columnspacing=1.6, handlelength=2.2)


def _trace_handles(plt, seeds, markers, bin_steps: float) -> list:
    """Legend entries for the per-seed markers and the bold mean (drawn in grey: each method has its colour)."""
    h = [plt.Line2D([], [], color="0.35", lw=0.7, marker=markers[s], ms=3.2, mew=0, label=f"seed {s}")
         for s in seeds]  # fmt: skip
    mean = f"mean over seeds, per {bin_steps:,.0f}-step bin with \u2265 {MIN_SEEDS} seeds"
    h.append(plt.Line2D([], [], color="0.35", lw=MEAN_LW, label=mean))
    return h


def _budget(train_episodes, evals, methods, budget) -> tuple[int, str]:
    """The training budget (env steps per run) and how the title says it."""
    if budget is None and _has(evals, "budget", "method"):
        b = evals.loc[evals["method"].isin(methods), "budget"].dropna()
        budget = int(b.max()) if len(b) else None
    if budget is not None:
        return int(budget), f"{int(budget):,} env steps per run"
    last = int(train_episodes["timesteps"].max()) if _has(train_episodes, "timesteps") else 1
    return max(last, 1), f"episodes up to {last:,} env steps"


def learning_curves(train_episodes, evals, routes: tuple[str, ...], path, bins: int = 10, *,
                    budget: int | None = None, profile: str | None = None):  # fmt: skip
    """Figure 5: every learner's training-episode total reward against env steps, one panel per route (shared y).

    Each seed's training episodes are a thin line with markers in the method's colour (marker: the seed), at
    the env step where the episode ended; the bold step is the mean over seeds in ``bins`` equal bins of the
    budget, drawn only where at least :data:`MIN_SEEDS` seeds ended an episode in the bin (a learner whose
    episodes are few and long, like SIRL's, gets a mean only where two of its seeds' episodes fall in one bin:
    its seeds' points are the data). The horizontal lines are the sparse and the dense expert's mean evaluation
    total reward on that route.

    ``budget``: env steps per training run (default: the evaluations' ``budget`` column, else the last
    episode's end); ``profile``: the profile's name for the title.
    """
    plt = _plt()
    from sirl.plots import expert_line, save_figure, style

    learners = [m for m in registry.learners() if _has(train_episodes, "method") and m in set(train_episodes["method"])]
    seeds = sorted(set(train_episodes["train_seed"])) if _has(train_episodes, "train_seed") else []
    markers = {s: SEED_MARKERS[k % len(SEED_MARKERS)] for k, s in enumerate(seeds)}
    budget, budget_text = _budget(train_episodes, evals, learners, budget)
    edges = np.linspace(0, budget, bins + 1)
    experts = [registry.role("prior"), registry.role("reference")]
    with style():
        fig, axes = plt.subplots(1, len(routes), figsize=(max(1.75 * len(routes) + 0.7, 6.4), 3.0), sharey=True,
                                 squeeze=False, layout="constrained")  # fmt: skip
        drawn_experts = set()
        for ax, route in zip(axes[0], routes, strict=True):
            t = train_episodes[train_episodes["train_route"] == route] if learners else train_episodes
            for m in learners:
                g = t[t["method"] == m]
                if len(g):
                    _seed_traces(ax, g, registry.get(m).colour or "0.3", markers, m)
                    _seed_mean(ax, g, edges, registry.get(m).colour or "0.3", m)
            if _has(evals, "eval_route", "train_route", "method", "total_reward"):
                e = evals[(evals["eval_route"] == route) & (evals["train_route"] == route)]
                for m in experts:
                    level = e.loc[e["method"] == m, "total_reward"]
                    if len(level):
                        ax.axhline(level.mean(), gid=f"expert|{m}", zorder=1.5, **expert_line(m))
                        drawn_experts.add(m)
            ax.set_title(route)
            ax.set_xlim(0, budget * 1.03)  # room for the markers of episodes that end at the budget
            ax.set_xlabel("env steps")
            ax.xaxis.set_major_locator(plt.MaxNLocator(4))
        axes[0][0].yaxis.set_major_locator(plt.MaxNLocator(6, steps=[1, 2, 2.5, 5, 10]))
        axes[0][0].set_ylabel("total reward per training episode")
        methods = [plt.Line2D([], [], color=registry.get(m).colour or "0.3", lw=MEAN_LW, label=registry.get(m).label)
                   for m in learners]  # fmt: skip
        levels = [plt.Line2D([], [], label=f"{registry.get(m).label}: evaluation mean", **expert_line(m))
                  for m in experts if m in drawn_experts]  # fmt: skip
        _legend(fig, plt, [methods, _trace_handles(plt, seeds, markers, budget / bins), levels])
        where = f", {profile} profile" if profile else ""
        fig.suptitle(f"Figure 5. Training episodes{where}: {budget_text}, {_seeds_text(seeds)}")
    save_figure(fig, path)
    return fig


def action_distributions(actions, path, *, bins: int = 40):
    """Figure 6: in each learner's column, the distribution of the actions it executed in its first training
    episode (filled, the method's colour) over the control prior's in the same steps (the sparse expert's mean,
    recorded in those runs; black outline), pooled over seeds. Rows: steer and throttle, each on its action range;
    densities (each histogram integrates to 1 over the range)."""
    plt = _plt()
    from sirl.plots import save_figure, style

    methods = [m for m in registry.learners() if _has(actions, "method") and m in set(actions["method"])]
    prior = registry.get(registry.role("prior")).label
    prior = prior[:1].lower() + prior[1:]  # mid-sentence
    seeds = sorted(set(actions["train_seed"])) if _has(actions, "train_seed") else []
    routes = sorted(set(actions["train_route"])) if _has(actions, "train_route") else []
    with style():
        fig, axes = plt.subplots(2, max(len(methods), 1), figsize=(1.75 * max(len(methods), 1) + 0.7, 3.9),
                                 squeeze=False, sharex="row", sharey="row", layout="constrained")  # fmt: skip
        for row, (name, lim, label) in enumerate((("steer", (-1, 1), "steer [-1, 1]"),
                                                  ("throttle", (0, 1), "throttle [0, 1]"))):  # fmt: skip
            edges = np.linspace(*lim, bins + 1)
            for col, m in enumerate(methods):
                ax = axes[row][col]
                a = actions[actions["method"] == m]
                ax.hist(np.clip(a[name], *lim), bins=edges, density=True, color=registry.get(m).colour or "0.5",
                        alpha=0.55, lw=0, gid=f"executed|{m}")  # fmt: skip
                p = a[f"prior_{name}"].dropna()
                ax.hist(np.clip(p, *lim), bins=edges, density=True, histtype="step", color="k", lw=1.0,
                        gid=f"prior|{m}")  # fmt: skip
                if row == 0:
                    ax.set_title(f"{registry.get(m).label}\n{len(a):,} steps")
                ax.set_xlim(*lim)
                ax.set_xlabel(label)
                ax.grid(axis="x", visible=False)
            axes[row][0].set_ylabel("density")
        handles = [plt.Rectangle((0, 0), 1, 1, color="0.55", alpha=0.55, lw=0,
                                 label="executed action (the method's colour)"),
                   plt.Line2D([], [], color="k", lw=1.0,
                              label=f"control prior (the {prior}'s mean) in the same steps")]  # fmt: skip
        fig.legend(handles=handles, loc="outside lower center", ncol=2)
        where = f" on {', '.join(routes)}" if routes else ""
        fig.suptitle(f"Figure 6. Actions in each method's first training episode{where} ({_seeds_text(seeds)} "
                     "pooled) against the control prior")  # fmt: skip
    save_figure(fig, path)
    return fig


def explained_labels(labels) -> dict[str, str]:
    """``{label: what it means alone}``: a label ``"same, X"`` names the last full label before it, with X."""
    out, base = {}, None
    for label in labels:
        head, _, rest = label.partition(",")
        if head.strip().lower() == "same" and base is not None:
            out[label] = f"{base}, with {rest.strip()}"
        else:
            out[label], base = label, label
    return out


def variant_curves(train_episodes, evals, path, route: str = "route00", bins: int = 10, *,
                   budget: int | None = None):  # fmt: skip
    """A study's SIRL variants: one panel each (shared axes, in the study's order), with each seed's
    training-episode total reward against env steps on ``route`` (thin lines, marker: the seed) and the mean over
    seeds in ``bins`` equal bins of env steps with at least :data:`MIN_SEEDS` seeds (bold step), over the sparse
    expert's evaluation total reward there (dashed: its mean; band: the range of its per-seed means).

    A panel's title is the variant's label as the tables print it; a label ``"same, X"`` gets what it is short
    for on a second line (:func:`explained_labels`)."""
    plt = _plt()
    from sirl.plots import expert_line, save_figure, style

    ours, prior = registry.role("ours"), registry.role("prior")
    t = train_episodes
    if _has(t, "method", "train_route"):
        t = t[(t["method"] == ours) & (t["train_route"] == route)]
    variants = list(dict.fromkeys(t["variant"])) if _has(t, "variant") else []  # the study's order, as run
    explained = explained_labels(variants)
    seeds = sorted(set(t["train_seed"])) if _has(t, "train_seed") else []
    markers = {s: SEED_MARKERS[k % len(SEED_MARKERS)] for k, s in enumerate(seeds)}
    budget, budget_text = _budget(t, evals[evals["method"] == ours] if _has(evals, "method") else None, [ours],
                                  budget)  # fmt: skip
    edges = np.linspace(0, budget, bins + 1)
    colours = [registry.get(ours).colour or "C0", *VARIANT_COLOURS]
    per_seed_tr = None
    if _has(evals, "eval_route", "method", "train_seed", "total_reward"):
        e = evals[(evals["eval_route"] == route) & (policy_names(evals) == prior)]
        per_seed_tr = e.groupby("train_seed")["total_reward"].mean() if len(e) else None
    n = max(len(variants), 1)
    ncols = min(n, 2)
    nrows = -(-n // ncols)
    with style():
        fig, axes = plt.subplots(nrows, ncols, figsize=(7.2, 0.6 + 2.35 * nrows), sharex=True, sharey=True,
                                 squeeze=False, layout="constrained")  # fmt: skip
        for k, ax in enumerate(axes.ravel()):
            if k >= len(variants):
                ax.set_visible(len(variants) == 0)
                continue
            variant = variants[k]
            g = t[t["variant"] == variant]
            colour = colours[k % len(colours)]
            if per_seed_tr is not None:
                ax.axhspan(per_seed_tr.min(), per_seed_tr.max(), color="0.9", lw=0, zorder=0.5)
                ax.axhline(per_seed_tr.mean(), gid=f"expert|{prior}", zorder=1.5, **expert_line(prior))
            _seed_traces(ax, g, colour, markers, variant)
            _seed_mean(ax, g, edges, colour, variant)
            title = variant
            if explained[variant] != variant:
                title += "\n" + textwrap.fill(f"= {explained[variant]}", 54)
            ax.set_title(title, loc="left", color=colour)
            ax.set_xlim(0, budget * 1.03)
        for ax in axes[-1]:
            ax.set_xlabel("env steps")
        for ax in axes[:, 0]:
            ax.set_ylabel("total reward\nper training episode")
        levels = []
        if per_seed_tr is not None:
            levels = [plt.Line2D([], [], label=f"{registry.get(prior).label}: evaluation mean", **expert_line(prior)),
                      plt.Rectangle((0, 0), 1, 1, color="0.9", lw=0, label="its range over seeds")]  # fmt: skip
        _legend(fig, plt, [_trace_handles(plt, seeds, markers, budget / bins), levels])
        fig.suptitle(f"Variants of {registry.get(ours).label}: training episodes on {route}: {budget_text}, "
                     f"{_seeds_text(seeds)}")  # fmt: skip
    save_figure(fig, path)
    return fig
