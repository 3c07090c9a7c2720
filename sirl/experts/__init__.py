"""The experts: a dense autopilot and the sparse expert, the paper's Monte Carlo Gaussian control prior.

- :mod:`sirl.experts.perception`: what an expert perceives (:class:`ExpertParams`, :class:`Perception`).
- :mod:`sirl.experts.dense`: :class:`DenseExpert`, the privileged route follower.
- :mod:`sirl.experts.sparse`: :class:`SparseExpert`, the dense expert queried every ``interval_m`` metres,
  and :class:`ControlPrior`, what any prior offers.

:class:`sirl.wrappers.PriorInfoWrapper` puts any prior's output in ``info["prior"]``.
"""

from sirl.experts.dense import DenseExpert
from sirl.experts.perception import ExpertParams, Perception
from sirl.experts.sparse import ControlPrior, SparseExpert

__all__ = ["ControlPrior", "DenseExpert", "ExpertParams", "Perception", "SparseExpert"]
