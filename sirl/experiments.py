"""The paper's experiments as grids of runs, and their tables and figures (what the notebooks call).

A :class:`Profile` sets the scale: ``smoke`` (CI: seconds, every code path), ``quick`` (the default of
``make reproduce``: every table and figure on 2 cores in well under an hour) and ``paper`` (the paper's
scale, hours; spread it over a Ray cluster). The grids share runs: Table 3 is the first training
episode of Table 1's route00 runs, Table 4 evaluates Table 1's models on the unseen ``test`` route,
Figure 5 is Table 1's training episodes and Figure 6 their first episode's actions; the sigma study
shares its sigma_psi = 0.01 runs with Table 1.

Tables report, per method, the mean over seeds of each run's mean over its evaluation episodes, with a
95% Student-t confidence interval over seeds, beside the paper's CARLA numbers (:data:`PAPER`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from sirl.runner import RunSpec, spec
from sirl.training import METHODS

LEARNERS = METHODS  # ("sirl", "sac", "residual", "kl")
TABLE1_METHODS = ("sirl", "sparse-expert", "sac", "residual", "kl", "dense-expert")  # the paper's row order
LABELS = {"sirl": "SIRL (ours)", "sparse-expert": "Sparse expert", "sac": "SAC", "residual": "Residual RL",
          "kl": "KL-regularised SAC", "dense-expert": "Expert (dense)"}  # fmt: skip
TRAIN_ROUTES = ("route00", "route01", "route02", "route03")
SIGMAS = (0.1, 0.05, 0.01, 0.005, 0.001)  # the paper's Table 2
SIGMA_DEFAULT = 0.01

# The paper's CARLA numbers (LaTeX source, Tables 1-4). TR "-" in the paper is None here. RC in percent.
PAPER: dict[str, Any] = {
    "table1": {
        "sirl": {"route00": (12.30, 100), "route01": (15.52, 100), "route02": (12.00, 100), "route03": (13.21, 100)},
        "sparse-expert": {"route00": (8.73, 100), "route01": (14.41, 100), "route02": (10.39, 100),
                          "route03": (12.27, 100)},
        "sac": {"route00": (None, 5.42), "route01": (None, 8.15), "route02": (None, 8.60), "route03": (None, 4.80)},
        "residual": {"route00": (None, 5.55), "route01": (None, 7.94), "route02": (None, 10.01),
                     "route03": (None, 12.3)},
        "kl": {"route00": (None, 4.46), "route01": (None, 5.81), "route02": (None, 6.25), "route03": (None, 6.48)},
        "dense-expert": {"route00": (14.2, 100), "route01": (17.43, 100), "route02": (16.23, 100),
                         "route03": (15.87, 100)},
    },
    "table2": {0.1: (100, 13.63), 0.05: (100, 14.89), 0.01: (100, 15.19), 0.005: (100, 14.87), 0.001: (100, 14.37)},
    "table3": {  # route completion %, outside route lanes %, collisions, red lights
        "sirl": (100, 0, 4, 0), "kl": (2.42, 22.26, 1, 0), "residual": (4.94, 2.26, 1, 0), "sac": (2.68, 32.2, 2, 1),
    },
    "table4": {"sirl": (12.90, 100), "sparse-expert": (12.27, 100), "sac": (None, 6.78), "residual": (None, 7.62),
               "kl": (None, 4.96), "dense-expert": (17.58, 100)},
    "tr_gain_over_sparse_pct": 15.79,
}  # fmt: skip


@dataclass(frozen=True)
class Profile:
    """The scale of the experiments. Steps are env steps (10 per simulated second)."""

    name: str
    seeds: tuple[int, ...]
    steps: int  # training budget of every learning run [env steps]
    long_steps: int = 30_000  # budget of the longer runs beyond the paper (make beyond-fusion-space)
    routes: tuple[str, ...] = TRAIN_ROUTES  # Table 1's training routes
    sigmas: tuple[float, ...] = SIGMAS  # Table 2
    eval_episodes: int = 2  # per run and route, deterministic policy
    generalise_from: tuple[str, ...] = ("route00",)  # Table 4: models trained here are driven on "test"
    env_config: dict = field(default_factory=dict)
    hyper: dict = field(default_factory=dict)  # stable-baselines3 overrides (smoke: fewer warm-up steps)
    checkpoint_every: int | None = None  # [env steps] an interrupted run goes on from its last checkpoint

    def __post_init__(self) -> None:
        if len(self.seeds) < 2:
            raise ValueError(f"seeds: bad value {self.seeds!r}; allowed: at least 2 seeds (for a confidence interval)")
        for name in ("steps", "long_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: bad value {getattr(self, name)!r}; allowed: an integer >= 1")
        bad = [r for r in self.generalise_from if r not in self.routes]
        if bad:
            raise ValueError(f"generalise_from: bad value {bad!r}; allowed: routes of the profile {self.routes}")


PROFILES = {
    "smoke": Profile("smoke", seeds=(0, 1), steps=200, routes=("route00", "route01"), sigmas=(0.1, 0.01),
                     eval_episodes=1, env_config={"time_limit_s": 8.0}, hyper={"learning_starts": 50}, long_steps=2000),
    # quick: 3600 steps cover route00's time limit (352 s), so every seed finishes its first episode (Table 3)
    "quick": Profile("quick", seeds=(0, 1, 2), steps=3600, checkpoint_every=1000),
    "paper": Profile("paper", seeds=(0, 1, 2, 3, 4), steps=100_000, eval_episodes=5, generalise_from=TRAIN_ROUTES,
                     checkpoint_every=10_000, long_steps=1_000_000),
}  # fmt: skip


def profile(name: str, **overrides) -> Profile:
    """The profile ``name`` (``smoke``, ``quick``, ``paper``), with fields replaced by ``overrides`` (None: kept)."""
    if name not in PROFILES:
        raise ValueError(f"profile: bad value {name!r}; allowed: {list(PROFILES)}")
    overrides = {k: (tuple(v) if isinstance(v, list) else v) for k, v in overrides.items() if v is not None}
    return replace(PROFILES[name], **overrides)


def _run(p: Profile, method: str, route: str, seed: int, **kw) -> RunSpec:
    expert = method not in LEARNERS
    eval_routes = (route, "test") if route in p.generalise_from else (route,)
    return spec(method, route, seed, 0 if expert else p.steps, eval_routes=eval_routes, eval_episodes=p.eval_episodes,
                env_config=p.env_config, hyper={} if expert else p.hyper, **kw)  # fmt: skip


def table1_specs(p: Profile) -> list[RunSpec]:
    """Every method on every training route, every seed (also Figure 5, Table 3, Table 4)."""
    return [_run(p, m, r, s) for m in TABLE1_METHODS for r in p.routes for s in p.seeds]


def table2_specs(p: Profile) -> list[RunSpec]:
    """SIRL on route00 with each sigma_psi. sigma_psi = 0.01 is SIRL's default, so those are Table 1's runs."""
    return [_run(p, "sirl", p.routes[0], s, sigma_prior=None if x == SIGMA_DEFAULT else x) for x in p.sigmas
            for s in p.seeds]  # fmt: skip


def table3_specs(p: Profile) -> list[RunSpec]:
    """The learning methods on route00 (their first training episode is the paper's Table 3)."""
    return [s for s in table1_specs(p) if s.method in LEARNERS and s.route == p.routes[0]]


def table4_specs(p: Profile) -> list[RunSpec]:
    """The runs whose models (or experts) are driven on the unseen test route."""
    return [s for s in table1_specs(p) if s.route in p.generalise_from]


def variant_specs(p: Profile, variants: dict[str, dict], steps: int | None = None, eval_episodes: int | None = None,
                  tags: dict[str, dict] | None = None) -> list[RunSpec]:  # fmt: skip
    """Beyond the paper: SIRL on the profile's first route in each named variant (``{label: hyper-parameter
    overrides}``, on top of the profile's; a ``sigma_prior`` key sets the spec's sigma_psi), for ``steps`` env
    steps (default twice the profile's), every seed, evaluated on that route for ``eval_episodes`` episodes
    (default the profile's); and the sparse expert on the same evaluation seeds. ``tags``: more labels per
    variant (not in the run key)."""
    if not variants or not all(isinstance(k, str) and isinstance(v, dict) for k, v in variants.items()):
        raise ValueError(f"variants: bad value {variants!r}; allowed: a non-empty dict of label -> hyper dict")
    route, budget = p.routes[0], 2 * p.steps if steps is None else steps
    n_eval = p.eval_episodes if eval_episodes is None else eval_episodes
    common = {"eval_routes": (route,), "eval_episodes": n_eval, "env_config": p.env_config}
    more = tags or {}
    sirl = []
    for label, hyper in variants.items():
        hyper = dict(hyper)
        sigma = hyper.pop("sigma_prior", None)
        sirl += [spec("sirl", route, s, budget, sigma_prior=sigma, hyper={**p.hyper, **hyper},
                      tags={"variant": label, **more.get(label, {})}, **common) for s in p.seeds]  # fmt: skip
    if n_eval == p.eval_episodes:  # Table 1's runs (evaluated on the test route too, which is not used here)
        return sirl + [_run(p, "sparse-expert", route, s) for s in p.seeds]
    return sirl + [spec("sparse-expert", route, s, **common) for s in p.seeds]


def target_entropy_specs(p: Profile, targets, steps: int | None = None) -> list[RunSpec]:
    """Beyond the paper: SIRL on the first route with SAC's target entropy at each of ``targets`` (for
    ``steps`` env steps, default twice the profile's), evaluated on that route; and the sparse expert's runs of
    Table 1 there (same evaluation seeds)."""
    targets = list(targets)
    if not targets or any(isinstance(t, bool) or not isinstance(t, int | float) or not np.isfinite(t) for t in targets):
        raise ValueError(f"targets: bad value {targets!r}; allowed: a non-empty list of finite numbers")
    labels = {f"sirl, target entropy {t:g}": float(t) for t in targets}
    return variant_specs(p, {k: {"target_entropy": t} for k, t in labels.items()}, steps,
                         tags={k: {"target_entropy": t} for k, t in labels.items()})  # fmt: skip


def variant_table(evals, train_episodes=None, route: str = "route00"):
    """Per policy (each SIRL variant of :func:`variant_specs`, the sparse expert): evaluation TR, RC, collisions
    and red lights on ``route``; each variant's TR gain over the sparse expert in percent, paired by seed (as
    Table 1's); and over training the fusion weight ``w``, ``sigma_pi`` and the training episodes' TR. Mean, 95%
    CI and n over seeds."""
    import pandas as pd

    def label(df):
        return np.where(df["method"] == "sparse-expert", "sparse-expert", df["variant"])

    e = evals[evals["eval_route"] == route].copy()
    e["policy"] = label(e)
    metrics = ["total_reward", "route_completion", "collisions", "red_lights"]
    out = [summarise(e, ["policy"], metrics)]
    seeds = per_seed(e, ["policy"], ["total_reward"]).pivot_table(index="train_seed", columns="policy",
                                                                 values="total_reward")  # fmt: skip
    if "sparse-expert" in seeds:
        level = abs(seeds["sparse-expert"].mean())
        for pol in [c for c in seeds.columns if c != "sparse-expert"]:
            gain = 100 * (seeds[pol] - seeds["sparse-expert"]) / level if level > 0 else seeds[pol] * np.nan
            mean, half, n = mean_ci(gain)
            row = {"policy": pol, "metric": "tr_gain_over_sparse_pct", "mean": mean, "ci95": half, "n": n}
            out.append(pd.DataFrame([row]))
    if train_episodes is not None and len(train_episodes):
        t = train_episodes[train_episodes["method"] == "sirl"].copy()
        t["policy"] = label(t)
        t = t.rename(columns={"total_reward": "train_total_reward"})
        out.append(summarise(t, ["policy"], ["w", "sigma_pi", "train_total_reward"]))
    out = pd.concat(out, ignore_index=True).sort_values(["policy", "metric"]).reset_index(drop=True)
    return out.assign(paper=None)  # not in the paper


def rl_only_evals(specs, runs, episodes: int):
    """The learned part alone (``mode="rl-only"``: SIRL's ensemble, no prior) of each trained SIRL run in ``specs``,
    on the first ``episodes`` of the run's own evaluation episodes (same seeds). Cached per run in
    ``eval_rl_only_{episodes}.csv`` beside its ``eval.csv``. Rows as :func:`sirl.runner.eval_episodes`'s."""
    from pathlib import Path

    from sirl.atomic import write_csv_atomic
    from sirl.runner import _table
    from sirl.training import evaluate

    if isinstance(episodes, bool) or not (isinstance(episodes, int) and episodes >= 1):
        raise ValueError(f"episodes: bad value {episodes!r}; allowed: an integer >= 1")
    file, done = f"eval_rl_only_{episodes}.csv", []
    for s in specs:
        run_dir = Path(runs) / s.name()
        if s.method != "sirl" or not (run_dir / "model.zip").exists():
            continue
        if not (run_dir / file).exists():
            rows = evaluate(run_dir, s.route, episodes, s.eval_seed(), mode="rl-only", traffic=s.traffic)
            write_csv_atomic(run_dir / file, [{"eval_route": s.route, **r} for r in rows])
        done.append(s)
    return _table(done, runs, file)


target_entropy_table = variant_table  # the target-entropy experiment's variants are labelled by their target


def variant_curves(train_episodes, evals, path, route: str = "route00", bins: int = 10):
    """Each SIRL variant's training-episode TR against env steps on ``route`` (mean over seeds; shaded: the range
    over seeds), with the sparse expert's evaluation TR there (mean; dotted: its range over seeds)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.0, 3.6))
    t = train_episodes[(train_episodes["method"] == "sirl") & (train_episodes["train_route"] == route)]
    for k, (variant, g) in enumerate(t.groupby("variant", sort=True)):
        _binned_curve(ax, g, bins, f"C{k}", variant)
    e = evals[(evals["eval_route"] == route) & (evals["method"] == "sparse-expert")]
    if len(e):
        per_seed_tr = e.groupby("train_seed")["total_reward"].mean()
        ax.axhline(per_seed_tr.mean(), ls="--", color="k", label=f"{LABELS['sparse-expert']} (eval)")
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


def ensemble_spread(specs, runs, route: str = "route00", seed: int = 123, steps: int = 600, every: int = 10):
    """What sigma_pi is made of, for each trained SIRL run in ``specs``: on the states of one episode driven by
    the sparse expert's prior (``route``, env seed ``seed``, every ``every``-th of its first ``steps`` steps), the
    learners' own pre-tanh std (root-mean-square over learners, the aleatoric part of the mixture's std), the
    spread of their means (the epistemic part), the mean |mu| (how deep into tanh's saturation the means sit) and
    each learner's entropy coefficient alpha, per action dimension (steer, throttle). In action space: the
    delta-method std of the mixture (``*_action_std``), the median of the ensemble's mean action
    (``*_rl_action``), its mean distance to the prior's action (``*_rl_vs_prior``), and the fusion weight ``w``
    the model itself gives on those states (``*_w``, in its own fusion space)."""
    from pathlib import Path

    import pandas as pd
    import torch

    from sirl.agents import SIRL
    from sirl.fusion import mixture, squash_moments
    from sirl.training import make_env

    env = make_env(route, "dense", seed)
    obs, info = env.reset(seed=seed)
    states, priors = [], []
    for _ in range(steps):
        obs, _, term, trunc, info = env.step(info["prior"]["mean"])
        states.append(obs)
        priors.append(info["prior"])
        if term or trunc:
            break
    env.close()
    states, priors = np.array(states[::every]), priors[::every]
    x = torch.as_tensor(states, dtype=torch.float32)
    rows = []
    for s in specs:
        path = Path(runs) / s.name() / "model.zip"
        if s.method != "sirl" or not path.exists():
            continue
        model = SIRL.load(path, device="cpu")
        with torch.no_grad():
            mu, sigma = model.policy.actor(x)  # (n_agents, B, A)
        within, between = sigma.pow(2).mean(0).sqrt().mean(0), mu.var(0, unbiased=False).sqrt().mean(0)
        action_mean, action_std = mixture(*squash_moments(mu, sigma))
        action_std = action_std.mean(0)
        prior = model.policy.scale_action(np.array([p["mean"] for p in priors], dtype=float))
        _, w, _ = model.composite(states, priors, deterministic=True)
        row = {**dict(s.tags), "train_seed": s.seed, "alpha": float(model.log_ent_coef.detach().exp().mean())}
        for k, name in enumerate(("steer", "throttle")):
            row.update({f"{name}_within_std": float(within[k]), f"{name}_between_std": float(between[k]),
                        f"{name}_abs_mu": float(mu[..., k].abs().mean()), f"{name}_action_std": float(action_std[k]),
                        f"{name}_rl_action": float(action_mean[:, k].median()),
                        f"{name}_rl_vs_prior": float(np.abs(action_mean[:, k].numpy() - prior[:, k]).mean()),
                        f"{name}_w": float(w[:, k].mean())})  # fmt: skip
        rows.append(row)
    return pd.DataFrame(rows)


# ---------------------------------------------------------------------------------------------------- statistics


def mean_ci(values, confidence: float = 0.95) -> tuple[float, float, int]:
    """Mean, half-width of the Student-t confidence interval, and n of the finite ``values``.

    The half-width is ``t_{(1+confidence)/2, n-1} * s / sqrt(n)`` with ``s`` the sample standard deviation;
    NaN for n < 2.
    """
    from scipy import stats

    if not 0 < confidence < 1:
        raise ValueError(f"confidence: bad value {confidence!r}; allowed: a number in (0, 1)")
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    n = x.size
    if n == 0:
        return float("nan"), float("nan"), 0
    if n < 2:
        return float(x.mean()), float("nan"), 1
    half = stats.t.ppf((1 + confidence) / 2, n - 1) * x.std(ddof=1) / np.sqrt(n)
    return float(x.mean()), float(half), n


def per_seed(df, by: list[str], metrics: list[str]):
    """Average the evaluation episodes of each run: one row per (``by``, ``train_seed``)."""
    return df.groupby([*by, "train_seed"], dropna=False)[metrics].mean().reset_index()


def summarise(df, by: list[str], metrics: list[str], confidence: float = 0.95):
    """Long table: ``by`` columns, ``metric``, ``mean``, ``ci95`` (half-width) and ``n`` (seeds)."""
    import pandas as pd

    seeds = per_seed(df, by, metrics)
    rows = []
    for keys, g in seeds.groupby(by, dropna=False, sort=False):
        keys = keys if isinstance(keys, tuple) else (keys,)
        for m in metrics:
            mean, half, n = mean_ci(g[m], confidence)
            rows.append({**dict(zip(by, keys, strict=True)), "metric": m, "mean": mean, "ci95": half, "n": n})
    return pd.DataFrame(rows)


def fmt(mean: float, half: float, digits: int = 2) -> str:
    """``mean ± half`` (just the mean where the interval is NaN; '-' where the mean is)."""
    if not np.isfinite(mean):
        return "-"
    return f"{mean:.{digits}f}" if not np.isfinite(half) else f"{mean:.{digits}f} ± {half:.{digits}f}"


# -------------------------------------------------------------------------------------------------------- tables


def table1(evals, routes: tuple[str, ...] = TRAIN_ROUTES):
    """Table 1 (long form): TR and RC of every method on its training route, with the paper's numbers (SIRL at
    its default sigma_psi; the sigma study's runs are Table 2's)."""
    df = _default_sirl(evals[evals["eval_route"] == evals["train_route"]])
    out = summarise(df, ["method", "train_route"], ["total_reward", "route_completion"])
    out = out.rename(columns={"train_route": "route"})
    out = out[out["route"].isin(routes)]

    def paper(row):
        tr, rc = PAPER["table1"].get(row["method"], {}).get(row["route"], (None, None))
        return tr if row["metric"] == "total_reward" else rc

    out["paper"] = out.apply(paper, axis=1)
    return _ordered(out)


def _default_sirl(df):
    """``df`` without the SIRL runs of the sigma study (those with a ``sigma_prior`` other than the default)."""
    return df[(df["method"] != "sirl") | df["sigma_prior"].isna()]


def _ordered(out):
    order = {m: i for i, m in enumerate(TABLE1_METHODS)}
    return out.sort_values(by="method", key=lambda c: c.map(order), kind="stable").reset_index(drop=True)


def wide(long, columns: str = "route"):
    """A readable table: a row per method, ``ours`` and ``paper`` per (``columns`` value, metric)."""
    import pandas as pd

    short = {"total_reward": "TR", "route_completion": "RC"}
    rows = {}
    for _, r in long.iterrows():
        row = rows.setdefault(LABELS.get(r["method"], r["method"]), {})
        name = f"{r[columns]} {short.get(r['metric'], r['metric'])}"
        row[f"{name} ours"] = fmt(r["mean"], r["ci95"])
        p = r.get("paper")
        row[f"{name} paper"] = "-" if p is None or (isinstance(p, float) and np.isnan(p)) else f"{p:g}"
    return pd.DataFrame.from_dict(rows, orient="index")


def table2(evals, sigmas: tuple[float, ...] = SIGMAS, train_episodes=None, route: str = "route00"):
    """Table 2: SIRL's RC and TR on ``route`` for each sigma_psi (and the mean fusion weight w while training)."""
    import pandas as pd

    df = evals[(evals["method"] == "sirl") & (evals["train_route"] == route) & (evals["eval_route"] == route)].copy()
    df["sigma_psi"] = df["sigma_prior"].fillna(SIGMA_DEFAULT)
    out = summarise(df, ["sigma_psi"], ["route_completion", "total_reward"])
    if train_episodes is not None and len(train_episodes) and "w" in train_episodes:
        t = train_episodes[(train_episodes["method"] == "sirl") & (train_episodes["train_route"] == route)].copy()
        t["sigma_psi"] = t["sigma_prior"].fillna(SIGMA_DEFAULT)
        out = pd.concat([out, summarise(t, ["sigma_psi"], ["w", "sigma_pi"])], ignore_index=True)
    out = out[out["sigma_psi"].isin(sigmas)]
    p = PAPER["table2"]
    out["paper"] = [
        p.get(s, (None, None))[0 if m == "route_completion" else 1] if m in ("route_completion", "total_reward")
        else None for s, m in zip(out["sigma_psi"], out["metric"], strict=True)
    ]  # fmt: skip
    return out.sort_values(["sigma_psi", "metric"], ascending=[False, True]).reset_index(drop=True)


