"""Finite-horizon prediction: the model's expected truncated return and its first-order σ.

For a policy π and horizon ``h`` the model's truncated value is ``V_h(s) = E[Σ_{t<h} γ^t r_t]``
with ``V_0 = 0``, ``Q_τ = r̄ + γ P V_{τ−1}`` and ``V_τ = Σ_a π Q_τ`` (the terminal state keeps
value 0). A set of starts ``s_e`` with horizons ``h_e`` and weights ``w_e`` is predicted as
``Ĝ = Σ_e w_e V_{h_e}(s_e)``; a *contrast* ``Σ_j a_j Ĝ_j`` over several policies (``a = (1, −1)``
for ``ΔV = V^π − V^πb``) shares the same model, so its σ comes from one joint gradient.

σ (delta method). Write ``τ`` for the steps that remain *after* the current one. The
finite-horizon analogue of the adjoint occupancy is ``x_τ``, the discounted probability of
being in each cell with τ steps to go, summed over the starts:
``x_{τ} = γ (P_π)ᵀ x_{τ+1} + Σ_{e: h_e − 1 = τ} w_e δ_{s_e}`` (one product per τ), and
``m_r(τ) = x_τ(s_r) π(a_r|s_r)`` for row ``r = (s, a)``. Then ``Ĝ = Σ_τ Σ_r m_r(τ) r̄_r``, and the
derivative of Ĝ with respect to ``p_r(k)`` is ``g_r(k) = M_r R_rk + γ Y_r(k)`` with
``M_r = Σ_τ m_r(τ)`` and ``Y_r(k) = Σ_τ m_r(τ) V_τ(k)``. Cov(p_r) = ``c_r (diag p − p pᵀ)`` and
independent rewards give ``Var Ĝ = Σ_r c_r (Σ_k p g² − (Σ_k p g)²) + M_r² Σ_k p² σR²``
(the infinite-horizon formula of :mod:`core.solvers` with ``d = R + γV`` replaced by ``g``).
Everything is accumulated over τ in O(T_max · nnz): ``Σ p R Y`` and ``Σ p Y`` from one product
of PR and P with ``V_τ``, ``Σ p Y²`` over the stored entries from ``Y`` gathered at the entries.
The rank-one (Dirichlet prior) part ``w_r Σ_k c_k Y_r(k)²`` is ``m_rᵀ G m_r`` with the Gram
matrix ``G_{ττ'} = Σ_k c_k V_τ(k) V_τ'(k)`` of the value sequence; a factor ``G = L Lᵀ`` with
few columns (Gram–Schmidt to ``_GRAM_RTOL``: the sequence converges geometrically, so there
are few) gives ``m_rᵀ G m_r = ‖Z_r‖²``, ``Z_r = Σ_τ m_r(τ) L_τ`` accumulated like ``M_r``.
P is never dense.

Every ``V_τ`` is shifted by its mean over the cells before it enters the variance: ``g_r(k)``
then moves by a constant in k, which leaves the variance exactly unchanged but keeps the
difference ``Σ p g² − (Σ p g)²`` free of the cancellation that a reward offset would cause.

Memory: the value sequences, ``(T_max + 1) · (S + 1)`` floats per policy, and the
occupancy accumulators, a few ``S·A``-vectors plus ``S·A × k`` for the Gram factor.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from core.errors import SolverError
from core.estimate import Estimate

__all__ = ["Prediction", "logged_values", "predict", "value_sequence"]

_GRAM_RTOL = 1e-12
_BLOCK_FLOATS = 8_000_000  # 64 MB of occupancies per block of steps
_POLICY_ATOL = 1e-9


@dataclass(frozen=True, eq=False)
class Prediction:
    """The model's prediction of a (contrast of) truncated returns from given starts.

    Attributes:
        per_start: Shape ``(E,)``; ``Σ_j a_j V^{π_j}_{h_e}(s_e)`` for every start.
        mean: ``Σ_e w_e per_start[e]`` (the weights default to ``1/E``).
        sigma: First-order posterior standard deviation of ``mean`` (delta method).
    """

    per_start: NDArray[np.float64]
    mean: float
    sigma: float


def _check_gamma(gamma: float) -> float:
    if not 0.0 < gamma < 1.0:
        msg = f"the discount γ must lie in (0, 1), got {gamma!r}"
        raise SolverError(msg, gamma=gamma)
    return float(gamma)


def _flat_policy(estimate: Estimate, policy: ArrayLike) -> NDArray[np.float64]:
    pi = np.asarray(policy, dtype=np.float64)
    shape = (estimate.n_states, estimate.n_actions)
    if pi.shape != shape:
        msg = f"a policy must have shape (S, A) = {shape}, got {pi.shape}"
        raise SolverError(msg, expected=list(shape), found=list(pi.shape))
    if not np.all(np.isfinite(pi)) or pi.min() < 0.0 or np.abs(pi.sum(axis=1) - 1).max() > 1e-6:
        msg = "a policy's rows must be probability distributions (≥ 0, summing to 1)"
        raise SolverError(msg)
    return pi.ravel()


def _state_of_row(estimate: Estimate) -> NDArray[np.int64]:
    return np.repeat(np.arange(estimate.n_states, dtype=np.int64), estimate.n_actions)


def value_sequence(
    estimate: Estimate, policy: ArrayLike, gamma: float, horizon: int
) -> NDArray[np.float64]:
    """The model's truncated values ``V_0 .. V_horizon`` of a policy.

    Args:
        estimate: The fitted model.
        policy: Shape ``(S, A)``; ``π(a|s)``.
        gamma: Discount γ in (0, 1).
        horizon: Largest horizon ``T ≥ 0``.

    Returns:
        Shape ``(T + 1, S + 1)``; row τ is ``V_τ`` (reward units), column S the terminal
        state (always 0).
    """
    gamma = _check_gamma(gamma)
    pi = _flat_policy(estimate, policy)
    return _values(estimate, pi, gamma, int(horizon))


def _values(
    estimate: Estimate, pi: NDArray[np.float64], gamma: float, horizon: int
) -> NDArray[np.float64]:
    s, a = estimate.n_states, estimate.n_actions
    out = np.zeros((horizon + 1, s + 1))
    for tau in range(1, horizon + 1):
        q = estimate.r_mean + gamma * estimate.P.matvec(out[tau - 1])
        out[tau, :s] = (pi * q).reshape(s, a).sum(axis=1)
    return out


def logged_values(
    estimate: Estimate,
    policy: ArrayLike,
    gamma: float,
    state: ArrayLike,
    action: ArrayLike,
    remaining: ArrayLike,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The model's ``Q_τ(s, a)`` and ``V_τ(s)`` at logged steps with τ steps to go (this one too).

    The control variates of the doubly robust estimator (:mod:`core.validation._offpolicy`).

    Args:
        estimate: The fitted model.
        policy: Shape ``(S, A)``; the evaluated policy π.
        gamma: Discount γ in (0, 1).
        state: Shape ``(N,)``; cells.
        action: Shape ``(N,)``; actions.
        remaining: Shape ``(N,)``; steps to go ``τ ≥ 1`` from each step on.

    Returns:
        ``(q, v)``, both of shape ``(N,)``.
    """
    gamma = _check_gamma(gamma)
    pi = _flat_policy(estimate, policy)
    s = np.asarray(state, dtype=np.int64)
    act = np.asarray(action, dtype=np.int64)
    tau = np.asarray(remaining, dtype=np.int64)
    if tau.size == 0:
        return np.zeros(0), np.zeros(0)
    values = _values(estimate, pi, gamma, int(tau.max()))
    rows = s * estimate.n_actions + act
    q = np.empty(tau.size)
    # Q_τ at the needed rows only; one product with P per distinct τ.
    order = np.argsort(tau, kind="stable")
    bounds = np.flatnonzero(np.diff(tau[order])) + 1
    for group in np.split(order, bounds):
        backup = estimate.r_mean + gamma * estimate.P.matvec(values[tau[group[0]] - 1])
        q[group] = backup[rows[group]]
    return q, values[tau, s]


