"""The one status table of the solvers (scipy style) and the solver warnings.

Every :class:`~core.solvers.SolveResult` carries ``status`` (an int from this table) and the
matching ``message``; nothing else invents status texts.
"""

from __future__ import annotations

from enum import IntEnum

__all__ = ["STATUS_MESSAGES", "QModificationWarning", "Status"]


class Status(IntEnum):
    """Outcome of a solve."""

    CONVERGED = 0
    MAX_ITERATIONS = 1
    DIVERGED = 2
    OSCILLATING = 3


STATUS_MESSAGES: dict[Status, str] = {
    Status.CONVERGED: "Converged: the fixed-point residual fell below tol.",
    Status.MAX_ITERATIONS: "Maximum number of iterations has been exceeded.",
    Status.DIVERGED: "Diverged: Q and σQ grew without bound (DUIPI-QM needs |ξ| + γ < 1).",
    Status.OSCILLATING: (
        "Oscillating: the policy kept returning to earlier ones (policy iteration or a "
        "DUIPI-QM limit cycle) or stopped improving; the best policy found is returned."
    ),
}


class QModificationWarning(RuntimeWarning):
    """DUIPI-QM was asked for |ξ| + γ ≥ 1, where Q and σQ may diverge (paper section 7.2)."""
