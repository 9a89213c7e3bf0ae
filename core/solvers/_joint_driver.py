"""The joint iteration's shared parts: the tie rule, Λ of eq. 18, the residual, the driver.

:class:`Driver` is the bookkeeping every schedule of :mod:`core.solvers._joint` shares: the
evaluation budget, the residual of every outer iteration, the callback and the best policy.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from core.solvers._evaluation import Values
from core.solvers._status import Status

__all__ = [
    "TIE_RTOL",
    "BudgetExhausted",
    "Driver",
    "Evaluator",
    "JointOutcome",
    "Sensitivity",
    "fixed_point_residual",
    "greedy",
    "harmonic_step",
    "one_hot",
]

# Relative width of a tie: floating-point noise in Q_u must not decide between two actions
# that are equal in exact arithmetic (ξ = 0 with duplicated actions, symmetric MDPs).
TIE_RTOL = 1e-11

Evaluator = Callable[[NDArray[np.float64], bool], Values]
# (pi_flat, its values, plus rows, minus rows, rows) -> (dQ, dσQ²) at rows, each (k, m),
# along the moves of mass minus -> plus (core.solvers._sensitivity).
Sensitivity = Callable[
    [NDArray[np.float64], Values, NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]],
    tuple[NDArray[np.float64], NDArray[np.float64]],
]


@dataclass(frozen=True, eq=False)
class JointOutcome:
    """Result of the joint iteration (internal).

    Attributes:
        pi: Shape ``(S, A)``; the returned policy.
        values: Its exact evaluation (with σ).
        status: Outcome code.
        residuals: Residual of every outer iteration.
    """

    pi: NDArray[np.float64]
    values: Values
    status: Status
    residuals: list[float]


class BudgetExhausted(Exception):
    """Raised inside root() callbacks when ``max_iter`` evaluations are used up."""


def greedy(qu: NDArray[np.float64], allowed: NDArray[np.bool_]) -> NDArray[np.int64]:
    """Per state, the lowest-index allowed action whose Q_u ties the maximum.

    Args:
        qu: Shape ``(S, A)``; ``Q − ξσQ``.
        allowed: Shape ``(S, A)``; at least one True per row.

    Returns:
        Shape ``(S,)``; the chosen action per state.
    """
    masked = np.where(allowed, qu, -np.inf)
    best = masked.max(axis=1, keepdims=True)
    tied = masked >= best - TIE_RTOL * np.maximum(1.0, np.abs(best))
    return np.asarray(np.argmax(tied, axis=1), dtype=np.int64)


def fixed_point_residual(
    qu: NDArray[np.float64], pi: NDArray[np.float64], allowed: NDArray[np.bool_]
) -> float:
    """``max_s (max_a Q_u(s,a) − min_{a: π(s,a)>0} Q_u(s,a))`` over allowed actions."""
    best = np.where(allowed, qu, -np.inf).max(axis=1)
    worst_used = np.where(pi > 0.0, qu, np.inf).min(axis=1)
    return max(float((best - worst_used).max()), 0.0)


def one_hot(idx: NDArray[np.int64], n_actions: int) -> NDArray[np.float64]:
    pi = np.zeros((idx.size, n_actions))
    pi[np.arange(idx.size), idx] = 1.0
    return pi


def harmonic_step(pi: NDArray[np.float64], a_max: NDArray[np.int64], t: int) -> NDArray[np.float64]:
    """Λ(π, Q, t) of eq. 18 for every state at once (returns a new array).

    Args:
        pi: Shape ``(S, A)``; the current policy.
        a_max: Shape ``(S,)``; the greedy action on Q_u per state.
        t: The iteration counter (step 1/t).
    """
    rows = np.arange(pi.shape[0])
    old = pi[rows, a_max]
    new = old + np.minimum(1.0 / t, 1.0 - old)
    # Eq. 18 scales the other actions by (1 − π_new(a_max)) / (1 − π_old(a_max)); where
    # π_old(a_max) = 1 they are already 0 and stay 0 (the 0/0 guard, docs/decisions.md#d1).
    denom = 1.0 - old
    scale = np.divide(1.0 - new, denom, out=np.zeros_like(denom), where=denom > 0.0)
    out = pi * scale[:, None]
    out[rows, a_max] = new
    return out


class Driver:
    """Bookkeeping shared by the schedules: evaluation budget, residuals, callback, best π."""

    def __init__(
        self,
        evaluator: Evaluator,
        allowed: NDArray[np.bool_],
        xi: float,
        max_iter: int,
        start: NDArray[np.float64],
        callback: Callable[[int, float], None] | None,
        sensitivity: Sensitivity,
    ) -> None:
        self.evaluator = evaluator
        self.sensitivity = sensitivity
        self.allowed = allowed
        self.xi = xi
        self.max_iter = max_iter
        self.start = start
        self.callback = callback
        self.shape = allowed.shape
        # At ξ = 0 the policy does not depend on σ: iterate on Q alone, add σ at the end.
        self.need_sigma = xi != 0.0
        self.residuals: list[float] = []
        self.best: tuple[float, NDArray[np.float64], Values] | None = None
        self.last: tuple[NDArray[np.float64], tuple[Values, NDArray[np.float64], float]] | None
        self.last = None

    def evaluate(self, pi: NDArray[np.float64]) -> tuple[Values, NDArray[np.float64], float]:
        """Evaluate ``pi`` (one outer iteration); returns values, Q_u ``(S, A)``, residual.

        The policy evaluated last is answered from memory, without an iteration: root
        finding restarts from the point where its previous attempt ended.
        """
        if self.last is not None and np.array_equal(self.last[0], pi):
            return self.last[1]
        if len(self.residuals) >= self.max_iter:
            raise BudgetExhausted
        values = self.evaluator(pi.ravel(), self.need_sigma)
        qu = (values.q - self.xi * np.sqrt(values.var_q)).reshape(self.shape)
        residual = fixed_point_residual(qu, pi, self.allowed) + values.residual
        self.last = (pi.copy(), (values, qu, residual))
        self.residuals.append(residual)
        performance = self.performance(pi, qu)
        if self.best is None or performance > self.best[0]:
            self.best = (performance, pi, values)
        if self.callback is not None:
            self.callback(len(self.residuals), residual)
        return values, qu, residual

    def qu_derivative(
        self,
        pi: NDArray[np.float64],
        values: Values,
        plus: NDArray[np.int64],
        minus: NDArray[np.int64],
        rows: NDArray[np.int64],
    ) -> NDArray[np.float64]:
        """``∂Q_u`` at ``rows`` along the moves of mass ``minus → plus``, shape ``(k, m)``.

        From the evaluation's derivatives of Q and σQ²: ``δσ = δσ² / (2σ)``, taken as 0 where
        σ = 0 (there σ is not differentiable).
        """
        dq, dvar_q = self.sensitivity(pi.ravel(), values, plus, minus, rows)
        sigma = np.sqrt(values.var_q[rows])[:, None]
        dsigma = np.divide(dvar_q, 2.0 * sigma, out=np.zeros_like(dvar_q), where=sigma > 0.0)
        return np.asarray(dq - self.xi * dsigma)

    def performance(self, pi: NDArray[np.float64], qu: NDArray[np.float64]) -> float:
        """The start value ``d0ᵀ Σ_a π Q_u`` that ranks candidate policies."""
        return float(self.start @ (pi * qu).sum(axis=1))

    def outcome(self, pi: NDArray[np.float64], values: Values, status: Status) -> JointOutcome:
        """Package ``pi`` with an evaluation that includes σ."""
        if not self.need_sigma:
            values = self.evaluator(pi.ravel(), True)
        return JointOutcome(pi, values, status, self.residuals)

    def best_outcome(self, status: Status) -> JointOutcome:
        """The best policy evaluated so far (by ``d0ᵀ Σ_a π Q_u``)."""
        if self.best is None:
            msg = "no policy was evaluated (max_iter must be at least 1)"
            raise RuntimeError(msg)
        _, pi, values = self.best
        return self.outcome(pi, values, status)
