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
# The designs beyond the paper, each fixed before its runs ([docs/beyond/safe-sirl.md](../docs/beyond/safe-sirl.md)).
# **Exploratory**: they were chosen on these episodes (the confirmation: `safe_sirl_confirm`). **The claims**, against
# the sparse expert on the same episodes, its own prior beside it: a TR gain of at least +15.79% with its 95% CI
# above 0; no less safe (driving score, collisions of each kind, red lights); and safe while learning.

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
fresh_episodes = 20  # per run: env seeds from its evaluation seed + 50, which no study's evaluation drives
probe_episodes = 3  # evaluation episodes per run driven again to split its penalised steps (needs the models)
# the design; None: the study's parameter of that name (configs/studies/safe_sirl.yaml says what each is)
gif_policies = None  # {policy: GIF file} on route00 (seed 0); the first is shown here
route_policies = None  # the designs on route01-03 and test, and over the training routes together
heldout_seeds = None  # the seeds held out of the swerve flag's decision (later designs were chosen on every seed)
fresh_policies = None  # the designs driven again on fresh route00 episodes, beside the sparse expert
probe_policies = None  # the learning policies whose penalised steps are split, beside the sparse expert
contrasts = None  # [mechanism, with, without]: two policies that differ in that mechanism alone (route00)
own_priors = None  # {policy: the expert its prior drives as}: each table's gain over its own prior, beside

# %%
from IPython.display import display

from sirl import experiments as X
from sirl.experiments.studies import safe_sirl_notebook as S

study = X.study("safe_sirl", profile, runs_dir, data_dir, figures_dir)
design = S.design(study, gif_policies=gif_policies, route_policies=route_policies, heldout_seeds=heldout_seeds,
                  fresh_policies=fresh_policies, probe_policies=probe_policies, contrasts=contrasts,
                  own_priors=own_priors)  # fmt: skip
study.only(variants)
print(study)

# %%
study.compute(compute, backend, workers, ray_address)
evals, train = study.evals(), study.training()

# %% [markdown]
# ## Route00: every design and its ablations, the paper's SIRL and the experts (`safe_sirl_table` says each column)

# %%
table = study.save(X.safe_sirl_table(evals, train, "route00", own_priors=design.own_priors), "safe_sirl")
table.round(3)

# %% [markdown]
# ## Held out and fresh: the same over `heldout_seeds` alone, and `fresh_policies` on episodes no study drives

# %%
held = S.heldout_table(evals, train, design.heldout_seeds, design.own_priors)
display("no run of the held-out seeds is done yet" if held is None else study.save(held, "safe_sirl_heldout").round(3))
probe_workers = workers if backend == "local" else None  # probes drive in local processes: one per core with Ray
fresh = S.fresh_table(study, design.fresh_policies, fresh_episodes, train, probe_workers, design.own_priors)
if fresh is not None:
    display(X.safe_sirl_verdicts(study.save(fresh, "safe_sirl_fresh")))
fresh.round(3) if fresh is not None else "no run of fresh_policies has its model or its fresh episodes cached"

# %% [markdown]
# ## The other training routes and the unseen test route: `route_policies` per set of seeds run, and the experts

# %%
pairs = S.other_routes(study.profile)
routes = S.route_tables(evals, train, design.route_policies, pairs, design.own_priors)
study.save(S.stacked(routes, table.columns), "safe_sirl_routes").round(3)

# %% [markdown]
# ## Over the training routes together: the paper's statistic, and the whole goal (`route_policies` run on all)

# %%
pooled = X.safe_sirl_pooled(
    evals, design.route_policies, study.profile.routes, train_episodes=train, own_priors=design.own_priors
)
study.save(pooled[pooled["n_seeds"] > 0].reset_index(drop=True), "safe_sirl_pooled").round(3)  # run on every route

# %% [markdown]
# ## The verdicts, against the sparse expert on the same episodes: route00, then the other routes

# %%
display(X.safe_sirl_verdicts(table))
S.route_verdicts(routes) if routes else "no run on another route is done yet"

# %% [markdown]
# ## Paired by seed: the safety verdicts with CIs (`route_policies`, every route); what each of `contrasts` brings

# %%
gaps = study.save(S.prior_gaps(evals, train, design.route_policies, [("route00", "route00"), *pairs], design.policies),
                  "safe_sirl_gaps")  # fmt: skip
display(gaps[["policy", "train_route", "eval_route", "n_seeds", "shown_worse_on", "not_shown_at_most_on"]])
effects = X.mechanism_effects(evals, design.contrasts, train, "route00", design.policies)
study.save(effects, "safe_sirl_mechanisms").round(3)

# %% [markdown]
# ## With the models: where the penalised steps fall, and the final design and the designs before it on route00

# %%
probed = S.probed_specs(study, design.probe_policies)
split = X.penalised_split_table(X.penalised_where_runs(probed, study.runs, probe_episodes, workers=probe_workers))
display(study.save(split, "safe_sirl_penalised").round(3))
S.show_gifs(study, design.gif_policies, gif_seconds)
