"""The paper's claims, each beside what one profile's tables show, with a verdict.

``python -m sirl.experiments.claims data/quick`` prints them as a markdown table (the README's claims table).
"""

from __future__ import annotations

from sirl import registry
from sirl.experiments import stats
from sirl.experiments.stats import SAFETY_KINDS, fmt, markdown_table, paired_safety, verdict

PLACEBO_W = 0.01  # the RL policy's weight in phi below which phi is the prior: a TR difference is not learning


def _placebo(v: str, w: float | None, where: str) -> tuple[str, str]:
    """``(verdict, note)``: an 'agrees' becomes 'inconclusive' when ``w`` (at ``where``) is below PLACEBO_W."""
    if w is None or not w < PLACEBO_W:
        return v, ""
    return ("inconclusive" if v == "agrees" else v), f"; w = {w:.1e} at {where}: phi is the prior (placebo)"


def _paired(episodes, ours: str, routes: str, cols: list[str]):
    """The evaluation episodes ``ours`` and the sparse expert both drove, side by side (the expert's columns with
    ``_ref``): ``routes="train"`` on the training routes, ``"test"`` on the unseen route."""
    ref = registry.role("prior")
    ep = episodes[(episodes["eval_route"] == episodes["train_route"]) if routes == "train"
                  else (episodes["eval_route"] == "test")]  # fmt: skip
    keys = ["train_route", "train_seed", "eval_route", "seed"]
    return ep[ep["method"] == ours][[*keys, *cols]].merge(ep[ep["method"] == ref][[*keys, *cols]], on=keys,
                                                          suffixes=("", "_ref"))  # fmt: skip


def _safety(episodes, ours: str, routes: str) -> dict | None:
    """:func:`paired_safety` of ``ours`` against the sparse expert on the evaluation episodes both drove (see
    :func:`_paired`): units are (training route, seed), and each kind's events are counted over all the
    episodes for its exact test."""
    cols = [*SAFETY_KINDS, "driving_score"]
    both = _paired(episodes, ours, routes, cols)
    if both.empty:
        return None
    units = both.groupby(["train_route", "train_seed"]).mean(numeric_only=True)
    mine = units[cols]
    theirs = units[[f"{c}_ref" for c in cols]].rename(columns=lambda c: c.removesuffix("_ref"))
    events = {k: (int(both[k].sum()), int(both[f"{k}_ref"].sum())) for k in SAFETY_KINDS}
    return paired_safety(mine, theirs, events={**events, "episodes": len(both)})


def _rl_stats(episodes, ours: str, routes: str) -> str:
    """rliable's reading of the TR comparison beside the Student-t one: the IQM of the per-run TR of ``ours`` and
    of the sparse expert (stratified bootstrap 95% CIs; runs are seeds, tasks the training routes) and the
    probability that ``ours`` beats it; '' with fewer than two seeds on every route."""
    both = _paired(episodes, ours, routes, ["total_reward"])
    runs = both.groupby(["train_route", "train_seed"])[["total_reward", "total_reward_ref"]].mean()
    mine = runs["total_reward"].unstack("train_route").dropna()
    theirs = runs["total_reward_ref"].unstack("train_route").loc[mine.index]
    if len(mine) < 2:
        return ""
    (m, m_lo, m_hi), (r, r_lo, r_hi) = stats.iqm_ci(mine.to_numpy()), stats.iqm_ci(theirs.to_numpy())
    pi, pi_lo, pi_hi = stats.probability_of_improvement(mine.to_numpy(), theirs.to_numpy())
    return (
        f"; IQM TR {m:.2f} [{m_lo:.2f}, {m_hi:.2f}] vs the sparse expert's {r:.2f} [{r_lo:.2f}, {r_hi:.2f}], "
        f"P(SIRL > sparse expert) {pi:.2f} [{pi_lo:.2f}, {pi_hi:.2f}] ({len(mine)} seeds)"
    )


def _paid(v: str, safety: dict | None) -> str:
    """A TR verdict that 'agrees' while SIRL is not shown to be as safe as the sparse expert says so."""
    if v == "agrees" and safety is not None and safety["verdict"] != "no less safe":
        return "agrees on TR, " + ("less safe than the sparse expert" if safety["verdict"] == "less safe"
                                   else "safety inconclusive")  # fmt: skip
    return v


