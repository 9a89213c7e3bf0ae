"""The estimate stage: from transition counts to the model with its uncertainty.

* :mod:`core.estimate.operators`: :class:`Estimate`, the means and second moments the solvers
  consume, and :class:`SparseRankOne`, the operator shape they are stored in.
* :mod:`core.estimate.transitions` and :mod:`core.estimate.rewards`: the estimator models,
  one class each; a new estimator is one class deriving from :class:`TransitionModel` or
  :class:`RewardModel`.
* :mod:`core.estimate.fit`: :func:`fit`, which combines them into operators.
* :mod:`core.estimate.sampling`: dense posterior samples of whole MDPs, for small MDPs only.
"""

from core.estimate.fit import fit, reward_posterior, successor_support
from core.estimate.operators import Estimate, SparseRankOne
from core.estimate.rewards import (
    MeanRewards,
    NormalGammaRewards,
    NormalRewards,
    RewardModel,
    RewardPosterior,
)
from core.estimate.sampling import sample_mdps
from core.estimate.transitions import DirichletTransitions, FrequentistTransitions, TransitionModel

__all__ = [
    "DirichletTransitions",
    "Estimate",
    "FrequentistTransitions",
    "MeanRewards",
    "NormalGammaRewards",
    "NormalRewards",
    "RewardModel",
    "RewardPosterior",
    "SparseRankOne",
    "TransitionModel",
    "fit",
    "reward_posterior",
    "sample_mdps",
    "successor_support",
]
