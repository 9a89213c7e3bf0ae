"""Newton's method on the indifference equations of a stochastic fixed point.

At the limit of eq. 18 the actions a policy mixes have equal ``Q_u = Q − ξσQ``. Given a
candidate support, :func:`newton` solves ``Q_u(s, a) = Q_u(s, b)`` for the mixing
probabilities with the evaluation's exact derivatives (:mod:`core.solvers._sensitivity`),
verifies the result against the fixed-point condition and adjusts the support.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from core.solvers._evaluation import Values
from core.solvers._joint_driver import TIE_RTOL, Driver, fixed_point_residual, greedy

__all__ = ["newton"]

# Support corrections tried per root-finding attempt before harmonic steps take over.
_SUPPORT_ATTEMPTS = 6
# Root finding: Newton's method with the exact Jacobian (one Jacobian costs one to two
# evaluations, so full steps update it by Broyden's formula, see _newton_steps). Not scipy's
# df-sane: it assumes a Jacobian near a positive multiple of I, which the plant grid's is not
# (docs/decisions.md#d12; figures in bench/README.md, "Solver tuning").

# Newton steps per support (each one evaluation plus backtracking) and halvings of a step.
_NEWTON_STEPS = 30
_LINE_SEARCH_HALVINGS = 6

# Root finding on one support ends early when its last ``_STALL_EVALUATIONS`` fixed-point
# residuals agree to ``_STALL_RTOL`` (relative) and its supported equations are below
# ``_STALL_SOLVED`` times the residual: the violation left is outside the support (see
# ``_solve_indifference``); measured on the plant grid (bench/README.md, "Solver tuning").
_STALL_EVALUATIONS = 3
_STALL_RTOL = 0.01
_STALL_SOLVED = 0.1


def newton(
    driver: Driver, tol: float, pi0: NDArray[np.float64], support: NDArray[np.bool_]
) -> tuple[NDArray[np.float64], Values] | None:
    """Solve the indifference equations on ``support``; verify; adjust the support."""
    for _ in range(_SUPPORT_ATTEMPTS):
        pi, values, qu = _solve_indifference(driver, tol, pi0, support)
        residual = fixed_point_residual(qu, pi, driver.allowed) + values.residual
        if residual <= tol and np.all(pi >= 0.0):
            return pi, values
        new_support = support & (pi > 0.0)
        best = np.where(driver.allowed, qu, -np.inf).max(axis=1, keepdims=True)
        slack = tol + TIE_RTOL * np.maximum(1.0, np.abs(best))
        # Actions outside the support that beat the best supported one join it; beating the
        # worst one would re-admit actions the Newton step had just driven to 0.
        used_best = np.where(new_support, qu, -np.inf).max(axis=1, keepdims=True)
        new_support |= driver.allowed & (qu > used_best + slack)
        empty = ~new_support.any(axis=1)
        if np.any(empty):
            idx = greedy(qu, driver.allowed)
            new_support[empty, idx[empty]] = True
        if np.array_equal(new_support, support):
            return None
        support = new_support
        pi0 = np.where(support, np.maximum(pi, 0.0), 0.0)
        sums = pi0.sum(axis=1, keepdims=True)
        pi0 = np.where(
            sums > 0.0,
            pi0 / np.where(sums > 0.0, sums, 1.0),
            support / support.sum(1, keepdims=True),
        )
    return None


class _Stop(Exception):
    """Raised by the indifference residual to end root finding at the current iterate."""

    def __init__(self, pi: NDArray[np.float64], values: Values, qu: NDArray[np.float64]) -> None:
        super().__init__("root finding stopped early")
        self.pi = pi
        self.values = values
        self.qu = qu


def _solve_indifference(
    driver: Driver, tol: float, pi0: NDArray[np.float64], support: NDArray[np.bool_]
) -> tuple[NDArray[np.float64], Values, NDArray[np.float64]]:
    """Root of ``Q_u(s, a) − Q_u(s, a_last) = 0`` over supported a of the mixed states.

    Unknowns are π(s, a) of every supported action except the last one of its state, whose
    probability is 1 minus the others; states with one supported action play it for sure.
    """
    n_states, n_actions = driver.shape
    counts = support.sum(axis=1)
    last = n_actions - 1 - np.argmax(support[:, ::-1], axis=1)
    free = support.copy()
    free[np.arange(n_states), last] = False
    free_s, free_a = np.nonzero(free)
    base = np.zeros(driver.shape)
    single = counts == 1
    base[np.nonzero(single)[0], last[single]] = 1.0
    weights = np.where(support, pi0, 0.0)
    weights = weights / np.maximum(weights.sum(axis=1, keepdims=True), 1e-300)
    x0 = weights[free_s, free_a]

    def build(x: NDArray[np.float64]) -> NDArray[np.float64]:
        pi = base.copy()
        pi[free_s, free_a] = x
        mixed = counts > 1
        rest = 1.0 - np.bincount(free_s, weights=x, minlength=n_states)
        pi[np.nonzero(mixed)[0], last[mixed]] = rest[mixed]
        return pi

    history: list[float] = []
    latest: list[tuple[NDArray[np.float64], Values]] = []

    def fun(x: NDArray[np.float64]) -> NDArray[np.float64]:
        pi = build(x)
        values, qu, residual = driver.evaluate(pi)
        latest[:] = [(pi, values)]
        f = np.asarray(qu[free_s, last[free_s]] - qu[free_s, free_a])
        # Two early ends, both decided by the caller's verification and support update:
        # the first iterate that passes the verification of ``_newton`` is the answer (a
        # rule on the supported equations alone would spend evaluations below ``tol`` and
        # one more to re-evaluate the solution); and once the supported equations are
        # nearly solved while the fixed-point residual stays put, the rest of the violation
        # lies outside this support (a better unsupported action, π < 0), which no step on
        # this support can remove.
        history.append(residual)
        settled = (
            len(history) >= _STALL_EVALUATIONS
            and np.ptp(history[-_STALL_EVALUATIONS:]) <= _STALL_RTOL * residual
        )
        if (residual <= tol and np.all(pi >= 0.0)) or (
            settled and np.max(np.abs(f), initial=0.0) <= _STALL_SOLVED * residual
        ):
            raise _Stop(pi, values, qu)
        return f

    rows_free = free_s * n_actions + free_a
    rows_last = free_s * n_actions + last[free_s]

    def boundary(x: NDArray[np.float64], step: NDArray[np.float64]) -> float:
        """The largest λ ≤ 1 with ``build(x + λ step) ≥ 0`` (free and last probabilities)."""
        rest = 1.0 - np.bincount(free_s, weights=x, minlength=n_states)[free_s]
        rest_step = -np.bincount(free_s, weights=step, minlength=n_states)[free_s]
        lam = 1.0
        for value, change in ((x, step), (rest, rest_step)):
            falling = change < 0.0
            if np.any(falling):
                lam = min(lam, float(np.min(value[falling] / -change[falling])))
        return max(lam, 0.0)

    def jacobian() -> NDArray[np.float64]:
        """``∂f/∂x`` at the latest evaluation, from the evaluation's sensitivities."""
        pi, values = latest[0]
        rows = np.concatenate([rows_last, rows_free])
        dqu = driver.qu_derivative(pi, values, rows_free, rows_last, rows)
        return np.asarray(dqu[: rows_last.size] - dqu[rows_last.size :])

    x = x0
    if x0.size:
        try:
            x = _newton_steps(fun, jacobian, boundary, x0)
        except _Stop as found:
            return found.pi, found.values, found.qu
    pi = build(x)
    values, qu, _ = driver.evaluate(pi)
    return pi, values, qu


