# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Beyond the paper: a SIRL better than its prior and no less safe
#
# The one SIRL that beat the sparse expert's total reward here (action-space fusion, TD3+BC's cloning term,
# target entropy -6, sigma_psi 0.1: the *base*) won by driving faster and colliding more; TR counts neither
# collisions nor red lights. Three mechanisms beyond the paper, each a documented option, fixed before any run
# (`configs/studies/safe_sirl.yaml` says why each value):
#
# - **hazard prior** (`sigma_psi_hazard`): the prior's std is tight (0.001) where the sparse expert flags a
#   hazard (its speed held down by a pedestrian, a light, a leader, a crossing or an obstacle), so phi is the
#   prior there, in training and deployment alike; elsewhere sigma_psi (0.1) lets the learners drive;
# - **infraction reward** (`training_reward: infraction`): the learner's reward less what the CARLA driving
#   score would take from a completed route for each collision and red light; TR stays the env's;
# - **swerve flag** (`hazard_keys: [hazard, swerve]`): the hazard prior also where the expert steers around an
#   obstacle, which a pass at its own speed does not flag as a speed hazard.
#
# The first design has all three. Its ablations: without the swerve flag; the base with the hazard prior alone, and
# with the infraction reward alone; the base. One design more, fixed after the first design's 5 seeds had run and
# before any run of its own: **first + lane reward** (`lane_reward: 0.1`), the first design with a dense, bounded
# lane-keeping term in the learner's reward (TR's pose error made dense, and a penalty for leaving the road), on
# route00; against the first design it is its own ablation, and **base + lane reward** is the same term on the
# base. Two more, fixed together after both lane designs had run and before any run of their own: **first + lane
# reward + pose features** and **base + lane reward + pose features** (`pose_features: true`), the observation with
# the pose error TR charges at TR's scale (0.5 at its threshold, where the observation's own entries are 0.06 and
# 0.03), each against its lane design without it. One more, fixed after first + lane reward + pose features had run
# on every route and before any run of its own: **first + lane reward + pose features + steering at speed
# hazards** (`hazard_keys: {hazard: [1], swerve: [0, 1]}`), whose hazard prior holds the throttle alone at a speed
# hazard and leaves the steering there to the fusion (a swerve still holds both): **the steering design**, labelled
# `final - prior options`. And one fixed after that design had run on every route, before any run of its own, on
# route00 (and `test`) and route03, then route01-02: **final - prior options + pedestrian hold**
# (`hazard_keys: {hazard: [1], swerve: [0, 1], pedestrian: [0, 1]}`), the same with the steering held too where
# the speed hazard is a pedestrian (the prior's `pedestrian` flag). Three more aimed at the prior, each one option of
# the sparse expert on the design before it, fixed before any run of its own: **final - light re-query - stop-line
# hold** (`flagged_interval_m: 1.0`, the prior queried every 1 m while it flags a swerve or a pedestrian), on it
# **final - stop-line hold** (`requery_on_light_change: true`, the prior queried too where the next light changes
# its state), and on that **the final design**, `safe sirl (final)` (`stop_line_hold: true`, the prior braking where
# the car stands at a stop line on amber or red, whatever its noisy samples say), each with its prior alone on the
# same episodes (`sparse expert + ...`). **The claims checked**: a TR gain over the sparse expert of at least the
# paper's +15.79% with its 95% CI above 0; no less safe on the same episodes (driving score at least the expert's,
# collisions of each kind and red lights at most its); and safe while learning (the training episodes' collisions and
# red lights at most what the expert makes in as many). Each design aimed at the prior was fixed with a rule: it
# becomes the final design if it meets the whole goal over the four training routes together (by means, learning
# included) and route by route on route01 and route02 (`configs/studies/safe_sirl.yaml`); the stop-line hold is the
# first that does.

