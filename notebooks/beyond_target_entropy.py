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
# # Beyond the paper: does a lower entropy target let the RL policy steer phi?
#
# In the quick profile SIRL's composite policy phi is the sparse expert to four decimals: with
# sigma_psi = 0.01 the ensemble's pre-tanh std sigma_pi stays near 0.9, so the fusion weight of the RL policy,
# w = sigma_psi^2 / (sigma_pi^2 + sigma_psi^2), is about 1e-4 (Table 2). SAC's automatic temperature holds the
# policy's entropy at its target, -dim(A) = -2 by default. A lower target makes the learners narrower, which
# raises w. Does phi then beat the sparse expert, or does an untrained RL policy take over, as it did with a
# wider prior (sigma_psi = 0.3, README)?
#
# Here: SIRL on route00 at sigma_psi = 0.01 with SAC's target entropy at -2 (the default), -6 and -10, for twice
# Table 1's budget, evaluated like Table 1 (the deterministic composite policy), with the sparse expert on the
# same evaluation seeds (Table 1's runs). Not in the paper; not tuned to any result.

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

study = X.study("beyond_target_entropy", profile, runs_dir, data_dir, figures_dir)
print(study)

# %%
study.compute(compute, backend, workers, ray_address)
table = study.save(X.target_entropy_table(study.evals(), study.training()), "beyond_target_entropy")
X.show(table)

# %% [markdown]
# What sigma_pi is made of: on 60 states of one episode driven by the prior, the learners' own pre-tanh std
# (`*_within_std`), the spread of their means (`*_between_std`), how far into tanh's saturation their means sit
# (`*_abs_mu`; |mu| = 2 is tanh 0.96) and the learners' entropy coefficient alpha (mean over learners).

# %%
spread = study.save(X.ensemble_spread(study.specs, study.runs), "beyond_target_entropy_spread")
spread.groupby("target_entropy").mean(numeric_only=True).drop(columns="train_seed").round(3)
