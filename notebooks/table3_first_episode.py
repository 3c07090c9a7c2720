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
# # Table 3 and Figure 6: the first training episode
#
# **The paper's claim** (Section IV-D, Table 3, Figure 6): in its very first training episode on route00,
# SIRL already completes the route (RC 100%) with 0% outside route lanes and no red light run (4
# collisions), because the composite policy follows the control prior from the first step; SAC, Residual RL
# and KL-regularised SAC end their first episode after 2-5% of the route. Figure 6: SIRL's first-episode
# actions are distributed like the control prior's, the baselines' are not.
#
# Here: the first training episode of every Table 1 run (each training route and seed: a unit per run), and the
# executed actions of those episodes (for Residual RL: prior + residual, as executed) against the sparse expert's
# prior mean.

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
from sirl.registry import labels, learners

study = X.study("table3", profile, runs_dir, data_dir, figures_dir)
p = study.profile
print(study)

# %%
study.compute(compute, backend, workers, ray_address)
t3 = study.save(X.table3(study.training(), p.routes, seeds=p.seeds), "table3_first_episode")
X.show(t3)

# %% [markdown]
# Figure 6: each method's executed actions in its first training episode (all seeds pooled) and the
# control prior's.

# %%
fig6 = X.study("fig6", profile, runs_dir, data_dir, figures_dir)  # Table 3's runs
actions = fig6.save(fig6.first_episode_actions(), "fig6_first_episode_actions")
X.action_distributions(actions, fig6.figures / "fig6_first_episode_actions.png")
shown(fig6.figures / "fig6_first_episode_actions.png")

# %%
sirl_rc = t3[(t3["method"] == "sirl") & (t3["metric"] == "route_completion")].iloc[0]
print(f"SIRL's first-episode RC: {X.fmt(sirl_rc['mean'], sirl_rc['ci95'])} % (paper: 100 %; the bar: >= 90 %)")
for m in [m for m in learners() if m != "sirl"]:
    r = t3[(t3["method"] == m) & (t3["metric"] == "route_completion")]
    if len(r):
        print(f"{labels()[m]}: RC {X.fmt(r.iloc[0]['mean'], r.iloc[0]['ci95'])} %")