# %% tags=["parameters"]
profile = "quick"  # smoke | quick | paper (configs/profiles.yaml); seeds and budgets: configs/studies/*.yaml
runs_dir = "runs"  # runs are cached here, under the profile's name (relative: to the repository root)
data_dir = "data"  # tables (CSV) go here, under the profile's name
figures_dir = "figures"  # figures go here, under the profile's name
backend = "local"  # local (one process per core) | ray
workers = None  # processes or Ray CPUs; None: one per core
ray_address = None  # a Ray cluster's address; None: a local Ray instance
variants = None  # labels of the study's variants to run (a subset: a screen); None: all
compute = True  # True: compute what is missing; False: tabulate what is cached; "archive": the archive alone
gif_seconds = 60  # length of the GIFs on route00 [simulated s]
# the policies driven on route00 as GIFs (seed 0), and their files under figures_dir/profile; the first is shown
# here, the others are files alone (each GIF is about 1 MB, and the executed notebook is committed)
gif_policies = {
    "safe sirl (final)": "safe_sirl_route00.gif",
    "final - prior options": "safe_sirl_steering_route00.gif",
    "safe sirl (first)": "safe_sirl_first_route00.gif",
    "first + lane reward + pose features": "safe_sirl_pose_features_route00.gif",
    "final - prior options + pedestrian hold": "safe_sirl_pedestrian_hold_route00.gif",
    "final - light re-query - stop-line hold": "safe_sirl_flagged_queries_route00.gif",
}
# the designs on route01-03 and test (each where it has run)
route_policies = [
    "safe sirl (first)",
    "first + lane reward + pose features",
    "final - prior options",
    "final - prior options + pedestrian hold",
    "final - light re-query - stop-line hold",
    "sparse expert + flagged queries",  # its prior alone, on the same episodes
    "final - stop-line hold",
    "sparse expert + flagged queries + light re-query",  # its prior alone
    "safe sirl (final)",
    "sparse expert + flagged queries + light re-query + stop-line hold",  # its prior alone
]
heldout_seeds = [2, 3, 4]  # seeds whose evaluation no design decision has seen (the swerve flag came after 0-1)
# the designs driven again on route00 on fresh episodes, beside the sparse expert (needs the models, or their cache)
fresh_policies = [
    "first + lane reward + pose features",
    "final - prior options",
    "final - prior options + pedestrian hold",
    "final - light re-query - stop-line hold",  # added after its runs, before any of its fresh episodes was driven
    "final - stop-line hold",  # so too
    "safe sirl (final)",  # added before any of its runs
]
fresh_episodes = 20  # per run: env seeds from its evaluation seed + 50, which no study's evaluation drives
probe_episodes = 3  # evaluation episodes per run driven again to split its penalised steps (needs the models)
# the learning policies whose penalised steps are split, beside the sparse expert
probe_policies = [
    "safe sirl (first)",
    "first + lane reward",
    "first + lane reward + pose features",
    "final - prior options",
    "final - prior options + pedestrian hold",
    "final - light re-query - stop-line hold",
    "final - stop-line hold",
    "safe sirl (final)",
    "base (four changes)",
]
contrasts = [  # [mechanism, with, without]: two policies that differ in that mechanism alone (route00)
    ["hazard prior, on the base", "base + hazard prior", "base (four changes)"],
    ["hazard prior, beside the infraction reward", "first - swerve flag", "base + infraction reward"],
    ["infraction reward, on the base", "base + infraction reward", "base (four changes)"],
    ["infraction reward, beside the hazard prior", "first - swerve flag", "base + hazard prior"],
    ["swerve flag, beside the other two", "safe sirl (first)", "first - swerve flag"],
    ["all three, on the base", "safe sirl (first)", "base (four changes)"],
    ["the base's four changes, on the paper's SIRL", "base (four changes)", "paper"],
    ["lane reward, beside the other three", "first + lane reward", "safe sirl (first)"],
    ["lane reward, on the base", "base + lane reward", "base (four changes)"],
    ["pose features, beside the other four", "first + lane reward + pose features", "first + lane reward"],
    ["pose features, on base + lane reward", "base + lane reward + pose features", "base + lane reward"],
    [
        "lane reward, beside pose features and the other three",
        "first + lane reward + pose features",
        "first + pose features",
    ],
    ["pose features, beside the other three", "first + pose features", "safe sirl (first)"],
    [
        "steering at speed hazards, beside the other five",
        "final - prior options",
        "first + lane reward + pose features",
    ],
    [
        "pedestrian hold, beside the other six",
        "final - prior options + pedestrian hold",
        "final - prior options",
    ],
    # the designs against their prior, paired by seed: the safety verdicts' differences with their CIs
    ["the first design, on its prior", "safe sirl (first)", "sparse-expert"],
    ["first + lane reward + pose features, on its prior", "first + lane reward + pose features", "sparse-expert"],
    [
        "steering at speed hazards (final - prior options), on its prior",
        "final - prior options",
        "sparse-expert",
    ],
    [
        "pedestrian hold, on its prior",
        "final - prior options + pedestrian hold",
        "sparse-expert",
    ],
    ["flagged queries, beside the other six", "final - light re-query - stop-line hold", "final - prior options"],
    ["flagged queries, on the sparse expert alone", "sparse expert + flagged queries", "sparse-expert"],
    ["flagged queries, on the paper's prior", "final - light re-query - stop-line hold", "sparse-expert"],
    [
        "flagged queries, on its own prior alone",
        "final - light re-query - stop-line hold",
        "sparse expert + flagged queries",
    ],
    [
        "light re-query, beside the other seven",
        "final - stop-line hold",
        "final - light re-query - stop-line hold",
    ],
    [
        "light re-query, on the sparse expert with flagged queries alone",
        "sparse expert + flagged queries + light re-query",
        "sparse expert + flagged queries",
    ],
    ["light re-query, on the paper's prior", "final - stop-line hold", "sparse-expert"],
    [
        "light re-query, on its own prior alone",
        "final - stop-line hold",
        "sparse expert + flagged queries + light re-query",
    ],
    [
        "stop-line hold, beside the other eight",
        "safe sirl (final)",
        "final - stop-line hold",
    ],
    [
        "stop-line hold, on the sparse expert with flagged queries and light re-query",
        "sparse expert + flagged queries + light re-query + stop-line hold",
        "sparse expert + flagged queries + light re-query",
    ],
    [
        "stop-line hold, on its own prior alone",
        "safe sirl (final)",
        "sparse expert + flagged queries + light re-query + stop-line hold",
    ],
    # the final design: its prior's three options together, and the whole design, on the paper's prior
    ["the prior's three options, beside the other six", "safe sirl (final)", "final - prior options"],
    ["the final design, on the paper's prior", "safe sirl (final)", "sparse-expert"],
]

