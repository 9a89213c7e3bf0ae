"""The estimate stage: from transition counts to the model with its uncertainty.

* :mod:`core.estimate.operators`: :class:`Estimate`, the means and second moments the solvers
  consume, and :class:`SparseRankOne`, the operator shape they are stored in.
* :mod:`core.estimate.fit`: the estimator models (transition and reward) and :func:`fit`.
* :mod:`core.estimate.sampling`: dense posterior samples of whole MDPs, for small MDPs only.
"""

from core.estimate.fit import (
    DirichletTransitions,
    FrequentistTransitions,
    MeanRewards,
    NormalGammaRewards,
    NormalRewards,
    RewardModel,
    RewardPosterior,
    TransitionModel,
    fit,
    reward_posterior,
    successor_support,
)
from core.estimate.operators import Estimate, SparseRankOne
from core.estimate.sampling import sample_mdps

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
