"""Environments of sirl: the town (``sirl/Town-v0``) and its parts."""

from sirl.envs.town import NAMED_ROUTES, TownLayout, TownMap, default_town
from sirl.envs.town_env import METRIC_KEYS, TownEnv

__all__ = ["METRIC_KEYS", "NAMED_ROUTES", "TownEnv", "TownLayout", "TownMap", "default_town"]
