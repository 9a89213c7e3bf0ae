"""DUIPI with Q-modification (DUIPI-QM, paper section 7.2).

The backup uses the *modified* value ``V(s) = (Q − ξσQ)(s, π(s))`` with π greedy on
``Q − ξσQ`` (lowest index on ties) and ``σV(s) = σQ(s, π(s))``; σQ follows the DUIPI update
of eqs. 27–28 with ``d = R + γV``. The resulting Q mixes rewards and uncertainties, so it is
no value function of π: :func:`~core.solvers.solve` reports the real Q/σQ of the chosen π in
its ``evaluation``.

Convergence: the paper keeps Q and σQ bounded "by choosing ξ + γ < 1", read here as
``|ξ| + γ < 1`` (docs/decisions.md#d7; a negative ξ adds ``|ξ|σ`` per backup). The condition is only
a heuristic, so divergence is detected rather than trusted: a run stops as diverged when Q or
σQ becomes non-finite or exceeds ``DIVERGENCE_FACTOR`` times the scale of the problem,
``(max |r| + max σ_one-step) / (1 − γ)``, which no convergent run approaches.

Residual of a sweep: ``max(‖Q' − Q‖∞, ‖σQ' − σQ‖∞)`` (value-iteration style).

Limit cycles: the iteration can also settle on a periodic orbit in which the greedy action
flips every sweep and the residual repeats instead of falling (the online RiverSwim loop
entered one from its ~10th step on, and ran every such solve to its sweep cap). A run
stops as oscillating once the greedy actions have repeated with a period
``2 ≤ p ≤ CYCLE_MAX_PERIOD`` over the last ``3p`` sweeps and the smallest residual of the
last ``p`` sweeps is within ``CYCLE_PROGRESS`` (relative) of the smallest of the ``p``
before; the iterates of the cycle are returned, and :func:`~core.solvers.solve` keeps the
cycle's policy with the best start value under the exact evaluation. (A converging run
whose greedy action flips between ties falls by far more than ``CYCLE_PROGRESS`` per
period, a diverging one grows by far more; period 1 with a constant residual is a drift,
which the divergence bound catches.)
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from core.solvers._evaluation import diagonal_pair_variance
from core.solvers._joint import greedy
from core.solvers._prepared import Prepared
from core.solvers._status import Status

__all__ = ["CYCLE_MAX_PERIOD", "CYCLE_PROGRESS", "DIVERGENCE_FACTOR", "QMOutcome", "run_qm"]

DIVERGENCE_FACTOR = 1e6
CYCLE_MAX_PERIOD = 8
CYCLE_PROGRESS = 1e-3


@dataclass(frozen=True, eq=False)
class QMOutcome:
    """Result of the DUIPI-QM iteration (internal).

    Attributes:
        q: Shape ``(n,)``; the modified Q.
        var_q: Shape ``(n,)``; its σQ².
        action: Shape ``(S,)``; the greedy action per state.
        status: Outcome code.
        residuals: Residual of every sweep.
        cycle: For a limit cycle, the ``(q, var_q, action)`` of each sweep of one period
            (the first entry is the returned iterate); empty otherwise.
    """

    q: NDArray[np.float64]
    var_q: NDArray[np.float64]
    action: NDArray[np.int64]
    status: Status
    residuals: list[float]
    cycle: list[tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]]


def _sigma_update(
    prep: Prepared, v: NDArray[np.float64], var_v: NDArray[np.float64], gamma: float
) -> NDArray[np.float64]:
    """Eq. 27 with ``d = R + γV``: ``c(Σpd² − Σp²d²) + Σp²σR² + γ² Σp² σV²``."""
    u = diagonal_pair_variance(prep, prep.extend(v), gamma)
    return np.asarray(u + gamma**2 * prep.P2.matvec(prep.extend(var_v)))


def run_qm(
    prep: Prepared,
    allowed: NDArray[np.bool_],
    *,
    xi: float,
    gamma: float,
    tol: float,
    max_iter: int,
    callback: Callable[[int, float], None] | None,
) -> QMOutcome:
    """Iterate DUIPI-QM from Q = σQ = 0 until the sweep residual is below ``tol``.

    Args:
        prep: The prepared estimate.
        allowed: Shape ``(S, A)``; allowed actions.
        xi: ξ.
        gamma: γ.
        tol: Sweep residual at which the run has converged.
        max_iter: Maximum number of sweeps.
        callback: Called as ``callback(sweep, residual)`` after every sweep.

    Returns:
        The outcome (the last finite iterate when the run diverged).
    """
    est = prep.estimate
    n_states, n_actions = allowed.shape
    q = np.zeros(est.n_pairs)
    var_q = np.zeros(est.n_pairs)
    one_step = diagonal_pair_variance(prep, np.zeros(n_states + 1), gamma)
    scale = np.max(np.abs(est.r_mean), initial=0.0) + np.sqrt(np.max(one_step, initial=0.0))
    bound = DIVERGENCE_FACTOR * max(float(scale) / (1.0 - gamma), 1.0)
    residuals: list[float] = []
    status = Status.MAX_ITERATIONS
    base = np.arange(n_states) * n_actions
    action = greedy(np.zeros(allowed.shape), allowed)
    recent: deque[tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]]
    recent = deque(maxlen=CYCLE_MAX_PERIOD)
    keys: deque[bytes] = deque(maxlen=3 * CYCLE_MAX_PERIOD)
    for sweep in range(1, max_iter + 1):
        qu = (q - xi * np.sqrt(var_q)).reshape(n_states, n_actions)
        action = greedy(qu, allowed)
        recent.append((q, var_q, action))
        keys.append(action.tobytes())
        # Every CYCLE_MAX_PERIOD sweeps: the test costs about a tenth of a sweep on small
        # problems, and a cycle found up to that many sweeps late costs only those sweeps.
        period = _cycle_period(keys, residuals) if sweep % CYCLE_MAX_PERIOD == 0 else 0
        if period:
            cycle = list(recent)[-period:]
            return QMOutcome(*cycle[0][:2], cycle[0][2], Status.OSCILLATING, residuals, cycle)
        rows = base + action
        v = qu.ravel()[rows]
        q_new = est.r_mean + gamma * prep.P.matvec(prep.extend(v))
        var_new = _sigma_update(prep, v, var_q[rows], gamma)
        residual = float(
            max(np.max(np.abs(q_new - q)), np.max(np.abs(np.sqrt(var_new) - np.sqrt(var_q))))
        )
        residuals.append(residual)
        if callback is not None:
            callback(sweep, residual)
        too_large = not (np.all(np.isfinite(q_new)) and np.all(np.isfinite(var_new)))
        too_large = too_large or max(np.max(np.abs(q_new)), np.sqrt(np.max(var_new))) > bound
        if too_large:
            status = Status.DIVERGED
            break
        q, var_q = q_new, var_new
        if residual <= tol:
            status = Status.CONVERGED
            qu = (q - xi * np.sqrt(var_q)).reshape(n_states, n_actions)
            action = greedy(qu, allowed)
            break
    return QMOutcome(q, var_q, action, status, residuals, [])


def _cycle_period(keys: deque[bytes], residuals: list[float]) -> int:
    """The period of a limit cycle the iteration is on (module docstring), or 0.

    ``keys[k]`` is the greedy action vector (as bytes) before sweep
    ``len(residuals) − len(keys) + k + 1``; ``residuals`` holds the sweeps done so far.
    """
    for period in range(2, CYCLE_MAX_PERIOD + 1):
        if len(keys) < 3 * period or len(residuals) < 2 * period:
            break
        # Cheap test first: on most sweeps the action vector differs from p sweeps ago.
        if keys[-1] != keys[-1 - period]:
            continue
        window = list(keys)[-3 * period :]
        if window[: 2 * period] != window[period:] or len(set(window)) == 1:
            continue
        last = min(residuals[-period:])
        before = min(residuals[-2 * period : -period])
        if abs(last - before) <= CYCLE_PROGRESS * before:
            return period
    return 0
