"""Frozen result objects of :func:`~core.solvers.evaluate` and :func:`~core.solvers.solve`.

Their arrays are made read-only on construction, so that a result handed to the report layer
or cached by the service cannot be changed under its readers.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

__all__ = ["Evaluation", "SolveResult"]


def _freeze(obj: object) -> None:
    for value in vars(obj).values():
        if isinstance(value, np.ndarray):
            value.setflags(write=False)


@dataclass(frozen=True, eq=False)
class Evaluation:
    """Q, V and their uncertainties of one fixed (stochastic) policy.

    Attributes:
        method: ``"full"`` (covariance across all state-action pairs, appendix eqs. 41–42) or
            ``"diagonal"`` (DUIPI, eqs. 27–30: correlations between pairs are dropped, so its σ
            is too small to promise anything where pairs share successors).
        q: Shape ``(S, A)``; ``Q^π``.
        sigma_q: Shape ``(S, A)``; ``σQ^π``.
        v: Shape ``(S,)``; ``V^π(s) = Σ_a π(a|s) Q^π(s, a)``.
        sigma_v: Shape ``(S,)``; ``σV^π``: full, ``sqrt(diag Cov(V))``; diagonal, eq. 30.
        start_expected: ``d0ᵀ V`` for the start distribution ``d0``.
        start_sigma: The standard deviation of ``d0ᵀ V``. Full: ``sqrt(d0ᵀ Cov(V) d0)`` with
            the covariance across states. Diagonal: ``sqrt(Σ_s d0(s)² σV(s)²)``, which ignores
            the correlations between states and is therefore no guarantee.
        residual: Max-norm residual of the linear solve, ``‖V − Π(r + γ P V)‖∞``.
    """

    method: Literal["full", "diagonal"]
    q: NDArray[np.float64]
    sigma_q: NDArray[np.float64]
    v: NDArray[np.float64]
    sigma_v: NDArray[np.float64]
    start_expected: float
    start_sigma: float
    residual: float

    def __post_init__(self) -> None:
        _freeze(self)

    def start_guaranteed(self, xi: float) -> float:
        """``start_expected − xi · start_sigma``: the start value guaranteed at level ``Φ(xi)``."""
        return self.start_expected - xi * self.start_sigma


@dataclass(frozen=True, eq=False)
class SolveResult:
    """A certain-optimal (or ξ-optimistic) policy with its Q-function and guarantee.

    Attributes:
        q: Shape ``(S, A)``; the method's Q at its fixed point (for DUIPI-QM the modified Q,
            which is no value function of ``policy``; see ``evaluation``).
        sigma_q: Shape ``(S, A)``; the method's σQ.
        q_u: Shape ``(S, A)``; ``q − xi · sigma_q``.
        policy: Shape ``(S, A)``; ``π(a|s)``, rows sum to 1, 0 on disallowed actions.
        v: Shape ``(S,)``; ``Σ_a π Q`` (DUIPI-QM: ``Q_u`` at the chosen action).
        sigma_v: Shape ``(S,)``; the method's σV.
        xi: The ξ solved for.
        gamma: The discount γ.
        method: ``"full"``, ``"diagonal"`` or ``"diagonal-qm"``.
        policy_kind: ``"stochastic"`` or ``"deterministic"``.
        converged: Whether ``status`` is converged.
        status: Code from :class:`~core.solvers.Status`.
        message: The status table's text for ``status``.
        nit: Number of outer iterations (policy evaluations, or sweeps for DUIPI-QM).
        residuals: Shape ``(nit,)``; the residual of every iteration (see :func:`solve`).
        allowed: Shape ``(S, A)``; the actions the policy could use.
        confidence: ``Φ(xi)``, the nominal probability of ``Q ≥ q_u`` under a normal reading.
        evaluation: The evaluation of ``policy`` held fixed, which carries the guarantee
            (full-matrix up to the size limit, see :func:`solve`).
    """

    q: NDArray[np.float64]
    sigma_q: NDArray[np.float64]
    q_u: NDArray[np.float64]
    policy: NDArray[np.float64]
    v: NDArray[np.float64]
    sigma_v: NDArray[np.float64]
    xi: float
    gamma: float
    method: Literal["full", "diagonal", "diagonal-qm"]
    policy_kind: Literal["stochastic", "deterministic"]
    converged: bool
    status: int
    message: str
    nit: int
    residuals: NDArray[np.float64]
    allowed: NDArray[np.bool_]
    confidence: float
    evaluation: Evaluation

    def __post_init__(self) -> None:
        _freeze(self)
