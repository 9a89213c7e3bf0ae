"""The joint iteration of Q, σQ and π (eqs. 16–18) on top of an exact policy evaluation.

Every outer iteration evaluates the current policy *exactly* (its Q^π and σQ^π, the fixed point
of ``C = D C Dᵀ`` for that π) instead of taking one Bellman sweep as Algorithm 1 does. NOTES
item 3: the fixed point of (Q, C, π) does not depend on where the Jacobian is taken, so taking
the inner iteration to its limit changes the path, never the point.

Three schedules:

- ``deterministic``: uncertainty-aware policy iteration, eq. 16. Stops when the greedy policy
  on ``Q_u = Q − ξσQ`` is the evaluated one; a return to an earlier policy is the oscillation
  of section 4 and ends the run with the best policy seen.
- ``harmonic``: Λ of eq. 18 with step 1/t, as Algorithm 1. The renormalisation uses the
  probability *before* the increment (NOTES item 1), which is what makes the row sum to 1,
  and a row with π(s, a_max) = 1 keeps its other entries at 0 (the 0/0 case). Converges like
  1/t: 10⁴–10⁵ iterations for a stochastic limit (NOTES item 5).
- ``fast`` (default for stochastic policies): policy iteration first; a deterministic fixed
  point is also the fixed point of eqs. 17–18 (Λ leaves it alone). If it oscillates, the
  policies of the cycle name the candidate support of π, and the indifference equations
  ``Q_u(s, a) = Q_u(s, b)`` for all supported a, b are solved for the mixing probabilities
  by Newton's method on the evaluation's exact derivatives (``_sensitivity``), a step that
  would leave the simplex stopping at its boundary. The result is verified against the limit
  condition of the harmonic schedule (every action with π > 0 has maximal Q_u, π ≥ 0); a
  failed verification adjusts the support (drops actions driven to 0 or below, adds better
  ones) and otherwise falls back to blocks of harmonic steps, each followed by a new
  root-finding attempt. The harmonic steps of a block read Q_u off a linear model (the
  exact derivatives at an evaluated π, on the states where the steps move mass),
  re-linearised every ``_MODEL_STEPS`` steps: one evaluation and one Jacobian per 10 steps
  instead of 10 evaluations. They only choose the next support guess and start; the
  verification is always on an exact evaluation. Measured with blocks of 40 steps on the
  plant grid of bench/plant_grid.py (ξ = 1): the full-matrix solve took 47 evaluations
  instead of 87 with exact harmonic steps, DUIPI 43 instead of 65; on 48 small grid problems
  810 instead of 1470.

Several fixed points (NOTES item 4: for ξ < 0 several deterministic policies can be
self-consistent). Algorithm 1 leaves the choice to its path: its first backups see short
horizons, and on Table 1 at ξ ≤ −3 that path leaves the tie start (action 1 everywhere) for
action 2 in state 1, a fixed point with a higher start value. Policy iteration with exact
evaluations never sees those short horizons, so the deterministic and fast schedules start
it twice, from the tie start and from the greedy policy of the first backup (Q = r̄,
σQ² = the one-step variance), and keep the fixed point with the larger start value
``d0ᵀ Σ_a π Q_u``: a rule that is stated, not an accident of the path, and that reproduces
Table 1. Both starts are kept for ξ > 0 too: there the fixed points differ as well (with
the first start only, the returned policy changed in 64 of 308 solves: small grid problems
and Table 1 at ξ ∈ [0.5, 4], both methods and policy kinds). At ξ = 0 one start suffices.
The fast schedule runs the second start only if the tie start converged: if it oscillates,
its cycle seeds the mixing, as Algorithm 1's path from the same start mixes there (on 192
stochastic solves of small grid problems, ξ ∈ {−1, 0.5, 1, 2}, skipping that second start
changed no policy and saved 20 % of the evaluations; on the plant grid of
bench/plant_grid.py, 12 of the full-matrix solve's 36).

Warm start: a caller that re-solves a slightly changed model (the online loop of
bench/_online.py, after every observation) can pass its last policy instead. Policy
iteration then runs once, from that policy, under the same stopping, oscillation and mixing
rules: a fixed point reached from there is a fixed point all the same, but which of several
it is now depends on the caller's start rather than on the two-start rule.

Residual of an iteration (reported, compared with ``tol``): the fixed-point violation
``max_s (max_a Q_u(s,a) − min_{a: π(s,a)>0} Q_u(s,a))`` over allowed actions, plus the linear
solve's residual ``‖V − Π(r + γPV)‖∞``.

Ties (NOTES item 4): an action ties the maximum when its Q_u is within ``TIE_RTOL`` (relative)
of it; among tied actions the lowest index wins, explicitly. At t = 1 of the harmonic schedule
Q = σQ = 0, so every row hands its whole mass to its lowest allowed action.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from core.solvers._evaluation import Values
from core.solvers._status import Status

__all__ = ["TIE_RTOL", "JointOutcome", "greedy", "run_joint"]

# Relative width of a tie: floating-point noise in Q_u must not decide between two actions
# that are equal in exact arithmetic (ξ = 0 with duplicated actions, symmetric MDPs).
TIE_RTOL = 1e-11

# Policy iteration that has not improved its best start value d0ᵀ Σ_a π Q_u for this many
# evaluations, without returning to an earlier policy, is oscillating (see _policy_iteration).
# At ξ = 0 policy iteration improves it at every step. At ξ ≠ 0, over 384 deterministic
# solves of small grid MDPs (ξ = −1, 0.5, 1, 2, both methods) no converging run had more
# than 2 evaluations in a row without improvement before it converged, and Table 1's runs
# (ξ = −5 … 5) need at most 2 evaluations per start in all; on the plant grid of
# bench/plant_grid.py the start value stops improving after 4–5 evaluations while 220
# states flip back and forth, so every further evaluation there is wasted (with 10 instead
# of 5 the full-matrix solve took 43 evaluations instead of 36).
_STALL_POLICIES = 5

# Harmonic steps between two root-finding attempts of the fast schedule, and steps per
# linear model of Q_u among them (each model costs one evaluation and its derivatives).
# Blocks of 20, 30 and 40: on 48 small grid problems 587, 594 and 602 evaluations; on the
# plant grid (ξ = 1) DUIPI 24, 22 and 30, the full matrix 26, 27 and 24.
_HARMONIC_BLOCK = 20
_MODEL_STEPS = 10
# Support corrections tried per root-finding attempt before harmonic steps take over.
_SUPPORT_ATTEMPTS = 6
# Root finding on the indifference equations: Newton's method with the exact Jacobian
# (from ``core.solvers._sensitivity``; one Jacobian costs one to two evaluations, so full
# steps update it by Broyden's formula instead, see _newton_steps). The
# derivative-free spectral residual method (scipy's df-sane) used before needs fewer
# evaluations where it works (on 4-D grid MDPs with 131 and 320 mixed states 55 and 42,
# against 144 and 173 for Newton–Krylov, 240 for Broyden's method), but it assumes a Jacobian
# not far from a positive multiple of I, and on the 1296-cell plant grid of
# bench/plant_grid.py (ξ = 1) it is not: near the fixed point the Jacobian on DUIPI's 101
# free probabilities has condition number 83 and 8 negative diagonal entries. There df-sane
# did not get below 1e-2 in 400 evaluations (also when preconditioned by the signed
# diagonal), MINPACK's hybrid method (finite-difference Jacobian) needed 429 evaluations for
# the whole solve, and Newton's method with the exact Jacobian 65 (DUIPI) and 87 (full
# matrix, which had not converged in 1000 evaluations before).

# Newton steps per support (each one evaluation plus backtracking) and halvings of a step.
_NEWTON_STEPS = 30
_LINE_SEARCH_HALVINGS = 6

# Root finding on one support ends early when its last ``_STALL_EVALUATIONS`` fixed-point
# residuals agree to ``_STALL_RTOL`` (relative) and its supported equations are below
# ``_STALL_SOLVED`` times the residual: the violation left is outside the support (see
# ``_solve_indifference``). Measured on the plant grid (with df-sane): in the stalls the
# supported equations fall to 0.3–5 % of a residual that repeats to three digits; while the
# root finder still makes progress they carry all of it.
_STALL_EVALUATIONS = 3
_STALL_RTOL = 0.01
_STALL_SOLVED = 0.1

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


class _BudgetExhausted(Exception):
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


def _one_hot(idx: NDArray[np.int64], n_actions: int) -> NDArray[np.float64]:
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
    # π_old(a_max) = 1 they are already 0 and stay 0 (the 0/0 guard of NOTES item 1).
    denom = 1.0 - old
    scale = np.divide(1.0 - new, denom, out=np.zeros_like(denom), where=denom > 0.0)
    out = pi * scale[:, None]
    out[rows, a_max] = new
    return out


class _Driver:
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
            raise _BudgetExhausted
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
    driver = _Driver(evaluator, allowed, xi, max_iter, start, callback, sensitivity)
    if schedule == "harmonic":
        return _harmonic(driver, tol, first_qu())
    runs: list[_Run] = []
    try:
        if initial is not None:
            runs.append(_policy_iteration(driver, tol, initial))
        else:
            runs.extend(_default_starts(driver, tol, schedule, first_qu))
    except _BudgetExhausted:
        return driver.best_outcome(Status.MAX_ITERATIONS)
    fixed = [run for run in runs if run.status == Status.CONVERGED]
    if fixed:
        # Several self-consistent policies (ξ < 0, NOTES item 4): keep the best start value
        # d0ᵀ Σ_a π Q_u; on equal values the earlier start (the tie start) wins.
        best = fixed[0]
        for run in fixed[1:]:
            if run.performance > best.performance + TIE_RTOL * max(1.0, abs(best.performance)):
                best = run
        return driver.outcome(best.pi, best.values, Status.CONVERGED)
    if schedule == "deterministic":
        return driver.best_outcome(Status.OSCILLATING)
    return _mix(driver, tol, runs[0].cycle)


def _default_starts(
    driver: _Driver, tol: float, schedule: str, first_qu: Callable[[], NDArray[np.float64]]
) -> list[_Run]:
    """The two starts of the module docstring, run by policy iteration.

    The tie start of Algorithm 1 (every state on its lowest allowed action), then the greedy
    policy on Algorithm 1's first backup. At ξ = 0 the fixed point is the optimal policy of
    the mean model, unique under the tie rule, so a second start could only find it again. A
    stochastic solve whose tie start oscillates mixes from that start's cycle, which is where
    Algorithm 1's own path goes from the same start.
    """
    allowed, xi = driver.allowed, driver.xi
    runs = [_policy_iteration(driver, tol, greedy(np.zeros(allowed.shape), allowed))]
    mixing = schedule == "fast" and runs[0].status != Status.CONVERGED
    if xi != 0.0 and not mixing:
        runs.append(_policy_iteration(driver, tol, greedy(first_qu(), allowed), runs[0]))
    return runs


@dataclass(frozen=True, eq=False)
class _Run:
    """One policy-iteration run: last π, its values, status, start value, cycle, visits."""

    pi: NDArray[np.float64]
    values: Values
    status: Status
    performance: float
    cycle: list[NDArray[np.int64]]
    visited: list[NDArray[np.int64]]


def _policy_iteration(
    driver: _Driver, tol: float, idx: NDArray[np.int64], earlier: _Run | None = None
) -> _Run:
    """Eq. 16 from the deterministic policy ``idx``, every policy evaluated exactly.

    Stops when the residual of the evaluated policy is within ``tol`` (the greedy policy,
    ties to the lowest index, is then π itself up to actions within tol of π's); a greedy
    policy seen before is an oscillation, and the policies from its first visit on form the
    cycle; so is a run whose best start value has not improved for ``_STALL_POLICIES``
    evaluations. A run that reaches a policy the ``earlier`` run visited ends there with
    that run's outcome: policy iteration is deterministic, so from there it would retrace
    the earlier run (to its fixed point or into its cycle; only a stall, counted from a
    different best, could end it elsewhere). In the online RiverSwim loop of
    bench/table3.py (DUIPI, ξ = −2) 91 % of second starts merge so, and retracing had been
    a quarter of all evaluations.
    """
    n_actions = driver.shape[1]
    seen: list[NDArray[np.int64]] = []
    best = -np.inf
    since_best = 0
    while True:
        if earlier is not None and any(np.array_equal(idx, old) for old in earlier.visited):
            return earlier
        pi = _one_hot(idx, n_actions)
        values, qu, residual = driver.evaluate(pi)
        seen.append(idx)
        new = greedy(qu, driver.allowed)
        performance = driver.performance(pi, qu)
        # The stopping rule of every schedule: a residual within tol is a fixed point within
        # tol, even where another action beats π's by less than tol; stepping on to that
        # action could only leave a point that already meets the rule.
        if residual <= tol:
            return _Run(pi, values, Status.CONVERGED, performance, [], seen)
        for k, old in enumerate(seen):
            if np.array_equal(old, new):
                return _Run(pi, values, Status.OSCILLATING, -np.inf, seen[k:], seen)
        if not seen[:-1] or performance > best + TIE_RTOL * max(1.0, abs(best)):
            best, since_best = performance, 0
        else:
            since_best += 1
        if since_best >= _STALL_POLICIES:
            # No exact cycle, but no progress either: on large grids the flips of many states
            # drift in and out of phase, so the same policy never recurs (seen on 10⁵ cells
            # at ξ = 1: 600 distinct policies, the residual alternating 0.12 / 0.15). The
            # policies since the best one play the part of the cycle.
            return _Run(pi, values, Status.OSCILLATING, -np.inf, seen[-since_best:], seen)
        idx = new


def _harmonic(driver: _Driver, tol: float, first_qu: NDArray[np.float64]) -> JointOutcome:
    """Algorithm 1's harmonic schedule: π uniform, Λ with step 1/t.

    Steps 1 and 2 are Algorithm 1's own: at t = 1 Q = σQ = 0 (all tie, the lowest allowed
    action takes the whole mass), at t = 2 the greedy action on its first backup
    ``first_qu``. From t = 3 on, each π is evaluated exactly (the inner iteration taken to
    its limit, NOTES item 3), so the path keeps Algorithm 1's start and its 1/t steps.
    """
    allowed = driver.allowed
    uniform = allowed / allowed.sum(axis=1, keepdims=True)
    pi = harmonic_step(uniform, greedy(np.zeros(driver.shape), allowed), 1)
    pi = harmonic_step(pi, greedy(first_qu, allowed), 2)
    t = 2
    try:
        while True:
            values, qu, residual = driver.evaluate(pi)
            if residual <= tol:
                return driver.outcome(pi, values, Status.CONVERGED)
            t += 1
            pi = harmonic_step(pi, greedy(qu, allowed), t)
    except _BudgetExhausted:
        pass
    # The last Λ step produced a π that was never evaluated: evaluate it outside the budget,
    # so that the returned Q and σQ belong to the returned π.
    final = driver.evaluator(pi.ravel(), True)
    return JointOutcome(pi, final, Status.MAX_ITERATIONS, driver.residuals)


def _mix(driver: _Driver, tol: float, cycle: list[NDArray[np.int64]]) -> JointOutcome:
    """The fast schedule after an oscillation: root finding on the indifference equations."""
    n_actions = driver.shape[1]
    pi = np.mean([_one_hot(idx, n_actions) for idx in cycle], axis=0)
    support = pi > 0.0
    t = len(cycle) + 1
    try:
        while True:
            found = _newton(driver, tol, pi, support)
            if found is not None:
                return driver.outcome(found[0], found[1], Status.CONVERGED)
            # Root finding failed on this support: harmonic steps move π toward the limit and
            # record which actions are still chosen, which is the next support guess. The
            # steps read Q_u off a linear model, re-linearised every _MODEL_STEPS steps.
            hits = np.zeros(driver.shape, dtype=bool)
            for block in range(_HARMONIC_BLOCK // _MODEL_STEPS):
                values, qu, residual = driver.evaluate(pi)
                if residual <= tol:
                    return driver.outcome(pi, values, Status.CONVERGED)
                model = _LinearModel(driver, pi, values, qu)
                for k in range(_MODEL_STEPS):
                    a_max = greedy(model.predict(pi), driver.allowed)
                    if (block * _MODEL_STEPS + k) >= _HARMONIC_BLOCK // 2:
                        hits[np.arange(a_max.size), a_max] = True
                    t += 1
                    pi = harmonic_step(pi, a_max, t)
            support = hits
    except _BudgetExhausted:
        pass
    # Out of budget: the latest harmonic iterate is the closest to the fixed point (the
    # best start value among unconverged policies means nothing here); evaluate it outside
    # the budget so that the returned Q and σQ belong to it.
    final = driver.evaluator(pi.ravel(), True)
    return JointOutcome(pi, final, Status.MAX_ITERATIONS, driver.residuals)


def _newton(
    driver: _Driver, tol: float, pi0: NDArray[np.float64], support: NDArray[np.bool_]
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
        # Actions outside the support that beat the best supported one join it. (Beating the
        # worst one re-admitted actions the Newton step had just driven to 0: on the plant
        # grid the full-matrix solve took 172 evaluations that way, 87 this way; on 48 small
        # grid problems 1612 and 1470.)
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


class _LinearModel:
    """Q_u linear in π about an evaluated policy, on every allowed row of its open states.

    Open states: the mixed ones and those whose greedy action is not their most probable
    one, i.e. where harmonic steps move mass; elsewhere Q_u is held at its evaluated value.
    The derivatives are the exact ones (``driver.sensitivity``) along moves of mass from
    each state's most probable action to its other allowed ones.
    """

    def __init__(
        self, driver: _Driver, pi: NDArray[np.float64], values: Values, qu: NDArray[np.float64]
    ) -> None:
        allowed = driver.allowed
        n_actions = driver.shape[1]
        moves = np.count_nonzero(pi, axis=1) > 1
        moves |= greedy(qu, allowed) != np.argmax(pi, axis=1)
        states = np.flatnonzero(moves & (allowed.sum(axis=1) > 1))
        local_s, local_a = np.nonzero(allowed[states])
        self.rows = states[local_s] * n_actions + local_a
        ref = states * n_actions + np.argmax(np.where(allowed, pi, -1.0)[states], axis=1)
        ref_of_row = ref[local_s]
        moving = self.rows != ref_of_row
        self.plus = self.rows[moving]
        self.jac = driver.qu_derivative(pi, values, self.plus, ref_of_row[moving], self.rows)
        self.qu = qu
        self.pi0 = pi.ravel().copy()

    def predict(self, pi: NDArray[np.float64]) -> NDArray[np.float64]:
        """The model's Q_u at ``pi``, shape ``(S, A)``."""
        out = self.qu.copy().ravel()
        out[self.rows] += self.jac @ (pi.ravel()[self.plus] - self.pi0[self.plus])
        return out.reshape(self.qu.shape)


class _Stop(Exception):
    """Raised by the indifference residual to end root finding at the current iterate."""

    def __init__(self, pi: NDArray[np.float64], values: Values, qu: NDArray[np.float64]) -> None:
        super().__init__("root finding stopped early")
        self.pi = pi
        self.values = values
        self.qu = qu


def _solve_indifference(
    driver: _Driver, tol: float, pi0: NDArray[np.float64], support: NDArray[np.bool_]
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
