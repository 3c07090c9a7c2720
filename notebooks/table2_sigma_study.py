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
# # Table 2: the control prior's sigma_psi
#
# **The paper's claim** (Section IV-C, Table 2): SIRL on route00 with sigma_psi in {0.1, 0.05, 0.01, 0.005,
# 0.001} completes the route every time, and its TR has an interior optimum at sigma_psi = 0.01 (15.19;
# 13.63 at 0.1 and 14.37 at 0.001): too wide a prior lets the untrained RL policy steer, too narrow a prior
# leaves it no room to improve on the expert.
#
# Here: the same sigmas (in the agent's normalised action units, see the README), SIRL on route00, the same
# budget as Table 1 (the sigma_psi = 0.01 runs are Table 1's). We also report the mean fusion weight
# w = sigma_psi^2 / (sigma_pi^2 + sigma_psi^2) over training, i.e. how much the RL policy steers.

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

study = X.study("table2", profile, runs_dir, data_dir, figures_dir)
sigmas = tuple(study.study.param("sigmas"))
print(study, f"sigmas {sigmas}")

# %%
study.compute(compute, backend, workers, ray_address)
t2 = study.save(X.table2(study.evals(), sigmas, study.training()), "table2_sigma_study")
X.show(t2)

# %%
tr = t2[t2["metric"] == "total_reward"].set_index("sigma_psi")["mean"]
best = tr.idxmax()
interior = best not in (max(sigmas), min(sigmas))
where = "interior" if interior else "at an end of the range"
print(f"best sigma_psi by mean TR: {best:g} ({where}); paper: 0.01 (interior)")

# %% [markdown]
# The paper calls sigma_psi^2 the hyper-parameter, so its values may be variances. The same table with each
# value read as sigma_psi^2: SIRL at sigma_psi = sqrt(value) (0.316 ... 0.032), the paper's number of that value
# beside it (`paper_sigma_psi_sq`). sqrt(0.01) = 0.1 is the run of the table above.

# %%
t2v = X.table2_variance(study.evals(), sigmas, study.training())
t2v = study.save(t2v, "table2_sigma_study_variance_reading")
X.show(t2v)