def _by_second_episode(curves, episodes, ours: str) -> tuple[str, str]:
    """``(text, verdict)`` of Figure 5's claim, route by route: SIRL's TR in its second training episode, and the
    mean of its later ones, less the sparse expert's evaluation TR on the route (the same seed's episodes), as a
    mean and Student-t CI over seeds, each read by :func:`verdict` against 0. 'agrees' where every route agrees
    on both, 'disagrees' where one is shown below the expert's level, 'inconclusive' otherwise (and where no run
    has a second training episode)."""
    ref = registry.role("prior")
    own = episodes[(episodes["method"] == ref) & (episodes["eval_route"] == episodes["train_route"])]
    level = own.groupby(["train_route", "train_seed"])["total_reward"].mean()
    parts, verdicts = [], []
    for route, g in curves[curves["method"] == ours].groupby("train_route"):
        if route not in level.index.get_level_values(0):
            parts.append(f"{route}: no sparse-expert evaluation to compare with")
            verdicts.append("inconclusive")
            continue
        lv = level.loc[route]
        second = (g[g["episode"] == 1].set_index("train_seed")["total_reward"] - lv).dropna()
        later = (g[g["episode"] >= 2].groupby("train_seed")["total_reward"].mean() - lv).dropna()
        if len(second) < 2:
            parts.append(f"{route}: {len(second)} seeds with a second training episode")
            verdicts.append("inconclusive")
            continue
        (m2, h2, _), (ml, hl, _) = stats.mean_ci(second), stats.mean_ci(later)
        v2, vl = verdict(m2, h2, 0.0), verdict(ml, hl, 0.0)
        parts.append(f"{route} 2nd {fmt(m2, h2, 1)} ({v2}), later {fmt(ml, hl, 1)} ({vl})")
        verdicts += [v2, vl]
    if "disagrees" in verdicts:
        v = "disagrees"
    else:
        v = "agrees" if verdicts and all(x == "agrees" for x in verdicts) else "inconclusive"
    return "TR less the sparse expert's: " + ("; ".join(parts) or "no training episodes"), v