# %%
import pandas as pd
from IPython.display import display

from sirl import experiments as X
from sirl.cli import main as sirl_cli
from sirl.plots import shown

study = X.study("safe_sirl", profile, runs_dir, data_dir, figures_dir)
policies = {dict(s.tags).get("variant") or s.method for s in study.specs}  # every policy of the study
study.only(variants)
print(study)

# %%
study.compute(compute, backend, workers, ray_address)
evals, train = study.evals(), study.training()

# %% [markdown]
# ## Route00: every design and its ablations, the paper's SIRL and the experts
# A run's score is the mean over its evaluation episodes; TR's gain over the sparse expert is paired by seed
# (Student-t CI over seeds), with rliable's probability of improvement; safety columns are means over seeds.
# `train_*`: each run's sums over its training episodes, beside what the sparse expert makes in as many
# (`expert_train_*`).

# %%
table = study.save(X.safe_sirl_table(evals, train, "route00"), "safe_sirl")
table.round(3)

# %% [markdown]
# ## Held out: the seeds no design decision has seen
# The swerve flag was added to the first design after the evaluation of seeds 0 and 1 of its first version
# (now the ablation "first - swerve flag") showed 8x the sparse expert's static collisions. The same table over
# `heldout_seeds` alone, whose evaluation episodes (their seeds follow the run's) no decision has seen.

# %%
held = evals["train_seed"].isin(heldout_seeds)
if held.any():
    held_train = train[train["train_seed"].isin(heldout_seeds)] if len(train) else train
    heldout = study.save(X.safe_sirl_table(evals[held], held_train, "route00"), "safe_sirl_heldout")
    held_view = heldout.round(3)
else:
    held_view = "no run of the held-out seeds is done yet"
held_view

