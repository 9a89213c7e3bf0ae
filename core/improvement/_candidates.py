"""Candidate policies for SigmaQ's improvement method: Π≤b-SPIBB and Approx-Soft-SPIBB ladders.

Π≤b-SPIBB (Laroche, Trichelair & Tachet des Combes, ICML 2019, section 3.3): a pair seen fewer
than N∧ times is *bootstrapped* — the new policy may give it at most the behaviour's
probability π_b(a|s) — and the rest of each cell's probability goes greedily to the best
actions under the model. Policy iteration within that constrained set converges to its
optimum on the model. A larger N∧ stays closer to the operators (``N∧ = ∞`` is π_b itself).

Approx-Soft-SPIBB (:mod:`~core.improvement.soft_spibb`) moves away from π_b within an error
budget ε per cell instead; a smaller ε stays closer (``ε = 0`` is π_b).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from core import Estimate
from core.improvement._adjoint import policy_q
from core.improvement.soft_spibb import approx_soft_spibb_step

__all__ = ["constrained_greedy", "constrained_iteration", "soft_spibb_policy", "spibb_policy"]

_MAX_ITERATIONS = 200
_Q_TOL = 1e-9
"""Relative change of Q at which Soft-SPIBB's policy iteration stops (its steps need not
reach an exact fixed point: the projection moves real-valued mass)."""


def constrained_greedy(
    q: NDArray[np.float64], behaviour: NDArray[np.float64], bootstrapped: NDArray[np.bool_]
) -> NDArray[np.float64]:
    """The Π≤b-SPIBB greedy step: the best policy with ``π ≤ π_b`` on bootstrapped pairs.

    Per cell, actions are taken in decreasing Q (ties: lowest index first); a bootstrapped
    action receives at most its behaviour probability, any other all that is left.

    Args:
        q: Shape ``(S, A)``; action values.
        behaviour: Shape ``(S, A)``; π_b, rows summing to 1.
        bootstrapped: Shape ``(S, A)``; pairs seen fewer than N∧ times.

    Returns:
        Shape ``(S, A)``; rows sum to 1 (a cell with every pair bootstrapped keeps π_b).
    """
    s, a = q.shape
    order = np.argsort(-q, axis=1, kind="stable")
    rows = np.arange(s)
    cap = np.where(bootstrapped, behaviour, np.inf)
    out = np.zeros((s, a))
    left = np.ones(s)
    for k in range(a):
        col = order[:, k]
        take = np.minimum(cap[rows, col], left)
        out[rows, col] = take
        left = left - take
    # Rounding can leave a few ulps (the behaviour's row sums); they go to the cell's best action.
    out[rows, order[:, 0]] += left
    return out


def spibb_policy(
    estimate: Estimate,
    behaviour: NDArray[np.float64],
    bootstrapped: NDArray[np.bool_],
    *,
    gamma: float,
) -> NDArray[np.float64]:
    """Π≤b-SPIBB by policy iteration on the model, starting from the behaviour policy.

    Args:
        estimate: The fitted model.
        behaviour: Shape ``(S, A)``; π_b.
        bootstrapped: Shape ``(S, A)``; pairs whose probability may not exceed π_b's.
        gamma: Discount in (0, 1).

    Returns:
        Shape ``(S, A)``; the constrained policy-iteration fixed point (or the last iterate
        after ``_MAX_ITERATIONS`` evaluations, which a stochastic tie can cause).
    """
    return constrained_iteration(
        lambda policy: policy_q(estimate, policy, gamma=gamma), behaviour, bootstrapped
    )


def constrained_iteration(
    q_of: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    behaviour: NDArray[np.float64],
    bootstrapped: NDArray[np.bool_],
) -> NDArray[np.float64]:
    """Π≤b-SPIBB policy iteration from π_b, evaluating with ``q_of`` (policy → Q, ``(S, A)``).

    Returns:
        Shape ``(S, A)``; the fixed point, or the last iterate after ``_MAX_ITERATIONS``.
    """
    policy = behaviour
    for _ in range(_MAX_ITERATIONS):
        new = constrained_greedy(q_of(policy), behaviour, bootstrapped)
        if np.array_equal(new, policy):
            break
        policy = new
    return policy


def soft_spibb_policy(
    estimate: Estimate,
    behaviour: NDArray[np.float64],
    errors: NDArray[np.float64],
    epsilon: float,
    *,
    gamma: float,
) -> NDArray[np.float64]:
    """Approx-Soft-SPIBB (:mod:`~core.improvement.soft_spibb`) by policy iteration on the model.

    The same projection as the reference method, on SigmaQ's model instead of the
    maximum-likelihood one; with ``alpha = 0`` and every pair tried the two models coincide,
    and so do the policies (tested).

    Args:
        estimate: The fitted model.
        behaviour: Shape ``(S, A)``; π_b.
        errors: Shape ``(S, A)``; the pair errors ``e(s, a)`` (:func:`pair_errors`).
        epsilon: The error budget ε ≥ 0 per cell.
        gamma: Discount in (0, 1).

    Returns:
        Shape ``(S, A)``; the policy-iteration fixed point (or the last iterate after
        ``_MAX_ITERATIONS`` evaluations).
    """
    policy = np.array(behaviour, dtype=np.float64)
    q_old = np.full(policy.shape, np.inf)
    for _ in range(_MAX_ITERATIONS):
        q = policy_q(estimate, policy, gamma=gamma)
        if np.max(np.abs(q - q_old)) <= _Q_TOL * max(1.0, float(np.max(np.abs(q)))):
            break
        policy = approx_soft_spibb_step(q, policy, behaviour, errors, epsilon)
        q_old = q
    return policy