TABLE3_METRICS = ("route_completion", "outside_route_lanes", "collisions", "red_lights")


def table3(train_episodes, route: str = "route00", seeds=None):
    """Table 3: the first training episode on ``route`` of each learning method (RC %, outside route lanes %,
    collisions, red lights), mean and 95% CI over seeds, with the paper's numbers (SIRL at its default sigma_psi).

    ``seeds``: the seeds every method must have a first episode for; a run whose budget ended before its first
    episode did is an error naming it (the table would silently average fewer seeds).
    """
    t = train_episodes
    first = _default_sirl(t[(t["episode"] == 0) & (t["train_route"] == route)])
    if seeds is not None:
        have = set(zip(first["method"], first["train_seed"], strict=True))
        missing = [f"{m} seed {s}" for m in LEARNERS for s in seeds if (m, s) not in have]
        if missing:
            raise ValueError(
                f"no first training episode on {route} for {', '.join(missing)}: its budget ended "
                "before the episode did; allowed: a budget of at least the route's time limit"
            )
    out = summarise(first, ["method"], list(TABLE3_METRICS))
    out["paper"] = [PAPER["table3"].get(m, (None,) * 4)[TABLE3_METRICS.index(k)]
                    for m, k in zip(out["method"], out["metric"], strict=True)]  # fmt: skip
    return _ordered(out)