def claims(data_dir) -> list[dict[str, str]]:
    """The paper's claims, each beside what the tables in ``data_dir`` (one profile's) show, with a verdict.

    Verdicts (:func:`verdict` where a gain is tested: the 95% CI over seeds must lie wholly on one side of 0):
    1. TR gain over the sparse expert, mean over the training routes (paper +15.79%): CI vs 0; rliable's IQM
       of each side's per-run TR and the probability of improvement beside it.
    1b. The sparse expert's level by the second training episode, above it after (Figure 5), per route: SIRL's
       TR in its second training episode and the mean of its later ones, less the expert's evaluation TR on
       the route, each CI vs 0 (:func:`_by_second_episode`).
    2. SIRL's RC 100% on every route: 'agrees' if SIRL's mean RC is >= 99% on every route.
    3. The baselines fail at equal budget (paper RC 4-12%): 'agrees' if every baseline's mean RC is < 20%
       on every route.
    4. A safe first episode (paper: SIRL RC 100%, 0% outside lanes, 0 red lights): 'agrees' if SIRL's mean
       first-episode RC >= 90%, outside lanes < 5% and red lights 0.
    5. An interior optimum of sigma_psi (paper: 0.01): 'agrees' if the best sigma_psi by mean TR is interior and
       its CI's lower end is above the mean TR at both ends of the range; 'disagrees' if the best is at an end
       and its CI's lower end is above every interior mean; 'inconclusive' otherwise.
    6. Generalisation to the test route with a TR gain (paper +5.1%, RC 100%): the gain's CI vs 0.

    Where Table 2 has the fusion weight ``w`` and it is below :data:`PLACEBO_W` (phi is the prior to within 1%),
    a claim about SIRL's TR (1, 5 and 6) is never 'agrees': the mechanism rules it out, whatever the TR, and
    the row says so.

    TR counts no infraction, so the TR claims against the sparse expert (1 and 6) carry a ``safety`` column:
    :func:`sirl.experiments.stats.paired_safety` on the episodes both drove (collisions by kind, red lights,
    driving score; SIRL / sparse expert, per episode), and a TR 'agrees' where SIRL is not shown no less safe
    becomes "agrees on TR, less safe than the sparse expert" (or "..., safety inconclusive"). The other rows'
    safety is '-'.
    """
    from pathlib import Path

    import pandas as pd

    d = Path(data_dir)
    ours, labels = registry.role("ours"), registry.labels()
    out = []
    t2 = pd.read_csv(d / "table2_sigma_study.csv")
    w = t2[t2["metric"] == "w"].set_index("sigma_psi")["mean"]
    default = registry.get(ours).sigma_psi_default()
    w_default = float(w.loc[default]) if default in w.index else None

    def add(claim, paper, ours, v, safety=None):
        s = "-" if safety is None else f"{safety['verdict']} (SIRL/sparse expert per episode: {safety['text']})"
        out.append({"claim": claim, "paper": paper, "ours": ours, "verdict": _paid(v, safety), "safety": s})

    episodes = pd.read_csv(d / "table1_eval_episodes.csv")

    t1 = pd.read_csv(d / "table1_driving_performance.csv")
    gain = pd.read_csv(d / "table1_tr_gain_over_sparse.csv").set_index("train_route")
    g = gain.loc["mean over routes"]
    per_route = ", ".join(f"{r} {fmt(gain.loc[r, 'mean'], gain.loc[r, 'ci95'], 1)}" for r in gain.index[:-1])
    v, note = _placebo(verdict(g["mean"], g["ci95"], 0.0), w_default, f"sigma_psi {default:g}")
    add("SIRL's TR beats the sparse expert's (Table 1)", "+15.79% on average", f"{fmt(g['mean'], g['ci95'], 1)}% "
        f"({per_route}){_rl_stats(episodes, ours, 'train')}{note}", v, _safety(episodes, ours, "train"))  # fmt: skip
    curves = pd.read_csv(d / "fig5_training_curves.csv")
    text, v = _by_second_episode(curves, episodes, ours)
    v, note = _placebo(v, w_default, f"sigma_psi {default:g}")
    add(
        "SIRL at the sparse expert's level by its 2nd training episode, above it after (Figure 5)",
        "at the expert's level by the 2nd iteration, above it after",
        text + note,
        v,
    )
    rc = t1[t1["metric"] == "route_completion"].set_index(["method", "route"])["mean"]
    sirl_rc = rc.loc[ours]
    add("SIRL completes every route (Table 1)", "RC 100% on all 4", ", ".join(f"{r} {v:.1f}%" for r, v in
        sirl_rc.items()), "agrees" if (sirl_rc >= 99).all() else "disagrees")  # fmt: skip
    base = {m: rc.loc[m] for m in registry.learners() if m != ours and m in rc.index.get_level_values(0)}
    add("SAC, Residual RL and KL-SAC fail at the same budget (Table 1)", "RC 4.5-12.3%",
        "; ".join(f"{labels[m]} RC {v.min():.1f}-{v.max():.1f}%" for m, v in base.items()),
        "agrees" if all((v < 20).all() for v in base.values()) else "disagrees")  # fmt: skip
    t3 = pd.read_csv(d / "table3_first_episode.csv").set_index(["method", "metric"])
    s3 = t3.loc[ours]
    rc3, out3, red3 = (s3.loc[k, "mean"] for k in ("route_completion", "outside_route_lanes", "red_lights"))
    add("A safe first training episode (Table 3)", "SIRL RC 100%, 0% outside lanes, 0 red lights",
        f"SIRL RC {rc3:.1f}%, {out3:.1f}% outside lanes, {red3:.2f} red lights, "
        f"{s3.loc['collisions', 'mean']:.2f} collisions",
        "agrees" if rc3 >= 90 and out3 < 5 and red3 == 0 else "disagrees")  # fmt: skip
    tr = t2[t2["metric"] == "total_reward"].set_index("sigma_psi").sort_index()
    best = tr["mean"].idxmax()
    ends, inner = [tr.index[0], tr.index[-1]], list(tr.index[1:-1])
    lo = tr.loc[best, "mean"] - tr.loc[best, "ci95"]
    if best in inner:
        v = "agrees" if all(lo > tr.loc[e, "mean"] for e in ends) else "inconclusive"
    else:
        v = "disagrees" if inner and all(lo > tr.loc[i, "mean"] for i in inner) else "inconclusive"
    v, note = _placebo(v, float(w.loc[best]) if best in w.index else None, f"sigma_psi {best:g}")
    add(
        "An interior optimum of sigma_psi (Table 2)",
        "best TR at 0.01 of 0.001-0.1",
        "TR " + ", ".join(f"{s:g}: {fmt(r['mean'], r['ci95'])}" for s, r in tr.iterrows()) + f"; best {best:g}" + note,
        v,
    )
    g4 = pd.read_csv(d / "table4_tr_gain_over_sparse.csv").set_index("train_route").loc["mean over routes"]
    t4 = pd.read_csv(d / "table4_generalisation.csv").set_index(["method", "metric"])
    v, note = _placebo(verdict(g4["mean"], g4["ci95"], 0.0), w_default, f"sigma_psi {default:g}")
    add("Generalisation to the unseen test route (Table 4)", "TR +5.1% over the sparse expert, RC 100%",
        f"TR {fmt(g4['mean'], g4['ci95'], 1)}% over the sparse expert, RC "
        f"{t4.loc[(ours, 'route_completion'), 'mean']:.1f}%{_rl_stats(episodes, ours, 'test')}{note}", v,
        _safety(episodes, ours, "test"))  # fmt: skip
    return out


def main(argv: list[str] | None = None) -> int:
    import argparse

    p = argparse.ArgumentParser(
        prog="python -m sirl.experiments.claims",
        description="the paper's claims against one profile's tables, as a markdown table",
    )
    p.add_argument("data_dir", help="e.g. data/quick")
    args = p.parse_args(argv)
    print(markdown_table(claims(args.data_dir)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
