"""Uncertainty-propagating solvers: full-matrix UP, DUIPI and DUIPI-QM (paper sections 2–7).

:func:`solve` returns certain-optimal (ξ > 0), expectation-optimal (ξ = 0) or optimistic
(ξ < 0) policies with ``Q``, ``σQ`` and ``Q_u = Q − ξσQ``; :func:`evaluate` evaluates a fixed
policy. Both consume only the :class:`~core.estimate.Estimate` contract.
"""

from core.solvers._evaluation import FULL_EVALUATION_MAX_STATES
from core.solvers._results import Evaluation, SolveResult
from core.solvers._solve import evaluate, solve
from core.solvers._status import STATUS_MESSAGES, QModificationWarning, Status

__all__ = [
    "FULL_EVALUATION_MAX_STATES",
    "STATUS_MESSAGES",
    "Evaluation",
    "QModificationWarning",
    "SolveResult",
    "Status",
    "evaluate",
    "solve",
]