# %% [markdown]
# ## Fresh episodes: the design that meets the TR goal, on episodes no study drives
# The designs after the first design (the lane term, the pose features) were fixed after seeing the evaluation of
# all its seeds, so no seed's evaluation episodes are unseen for them. `fresh_policies` and the sparse expert drive
# `fresh_episodes` other route00 episodes per run (env seeds from the run's evaluation seed + 50: no study's
# evaluation drives them), deployed as evaluated; this check was fixed before any of them was driven. The
# training columns are the runs' own, as above.

# %%
plain_expert = [s for s in study.specs if s.method == "sparse-expert" and not s.tags]  # the baseline's runs alone
fresh_specs = [s for s in study.specs if s.route == "route00"
               and (s in plain_expert or dict(s.tags).get("variant") in fresh_policies)]  # fmt: skip
probe_workers = workers if backend == "local" else None  # probes drive in local processes: one per core with Ray
fresh = X.fresh_evals(fresh_specs, study.runs, fresh_episodes, workers=probe_workers)
if len(fresh) and fresh["method"].eq("sirl").any():
    fresh_table = study.save(X.safe_sirl_table(fresh, train, "route00"), "safe_sirl_fresh")
    display(X.safe_sirl_verdicts(fresh_table))
    fresh_view = fresh_table.round(3)
else:
    fresh_view = "no run of fresh_policies has its model or its fresh episodes cached"
fresh_view

# %% [markdown]
# ## The designs on the other training routes and on the unseen test route
# One table per route and per set of seeds: the `route_policies` that have run those seeds there, and the experts on
# the same episodes (a partial grid may have more of the experts, and one design fewer seeds than the other).


# %%
def seeds_run(policy, train_route, eval_route):  # the seeds the policy has finished there (a partial grid: some)
    e = evals[(evals["train_route"] == train_route) & (evals["eval_route"] == eval_route)]
    return tuple(sorted(e.loc[e["variant"] == policy, "train_seed"].unique()))


pairs = [(r, r) for r in study.profile.routes[1:]] + [("route00", "test")]
routes = []
for r, e in pairs:
    by_seeds = {}  # seeds -> the policies that have run exactly those there
    for p in route_policies:
        if seeds := seeds_run(p, r, e):
            by_seeds.setdefault(seeds, []).append(p)
    for seeds, ps in by_seeds.items():
        t = X.safe_sirl_table(evals[evals["train_seed"].isin(seeds)], train, r, e)
        routes.append(t[t["policy"].isin([*ps, "sparse-expert", "dense-expert"])].reset_index(drop=True))
others = pd.concat(routes, ignore_index=True) if routes else pd.DataFrame()
others = study.save(others.reindex(columns=table.columns), "safe_sirl_routes")
others.round(3)

# %% [markdown]
# ## Over the training routes together: the paper's statistic, and the whole goal
# The paper's +15.79% is SIRL's TR summed over its four training routes against the sparse expert's. The same
# for `route_policies`, each trained and driven on every route of the profile, over the seeds run on all of them
# (Student-t CI over seeds). The safety counts are read over the same routes together: each per episode beside the
# expert's on the same episodes, worse by means (`worse_than_the_expert_on`) and with the CIs (`shown_worse_on`,
# `not_shown_at_most_on`: each seed's mean over the routes less the expert's, CI over seeds); and safe while
# learning, each seed's training collisions and red lights summed over its runs on the routes, against what the
# expert makes in as many episodes on each route.

# %%
pooled = X.safe_sirl_pooled(evals, route_policies, study.profile.routes, train_episodes=train)
pooled = study.save(pooled[pooled["n_seeds"] > 0].reset_index(drop=True), "safe_sirl_pooled")  # run on every route
pooled.round(3)

# %% [markdown]
# ## The verdicts
# Each against the sparse expert on the same episodes (route00): TR's gain, the safety columns, learning. The
# safety verdicts compare means; the two designs' differences from the expert paired by seed, with their CIs,
# are the last rows of the mechanisms' table below ("on its prior").

# %%
X.safe_sirl_verdicts(table)

# %% [markdown]
# The same for the designs on the other routes (each table above is over the seeds its designs have run there, so
# the sparse expert's row is over the same episodes).