def table4(evals):
    """Table 4: TR and RC on the unseen ``test`` route, of the models trained on the profile's routes."""
    df = _default_sirl(evals[evals["eval_route"] == "test"])
    out = summarise(df, ["method"], ["total_reward", "route_completion"])
    out["paper"] = [PAPER["table4"].get(m, (None, None))[0 if k == "total_reward" else 1]
                    for m, k in zip(out["method"], out["metric"], strict=True)]  # fmt: skip
    out.insert(1, "route", "test")
    return _ordered(out)


def tr_gain_over_sparse(evals, route_column: str = "train_route", eval_route: str | None = None):
    """Per route: SIRL's TR gain over the sparse expert in percent, with the mean and 95% CI over seeds.

    Paired by seed (both drive the same evaluation episodes, with the same env and expert seeds): seed ``s``
    gives ``100 (TR_sirl(s) - TR_sparse(s)) / |mean_s TR_sparse(s)|``. "mean over routes" is the paper's
    statistic (its 15.79% is sum TR_sirl / sum TR_sparse - 1 over the four routes of Table 1): for each seed,
    ``100 (sum_r TR_sirl(r, s) - sum_r TR_sparse(r, s)) / |sum_r mean_s TR_sparse(r, s)|``, with its interval over
    seeds (seeds missing on some route are left out). SIRL runs of the sigma study are not counted.
    """
    import pandas as pd

    df = evals if eval_route is None else evals[evals["eval_route"] == eval_route]
    if eval_route is None:
        df = df[df["eval_route"] == df["train_route"]]
    df = _default_sirl(df)
    seeds = per_seed(df[df["method"].isin(["sirl", "sparse-expert"])], ["method", route_column], ["total_reward"])
    piv = seeds.pivot_table(index=[route_column, "train_seed"], columns="method", values="total_reward")
    if not {"sirl", "sparse-expert"} <= set(piv.columns):
        return pd.DataFrame(columns=[route_column, "mean", "ci95", "n"])
    level = piv.groupby(route_column)["sparse-expert"].transform("mean").abs()
    piv["gain_pct"] = 100 * (piv["sirl"] - piv["sparse-expert"]) / level.where(level > 0)
    rows = []
    for route, g in piv.reset_index().groupby(route_column):
        mean, half, n = mean_ci(g["gain_pct"])
        rows.append({route_column: route, "mean": mean, "ci95": half, "n": n})
    full = piv.dropna(subset=["sirl", "sparse-expert"]).reset_index()
    full = full[full.groupby("train_seed")[route_column].transform("nunique") == full[route_column].nunique()]
    total = full.groupby("train_seed")[["sirl", "sparse-expert"]].sum()
    level = abs(full.groupby(route_column)["sparse-expert"].mean().sum())
    pooled = 100 * (total["sirl"] - total["sparse-expert"]) / level if level > 0 else total["sirl"] * np.nan
    mean, half, n = mean_ci(pooled) if len(total) else (np.nan, np.nan, 0)
    rows.append({route_column: "mean over routes", "mean": mean, "ci95": half, "n": n})
    return pd.DataFrame(rows)


