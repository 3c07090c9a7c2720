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
# Both on route00 at sigma_psi = 0.01, 3 seeds, for `steps` env steps, evaluated with the deterministic
# composite policy on `eval_episodes` episodes per seed, with the sparse expert on the same episodes. Then the
# variant with a wider prior, sigma_psi = 0.05 and 0.1 (the top of the paper's Table 2 range), to see how
# much say the RL policy can take. Not in the paper.

# %% tags=["parameters"]
profile = "quick"  # smoke | quick | paper
seeds = None  # list of seeds; None: the profile's
steps = None  # env steps per training run; None: the profile's long_steps (quick: 30000)
eval_episodes = 10  # evaluation episodes per run (the sparse expert drives the same ones)
rl_only_episodes = 3  # of those, driven again by each run's ensemble alone (mode rl-only)
variants = None  # labels of VARIANTS below to run (a subset); None: all of them
runs_dir = "runs"  # runs are cached here, under the profile's name (relative: to the repository root)
data_dir = "data"  # tables (CSV) go here, under the profile's name
figures_dir = "figures"  # figures go here, under the profile's name
backend = "local"  # local (one process per core) | ray
workers = None  # processes or Ray CPUs; None: one per core
ray_address = None  # a Ray cluster's address; None: a local Ray instance

# %%
import pandas as pd

from sirl import experiments as X
from sirl.plots import shown
from sirl.runner import eval_episodes as eval_table
from sirl.runner import run_grid, training_episodes

p, runs, data, figures = X.setup(profile, seeds, None, runs_dir, data_dir, figures_dir)
VARIANT = {"fusion_space": "action", "bc_weight": 0.4, "target_entropy": -6.0}
VARIANTS = {
    "sirl (paper: pre-tanh fusion)": {},
    "sirl, action-space fusion + TD3+BC, target entropy -6": VARIANT,
    "same, sigma_psi 0.05": {**VARIANT, "sigma_prior": 0.05},
    "same, sigma_psi 0.1": {**VARIANT, "sigma_prior": 0.1},
}
unknown = sorted(set(variants or ()) - set(VARIANTS))
if unknown:
    raise ValueError(f"variants: bad value {unknown!r}; allowed: labels of {list(VARIANTS)}")
VARIANTS = {k: v for k, v in VARIANTS.items() if variants is None or k in variants}
budget = p.long_steps if steps is None else steps
specs = X.variant_specs(p, VARIANTS, budget, eval_episodes)
print(f"profile {p.name}: {len(specs)} runs, {budget} env steps, {len(p.seeds)} seeds, {eval_episodes} eval episodes")

# %%
run_grid(specs, runs, backend=backend, workers=workers, address=ray_address, checkpoint_every=p.checkpoint_every)
evals, train = eval_table(specs, runs), training_episodes(specs, runs)
table = X.variant_table(evals, train)
X.write_table(table, data / "beyond_fusion_space.csv")
X.show(table)

# %% [markdown]
# The learning curve: each variant's training-episode TR (the stochastic composite policy; mean over seeds,
# shaded: the range) against env steps, beside the sparse expert's evaluation TR (dashed; dotted: the range
# of its per-seed means). The training episodes and the evaluation episodes have different traffic seeds.

# %%
X.variant_curves(train, evals, figures / "beyond_fusion_space_curve.png")
shown(figures / "beyond_fusion_space_curve.png")

# %% [markdown]
# The last training episode of each run, and every training episode in `beyond_fusion_space_curve.csv`.

# %%
curve = train.groupby(["variant", "train_seed"])[["timesteps", "total_reward", "route_completion", "w", "sigma_pi"]]
X.write_table(train[["variant", "train_seed", "episode", "timesteps", "total_reward", "route_completion",
                     "collisions", "red_lights", "outside_route_lanes", "w", "sigma_pi"]],
              data / "beyond_fusion_space_curve.csv")  # fmt: skip
curve.tail(1).round(3)

# %% [markdown]
# What the learners learned: on the states of one prior-driven episode, the learners' own pre-tanh std, the
# spread of their means, how far into tanh's saturation their means sit, and their entropy coefficient.

# %%
spread = X.ensemble_spread(specs, runs)
X.write_table(spread, data / "beyond_fusion_space_spread.csv")
spread.groupby("variant").mean(numeric_only=True).drop(columns="train_seed").round(3)

# %% [markdown]
# Both deployments: the composite policy phi (`fused`, as above) and the ensemble alone (`rl-only`, no prior),
# on the first `rl_only_episodes` evaluation episodes of each run, beside the sparse expert on the same
# episodes. TR counts only route completion and lane keeping; collisions are counted apart.

# %%
rl_only = X.rl_only_evals(specs, runs, rl_only_episodes)
first = evals[evals["episode"] < rl_only_episodes]
both = pd.concat([first, rl_only.assign(variant=rl_only["variant"] + " [rl-only]")], ignore_index=True)
deployments = X.variant_table(both)
X.write_table(deployments, data / "beyond_fusion_space_deployments.csv")
X.show(deployments)
