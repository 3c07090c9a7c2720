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
# # Ablation on route00: which change makes SIRL learn here?
#
# The paper's SIRL at sigma_psi = 0.01 is a placebo in this town: the RL policy's weight in phi is about 1e-4, so
# phi is the prior. The variant that beats the sparse expert changes four things at once. Here each change alone,
# from the paper's SIRL, on route00 at the profile's long budget (the configurations and why each was chosen:
# `configs/studies/ablation_route00.yaml`, fixed before any run), with the sparse and the dense expert driving the
# same evaluation episodes. Both deployments: the composite policy phi (`fused`) and the ensemble alone
# (`rl-only`, on the first `rl_only_episodes` episodes). **The claim checked**: whether any single change makes
# SIRL beat its prior, and at what cost in safety (TR counts no collision or red light).
#
# Statistics: a run's score is the mean over its evaluation episodes; TR with a Student-t CI over seeds,
# rliable's IQM with a stratified bootstrap CI, the paired gain over the sparse expert, and rliable's probability
# of improvement over it. A row's w below 0.01 means phi is still the prior there, whatever its TR.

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

# %%
from sirl import experiments as X

study = X.study("ablation_route00", profile, runs_dir, data_dir, figures_dir)
study.only(variants)  # a subset of the variants (a screen), with every expert run
rl_only_episodes = study.study.param("rl_only_episodes")
print(study)

# %%
study.compute(compute, backend, workers, ray_address)
evals, train = study.evals(), study.training()
rl_only = X.rl_only_evals(study.specs, study.runs, rl_only_episodes)
both = X.deployments(evals, rl_only)
table = study.save(X.ablation_table(both, train), "ablation_route00")
table.round(3)

# %% [markdown]
# Episode by episode: each policy's TR less the sparse expert's on the same evaluation episode (the same training
# seed and episode seed), pooled over seeds, with the standard error and the pairs won and lost; and the same
# differences in collisions, red lights and driving score. A screen's measure of the noise: the claims rest on
# the seeds (the table above).

# %%
study.save(X.paired_episodes(both), "ablation_route00_paired").round(3)