# ------------------------------------------------------------------------------------------------------- figures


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
    colours = {"sirl": "C0", "sac": "C3", "residual": "C2", "kl": "C4"}
    for ax, route in zip(axes[0], routes, strict=True):
        t = train_episodes[train_episodes["train_route"] == route] if len(train_episodes) else train_episodes
        for m in LEARNERS:
            g = t[t["method"] == m] if len(t) else t
            if not len(g):
                continue
            _binned_curve(ax, g, bins, colours[m], LABELS[m])
        e = evals[(evals["eval_route"] == route) & (evals["train_route"] == route)]
        for m, style in (("sparse-expert", "--"), ("dense-expert", ":")):
            level = e[e["method"] == m]["total_reward"]
            if len(level):
                ax.axhline(level.mean(), ls=style, color="k", label=f"{LABELS[m]} (eval)")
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

    methods = [m for m in LEARNERS if m in set(actions["method"])]
    fig, axes = plt.subplots(2, len(methods) + 1, figsize=(3.2 * (len(methods) + 1), 5.2), squeeze=False)
    prior = actions[actions["method"] == "sirl"] if "sirl" in methods else actions
    for row, (name, lim) in enumerate((("steer", (-1, 1)), ("throttle", (0, 1)))):  # the action space
        bins = np.linspace(*lim, 41)
        for col, m in enumerate(methods):
            a = actions[actions["method"] == m]
            axes[row][col].hist(np.clip(a[name], *lim), bins=bins, color="C0", density=True)
            axes[row][col].set_title(f"{LABELS[m]}: {name}", fontsize=9)
        p = prior[f"prior_{name}"].dropna()
        axes[row][-1].hist(np.clip(p, *lim), bins=bins, color="C1", density=True)
        axes[row][-1].set_title(f"control prior: {name}", fontsize=9)
    for ax in axes.ravel():
        ax.set_yticks([])
    fig.tight_layout()
    from sirl.plots import save_figure

    save_figure(fig, path)
    return fig


