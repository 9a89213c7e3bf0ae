"""First-order (delta-method) moments of start-distribution values by one adjoint solve.

For a policy π the start-distribution value ``V(d0) = d0ᵀ V^π`` depends on every pair's
transition row ``p(·|s, a)`` and mean rewards ``R(s, a, ·)``. Its gradient with respect to the
row of pair (s, a) is ``w(s, a) · d`` with ``d_k = R(s, a, k) + γ V^π(k)`` and the weight
``w(s, a) = g(s) π(a|s)``, where ``g = d0ᵀ (I − γ P_π)⁻¹`` is the discounted occupancy of the
start distribution (one *adjoint* solve). The posterior covariance is block diagonal per pair
(``Cov(p) = c (diag p − p pᵀ)``, rewards independent), so

    Var V(d0) = Σ_(s,a) w² · [c (Σ_k p_k d_k² − (Σ_k p_k d_k)²) + Σ_k p_k² σR_k²],

which is exactly the full-matrix start-state variance ``d0ᵀ M U Mᵀ d0`` of appendix eqs. 41–42,
in O(nnz) work beyond two sparse solves instead of an O(S³) inverse.

For the improvement ``ΔV = V^π(d0) − V^πb(d0)`` on the *same* model, the gradient at pair
(s, a) is the successor vector ``x = w_π d^π − w_b d^b``; its block sum is computed from the
estimate's operators without forming x (``Σ p d^π d^b = Σ p R² + γ Σ p R (V^π + V^b) + γ² Σ p
V^π V^b``), so the rank-one prior part of a Dirichlet estimate is never densified.

The behaviour policy is itself estimated from the log (``π̂_b(a|s) = n(s, a)/n(s)``, multinomial
covariance ``(diag π̂ − π̂ π̂ᵀ)/n(s)`` per cell). Its error enters ΔV through ``−V^πb``
(gradient ``−g_b(s) Q^b(s, a)``) and, in cells where the new policy *defers to the operators*
(hands control back to them, so the true π_b acts there), through ``+g_π(s) Q^π(s, a)``. In
the other cells the new policy is a fixed table and carries no estimation error of its own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from core import Estimate
from core.improvement._linear import PolicySystem

__all__ = [
    "ImprovementMoments",
    "PolicyValues",
    "cross_moment",
    "improvement_moments",
    "policy_q",
    "policy_values",
    "start_variance",
]


@dataclass(frozen=True, eq=False)
class PolicyValues:
    """A policy's mean values on the model and the occupancy of the start distribution.

    Attributes:
        policy: Shape ``(S, A)``; the policy evaluated.
        v: Shape ``(S,)``; ``V^π`` (reward units per episode, discounted).
        q: Shape ``(S*A,)``; ``Q^π`` per row ``s*A + a``.
        occupancy: Shape ``(S,)``; ``g = d0ᵀ (I − γ P_π)⁻¹`` (discounted visits, sums to
            ``1/(1−γ)`` when no episode terminates).
        start_value: ``d0ᵀ V^π``.
    """

    policy: NDArray[np.float64]
    v: NDArray[np.float64]
    q: NDArray[np.float64]
    occupancy: NDArray[np.float64]
    start_value: float

    @property
    def weight(self) -> NDArray[np.float64]:
        """Shape ``(S*A,)``; ``w(s, a) = g(s) π(a|s)``, the discounted pair occupancy."""
        return np.asarray((self.occupancy[:, None] * self.policy).ravel())


@dataclass(frozen=True, eq=False)
class ImprovementMoments:
    """First-order moments of ``ΔV = V^π(d0) − V^πb(d0)`` on one model.

    Attributes:
        expected: ``d0ᵀ (V^π − V^πb)`` on the model.
        variance: First-order Var ΔV: the model's part plus the behaviour estimate's part.
        pair_variance: Shape ``(S, A)``; each pair's contribution to the model's part
            (where more data on that pair would shrink σ(ΔV) the most).
        behaviour_variance: Shape ``(S,)``; each cell's contribution through the estimate
            π̂_b (0 where the caller gave no behaviour counts).
        new: The new policy's values.
        old: The behaviour policy's values.
    """

    expected: float
    variance: float
    pair_variance: NDArray[np.float64]
    behaviour_variance: NDArray[np.float64]
    new: PolicyValues
    old: PolicyValues

    @property
    def sigma(self) -> float:
        """σ(ΔV), the square root of :attr:`variance`."""
        return float(np.sqrt(self.variance))


def policy_values(
    estimate: Estimate, policy: NDArray[np.float64], *, gamma: float, start: NDArray[np.float64]
) -> PolicyValues:
    """``V^π``, ``Q^π`` and the start occupancy ``g`` of ``policy`` on the model's means.

    Args:
        estimate: The fitted model.
        policy: Shape ``(S, A)``; rows summing to 1.
        gamma: Discount in (0, 1).
        start: Shape ``(S,)``; the start distribution d0.

    Returns:
        The values (two sparse solves with ``I − γ P_π``: the value and the adjoint one).
    """
    s = estimate.n_states
    system = PolicySystem.of(estimate, policy, gamma)
    r_pi = (policy.ravel() * estimate.r_mean).reshape(s, -1).sum(axis=1)
    v = system.solve(r_pi, transpose=False)
    g = system.solve(np.asarray(start, dtype=np.float64), transpose=True)
    q = estimate.r_mean + gamma * estimate.P.matvec(_extend(v))
    return PolicyValues(policy, v, np.asarray(q), g, float(start @ v))


def policy_q(
    estimate: Estimate, policy: NDArray[np.float64], *, gamma: float
) -> NDArray[np.float64]:
    """``Q^π`` of shape ``(S, A)`` on the model's means (one sparse solve, no occupancy)."""
    s = estimate.n_states
    system = PolicySystem.of(estimate, policy, gamma)
    v = system.solve((policy.ravel() * estimate.r_mean).reshape(s, -1).sum(axis=1), transpose=False)
    q = estimate.r_mean + gamma * estimate.P.matvec(_extend(v))
    return np.asarray(q).reshape(s, -1)


