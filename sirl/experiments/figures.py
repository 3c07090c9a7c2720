"""The paper's figures (5: training curves, 6: first-episode actions) and the studies' figures, saved with
:func:`sirl.plots.save_figure`."""

from __future__ import annotations

import numpy as np

from sirl import registry


def _binned_curve(ax, episodes, bins: int, colour: str, label: str) -> None:
    """Training-episode TR in ``bins`` equal bins of env steps: the mean over seeds of each seed's bin mean, and
    the range over seeds shaded."""
    edges = np.linspace(0, episodes["timesteps"].max(), bins + 1)
    g = episodes.assign(bin=np.clip(np.digitize(episodes["timesteps"], edges[1:-1]), 0, bins - 1))
    per = g.groupby(["bin", "train_seed"])["total_reward"].mean().groupby("bin")
    x = (edges[:-1] + edges[1:])[per.mean().index] / 2
    ax.plot(x, per.mean().values, "o-", ms=3, color=colour, label=label)
    ax.fill_between(x, per.min().values, per.max().values, color=colour, alpha=0.15)


def learning_curves(train_episodes, evals, routes: tuple[str, ...], path, bins: int = 10):
    """Figure 5: SIRL's (and the baselines') training-episode TR against env steps, per route, mean over seeds
    (shaded: the range over seeds), with the sparse and the dense expert's level on that route."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(routes), figsize=(4.2 * len(routes), 3.4), squeeze=False, sharey=False)
    for ax, route in zip(axes[0], routes, strict=True):
        t = train_episodes[train_episodes["train_route"] == route] if len(train_episodes) else train_episodes
        for m in registry.learners():
            g = t[t["method"] == m] if len(t) else t
            if not len(g):
                continue
            _binned_curve(ax, g, bins, registry.get(m).colour, registry.get(m).label)
        e = evals[(evals["eval_route"] == route) & (evals["train_route"] == route)]
        for m, style in ((registry.role("prior"), "--"), (registry.role("reference"), ":")):
            level = e[e["method"] == m]["total_reward"]
            if len(level):
                ax.axhline(level.mean(), ls=style, color="k", label=f"{registry.get(m).label} (eval)")
        ax.set_title(route)
        ax.set_xlabel("env steps")
        ax.set_ylabel("total reward per training episode")
    axes[0][0].legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    from sirl.plots import save_figure

    save_figure(fig, path)
    return fig


def action_distributions(actions, path):
    """Figure 6: the distribution of each method's executed actions in its first training episode, against the
    control prior's (the sparse expert's mean, recorded in the same episodes)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = [m for m in registry.learners() if m in set(actions["method"])]
    fig, axes = plt.subplots(2, len(methods) + 1, figsize=(3.2 * (len(methods) + 1), 5.2), squeeze=False)
    ours = registry.role("ours")
    prior = actions[actions["method"] == ours] if ours in methods else actions
    for row, (name, lim) in enumerate((("steer", (-1, 1)), ("throttle", (0, 1)))):  # the action space
        bins = np.linspace(*lim, 41)
        for col, m in enumerate(methods):
            a = actions[actions["method"] == m]
            axes[row][col].hist(np.clip(a[name], *lim), bins=bins, color="C0", density=True)
            axes[row][col].set_title(f"{registry.get(m).label}: {name}", fontsize=9)
        p = prior[f"prior_{name}"].dropna()
        axes[row][-1].hist(np.clip(p, *lim), bins=bins, color="C1", density=True)
        axes[row][-1].set_title(f"control prior: {name}", fontsize=9)
    for ax in axes.ravel():
        ax.set_yticks([])
    fig.tight_layout()
    from sirl.plots import save_figure

    save_figure(fig, path)
    return fig


def variant_curves(train_episodes, evals, path, route: str = "route00", bins: int = 10):
    """Each SIRL variant's training-episode TR against env steps on ``route`` (mean over seeds; shaded: the range
    over seeds), with the sparse expert's evaluation TR there (mean; dotted: its range over seeds)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.0, 3.6))
    t = train_episodes[(train_episodes["method"] == registry.role("ours")) & (train_episodes["train_route"] == route)]
    for k, (variant, g) in enumerate(t.groupby("variant", sort=True)):
        _binned_curve(ax, g, bins, f"C{k}", variant)
    prior = registry.role("prior")
    e = evals[(evals["eval_route"] == route) & (evals["method"] == prior)]
    if len(e):
        per_seed_tr = e.groupby("train_seed")["total_reward"].mean()
        ax.axhline(per_seed_tr.mean(), ls="--", color="k", label=f"{registry.get(prior).label} (eval)")
        for v in (per_seed_tr.min(), per_seed_tr.max()):
            ax.axhline(v, ls=":", lw=0.8, color="k")
    ax.set_title(route)
    ax.set_xlabel("env steps")
    ax.set_ylabel("total reward per training episode")
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    from sirl.plots import save_figure

    save_figure(fig, path)
    return fig