def write_table(df, path) -> None:
    """``df`` to CSV at ``path``, atomically."""
    from pathlib import Path

    from sirl.atomic import write_csv_atomic

    write_csv_atomic(Path(path), df.to_dict("records"))


# ----------------------------------------------------------------------------------------------- notebook glue


def setup(profile_name: str, seeds=None, steps=None, runs_dir: str = "runs", data_dir: str = "data",
          figures_dir: str = "figures"):  # fmt: skip
    """A notebook's set-up: the profile and its folders ``(profile, runs, data, figures)``.

    Relative folders are taken from the repository root (the folder above ``notebooks/`` when the notebook
    runs there); each gets the profile's name as a sub-folder, so the profiles never mix their files. With
    ``seeds`` or ``steps`` overridden the sub-folder says so (e.g. ``quick+seeds=0,1+steps=5000``), so the
    profile's own tables are never overwritten by a variant.
    """
    from pathlib import Path

    p = profile(profile_name, seeds=seeds, steps=steps)
    if seeds is not None or steps is not None:
        tag = (f"+seeds={','.join(map(str, p.seeds))}" if seeds is not None else "") + (
            f"+steps={p.steps}" if steps is not None else ""
        )
        p = replace(p, name=p.name + tag)
    here = Path.cwd()
    root = here.parent if here.name == "notebooks" else here
    folders = [(Path(d) if Path(d).is_absolute() else root / d) / p.name for d in (runs_dir, data_dir, figures_dir)]
    for f in folders[1:]:
        f.mkdir(parents=True, exist_ok=True)
    return (p, *folders)