def _newton_direction(jac: NDArray[np.float64], f: NDArray[np.float64]) -> NDArray[np.float64]:
    """``−J⁻¹ f`` by LU; least squares where J is singular.

    A degenerate support (two actions with identical rows) makes J singular, and then the
    minimum-norm step is the sensible one. LU first because SVD-based least squares costs
    several times more: on 700 unknowns (plant_walk.py, full matrix) it dominated the solve.
    """
    try:
        step = np.linalg.solve(jac, -f)
    except np.linalg.LinAlgError:
        step = np.linalg.lstsq(jac, -f, rcond=None)[0]
    if not np.all(np.isfinite(step)):
        step = np.linalg.lstsq(jac, -f, rcond=None)[0]
    return np.asarray(step, dtype=np.float64)


def _newton_steps(
    fun: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    jacobian: Callable[[], NDArray[np.float64]],
    boundary: Callable[[NDArray[np.float64], NDArray[np.float64]], float],
    x: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Newton's method on one support, with a backtracking line search on ``max |f|``.

    The exact Jacobian is taken at the start and after every step that needed backtracking;
    full steps update it by Broyden's rank-one formula instead, which costs nothing beyond
    the step's evaluation (an exact Jacobian of the full matrix costs about two evaluations).
    A step that would make a probability negative stops at the boundary of the simplex
    instead and ends the run: the action that reached 0 leaves the support in the caller's
    update (an active-set step). ``fun`` ends the iteration by raising :class:`_Stop`
    (solved, or stalled on a support that misses an action); otherwise it runs
    ``_NEWTON_STEPS`` steps.
    """
    f = fun(x)
    jac = jacobian()
    for _ in range(_NEWTON_STEPS):
        step = _newton_direction(jac, f)
        reach = boundary(x, step)
        if reach < 1.0:
            return np.maximum(x + reach * step, 0.0)
        size = float(np.max(np.abs(f)))
        lam = 1.0
        for _ in range(_LINE_SEARCH_HALVINGS):
            trial = x + lam * step
            f_trial = fun(trial)
            if float(np.max(np.abs(f_trial))) < size:
                break
            lam /= 2.0
        if lam == 1.0:
            # Broyden's good update: the new J maps this step onto the change it caused.
            jac = jac + np.outer(f_trial - f - jac @ step, step) / float(step @ step)
        else:
            jac = jacobian()
        x, f = trial, f_trial
    return x
