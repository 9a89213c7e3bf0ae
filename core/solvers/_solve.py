"""The public entry points :func:`solve` and :func:`evaluate`: checks, dispatch, results."""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from core.errors import SolverError
from core.estimate import Estimate
from core.solvers._evaluation import (
    FULL_EVALUATION_MAX_STATES,
    Values,
    diagonal_pair_variance,
    diagonal_values,
    full_pair_variance,
    full_values,
)
from core.solvers._joint import greedy, run_joint
from core.solvers._prepared import Prepared, prepare
from core.solvers._qm import run_qm
from core.solvers._results import Evaluation, SolveResult
from core.solvers._sensitivity import diagonal_sensitivity, full_sensitivity
from core.solvers._status import STATUS_MESSAGES, QModificationWarning, Status
from core.solvers._threads import one_blas_thread
from core.solvers._validation import (
    check_choice,
    check_full_size,
    check_gamma,
    check_max_iter,
    check_policy,
    check_tol,
    check_xi,
    resolve_allowed,
    resolve_start,
)

__all__ = ["evaluate", "solve"]

_METHODS = ("full", "diagonal", "diagonal-qm")
_POLICIES = ("stochastic", "deterministic")
_REPORTS = ("auto", "full", "diagonal")
_SCHEDULES = ("auto", "fast", "harmonic")

# Default budgets: policy evaluations for the fast and deterministic schedules (each is
# exact, a handful suffice unless the mixing has many unknowns), Λ steps for the harmonic one
# (1/t convergence, docs/decisions.md#d5), sweeps for DUIPI-QM.
_DEFAULT_MAX_EVALUATIONS = 1000
_DEFAULT_MAX_HARMONIC = 100_000
_DEFAULT_MAX_SWEEPS = 100_000

# Iterative policy solves (large diagonal problems) are taken to this fraction of the
# solve's tol: the evaluation's inexactness then takes at most a tenth of the budget that
# the outer stopping rule compares with tol.
_INNER_TOL_FRACTION = 0.1
_EVALUATION_RTOL = 1e-12


def _phi(x: float) -> float:
    """Standard normal distribution function Φ(x)."""
    return 0.5 * math.erfc(-x / math.sqrt(2.0))


def _values(
    prep: Prepared,
    pi: NDArray[np.float64],
    gamma: float,
    method: str,
    start: NDArray[np.float64],
    tol: float,
    need_sigma: bool = True,
) -> Values:
    if method == "full":
        return full_values(prep, pi, gamma, tol=tol, start=start, need_sigma=need_sigma)
    return diagonal_values(prep, pi, gamma, tol=tol, start=start, need_sigma=need_sigma)


def _evaluation_tol(estimate: Estimate, gamma: float) -> float:
    """Accuracy of an iterative policy solve in :func:`evaluate` (absolute, reward units).

    ``_EVALUATION_RTOL`` of the value scale ``max |r̄| / (1 − γ)``: as exact as the direct
    solves of smaller problems, up to the rounding of sums over the horizon.
    """
    scale = float(np.max(np.abs(estimate.r_mean), initial=0.0)) / (1.0 - gamma)
    return _EVALUATION_RTOL * max(scale, 1.0)


def _evaluation(
    prep: Prepared,
    values: Values,
    method: Literal["full", "diagonal"],
    start: NDArray[np.float64],
) -> Evaluation:
    shape = (prep.n_states, prep.n_actions)
    return Evaluation(
        method=method,
        q=values.q.reshape(shape).copy(),
        sigma_q=np.sqrt(values.var_q).reshape(shape),
        v=values.v.copy(),
        sigma_v=np.sqrt(np.maximum(values.var_v, 0.0)),
        start_expected=float(start @ values.v),
        start_sigma=math.sqrt(max(values.start_var, 0.0)),
        residual=values.residual,
    )


