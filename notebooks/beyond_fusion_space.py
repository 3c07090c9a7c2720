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
# # Beyond the paper: fusing in action space, with learners kept on their data
#
# In the quick profile SIRL's composite policy phi is the sparse expert to four decimals (Tables 1 and 2;
# w is about 1e-4), and lowering SAC's target entropy does not change that (`beyond_target_entropy`). Two
# things stand in the way, both measured on route00 (README):
#
# 1. **The learners learn nonsense steering.** The prior drives with a std of 0.01, so the critics only ever
#    see actions within about 0.01 of the prior's. The actors then follow the critics' extrapolation to actions
#    no one has tried: after 3000 steps every seed's learners steer to one side (median steering mean +0.71 or
#    -0.82 on a prior-driven episode where the prior steers about 0), while SAC from scratch, which explores,
#    steers about 0. This is the extrapolation error of off-policy learning from a narrow behaviour policy
#    (Fujimoto et al., BCQ, 2019).
# 2. **Pre-tanh fusion reads a saturated mean as uncertain.** The learners' means sit deep in tanh's saturation
#    (|mu| 2.3-3.7) with their own pre-tanh std near 0.5, so sigma_pi stays near 0.9 whatever SAC's entropy.
#
# Here, against the paper's SIRL (fusion in pre-tanh space, SAC's losses), one variant that addresses both:
#
# - **fusion in action space**: each learner's Gaussian is carried through tanh by the delta method
#   (sigma (1 - tanh^2 mu)) before the mixture and the product with the prior (`fusion_space="action"`);
# - **TD3+BC's cloning term** in each learner's actor loss (`bc_weight=0.4`, TD3+BC's published alpha = 2.5,
#   not tuned here), which keeps the learners near the buffer's actions;
# - **SAC's target entropy -6** (-3 per action dimension): a Gaussian with that entropy has a std of
#   exp(-3 - ln(2 pi e)/2) = 0.012, about sigma_psi = 0.01, so a trained policy and the prior would steer about
#   equally (w about 0.4). Chosen from this arithmetic before any run, not tuned.
#
# Both on route00 at sigma_psi = 0.01, for the profile's long budget, evaluated with the deterministic composite
# policy on the study's `eval_episodes` episodes per seed (`configs/studies/beyond_fusion_space.yaml`), with the
# sparse expert on the same episodes. Then the variant with a wider prior, sigma_psi = 0.05 and 0.1 (the top of the
# paper's Table 2 range), to see how
# much say the RL policy can take. Not in the paper.

# %% tags=["parameters"]
profile = "quick"  # smoke | quick | paper (configs/profiles.yaml); seeds and budgets: configs/studies/*.yaml
runs_dir = "runs"  # runs are cached here, under the profile's name (relative: to the repository root)
data_dir = "data"  # tables (CSV) go here, under the profile's name
figures_dir = "figures"  # figures go here, under the profile's name
backend = "local"  # local (one process per core) | ray
workers = None  # processes or Ray CPUs; None: one per core
ray_address = None  # a Ray cluster's address; None: a local Ray instance
variants = None  # labels of the study's variants to run (a subset, with the same runs); None: all
compute = True  # True: compute what is missing; False: tabulate what is cached; "archive": the archive alone

# %%
from sirl import experiments as X
from sirl.plots import shown

study = X.study("beyond_fusion_space", profile, runs_dir, data_dir, figures_dir)
study.only(variants)  # a subset of the variants (a screen), with every expert run
rl_only_episodes = study.study.param("rl_only_episodes")
print(study)

# %%
study.compute(compute, backend, workers, ray_address)
evals, train = study.evals(), study.training()
table = study.save(X.variant_table(evals, train), "beyond_fusion_space")
X.show(table)

# %% [markdown]
# Episode by episode: each variant's TR less the sparse expert's on the same evaluation episode (the same training
# seed and episode seed), pooled over seeds, with the standard error and the pairs won and lost, and the same
# differences in collisions, red lights and driving score.

# %%
study.save(X.paired_episodes(evals), "beyond_fusion_space_paired").round(3)

# %% [markdown]
# The learning curve: each variant's training-episode TR (the stochastic composite policy; one line per seed)
# against env steps, one panel per variant, beside the sparse expert's evaluation TR (dashed; grey: the range
# of its per-seed means). The training episodes and the evaluation episodes have different traffic seeds.

# %%
X.variant_curves(train, evals, study.figures / "beyond_fusion_space_curve.png")
shown(study.figures / "beyond_fusion_space_curve.png")

# %% [markdown]
# The last training episode of each run, and every training episode in `beyond_fusion_space_curve.csv`.

# %%
curve = train.groupby(["variant", "train_seed"])[["timesteps", "total_reward", "route_completion", "w", "sigma_pi"]]
study.save(train[["variant", "train_seed", "episode", "timesteps", "total_reward", "route_completion", "collisions",
                  "red_lights", "outside_route_lanes", "w", "sigma_pi"]], "beyond_fusion_space_curve")  # fmt: skip
curve.tail(1).round(3)

# %% [markdown]
# What the learners learned: on the states of one prior-driven episode, the learners' own pre-tanh std, the
# spread of their means, how far into tanh's saturation their means sit, and their entropy coefficient.

# %%
spread = study.save(X.ensemble_spread(study.specs, study.runs), "beyond_fusion_space_spread")
spread.groupby("variant").mean(numeric_only=True).drop(columns="train_seed").round(3)

# %% [markdown]
# Both deployments: the composite policy phi (`fused`, as above) and the ensemble alone (`rl-only`, no prior),
# on the first `rl_only_episodes` evaluation episodes of each run, beside the sparse expert on the same
# episodes. TR counts only route completion and lane keeping; collisions are counted apart.

# %%
rl_only = X.rl_only_evals(study.specs, study.runs, rl_only_episodes)
first = evals[evals["episode"] < rl_only_episodes]
both = X.deployments(first, rl_only)
deployments = study.save(X.variant_table(both), "beyond_fusion_space_deployments")
X.show(deployments)
