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
# # Table 1 and Figure 5: driving performance
#
# **The paper's claim** (Section IV-C, Table 1, Figure 5): trained for the same number of steps on each of
# four routes, SIRL's composite policy completes every route (RC 100%) and has a higher total reward (TR)
# than the sparse expert it learns from, by 15.79% on average; SAC, Residual RL and KL-regularised SAC
# fail (RC 4-12%). SIRL reaches the sparse expert's level by its second training episode (Figure 5).
#
# Here: the same methods on our highway-env town (dense traffic, pedestrians, obstacles and red-light
# runners on). Every run trains with its own seed, then drives evaluation episodes with its
# deterministic policy (SIRL: the composite policy phi); the experts drive the same evaluation episodes.
# Numbers are the mean over seeds and a 95% Student-t confidence interval; the paper's CARLA numbers sit
# beside them. Our TR and the paper's are on different towns and are not comparable in absolute terms.

# %% tags=["parameters"]
profile = "quick"  # smoke | quick | paper (configs/profiles.yaml); seeds and budgets: configs/studies/*.yaml
runs_dir = "runs"  # runs are cached here, under the profile's name (relative: to the repository root)
data_dir = "data"  # tables (CSV) go here, under the profile's name
figures_dir = "figures"  # figures go here, under the profile's name
backend = "local"  # local (one process per core) | ray
workers = None  # processes or Ray CPUs; None: one per core
ray_address = None  # a Ray cluster's address; None: a local Ray instance
compute = True  # True: compute what is missing; False: tabulate what is cached; "archive": the archive alone

# %%
from sirl import experiments as X
from sirl.plots import shown

study = X.study("table1", profile, runs_dir, data_dir, figures_dir)
p = study.profile
print(study)

# %%
study.compute(compute, backend, workers, ray_address)
evals, train = study.evals(), study.training()
study.save(evals, "table1_eval_episodes")  # every evaluation episode, every metric
t1 = study.save(X.table1(evals, p.routes), "table1_driving_performance")
X.wide(t1)

# %% [markdown]
# SIRL's TR gain over the sparse expert, paired by seed (the two drive the same evaluation episodes).
# The paper: +15.79% on average over the four routes.

# %%
gain = study.save(X.tr_gain_over_sparse(evals), "table1_tr_gain_over_sparse")
gain

# %% [markdown]
# Figure 5: TR of each training episode against env steps, one thin line per seed (never joining seeds), the
# mean over seeds only where at least two seeds ended an episode, with the experts' evaluation level per route.

# %%
curves = train[["method", "train_route", "train_seed", "episode", "timesteps", "total_reward", "route_completion"]]
study.save(curves, "fig5_training_curves")
X.learning_curves(train, evals, p.routes, study.figures / "fig5_training_curves.png", profile=p.name)
shown(study.figures / "fig5_training_curves.png")

# %%
overall = gain[gain["train_route"] == "mean over routes"].iloc[0]
rc = t1[(t1["method"] == "sirl") & (t1["metric"] == "route_completion")]["mean"]
print(
    f"TR gain over the sparse expert: {X.fmt(overall['mean'], overall['ci95'])} % (paper: +15.79 %): "
    f"{X.verdict(overall['mean'], overall['ci95'], 0.0)} that SIRL beats the sparse expert"
)
print(f"SIRL's RC on the {len(rc)} routes: {', '.join(f'{v:.1f}' for v in rc)} % (paper: 100 % on each)")
