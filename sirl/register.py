"""Registers the gymnasium env ``sirl/Town-v0`` (once per process): ``import sirl`` does it, and so does every module
that makes the env by its id (``import sirl.register``, which leaves the package's own ``sirl.load`` out of its
imports)."""

from gymnasium.envs.registration import register
from gymnasium.envs.registration import registry as _gym_registry

if "sirl/Town-v0" not in _gym_registry:
    register(id="sirl/Town-v0", entry_point="sirl.envs.town_env:TownEnv")
