"""Argument checks of :func:`~core.solvers.solve` and :func:`~core.solvers.evaluate`.

Each check raises :class:`~core.errors.SolverError` saying what was expected and what was
found, with the offending argument in ``fields``.
"""

from __future__ import annotations

import math
from collections.abc import Collection

import numpy as np
from numpy.typing import ArrayLike, NDArray

from core.errors import SolverError
from core.estimate import Estimate
from core.solvers._evaluation import FULL_EVALUATION_MAX_STATES

__all__ = [
    "check_choice",
    "check_full_size",
    "check_gamma",
    "check_max_iter",
    "check_policy",
    "check_tol",
    "check_xi",
    "default_allowed",
    "resolve_allowed",
    "resolve_start",
]

# Rows of a policy must sum to 1 within this (it absorbs float rounding of user tables).
_ROW_SUM_ATOL = 1e-9


def check_gamma(gamma: float) -> float:
    """γ must lie in the open interval (0, 1)."""
    if not (isinstance(gamma, int | float) and 0.0 < gamma < 1.0):
        msg = f"gamma must lie in the open interval (0, 1), got {gamma!r}"
        raise SolverError(msg, argument="gamma", found=repr(gamma))
    return float(gamma)


def check_xi(xi: float) -> float:
    """ξ must be a finite number."""
    if not (isinstance(xi, int | float) and math.isfinite(xi)):
        msg = f"xi must be a finite number, got {xi!r}"
        raise SolverError(msg, argument="xi", found=repr(xi))
    return float(xi)


def check_tol(tol: float) -> float:
    """The tolerance must be a positive finite number."""
    if not (isinstance(tol, int | float) and math.isfinite(tol) and tol > 0.0):
        msg = f"tol must be a positive finite number, got {tol!r}"
        raise SolverError(msg, argument="tol", found=repr(tol))
    return float(tol)


def check_max_iter(max_iter: int | None, default: int) -> int:
    """``max_iter`` is ``None`` (use ``default``) or an integer ≥ 1."""
    if max_iter is None:
        return default
    if isinstance(max_iter, bool) or not isinstance(max_iter, int) or max_iter < 1:
        msg = f"max_iter must be an integer of at least 1, got {max_iter!r}"
        raise SolverError(msg, argument="max_iter", found=repr(max_iter))
    return max_iter


def check_choice(name: str, value: object, choices: Collection[str]) -> None:
    """``value`` must be one of ``choices``."""
    if value not in choices:
        listed = ", ".join(repr(c) for c in choices)
        msg = f"{name} must be one of {listed}, got {value!r}"
        raise SolverError(msg, argument=name, found=repr(value))


def check_full_size(estimate: Estimate, what: str) -> None:
    """The full-matrix evaluation is limited to ``FULL_EVALUATION_MAX_STATES`` states."""
    if estimate.n_states > FULL_EVALUATION_MAX_STATES:
        msg = (
            f"{what} needs S <= {FULL_EVALUATION_MAX_STATES} states (dense S×S work within "
            f"~2 GB), got S = {estimate.n_states}; use the diagonal method or evaluation"
        )
        raise SolverError(
            msg, argument=what, found=estimate.n_states, limit=FULL_EVALUATION_MAX_STATES
        )


def default_allowed(estimate: Estimate) -> NDArray[np.bool_]:
    """The supported actions of every state; all actions in a state with none supported.

    A state that the data supports for no action still needs a policy row; allowing every
    action there (rather than none) keeps π a distribution, and the report layer warns.
    """
    allowed = np.asarray(estimate.supported, dtype=bool).reshape(
        estimate.n_states, estimate.n_actions
    )
    allowed = allowed.copy()
    allowed[~allowed.any(axis=1)] = True
    return allowed


def resolve_allowed(estimate: Estimate, allowed: ArrayLike | None) -> NDArray[np.bool_]:
    """Validate ``allowed`` (shape ``(S, A)``, ≥ 1 action per state) or build the default."""
    if allowed is None:
        return default_allowed(estimate)
    mask = np.asarray(allowed)
    expected = (estimate.n_states, estimate.n_actions)
    if mask.shape != expected:
        msg = f"allowed must have shape (S, A) = {expected!r}, got {mask.shape!r}"
        raise SolverError(msg, argument="allowed", expected=expected, found=mask.shape)
    if mask.dtype != np.bool_:
        msg = f"allowed must be a boolean array, got dtype {mask.dtype.name!r}"
        raise SolverError(msg, argument="allowed", found=mask.dtype.name)
    empty = np.flatnonzero(~mask.any(axis=1))
    if empty.size:
        msg = (
            "allowed must allow at least one action in every state, "
            f"found none in state {int(empty[0])} ({empty.size} state(s) in all)"
        )
        raise SolverError(msg, argument="allowed", found=[int(s) for s in empty[:10]])
    return mask.copy()


def resolve_start(estimate: Estimate, start: ArrayLike | None) -> NDArray[np.float64]:
    """Validate the start distribution d0 (shape ``(S,)``, ≥ 0, sum 1) or default to uniform."""
    n_states = estimate.n_states
    if start is None:
        return np.full(n_states, 1.0 / n_states)
    d0 = np.asarray(start, dtype=np.float64)
    if d0.shape != (n_states,):
        msg = f"start must have shape (S,) = ({n_states},), got {d0.shape!r}"
        raise SolverError(msg, argument="start", expected=(n_states,), found=d0.shape)
    if not np.all(np.isfinite(d0)) or d0.min() < 0.0:
        msg = f"start must be finite and non-negative, found minimum {float(np.min(d0))!r}"
        raise SolverError(msg, argument="start", found=float(np.min(d0)))
    total = float(d0.sum())
    if abs(total - 1.0) > _ROW_SUM_ATOL:
        msg = f"start must sum to 1, got a sum of {total!r}"
        raise SolverError(msg, argument="start", found=total)
    return d0


def check_policy(
    estimate: Estimate, policy: ArrayLike, argument: str = "policy"
) -> NDArray[np.float64]:
    """A policy table: shape ``(S, A)``, finite, ≥ 0, rows summing to 1.

    ``argument`` names the checked argument in the error (``policy``, ``initial_policy``).
    """
    pi = np.asarray(policy, dtype=np.float64)
    expected = (estimate.n_states, estimate.n_actions)
    if pi.shape != expected:
        msg = f"{argument} must have shape (S, A) = {expected!r}, got {pi.shape!r}"
        raise SolverError(msg, argument=argument, expected=expected, found=pi.shape)
    if not np.all(np.isfinite(pi)) or pi.min() < 0.0:
        msg = f"{argument} must be finite and non-negative, found minimum {float(np.min(pi))!r}"
        raise SolverError(msg, argument=argument, found=float(np.min(pi)))
    sums = pi.sum(axis=1)
    bad = np.flatnonzero(np.abs(sums - 1.0) > _ROW_SUM_ATOL)
    if bad.size:
        s = int(bad[0])
        msg = f"{argument} rows must sum to 1, row {s} sums to {float(sums[s])!r}"
        raise SolverError(msg, argument=argument, found=float(sums[s]), state=s)
    return pi