def verdict(ours_mean: float, ours_ci: float, threshold: float, higher: bool = True) -> str:
    """Whether ``ours`` clears ``threshold``: 'agrees' if its 95% CI lies wholly on the claimed side, 'disagrees'
    if wholly on the other, 'inconclusive' otherwise (or with fewer than 2 seeds)."""
    if not np.isfinite(ours_mean) or not np.isfinite(ours_ci):
        return "inconclusive"
    lo, hi = ours_mean - ours_ci, ours_mean + ours_ci
    if higher:
        return "agrees" if lo > threshold else "disagrees" if hi < threshold else "inconclusive"
    return "agrees" if hi < threshold else "disagrees" if lo > threshold else "inconclusive"


def show(long, digits: dict[str, int] | None = None):
    """A long table with ``ours`` = 'mean ± ci95' beside ``paper`` (``digits`` per metric; default 2)."""
    digits = {"w": 5, "sigma_pi": 3, **(digits or {})}
    ours = [fmt(m, c, digits.get(k, 2)) for m, c, k in zip(long["mean"], long["ci95"], long["metric"], strict=True)]
    keep = [c for c in long.columns if c not in ("mean", "ci95", "paper", "n")]
    return long[keep].assign(ours=ours, paper=long["paper"], n=long["n"])


