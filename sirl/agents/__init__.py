"""Agents with stable-baselines3's interface: SIRL (ours) and the baselines.

``SAC`` is stable-baselines3's own, re-exported so that every method is importable from here.
"""

from stable_baselines3 import SAC

from sirl.agents.kl import KLSAC
from sirl.agents.residual import ResidualSAC
from sirl.agents.sirl import SIRL, SIRLPolicy

__all__ = ["KLSAC", "SAC", "SIRL", "ResidualSAC", "SIRLPolicy"]
