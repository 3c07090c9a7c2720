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
profile = "quick"  # smoke | quick | paper (configs/profiles.yaml); seeds and budgets: configs/studies/*.yaml
runs_dir = "runs"  # runs are cached here, under the profile's name (relative: to the repository root)
data_dir = "data"  # tables (CSV) go here, under the profile's name
figures_dir = "figures"  # figures go here, under the profile's name
backend = "local"  # local (one process per core) | ray
workers = None  # processes or Ray CPUs; None: one per core
ray_address = None  # a Ray cluster's address; None: a local Ray instance
compute = True  # True: compute what is missing; False: tabulate what is cached; "archive": the archive alone

# %%
import gymnasium as gym
import pandas as pd

import sirl  # noqa: F401  (registers sirl/Town-v0)
from sirl import experiments as X
from sirl.cli import main as sirl_cli
from sirl.episode import ExpertDriver, run_episode
from sirl.plots import save_figure, shown, town_map_figure

study = X.study("quickstart", profile, runs_dir, data_dir, figures_dir)
p, figures = study.profile, study.figures
print(study)
gif_seconds = 3 if profile == "smoke" else 60  # length of the GIF [simulated s]

# %% [markdown]
# ## The town and its routes

# %%
town = town_map_figure()
shown(save_figure(town, figures / "town_routes.png"))

# %% [markdown]
# ## The experts drive route00 in dense traffic
# `info["metrics"]` holds the running episode metrics. An expert's `act()` gives the env's action for its
# current state; `sirl.wrappers.PriorInfoWrapper(env, SparseExpert(env))` would put the sparse expert's
# Gaussian prior into `info["prior"]` instead, which is what the learners read. `sirl.episode.run_episode`
# drives one episode with any driver (an expert, a trained model, random actions).

# %%
rows = []
for driver in ("dense-expert", "sparse-expert"):
    for seed in p.seeds:
        env = gym.make("sirl/Town-v0", config={"route": "route00", "traffic": "dense", **p.env_config})
        info = run_episode(env, ExpertDriver(driver), seed).info
        rows.append({"driver": driver, "seed": seed, **info["metrics"]})
        env.close()
experts = study.save(pd.DataFrame(rows), "quickstart_experts")
experts[["driver", "seed", "total_reward", "route_completion", "collisions", "red_lights", "steps"]]

# %% [markdown]
# ## A GIF of the dense expert

# %%
gif = figures / "quickstart_route00_dense_expert.gif"
args = ["render", "--route", "route00", "--driver", "dense-expert", "--traffic", "dense", "--seed", "0"]
assert sirl_cli([*args, "--seconds", str(gif_seconds), "--every", "3", "--size", "360", "--out", str(gif)]) == 0
shown(gif)

# %% [markdown]
# ## A short SIRL run (the profile's budget; the same run as Table 1's route00, seed 0, so it is cached)

# %%
study.compute(compute, backend, workers, ray_address)
train = study.save(study.training(), "quickstart_sirl_training")
print(train[["episode", "timesteps", "total_reward", "route_completion", "collisions", "w", "sigma_pi"]])
print(study.evals()[["eval_route", "total_reward", "route_completion", "collisions"]])

# %% [markdown]
# ## Trained agents without training: the shipped models
# `models/` holds the actor weights alone (about 1 MB each) of Table 1's route00 runs of SIRL and SAC with seed 0
# at the quick budget (`make models` remakes them). `sirl evaluate DIR` and `sirl render --run DIR` drive them
# as any run directory; they cannot train on (no critics, no optimiser state, no replay buffer).

# %%
from sirl.evaluation import evaluation_rows

models = X.repo_root() / "models"
shipped = pd.DataFrame(
    [
        {"model": name, **row}
        for name in ("route00_sirl_s0", "route00_sac_s0")
        for row in evaluation_rows(models / name, episodes=1, seed=1000, env_config=p.env_config or None)
    ]
)
shipped[["model", "route", "seed", "total_reward", "route_completion", "collisions", "red_lights", "steps"]]

# %%
gif = figures / "quickstart_route00_sirl_shipped.gif"
args = ["render", "--run", str(models / "route00_sirl_s0"), "--seed", "1000", "--every", "3", "--size", "360"]
assert sirl_cli([*args, "--seconds", str(gif_seconds), "--out", str(gif)]) == 0
shown(gif)