# -------------------------------------------------------------------------------------------------------- claims


def claims(data_dir) -> list[dict[str, str]]:
    """The paper's claims, each beside what the tables in ``data_dir`` (one profile's) show, with a verdict.

    Verdicts (:func:`verdict` where a gain is tested: the 95% CI over seeds must lie wholly on one side of 0):
    1. TR gain over the sparse expert, mean over the training routes (paper +15.79%): CI vs 0.
    2. SIRL's RC 100% on every route: 'agrees' if SIRL's mean RC is >= 99% on every route.
    3. The baselines fail at equal budget (paper RC 4-12%): 'agrees' if every baseline's mean RC is < 20%
       on every route.
    4. A safe first episode (paper: SIRL RC 100%, 0% outside lanes, 0 red lights): 'agrees' if SIRL's mean
       first-episode RC >= 90%, outside lanes < 5% and red lights 0.
    5. An interior optimum of sigma_psi (paper: 0.01): 'agrees' if the best sigma_psi by mean TR is interior and
       its CI's lower end is above the mean TR at both ends of the range; 'disagrees' if the best is at an end
       and its CI's lower end is above every interior mean; 'inconclusive' otherwise.
    6. Generalisation to the test route with a TR gain (paper +5.1%, RC 100%): the gain's CI vs 0.
    """
    from pathlib import Path

    import pandas as pd

    d = Path(data_dir)
    out = []

    def add(claim, paper, ours, v):
        out.append({"claim": claim, "paper": paper, "ours": ours, "verdict": v})

    t1 = pd.read_csv(d / "table1_driving_performance.csv")
    gain = pd.read_csv(d / "table1_tr_gain_over_sparse.csv").set_index("train_route")
    g = gain.loc["mean over routes"]
    per_route = ", ".join(f"{r} {fmt(gain.loc[r, 'mean'], gain.loc[r, 'ci95'], 1)}" for r in gain.index[:-1])
    add("SIRL's TR beats the sparse expert's (Table 1)", "+15.79% on average", f"{fmt(g['mean'], g['ci95'], 1)}% "
        f"({per_route})", verdict(g["mean"], g["ci95"], 0.0))  # fmt: skip
    rc = t1[t1["metric"] == "route_completion"].set_index(["method", "route"])["mean"]
    sirl_rc = rc.loc["sirl"]
    add("SIRL completes every route (Table 1)", "RC 100% on all 4", ", ".join(f"{r} {v:.1f}%" for r, v in
        sirl_rc.items()), "agrees" if (sirl_rc >= 99).all() else "disagrees")  # fmt: skip
    base = {m: rc.loc[m] for m in ("sac", "residual", "kl") if m in rc.index.get_level_values(0)}
    add("SAC, Residual RL and KL-SAC fail at the same budget (Table 1)", "RC 4.5-12.3%",
        "; ".join(f"{LABELS[m]} RC {v.min():.1f}-{v.max():.1f}%" for m, v in base.items()),
        "agrees" if all((v < 20).all() for v in base.values()) else "disagrees")  # fmt: skip
    t3 = pd.read_csv(d / "table3_first_episode.csv").set_index(["method", "metric"])
    s3 = t3.loc["sirl"]
    rc3, out3, red3 = (s3.loc[k, "mean"] for k in ("route_completion", "outside_route_lanes", "red_lights"))
    add("A safe first training episode (Table 3)", "SIRL RC 100%, 0% outside lanes, 0 red lights",
        f"SIRL RC {rc3:.1f}%, {out3:.1f}% outside lanes, {red3:.2f} red lights, "
        f"{s3.loc['collisions', 'mean']:.2f} collisions",
        "agrees" if rc3 >= 90 and out3 < 5 and red3 == 0 else "disagrees")  # fmt: skip
    t2 = pd.read_csv(d / "table2_sigma_study.csv")
    tr = t2[t2["metric"] == "total_reward"].set_index("sigma_psi").sort_index()
    best = tr["mean"].idxmax()
    ends, inner = [tr.index[0], tr.index[-1]], list(tr.index[1:-1])
    lo = tr.loc[best, "mean"] - tr.loc[best, "ci95"]
    if best in inner:
        v = "agrees" if all(lo > tr.loc[e, "mean"] for e in ends) else "inconclusive"
    else:
        v = "disagrees" if inner and all(lo > tr.loc[i, "mean"] for i in inner) else "inconclusive"
    add(
        "An interior optimum of sigma_psi (Table 2)",
        "best TR at 0.01 of 0.001-0.1",
        "TR " + ", ".join(f"{s:g}: {fmt(r['mean'], r['ci95'])}" for s, r in tr.iterrows()) + f"; best {best:g}",
        v,
    )
    g4 = pd.read_csv(d / "table4_tr_gain_over_sparse.csv").set_index("train_route").loc["mean over routes"]
    t4 = pd.read_csv(d / "table4_generalisation.csv").set_index(["method", "metric"])
    add("Generalisation to the unseen test route (Table 4)", "TR +5.1% over the sparse expert, RC 100%",
        f"TR {fmt(g4['mean'], g4['ci95'], 1)}% over the sparse expert, RC "
        f"{t4.loc[('sirl', 'route_completion'), 'mean']:.1f}%", verdict(g4["mean"], g4["ci95"], 0.0))  # fmt: skip
    return out


def main(argv: list[str] | None = None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m sirl.experiments")
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("claims", help="the paper's claims against one profile's tables, as a markdown table")
    c.add_argument("data_dir", help="e.g. data/quick")
    args = p.parse_args(argv)
    print(markdown_table(claims(args.data_dir)))
    return 0


def markdown_table(rows: list[dict]) -> str:
    """``rows`` (dicts with the same keys) as a GitHub markdown table."""
    keys = list(rows[0]) if rows else []
    cell = [[str(r[k]).replace("|", "/") for k in keys] for r in rows]
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    return "\n".join(lines + ["| " + " | ".join(c) + " |" for c in cell])


if __name__ == "__main__":
    raise SystemExit(main())