# %%
def verdicts(t):  # one route's table: its learning policies against the sparse expert there
    return X.safe_sirl_verdicts(t).assign(train_route=t["train_route"].iloc[0], eval_route=t["eval_route"].iloc[0])


pd.concat([verdicts(t) for t in routes], ignore_index=True) if routes else "no run on another route is done yet"

# %% [markdown]
# ## The safety verdicts read with CIs
# The verdicts above compare means, and some counts differ from the sparse expert's by a few hits in 100 episodes.
# The same comparisons paired by seed on the same episodes, for `route_policies` on every route where they have run:
# each policy less the sparse expert, with the 95% Student-t CI over seeds, and two readings of "no less safe":
# `shown_worse_on` (the CI wholly on the worse side) and `not_shown_at_most_on` (the CI reaches the worse side,
# the strict reading).


# %%
def against_the_prior(r, e):  # each of route_policies less the sparse expert, trained on r and driven on e
    c = [[p, p, "sparse-expert"] for p in route_policies]
    return X.mechanism_effects(evals, c, train, r, policies, eval_route=e).assign(train_route=r, eval_route=e)


gaps = pd.concat([against_the_prior(r, e) for r, e in [("route00", "route00"), *pairs]], ignore_index=True)
gaps = X.safety_ci_verdicts(gaps[gaps["n_seeds"] > 0]).rename(columns={"mechanism": "policy"})
gaps = study.save(gaps.reset_index(drop=True), "safe_sirl_gaps")
gaps[["policy", "train_route", "eval_route", "n_seeds", "shown_worse_on", "not_shown_at_most_on"]]

# %% [markdown]
# ## What each mechanism brings
# Each of `contrasts` is two policies that differ in one mechanism alone, on route00: with it less without it, per
# seed on the evaluation episodes both drive, then the mean and Student-t CI over seeds. TR's difference is in
# points of the gain over the sparse expert (the first design's gain is the base's plus "all three"); safety:
# the difference per episode; training: in each run's sums over its training episodes. A contrast with a side not
# run yet has no seeds.

# %%
effects = study.save(X.mechanism_effects(evals, contrasts, train, "route00", policies), "safe_sirl_mechanisms")
effects.round(3)

# %% [markdown]
# ## Where the penalised steps fall
# TR is 20 on completion less 0.01 per step off the desired pose. The first design holds phi at the prior where
# the prior flags a hazard or a swerve, so its learners steer only the other steps. The first `probe_episodes`
# evaluation episodes of each run (the tables' episodes) are driven again, step by step: the share of steps
# flagged, of the penalised steps those on flagged steps and at a standstill, the penalised rate per flagged and
# unflagged step, w on the unflagged ones, and `ceiling_gain_pct`: what the episodes would gain without one
# penalised unflagged step (the most that better steering where the learners have a say could bring). Runs whose
# models are gone (restored from the archive) are left out unless their split was cached before.

# %%
probed = [s for s in study.specs if not (s.learns or s.tags) or dict(s.tags).get("variant") in probe_policies]
where = X.penalised_where_runs(probed, study.runs, probe_episodes, workers=probe_workers)
split = study.save(X.penalised_split_table(where), "safe_sirl_penalised")
split.round(3)

# %% [markdown]
# ## The final design and the designs before it, driving route00

# %%
for k, (policy, name) in enumerate(gif_policies.items()):
    done = [s for s in study.specs if dict(s.tags).get("variant") == policy and s.route == "route00"
            and (study.runs / s.name() / "model.zip").exists()]  # fmt: skip
    gif = study.figures / name
    if done:
        args = ["render", "--run", str(study.runs / done[0].name()), "--every", "3", "--size", "360"]
        assert sirl_cli([*args, "--seconds", str(gif_seconds), "--out", str(gif)]) == 0
    elif gif.exists():  # no model here (a restored run): the GIF rendered when it was trained
        print(f"{policy}: {gif.name}, rendered by an earlier run of this notebook (no model of it here)")
    if gif.exists() and k == 0:
        display(shown(gif))
    elif gif.exists():
        print(f"{policy}: {gif}")
