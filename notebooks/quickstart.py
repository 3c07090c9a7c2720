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
# # Quickstart: the town, the experts, a GIF and a short SIRL run
#
# A tour of what the package gives: the town built on highway-env's road network with its named routes,
# the dense expert (a privileged autopilot) and the sparse expert (the same autopilot queried every 5 m:
# the control prior), a GIF of an episode, and a short SIRL training run whose composite policy drives from
# its first step. **The paper's claim checked here** is only the premise of the method: the sparse
# expert is worse than the dense one, but safe enough to learn from.

# %% tags=["parameters"]
profile = "quick"  # smoke | quick | paper
seeds = None  # list of seeds; None: the profile's
steps = None  # env steps per training run (10 per simulated second); None: the profile's
runs_dir = "runs"  # runs are cached here, under the profile's name (relative: to the repository root)
data_dir = "data"  # tables (CSV) go here, under the profile's name
figures_dir = "figures"  # figures go here, under the profile's name
backend = "local"  # local (one process per core) | ray
workers = None  # processes or Ray CPUs; None: one per core
ray_address = None  # a Ray cluster's address; None: a local Ray instance
gif_seconds = None  # length of the GIF [simulated s]; None: 3 in smoke, 60 otherwise

# %%
import gymnasium as gym
import pandas as pd

import sirl  # noqa: F401  (registers sirl/Town-v0)
from sirl import experiments as X
from sirl.cli import main as sirl_cli
from sirl.experts import DenseExpert, SparseExpert
from sirl.plots import save_figure, shown, town_map_figure
from sirl.runner import eval_episodes, run_grid, training_episodes

p, runs, data, figures = X.setup(profile, seeds, steps, runs_dir, data_dir, figures_dir)
gif_seconds = gif_seconds or (3 if p.name == "smoke" else 60)

# %% [markdown]
# ## The town and its routes

# %%
town = town_map_figure()
shown(save_figure(town, figures / "town_routes.png"))

# %% [markdown]
# ## The experts drive route00 in dense traffic
# `info["metrics"]` holds the running episode metrics. An expert's `act()` gives the env's action for its
# current state; `PriorInfoWrapper(env, SparseExpert(env))` would put the sparse expert's Gaussian prior
# into `info["prior"]` instead, which is what the learners read.

# %%
rows = []
for driver in ("dense-expert", "sparse-expert"):
    for seed in p.seeds:
        env = gym.make("sirl/Town-v0", config={"route": "route00", "traffic": "dense", **p.env_config})
        obs, info = env.reset(seed=seed)
        expert = DenseExpert(env) if driver == "dense-expert" else SparseExpert(env, interval_m=5.0, seed=seed)
        done = False
        while not done:
            obs, reward, term, trunc, info = env.step(expert.act())
            done = term or trunc
        rows.append({"driver": driver, "seed": seed, **info["metrics"]})
        env.close()
experts = pd.DataFrame(rows)
X.write_table(experts, data / "quickstart_experts.csv")
experts[["driver", "seed", "total_reward", "route_completion", "collisions", "red_lights", "steps"]]

# %% [markdown]
# ## A GIF of the dense expert

# %%
gif = figures / "quickstart_route00_dense_expert.gif"
sirl_cli(
    [
        "render",
        "--route",
        "route00",
        "--driver",
        "dense-expert",
        "--traffic",
        "dense",
        "--seed",
        "0",
        "--seconds",
        str(gif_seconds),
        "--every",
        "3",
        "--size",
        "360",
        "--out",
        str(gif),
    ]
)

# %% [markdown]
# ## A short SIRL run (the profile's budget; the same run as Table 1's route00, seed 0, so it is cached)

# %%
specs = [s for s in X.table1_specs(p) if s.method == "sirl" and s.route == "route00"][:1]
run_grid(specs, runs, backend=backend, workers=workers, address=ray_address, checkpoint_every=p.checkpoint_every)
train = training_episodes(specs, runs)
X.write_table(train, data / "quickstart_sirl_training.csv")
print(train[["episode", "timesteps", "total_reward", "route_completion", "collisions", "w", "sigma_pi"]])
print(eval_episodes(specs, runs)[["eval_route", "total_reward", "route_completion", "collisions"]])
