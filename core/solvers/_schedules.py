"""The schedules of the joint iteration: policy iteration, harmonic Λ steps, and mixing.

See :mod:`core.solvers._joint` for when each runs; the root finding that :func:`mix` calls is
in :mod:`core.solvers._indifference`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from core.solvers._evaluation import Values
from core.solvers._indifference import newton
from core.solvers._joint_driver import (
    TIE_RTOL,
    BudgetExhausted,
    Driver,
    JointOutcome,
    greedy,
    harmonic_step,
    one_hot,
)
from core.solvers._status import Status

__all__ = ["STALL_POLICIES", "LinearModel", "Run", "harmonic", "mix", "policy_iteration"]

# Policy iteration that has not improved its best start value d0ᵀ Σ_a π Q_u for this many
# evaluations, without returning to an earlier policy, is oscillating (see policy_iteration):
# converging runs never went more than 2 evaluations without improving, and on large grids a
# stalled run only wastes evaluations (figures: bench/README.md, "Solver tuning").
STALL_POLICIES = 5

# Harmonic steps between two root-finding attempts of the fast schedule, and steps per
# linear model of Q_u among them (each model costs one evaluation and its derivatives).
# Blocks of 20 to 40 cost about the same (bench/README.md, "Solver tuning").
_HARMONIC_BLOCK = 20
_MODEL_STEPS = 10


@dataclass(frozen=True, eq=False)
class Run:
    """One policy-iteration run: last π, its values, status, start value, cycle, visits."""

    pi: NDArray[np.float64]
    values: Values
    status: Status
    performance: float
    cycle: list[NDArray[np.int64]]
    visited: list[NDArray[np.int64]]


def policy_iteration(
    driver: Driver, tol: float, idx: NDArray[np.int64], earlier: Run | None = None
) -> Run:
    """Eq. 16 from the deterministic policy ``idx``, every policy evaluated exactly.

    Stops when the residual of the evaluated policy is within ``tol`` (the greedy policy,
    ties to the lowest index, is then π itself up to actions within tol of π's); a greedy
    policy seen before is an oscillation, and the policies from its first visit on form the
    cycle; so is a run whose best start value has not improved for ``STALL_POLICIES``
    evaluations. A run that reaches a policy the ``earlier`` run visited ends there with
    that run's outcome: policy iteration is deterministic, so from there it would retrace
    the earlier run (to its fixed point or into its cycle; only a stall, counted from a
    different best, could end it elsewhere); merging saves the retrace (bench/README.md,
    "Solver tuning").
    """
    n_actions = driver.shape[1]
    seen: list[NDArray[np.int64]] = []
    best = -np.inf
    since_best = 0
    while True:
        if earlier is not None and any(np.array_equal(idx, old) for old in earlier.visited):
            return earlier
        pi = one_hot(idx, n_actions)
        values, qu, residual = driver.evaluate(pi)
        seen.append(idx)
        new = greedy(qu, driver.allowed)
        performance = driver.performance(pi, qu)
        # The stopping rule of every schedule: a residual within tol is a fixed point within
        # tol, even where another action beats π's by less than tol; stepping on to that
        # action could only leave a point that already meets the rule.
        if residual <= tol:
            return Run(pi, values, Status.CONVERGED, performance, [], seen)
        for k, old in enumerate(seen):
            if np.array_equal(old, new):
                return Run(pi, values, Status.OSCILLATING, -np.inf, seen[k:], seen)
        if not seen[:-1] or performance > best + TIE_RTOL * max(1.0, abs(best)):
            best, since_best = performance, 0
        else:
            since_best += 1
        if since_best >= STALL_POLICIES:
            # No exact cycle, but no progress either: on large grids the flips of many states
            # drift in and out of phase, so the same policy never recurs. The policies since
            # the best one play the part of the cycle.
            return Run(pi, values, Status.OSCILLATING, -np.inf, seen[-since_best:], seen)
        idx = new


def harmonic(driver: Driver, tol: float, first_qu: NDArray[np.float64]) -> JointOutcome:
    """Algorithm 1's harmonic schedule: π uniform, Λ with step 1/t.

    Steps 1 and 2 are Algorithm 1's own: at t = 1 Q = σQ = 0 (all tie, the lowest allowed
    action takes the whole mass), at t = 2 the greedy action on its first backup
    ``first_qu``. From t = 3 on, each π is evaluated exactly (the inner iteration taken to
    its limit, docs/decisions.md#d3), so the path keeps Algorithm 1's start and its 1/t steps.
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
    except BudgetExhausted:
        pass
    # The last Λ step produced a π that was never evaluated: evaluate it outside the budget,
    # so that the returned Q and σQ belong to the returned π.
    final = driver.evaluator(pi.ravel(), True)
    return JointOutcome(pi, final, Status.MAX_ITERATIONS, driver.residuals)


def mix(driver: Driver, tol: float, cycle: list[NDArray[np.int64]]) -> JointOutcome:
    """The fast schedule after an oscillation: root finding on the indifference equations."""
    n_actions = driver.shape[1]
    pi = np.mean([one_hot(idx, n_actions) for idx in cycle], axis=0)
    support = pi > 0.0
    t = len(cycle) + 1
    try:
        while True:
            found = newton(driver, tol, pi, support)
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
                model = LinearModel(driver, pi, values, qu)
                for k in range(_MODEL_STEPS):
                    a_max = greedy(model.predict(pi), driver.allowed)
                    if (block * _MODEL_STEPS + k) >= _HARMONIC_BLOCK // 2:
                        hits[np.arange(a_max.size), a_max] = True
                    t += 1
                    pi = harmonic_step(pi, a_max, t)
            support = hits
    except BudgetExhausted:
        pass
    # Out of budget: the latest harmonic iterate is the closest to the fixed point (the
    # best start value among unconverged policies means nothing here); evaluate it outside
    # the budget so that the returned Q and σQ belong to it.
    final = driver.evaluator(pi.ravel(), True)
    return JointOutcome(pi, final, Status.MAX_ITERATIONS, driver.residuals)


class LinearModel:
    """Q_u linear in π about an evaluated policy, on every allowed row of its open states.

    Open states: the mixed ones and those whose greedy action is not their most probable
    one, i.e. where harmonic steps move mass; elsewhere Q_u is held at its evaluated value.
    The derivatives are the exact ones (``driver.sensitivity``) along moves of mass from
    each state's most probable action to its other allowed ones.
    """

    def __init__(
        self, driver: Driver, pi: NDArray[np.float64], values: Values, qu: NDArray[np.float64]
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
