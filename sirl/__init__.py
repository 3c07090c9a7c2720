"""sirl: Sparse Imitation Reinforcement Learning on a highway-env town.

``import sirl`` registers the gymnasium env ``sirl/Town-v0``.
"""

from importlib.metadata import PackageNotFoundError, version

from gymnasium.envs.registration import register
from gymnasium.envs.registration import registry as _gym_registry

try:
    __version__ = version("sirl")
except PackageNotFoundError:  # a source tree that was not installed
    __version__ = "0.1.0"

if "sirl/Town-v0" not in _gym_registry:
    register(id="sirl/Town-v0", entry_point="sirl.envs.town_env:TownEnv")
