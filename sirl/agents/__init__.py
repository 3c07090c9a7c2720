"""Agents with stable-baselines3's interface: SIRL (ours) and the baselines.

``SAC`` is stable-baselines3's own, re-exported so that every method is importable from here.
"""

from stable_baselines3 import SAC

from sirl.agents.kl import KLSAC
from sirl.agents.residual import ResidualSAC
from sirl.agents.sirl import SIRL
from sirl.agents.sirl_policy import SIRLPolicy

__all__ = ["KLSAC", "SAC", "SIRL", "ResidualSAC", "SIRLPolicy"]