def predict(
    estimate: Estimate,
    policies: Sequence[ArrayLike],
    gamma: float,
    start: ArrayLike,
    horizon: ArrayLike,
    *,
    coefficients: Sequence[float] | None = None,
    weights: ArrayLike | None = None,
) -> Prediction:
    """The model's truncated return ``Σ_j a_j Σ_e w_e V^{π_j}_{h_e}(s_e)`` with its σ.

    Args:
        estimate: The fitted model (sparse plus rank-one operators; never densified).
        policies: Policies ``π_j``, each of shape ``(S, A)``.
        gamma: Discount γ in (0, 1).
        start: Shape ``(E,)``; start cells ``s_e``.
        horizon: Shape ``(E,)``; horizons ``h_e ≥ 0`` (steps).
        coefficients: ``a_j`` per policy (default 1 each); ``(1, −1)`` gives ``ΔV``.
        weights: Shape ``(E,)``; ``w_e`` (default ``1/E``).

    Returns:
        The prediction; see the module docstring for σ.

    Raises:
        SolverError: On bad γ, policies, starts or horizons (with the values found).
    """
    gamma = _check_gamma(gamma)
    pis = [_flat_policy(estimate, p) for p in policies]
    coef = np.ones(len(pis)) if coefficients is None else np.asarray(coefficients, float)
    s0 = np.asarray(start, dtype=np.int64)
    h = np.asarray(horizon, dtype=np.int64)
    n = s0.size
    w = np.full(n, 1.0 / max(n, 1)) if weights is None else np.asarray(weights, float)
    if coef.shape != (len(pis),) or h.shape != s0.shape or w.shape != s0.shape or s0.ndim != 1:
        msg = (
            f"need one coefficient per policy and starts, horizons, weights of one length; got "
            f"{coef.shape} for {len(pis)} policies and {s0.shape}, {h.shape}, {w.shape}"
        )
        raise SolverError(msg)
    if n and (s0.min() < 0 or s0.max() >= estimate.n_states or h.min() < 0):
        msg = f"starts must be cells in [0, {estimate.n_states}) and horizons ≥ 0"
        raise SolverError(msg)
    t_max = int(h.max(initial=0))
    values = [_values(estimate, pi, gamma, t_max) for pi in pis]
    per_start = np.zeros(n)
    for a_j, v in zip(coef, values, strict=True):
        per_start += a_j * v[h, s0]
    mean = float(w @ per_start)
    if t_max == 0:
        return Prediction(per_start, mean, 0.0)
    return Prediction(
        per_start, mean, math.sqrt(_variance(estimate, pis, coef, values, gamma, s0, h, w))
    )