@one_blas_thread
def evaluate(
    estimate: Estimate,
    policy: NDArray[np.float64],
    *,
    gamma: float,
    method: Literal["full", "diagonal"] = "full",
    start: NDArray[np.float64] | None = None,
) -> Evaluation:
    """Q^π, σQ^π, V^π, σV^π and the start-state guarantee of a fixed stochastic policy.

    Runs with one BLAS thread beyond 64 states, as :func:`solve` does
    (``core.solvers._threads``).

    Args:
        estimate: The fitted model.
        policy: Shape ``(S, A)``; ``π(a|s)``, rows summing to 1.
        gamma: Discount γ in (0, 1).
        method: ``"full"`` (appendix eqs. 41–42, covariances across all pairs; at most
            ``FULL_EVALUATION_MAX_STATES`` states) or ``"diagonal"`` (DUIPI, eqs. 27–30).
        start: Shape ``(S,)``; the start distribution d0 (default uniform over cells).

    Returns:
        The evaluation.

    Raises:
        SolverError: On bad arguments (with the actual value) or a too large full evaluation.
    """
    check_choice("method", method, ("full", "diagonal"))
    gamma = check_gamma(gamma)
    pi = check_policy(estimate, policy)
    d0 = resolve_start(estimate, start)
    if method == "full":
        check_full_size(estimate, "a full-matrix evaluation")
    prep = prepare(estimate)
    values = _values(prep, pi.ravel(), gamma, method, d0, _evaluation_tol(estimate, gamma))
    return _evaluation(prep, values, method, d0)


