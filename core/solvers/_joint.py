"""The joint iteration of Q, σQ and π (eqs. 16–18) on top of an exact policy evaluation.

Every outer iteration evaluates the current policy *exactly* (its Q^π and σQ^π, the fixed point
of ``C = D C Dᵀ`` for that π) instead of taking one Bellman sweep as Algorithm 1 does: the fixed
point of (Q, C, π) does not depend on where the Jacobian is taken (docs/decisions.md#d3).

Three schedules (:mod:`core.solvers._schedules`):

- ``deterministic``: uncertainty-aware policy iteration, eq. 16. Stops when the greedy policy
  on ``Q_u = Q − ξσQ`` is the evaluated one; a return to an earlier policy is the oscillation
  of section 4 and ends the run with the best policy seen.
- ``harmonic``: Λ of eq. 18 with step 1/t, as Algorithm 1, renormalised with the probability
  *before* the increment (docs/decisions.md#d1). Converges like 1/t (docs/decisions.md#d5).
- ``fast`` (default for stochastic policies): policy iteration first; a deterministic fixed
  point is also the fixed point of eqs. 17–18. If it oscillates, the policies of the cycle
  name the candidate support of π, and the indifference equations ``Q_u(s, a) = Q_u(s, b)``
  are solved for the mixing probabilities by Newton's method on the evaluation's exact
  derivatives (:mod:`core.solvers._indifference`). The result is verified against the limit
  condition of the harmonic schedule; a failed verification adjusts the support and
  otherwise falls back to blocks of harmonic steps on a linear model of Q_u, each followed
  by a new root-finding attempt. The steps only choose the next support guess and start;
  the verification is always on an exact evaluation (docs/decisions.md#d11).

Several fixed points (docs/decisions.md#d4): policy iteration starts twice, from the tie start
(every state on its lowest allowed action) and from the greedy policy of Algorithm 1's first
backup, and keeps the fixed point with the larger start value ``d0ᵀ Σ_a π Q_u``: a stated rule
that reproduces Table 1. At ξ = 0 one start suffices; the fast schedule runs the second start
only if the tie start converged (an oscillating tie start seeds the mixing instead).

Warm start: a caller that re-solves a slightly changed model can pass its last policy instead.
Policy iteration then runs once, from that policy, under the same stopping, oscillation and
mixing rules; which of several fixed points it reaches then depends on the caller's start.

Residual of an iteration (reported, compared with ``tol``): the fixed-point violation
``max_s (max_a Q_u(s,a) − min_{a: π(s,a)>0} Q_u(s,a))`` over allowed actions, plus the linear
solve's residual ``‖V − Π(r + γPV)‖∞``.

Ties (docs/decisions.md#d4): an action ties the maximum when its Q_u is within ``TIE_RTOL``
(relative) of it; among tied actions the lowest index wins, explicitly.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from core.solvers._joint_driver import (
    TIE_RTOL,
    BudgetExhausted,
    Driver,
    Evaluator,
    JointOutcome,
    Sensitivity,
    greedy,
)
from core.solvers._schedules import Run, harmonic, mix, policy_iteration
from core.solvers._status import Status

__all__ = ["TIE_RTOL", "JointOutcome", "greedy", "run_joint"]


def run_joint(
    evaluator: Evaluator,
    allowed: NDArray[np.bool_],
    *,
    xi: float,
    schedule: str,
    tol: float,
    max_iter: int,
    start: NDArray[np.float64],
    first_qu: Callable[[], NDArray[np.float64]],
    callback: Callable[[int, float], None] | None,
    sensitivity: Sensitivity,
    initial: NDArray[np.int64] | None = None,
) -> JointOutcome:
    """Run the joint iteration with one of the schedules described in the module docstring.

    Args:
        evaluator: ``(pi_flat, need_sigma) -> Values``, an exact policy evaluation.
        sensitivity: Derivatives of the evaluation along moves of probability mass (see
            :data:`Sensitivity`), for Newton's method on the indifference equations.
        allowed: Shape ``(S, A)``; allowed actions (≥ 1 per row).
        xi: ξ.
        schedule: ``"deterministic"``, ``"harmonic"`` or ``"fast"``.
        tol: Residual below which the iteration has converged.
        max_iter: Maximum number of policy evaluations.
        start: Shape ``(S,)``; start distribution, ranks candidate policies.
        first_qu: Returns ``Q_u`` after Algorithm 1's (or 2's) first backup, shape
            ``(S, A)``, which decides its second step; its greedy policy is the second
            policy-iteration start. Called only where that start is needed.
        callback: Called as ``callback(iteration, residual)`` after every evaluation.
        initial: Shape ``(S,)``; a caller's start action per state (a warm start, not for
            the harmonic schedule): policy iteration runs once, from there, instead of from
            the two default starts.

    Returns:
        The outcome.
    """
    driver = Driver(evaluator, allowed, xi, max_iter, start, callback, sensitivity)
    if schedule == "harmonic":
        return harmonic(driver, tol, first_qu())
    runs: list[Run] = []
    try:
        if initial is not None:
            runs.append(policy_iteration(driver, tol, initial))
        else:
            runs.extend(_default_starts(driver, tol, schedule, first_qu))
    except BudgetExhausted:
        return driver.best_outcome(Status.MAX_ITERATIONS)
    fixed = [run for run in runs if run.status == Status.CONVERGED]
    if fixed:
        # Several self-consistent policies (ξ < 0, docs/decisions.md#d4): keep the best start value
        # d0ᵀ Σ_a π Q_u; on equal values the earlier start (the tie start) wins.
        best = fixed[0]
        for run in fixed[1:]:
            if run.performance > best.performance + TIE_RTOL * max(1.0, abs(best.performance)):
                best = run
        return driver.outcome(best.pi, best.values, Status.CONVERGED)
    if schedule == "deterministic":
        return driver.best_outcome(Status.OSCILLATING)
    return mix(driver, tol, runs[0].cycle)


def _default_starts(
    driver: Driver, tol: float, schedule: str, first_qu: Callable[[], NDArray[np.float64]]
) -> list[Run]:
    """The two starts of the module docstring, run by policy iteration.

    The tie start of Algorithm 1 (every state on its lowest allowed action), then the greedy
    policy on Algorithm 1's first backup. At ξ = 0 the fixed point is the optimal policy of
    the mean model, unique under the tie rule, so a second start could only find it again. A
    stochastic solve whose tie start oscillates mixes from that start's cycle, which is where
    Algorithm 1's own path goes from the same start.
    """
    allowed, xi = driver.allowed, driver.xi
    runs = [policy_iteration(driver, tol, greedy(np.zeros(allowed.shape), allowed))]
    mixing = schedule == "fast" and runs[0].status != Status.CONVERGED
    if xi != 0.0 and not mixing:
        runs.append(policy_iteration(driver, tol, greedy(first_qu(), allowed), runs[0]))
    return runs
