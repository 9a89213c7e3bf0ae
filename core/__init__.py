"""SigmaQ's engine: from transition logs to certain-optimal policies with their guarantee.

The numerics follow Schneegass, Hans & Udluft, "Uncertainty in Reinforcement Learning —
Awareness, Quantisation, and Control" (see ``shared/paper``). This package has no HTTP and no
database; :mod:`service` is a thin layer over it. Used as a library::

    from core import DirichletTransitions, NormalRewards, TransitionCounts, fit, solve

    counts = TransitionCounts.from_transitions(s, a, s_next, r, terminated,
                                               n_states=S, n_actions=A)
    estimate = fit(counts, DirichletTransitions(1.0), NormalRewards(1.0, 0.0, 1.0))
    result = solve(estimate, xi=1.0, gamma=0.975)   # result.policy, result.q_u, ...
"""

from core.counts import TransitionCounts
from core.errors import CoreError, EstimationError, LogReadError, SolverError, SpecError
from core.estimate import (
    DirichletTransitions,
    Estimate,
    FrequentistTransitions,
    MeanRewards,
    NormalGammaRewards,
    NormalRewards,
    SparseRankOne,
    fit,
    sample_mdps,
)
from core.solvers import Evaluation, SolveResult, evaluate, solve

__all__ = [
    "CoreError",
    "DirichletTransitions",
    "Estimate",
    "EstimationError",
    "Evaluation",
    "FrequentistTransitions",
    "LogReadError",
    "MeanRewards",
    "NormalGammaRewards",
    "NormalRewards",
    "SolveResult",
    "SolverError",
    "SparseRankOne",
    "SpecError",
    "TransitionCounts",
    "evaluate",
    "fit",
    "sample_mdps",
    "solve",
]
