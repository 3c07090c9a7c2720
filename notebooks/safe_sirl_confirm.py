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
# # Safe SIRL, confirmed: the final design on new seeds and new episodes
#
# The study fixed before any of its runs (`configs/studies/safe_sirl_confirm.yaml`, its page
# [docs/beyond/safe-sirl-confirm.md](../docs/beyond/safe-sirl-confirm.md)): the final safe-SIRL design, frozen, on
# training seeds 5-9 and evaluation episodes from 1 000 000 on, which no design decision has seen; against the
# paper's sparse expert and against its own prior (the sparse expert with the design's three options), both driving
# the same episodes. **The rule**, as registered: TR's gain confirmed where its 95% Student-t CI over seeds lies
# above 0; each rare event read with the exact interval of its rate ratio; the headline on the four training routes
# together against the sparse expert. Read once every run is done; until then the table says how many seeds it has.

# %% tags=["parameters"]
profile = "paper"  # smoke | quick | paper (configs/profiles.yaml); the study's seeds: configs/studies/*.yaml
runs_dir = "runs"  # runs are cached here, under the profile's name (relative: to the repository root)
data_dir = "data"  # tables (CSV) go here, under the profile's name
figures_dir = "figures"  # figures go here, under the profile's name
backend = "local"  # local (one process per core) | ray
workers = None  # processes or Ray CPUs; None: one per core
ray_address = None  # a Ray cluster's address; None: a local Ray instance
compute = True  # True: compute what is missing; False: tabulate what is cached; "archive": the archive alone

# %%
from sirl import experiments as X
from sirl.experiments.studies.safe_sirl_confirm import confirm_table

study = X.study("safe_sirl_confirm", profile, runs_dir, data_dir, figures_dir)
design, references = study.study.param("design"), list(study.study.param("references"))
rule = study.study.param("rule")
print(study)

# %%
study.compute(compute, backend, workers, ray_address)
evals, train = study.evals(), study.training()
done = evals.groupby("train_route")["train_seed"].nunique().to_dict() if len(evals) else {}
print(f"seeds evaluated per training route: {done}")

# %% [markdown]
# ## The table: the design against each reference, route by route, pooled (`all`), on `test` and on `random`

# %%
table = study.save(confirm_table(evals, design, references, train), "safe_sirl_confirm")
table[["reference", "route", "n_seeds", "eval_episodes", "tr_gain_pct", "tr_gain_ci_low", "tr_gain_ci_high",
       "tr_verdict", "headline"]].round(2)  # fmt: skip

# %% [markdown]
# ## Safety: every count with the exact interval of its rate ratio, and the red lights' exact upper bound

# %%
kinds = ["collisions_vehicle", "collisions_pedestrian", "collisions_static", "red_lights"]
safety = ["reference", "route", "driving_score", "driving_score_ref", *(f"{k}_verdict" for k in kinds),
          "red_lights_upper", "red_lights_ref_upper", "train_collisions", "train_red_lights"]  # fmt: skip
table[safety].round(4)

# %% [markdown]
# ## The headline, by the registered rule

# %%
print(rule["headline"])
head = table[table["headline"] != ""]
print(head[["reference", "route", "n_seeds", "tr_gain_pct", "tr_gain_ci_low", "headline"]].to_string(index=False))