@one_blas_thread
def solve(
    estimate: Estimate,
    *,
    xi: float,
    gamma: float,
    method: Literal["full", "diagonal", "diagonal-qm"] = "full",
    policy: Literal["stochastic", "deterministic"] = "stochastic",
    tol: float = 1e-8,
    max_iter: int | None = None,
    allowed: NDArray[np.bool_] | None = None,
    start: NDArray[np.float64] | None = None,
    report_evaluation: Literal["auto", "full", "diagonal"] = "auto",
    callback: Callable[[int, float], None] | None = None,
    schedule: Literal["auto", "fast", "harmonic"] = "auto",
    initial_policy: NDArray[np.float64] | None = None,
) -> SolveResult:
    """A certain-optimal policy (ξ > 0), the expectation-optimal one (ξ = 0) or an optimistic one.

    Maximises ``Q_u = Q − ξσQ`` (eqs. 13–18) jointly with the propagation of the estimate's
    uncertainty: ``method="full"`` propagates the full covariance (Algorithm 1, in the closed
    form of appendix eqs. 41–42), ``"diagonal"`` only its diagonal (DUIPI, Algorithm 2 with
    eq. 30), ``"diagonal-qm"`` backs up Q_u itself (DUIPI-QM, section 7.2; deterministic by
    construction, ``policy`` is ignored and reported as ``"deterministic"``; a limit cycle of
    its greedy policy stops it as oscillating with the cycle's best policy).

    Beyond 64 states the solve runs with every BLAS library limited to one thread and
    restores their setting afterwards: numpy's and scipy's thread pools otherwise compete
    for the cores (``core.solvers._threads`` has the measurements).

    ``policy="deterministic"`` runs uncertainty-aware policy iteration (eq. 16); a return to
    an earlier policy (section 4), or 5 evaluations without a better start value, stops it
    with the best policy seen (by ``d0ᵀ Σ_a π Q_u``) and the "oscillating" status.
    ``policy="stochastic"`` runs the joint iteration of eqs. 17–18 to its fixed point, where
    every action with π > 0 has maximal Q_u. ``schedule`` chooses how: ``"fast"``
    (= ``"auto"``) evaluates each policy exactly and solves the indifference equations for
    the mixing probabilities (Newton's method on the evaluation's exact derivatives);
    ``"harmonic"`` is Algorithm 1's literal Λ schedule with step 1/t (converges like 1/t;
    ``max_iter`` counts its steps), kept to show that both reach the same point.

    Args:
        estimate: The fitted model.
        xi: ξ (finite); ``Φ(ξ)`` is the nominal confidence.
        gamma: Discount γ in (0, 1).
        method: See above.
        policy: See above.
        tol: The iteration stops when its residual is at most ``tol``. Residual: the
            fixed-point violation ``max_s (max_a Q_u(s,a) − min_{a: π(s,a)>0} Q_u(s,a))``
            over allowed actions plus the evaluation residual ``‖V − Π(r + γPV)‖∞``; for
            DUIPI-QM the change of Q and σQ in one sweep.
        max_iter: Maximum outer iterations (policy evaluations; harmonic steps; QM sweeps).
        allowed: Shape ``(S, A)``; actions the policy may use. Default: the supported pairs
            of the estimate, and every action in a state where none is supported.
        start: Shape ``(S,)``; start distribution d0 (default uniform over cells).
        report_evaluation: Which evaluation of the returned policy carries the guarantee:
            ``"auto"`` is full-matrix up to ``FULL_EVALUATION_MAX_STATES`` states, else
            diagonal; ``"full"`` beyond the limit raises.
        callback: ``callback(iteration, residual)`` after every outer iteration; an
            exception it raises propagates (this is how a running solve is cancelled).
        schedule: ``"auto"``, ``"fast"`` or ``"harmonic"`` (stochastic policies only).
        initial_policy: Shape ``(S, A)``; a warm start, typically the ``policy`` of an
            earlier solve of a similar model. Policy iteration then starts once, from the
            allowed action of largest probability in each state (lowest index on ties),
            instead of from the two default starts (``core.solvers._joint``). Not for the
            harmonic schedule or DUIPI-QM.

    Returns:
        The result; ``result.evaluation`` holds the guarantee of the returned policy.

    Raises:
        SolverError: On bad arguments, reporting the actual value.

    Warns:
        QModificationWarning: DUIPI-QM with ``|ξ| + γ ≥ 1``.
    """
    check_choice("method", method, _METHODS)
    check_choice("policy", policy, _POLICIES)
    check_choice("report_evaluation", report_evaluation, _REPORTS)
    check_choice("schedule", schedule, _SCHEDULES)
    xi = check_xi(xi)
    gamma = check_gamma(gamma)
    tol = check_tol(tol)
    if schedule == "harmonic" and (policy == "deterministic" or method == "diagonal-qm"):
        msg = (
            "schedule='harmonic' applies to stochastic policies of the full or diagonal "
            f"method, got policy={policy!r} and method={method!r}"
        )
        raise SolverError(msg, argument="schedule", found=schedule)
    if initial_policy is not None and (schedule == "harmonic" or method == "diagonal-qm"):
        msg = (
            "initial_policy applies to the fast and deterministic schedules of the full or "
            f"diagonal method, got schedule={schedule!r} and method={method!r}"
        )
        raise SolverError(msg, argument="initial_policy", found=f"{schedule}/{method}")
    mask = resolve_allowed(estimate, allowed)
    initial = None
    if initial_policy is not None:
        initial = greedy(check_policy(estimate, initial_policy, "initial_policy"), mask)
    d0 = resolve_start(estimate, start)
    if method == "full":
        check_full_size(estimate, "method='full'")
    if report_evaluation == "full":
        check_full_size(estimate, "report_evaluation='full'")
    report: Literal["full", "diagonal"] = (
        "full"
        if report_evaluation == "full"
        or (report_evaluation == "auto" and estimate.n_states <= FULL_EVALUATION_MAX_STATES)
        else "diagonal"
    )
    prep = prepare(estimate)
    if method == "diagonal-qm":
        return _solve_qm(prep, mask, d0, xi, gamma, tol, max_iter, callback, report)
    kind = "harmonic" if schedule == "harmonic" else "fast"
    if policy == "deterministic":
        kind = "deterministic"
    budget = check_max_iter(
        max_iter, _DEFAULT_MAX_HARMONIC if kind == "harmonic" else _DEFAULT_MAX_EVALUATIONS
    )
    inner: Literal["full", "diagonal"] = "full" if method == "full" else "diagonal"
    inner_tol = _INNER_TOL_FRACTION * tol

    def evaluator(pi: NDArray[np.float64], need_sigma: bool) -> Values:
        return _values(prep, pi, gamma, inner, d0, inner_tol, need_sigma)

    def sensitivity(
        pi: NDArray[np.float64],
        values: Values,
        plus: NDArray[np.int64],
        minus: NDArray[np.int64],
        rows: NDArray[np.int64],
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        if inner == "full":
            return full_sensitivity(prep, pi, gamma, values, plus, minus, rows)
        return diagonal_sensitivity(prep, pi, gamma, values, plus, minus, rows)

    outcome = run_joint(
        evaluator,
        mask,
        xi=xi,
        schedule=kind,
        tol=tol,
        max_iter=budget,
        start=d0,
        first_qu=lambda: _first_qu(prep, xi, gamma, inner),
        callback=callback,
        sensitivity=sensitivity,
        initial=initial,
    )
    own = _evaluation(prep, outcome.values, inner, d0)
    guarantee = own
    if report != inner:
        reported = _values(prep, outcome.pi.ravel(), gamma, report, d0, inner_tol)
        guarantee = _evaluation(prep, reported, report, d0)
    return _result(
        prep,
        own.q,
        own.sigma_q,
        outcome.pi,
        own.v,
        own.sigma_v,
        xi,
        gamma,
        method,
        policy,
        outcome.status,
        outcome.residuals,
        mask,
        guarantee,
    )


def _first_qu(
    prep: Prepared, xi: float, gamma: float, method: Literal["full", "diagonal"]
) -> NDArray[np.float64]:
    """Q_u after the first backup of Algorithm 1 (full) or Algorithm 2 (diagonal), ``(S, A)``.

    Both start from Q = σQ = 0 and a first Λ step that puts every state on its lowest
    action; the backup gives Q¹ = r̄. Algorithm 1 then takes the Jacobian at the new Q, so
    ``d = R + γV¹`` with ``V¹(s) = r̄(s, 0)``; Algorithm 2 uses the old ``V = 0``.
    """
    est = prep.estimate
    if method == "full":
        v_ext = prep.extend(est.r_mean.reshape(prep.n_states, prep.n_actions)[:, 0].copy())
        mean = est.r_mean + gamma * prep.P.matvec(v_ext)
        u = full_pair_variance(prep, mean, v_ext, gamma)
    else:
        u = diagonal_pair_variance(prep, np.zeros(prep.n_states + 1), gamma)
    return np.asarray((est.r_mean - xi * np.sqrt(u)).reshape(prep.n_states, prep.n_actions))


def _solve_qm(
    prep: Prepared,
    mask: NDArray[np.bool_],
    d0: NDArray[np.float64],
    xi: float,
    gamma: float,
    tol: float,
    max_iter: int | None,
    callback: Callable[[int, float], None] | None,
    report: Literal["full", "diagonal"],
) -> SolveResult:
    if abs(xi) + gamma >= 1.0:
        msg = (
            f"DUIPI-QM with |xi| + gamma = {abs(xi) + gamma!r} >= 1 may diverge "
            "(paper section 7.2); divergence is detected and reported"
        )
        # The caller of solve(), past one_blas_thread's wrapper.
        warnings.warn(msg, QModificationWarning, stacklevel=4)
    budget = check_max_iter(max_iter, _DEFAULT_MAX_SWEEPS)
    outcome = run_qm(prep, mask, xi=xi, gamma=gamma, tol=tol, max_iter=budget, callback=callback)
    shape = mask.shape
    rows = np.arange(shape[0])
    inner_tol = _INNER_TOL_FRACTION * tol

    # The returned iterate; on a limit cycle, the cycle's iterate whose greedy policy has the
    # best start value d0ᵀ Σ_a π Q_u under the exact evaluation (the rule of the joint
    # iteration's oscillations; the first one on ties).
    def scored(
        entry: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]],
    ) -> tuple[float, Values]:
        one_hot = np.zeros(shape)
        one_hot[rows, entry[2]] = 1.0
        values = _values(prep, one_hot.ravel(), gamma, report, d0, inner_tol)
        qu = (values.q - xi * np.sqrt(values.var_q)).reshape(shape)
        return float(d0 @ qu[rows, entry[2]]), values

    candidates = outcome.cycle or [(outcome.q, outcome.var_q, outcome.action)]
    ranked = [(*scored(entry), entry) for entry in candidates]
    _, values, (q_flat, var_flat, action) = max(ranked, key=lambda item: item[0])
    pi = np.zeros(shape)
    pi[rows, action] = 1.0
    q = q_flat.reshape(shape)
    sigma_q = np.sqrt(var_flat).reshape(shape)
    v = (q - xi * sigma_q)[rows, action]
    guarantee = _evaluation(prep, values, report, d0)
    return _result(
        prep,
        q,
        sigma_q,
        pi,
        v,
        sigma_q[rows, action],
        xi,
        gamma,
        "diagonal-qm",
        "deterministic",
        outcome.status,
        outcome.residuals,
        mask,
        guarantee,
    )


def _result(
    prep: Prepared,
    q: NDArray[np.float64],
    sigma_q: NDArray[np.float64],
    pi: NDArray[np.float64],
    v: NDArray[np.float64],
    sigma_v: NDArray[np.float64],
    xi: float,
    gamma: float,
    method: Literal["full", "diagonal", "diagonal-qm"],
    policy_kind: Literal["stochastic", "deterministic"],
    status: Status,
    residuals: list[float],
    mask: NDArray[np.bool_],
    evaluation: Evaluation,
) -> SolveResult:
    return SolveResult(
        q=q.copy(),
        sigma_q=sigma_q.copy(),
        q_u=q - xi * sigma_q,
        policy=pi.copy(),
        v=v.copy(),
        sigma_v=sigma_v.copy(),
        xi=xi,
        gamma=gamma,
        method=method,
        policy_kind=policy_kind,
        converged=status == Status.CONVERGED,
        status=int(status),
        message=STATUS_MESSAGES[status],
        nit=len(residuals),
        residuals=np.asarray(residuals, dtype=np.float64),
        allowed=mask.copy(),
        confidence=_phi(xi),
        evaluation=evaluation,
    )
