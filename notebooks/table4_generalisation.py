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
# # Table 4: generalisation to the unseen test route
#
# **The paper's claim** (Section IV-E, Table 4): driven on a route never seen in training, SIRL completes it
# (RC 100%) with a TR above the sparse expert's (12.90 against 12.27); the RL baselines fail (RC 5-8%).
#
# Here: the models of Table 1 trained on the profile's `generalise_from` routes (route00 in `quick`; all
# four in `paper`) drive the `test` route, which shares no same-direction lane with the training routes;
# the experts drive the same episodes.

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

study = X.study("table4", profile, runs_dir, data_dir, figures_dir)
print(study, f"(models trained on {list(study.profile.generalise_from)}, driven on 'test')")

# %%
study.compute(compute, backend, workers, ray_address)
evals = study.evals()
t4 = study.save(X.table4(evals), "table4_generalisation")
by_route = study.save(X.table4_by_route(evals), "table4_generalisation_by_route")  # each training route's models
X.wide(t4)

# %%
gain = study.save(X.tr_gain_over_sparse(evals, eval_route="test"), "table4_tr_gain_over_sparse")
g = gain[gain["train_route"] == "mean over routes"].iloc[0]
print(
    f"SIRL's TR gain over the sparse expert on 'test': {X.fmt(g['mean'], g['ci95'])} % (paper: +5.1 %): "
    f"{X.verdict(g['mean'], g['ci95'], 0.0)} that SIRL beats the sparse expert there"
)
