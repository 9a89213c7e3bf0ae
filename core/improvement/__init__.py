"""Safe policy improvement over today's operation (the behaviour policy of the log).

The contract shared by every improvement method — SigmaQ's own and the reference methods of
the safe-policy-improvement literature — and by the benchmarks that compare them:

* :class:`Batch`: the logged transitions on the grid (cell and action indices), with their
  episodes, so that a method can count, estimate the behaviour policy or hold episodes out.
* :class:`Improvement`: what a method returns — the policy and, where the method has one, its
  claim about the improvement ``ΔV = V^π − V^πb`` from the start distribution.
"""

from core.improvement._batch import Batch, Improvement, empirical_behaviour
from core.improvement._guaranteed import (
    GuaranteedImprovement,
    guaranteed_improvement,
    guaranteed_improvements,
)

__all__ = [
    "Batch",
    "GuaranteedImprovement",
    "Improvement",
    "empirical_behaviour",
    "guaranteed_improvement",
    "guaranteed_improvements",
]
