"""SigmaQ's engine: from transition logs to certain-optimal policies with their guarantee.

The numerics follow Schneegass, Hans & Udluft, "Uncertainty in Reinforcement Learning —
Awareness, Quantisation, and Control" (see ``shared/paper``). This package has no HTTP and no
database; :mod:`service` is a thin layer over it.
"""

from core.counts import TransitionCounts
from core.errors import CoreError, EstimationError, LogReadError, SolverError, SpecError
from core.estimate import Estimate, SparseRankOne

__all__ = [
    "CoreError",
    "Estimate",
    "EstimationError",
    "LogReadError",
    "SolverError",
    "SparseRankOne",
    "SpecError",
    "TransitionCounts",
]
