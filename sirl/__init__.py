"""sirl: Sparse Imitation Reinforcement Learning on a highway-env town.

``import sirl`` registers the gymnasium env ``sirl/Town-v0``.
"""

from gymnasium.envs.registration import register, registry

__version__ = "0.1.0"

if "sirl/Town-v0" not in registry:
    register(id="sirl/Town-v0", entry_point="sirl.envs.town_env:TownEnv")