def _variance(
    est: Estimate,
    pis: list[NDArray[np.float64]],
    coef: NDArray[np.float64],
    values: list[NDArray[np.float64]],
    gamma: float,
    s0: NDArray[np.int64],
    h: NDArray[np.int64],
    w: NDArray[np.float64],
) -> float:
    """``Var Ĝ`` of the contrast by the accumulation of the module docstring."""
    n_states = est.n_states
    t_max = values[0].shape[0] - 1
    row_state = _state_of_row(est)
    op = est.P
    entry_rows, entry_cols = op.entry_rows, op.indices
    p_t = sp.csr_array(op.sparse.T)
    # Successor values V_τ, τ = 0 .. T−1, each shifted by its mean over the cells (exact);
    # in place, as the caller is done with the values: one (T + 1)(S + 1) array per policy.
    shifted = []
    for v in values:
        v -= v[:, :n_states].mean(axis=1, keepdims=True)
        shifted.append(v[:t_max])
    factor = _gram_factor(shifted, op.col_support) if np.any(op.row_weight) else None
    injection = _injections(s0, h, w, n_states, t_max)

    n_rows = est.n_pairs
    big_m = np.zeros(n_rows)
    big_a = np.zeros(n_rows)
    big_b = np.zeros(n_rows)
    y_entries = np.zeros(entry_rows.size)
    z = np.zeros((n_rows, 0 if factor is None else factor.shape[1]))
    # The products with P, PR and the Gram factor take a block of steps at a time (BLAS-3
    # instead of one pass over the S·A rows per step); the occupancy itself is sequential.
    block = int(np.clip(_BLOCK_FLOATS // max(n_rows, 1), 1, 32))
    buffer = np.empty((block, n_rows))
    for j, (pi, a_j, v) in enumerate(zip(pis, coef, shifted, strict=True)):
        x = np.zeros(n_states)
        taus: list[int] = []
        for tau in range(t_max - 1, -1, -1):
            if tau < t_max - 1:
                flow = x[row_state] * pi
                x = gamma * (p_t @ flow + op.col_support * (op.row_weight @ flow))[:n_states]
            x += injection.get(tau, 0.0)
            m = buffer[len(taus)]
            np.multiply(a_j * x[row_state], pi, out=m)
            big_m += m
            y_entries += m[entry_rows] * v[tau][entry_cols]
            taus.append(tau)
            if len(taus) < block and tau > 0:
                continue
            occupancy, succ = buffer[: len(taus)], v[taus].T
            big_b += np.einsum("ij,ji->i", op.matvec(succ), occupancy)
            big_a += np.einsum("ij,ji->i", est.PR.matvec(succ), occupancy)
            if factor is not None:
                z += occupancy.T @ factor[j * t_max + np.array(taus)]
            taus = []
    sum_pg2 = big_m**2 * est.r2_mean + 2.0 * gamma * big_m * big_a
    sum_py2 = np.bincount(entry_rows, weights=op.data * y_entries**2, minlength=n_rows)
    if factor is not None:
        sum_py2 += op.row_weight * np.einsum("ij,ij->i", z, z)
    sum_pg2 += gamma**2 * sum_py2
    sum_pg = big_m * est.r_mean + gamma * big_b
    per_row = est.cov_scale * np.maximum(sum_pg2 - sum_pg**2, 0.0) + big_m**2 * est.p2_var_r
    return float(max(per_row.sum(), 0.0))


def _injections(
    s0: NDArray[np.int64], h: NDArray[np.int64], w: NDArray[np.float64], n_states: int, t_max: int
) -> dict[int, NDArray[np.float64]]:
    """Per τ = h_e − 1, the start weights ``Σ w_e δ_{s_e}`` that enter the occupancy there."""
    keep = h > 0
    tau = h[keep] - 1
    order = np.argsort(tau, kind="stable")
    tau, cells, weight = tau[order], s0[keep][order], w[keep][order]
    bounds = np.flatnonzero(np.diff(tau)) + 1
    return {
        int(tau[g[0]]): np.bincount(cells[g], weights=weight[g], minlength=n_states).astype(float)
        for g in np.split(np.arange(tau.size), bounds)
        if g.size and tau[g[0]] < t_max
    }


def _gram_factor(
    shifted: list[NDArray[np.float64]], col_support: NDArray[np.float64]
) -> NDArray[np.float64]:
    """``L`` with ``L Lᵀ = G``, ``G = V C Vᵀ`` over all (policy, τ) rows, to ``_GRAM_RTOL``.

    Gram–Schmidt over the rows (twice, for orthogonality in floating point): a row whose
    remainder is below ``_GRAM_RTOL`` of a bound on the largest row norm adds no basis
    vector. The sequences converge geometrically, so the basis stays small and this costs
    O(T · k · S), far less than a dense eigensolver of the (T × T) Gram matrix (figures:
    bench/README.md, "core.validation").
    """
    root = np.sqrt(col_support)
    n_rows = sum(v.shape[0] for v in shifted)
    largest = max(float(np.abs(v).max(initial=0.0)) for v in shifted)
    tol = _GRAM_RTOL * max(largest * float(np.linalg.norm(root)), 1e-300)
    basis: list[NDArray[np.float64]] = []
    coef = np.zeros((n_rows, 0))
    rows = (row for v in shifted for row in v)  # no stacked copy of the sequences
    for i, row in enumerate(rows):
        rest = row * root
        if basis:
            q = np.array(basis)
            proj = q @ rest
            rest -= proj @ q
            again = q @ rest
            rest -= again @ q
            coef[i] = proj + again
        norm = float(np.linalg.norm(rest))
        if norm > tol:
            basis.append(rest / norm)
            coef = np.hstack([coef, np.zeros((n_rows, 1))])
            coef[i, -1] = norm
    return coef
