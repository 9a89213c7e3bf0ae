"""Safe policy improvement over today's operation (the behaviour policy of the log).

The contract shared by every improvement method — SigmaQ's own and the reference methods of
the safe-policy-improvement literature — and by the benchmarks that compare them:

* :class:`Batch`: the logged transitions on the grid (cell and action indices), with their
  episodes, so that a method can count, estimate the behaviour policy or hold episodes out.
* :class:`Improvement`: what a method returns — the policy and, where the method has one, its
  claim about the improvement ``ΔV = V^π − V^πb`` from the start distribution.
* :data:`REFERENCE_METHODS`: the literature's methods (basic RL, RaMDP, Π_b-SPIBB,
  Π≤b-SPIBB alias Lower-SPIBB, Approx-Soft-SPIBB) on the maximum-likelihood model.
"""

from core.improvement._batch import Batch, Improvement, empirical_behaviour
from core.improvement._guaranteed import (
    GuaranteedImprovement,
    guaranteed_improvement,
    guaranteed_improvements,
)
from core.improvement._ml import MLModel
from core.improvement._registry import SIGMAQ_METHODS
from core.improvement.reference import REFERENCE_METHODS, ImprovementMethod
from core.improvement.soft_spibb import approx_soft_spibb
from core.improvement.spibb import basic_rl, pi_b_spibb, pi_leq_b_spibb, ramdp

__all__ = [
    "REFERENCE_METHODS",
    "SIGMAQ_METHODS",
    "Batch",
    "GuaranteedImprovement",
    "Improvement",
    "ImprovementMethod",
    "MLModel",
    "approx_soft_spibb",
    "basic_rl",
    "empirical_behaviour",
    "guaranteed_improvement",
    "guaranteed_improvements",
    "pi_b_spibb",
    "pi_leq_b_spibb",
    "ramdp",
]