def _extend(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.append(v, 0.0)


def cross_moment(
    estimate: Estimate, v1: NDArray[np.float64], v2: NDArray[np.float64], gamma: float
) -> NDArray[np.float64]:
    """``Σ_k p_k d1_k d2_k`` per row with ``d = R + γ V`` (``V`` terminal-extended)."""
    e1, e2 = _extend(v1), _extend(v2)
    return np.asarray(
        estimate.r2_mean
        + gamma * estimate.PR.matvec(e1 + e2)
        + gamma**2 * estimate.P.matvec(e1 * e2)
    )


def improvement_moments(
    estimate: Estimate,
    policy: NDArray[np.float64],
    behaviour: NDArray[np.float64],
    *,
    gamma: float,
    start: NDArray[np.float64],
    behaviour_visits: NDArray[np.float64] | None = None,
    deferred: NDArray[np.bool_] | None = None,
    old: PolicyValues | None = None,
) -> ImprovementMoments:
    """E and first-order Var of ``ΔV = V^π(d0) − V^πb(d0)``, with per-pair contributions.

    Passing ``policy = behaviour`` with ``deferred`` all true (or without behaviour counts)
    gives ΔV = 0 and σ = 0 exactly (the same arrays enter both sides).

    Args:
        estimate: The fitted model (its covariance is block diagonal per pair).
        policy: Shape ``(S, A)``; the new policy π.
        behaviour: Shape ``(S, A)``; the (estimated) behaviour policy π̂_b.
        gamma: Discount in (0, 1).
        start: Shape ``(S,)``; the start distribution d0.
        behaviour_visits: Shape ``(S,)``; the transitions per cell that π̂_b was counted
            from. None: π̂_b is treated as known (no behaviour-estimate term).
        deferred: Shape ``(S,)``; cells where π defers to the operators (their true π_b acts
            there). None: no cell.
        old: The behaviour's :func:`policy_values` if already computed (same model, γ, d0).

    Returns:
        The moments; O(nnz) beyond four sparse solves (two per policy).
    """
    s, a = estimate.n_states, estimate.n_actions
    new = policy_values(estimate, policy, gamma=gamma, start=start)
    if old is None:
        old = policy_values(estimate, behaviour, gamma=gamma, start=start)
    w_new, w_old = new.weight, old.weight
    m_nn = cross_moment(estimate, new.v, new.v, gamma)
    m_oo = cross_moment(estimate, old.v, old.v, gamma)
    m_no = cross_moment(estimate, new.v, old.v, gamma)
    second = w_new**2 * m_nn + w_old**2 * m_oo - 2.0 * w_new * w_old * m_no
    first = w_new * new.q - w_old * old.q
    # c (Σ p x² − (Σ p x)²) ≥ 0 exactly; rounding can leave it a few ulps negative.
    spread = np.maximum(estimate.cov_scale * (second - first**2), 0.0)
    pair = spread + (w_new - w_old) ** 2 * estimate.p2_var_r
    cell = np.zeros(s)
    if behaviour_visits is not None:
        grad = -old.occupancy[:, None] * old.q.reshape(s, a)
        if deferred is not None:
            grad = grad + np.where(deferred[:, None], new.occupancy[:, None], 0.0) * new.q.reshape(
                s, a
            )
        mean = (behaviour * grad).sum(axis=1)
        var = (behaviour * (grad - mean[:, None]) ** 2).sum(axis=1)
        cell = var / np.maximum(behaviour_visits, 1.0)
    expected = new.start_value - old.start_value
    variance = float(pair.sum() + cell.sum())
    return ImprovementMoments(expected, variance, pair.reshape(s, a), cell, new, old)


def start_variance(
    estimate: Estimate, policy: NDArray[np.float64], *, gamma: float, start: NDArray[np.float64]
) -> tuple[float, float]:
    """``(E, Var)`` of the start-distribution value ``d0ᵀ V^π`` to first order.

    Equals the full-matrix start-state variance of :func:`core.solvers.evaluate` (appendix
    eqs. 41–42) in O(nnz) beyond two sparse solves.
    """
    values = policy_values(estimate, policy, gamma=gamma, start=start)
    w = values.weight
    m = cross_moment(estimate, values.v, values.v, gamma)
    spread = np.maximum(estimate.cov_scale * (m - values.q**2), 0.0)
    return values.start_value, float((w**2 * (spread + estimate.p2_var_r)).sum())
