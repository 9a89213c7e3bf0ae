"""Derivatives of the exact policy evaluations along moves of probability mass.

A direction j moves mass from row ``minus[j]`` to row ``plus[j]`` of the same state σ_j:
``δπ = e_plus − e_minus``. Both functions return ``(dQ, dσQ²)`` of shape ``(n, m)`` (or
rows of it), the derivatives of the evaluation of a fixed π along the m directions; the
joint iteration's Newton steps on the indifference equations use them (``_joint``). Both
are tested against central differences of the evaluations.

Common to both: ``V = W Π r`` with ``W = (I − γ Π P)⁻¹``, so ``δV = W e_σ ΔQ_σ`` with
``ΔQ_σ = Q(plus) − Q(minus)``, and ``δQ = γ P δV``.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from core.solvers._evaluation import Values, full_pair_variance, policy_inverse, solve_columns
from core.solvers._prepared import Operator, Prepared

__all__ = ["diagonal_sensitivity", "full_sensitivity"]

# Largest row block of G = γ P W formed at once by full_sensitivity (at 8000 states and
# thousands of mixed states G[rows] alone would take several hundred MB).
_BLOCK_BYTES = 64 * 2**20


def _mean_directions(
    prep: Prepared, values: Values, plus: NDArray[np.int64], minus: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
    """States σ_j, column indices, and ``ΔQ_j = Q(plus_j) − Q(minus_j)``."""
    return prep.state_of_row[plus], np.arange(plus.size), values.q[plus] - values.q[minus]


def _extend_rows(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Append the terminal state's zero row, ``(S, m) -> (S+1, m)``."""
    return np.vstack([x, np.zeros((1, x.shape[1]))])


def _rows(op: Operator, rows: NDArray[np.int64], x: NDArray[np.float64]) -> NDArray[np.float64]:
    """``op[rows] @ x`` for ``x`` of shape ``(S+1, k)``: only the selected rows are formed."""
    sub = sp.csr_array(op.sparse[rows])
    return np.asarray(sub @ x) + np.outer(op.row_weight[rows], op.col_support @ x)


def _pi2_per_state(
    prep: Prepared, pi: NDArray[np.float64], need: NDArray[np.int64], x: NDArray[np.float64]
) -> NDArray[np.float64]:
    """``Σ_a π(s,a)² x(s,a)`` per state, for ``x`` given on the sorted rows ``need``: (S, m).

    Both variances weigh δU so (δσV²'s right-hand side, δD), which is why δU is only formed
    at ``rows`` and where π > 0: (k, m) arrays instead of (n, m).
    """
    weigh = sp.csr_array(
        (pi[need] ** 2, (prep.state_of_row[need], np.arange(need.size))),
        shape=(prep.n_states, need.size),
    )
    return np.asarray(weigh @ x)


def diagonal_sensitivity(
    prep: Prepared,
    pi: NDArray[np.float64],
    gamma: float,
    values: Values,
    plus: NDArray[np.int64],
    minus: NDArray[np.int64],
    rows: NDArray[np.int64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Derivatives of the DUIPI evaluation's Q and σQ² at ``rows`` (see the module docstring).

    Differentiating the fixed point of eqs. 26–30 for a fixed π
    (``V = Π Q``, ``Q = r + γ P V``, ``σV² = Π² σQ²``, ``σQ² = U(V) + γ² P2 σV²``) gives

        δV = W₁ (δΠ Q),                    δQ = γ P δV,
        δU = c ∘ (2γ (PR − P2R) δV + 2γ² (P − P2)(V ∘ δV)),
        δσV² = W₂ (δ(Π²) σQ² + Π² δU),     δσQ² = δU + γ² P2 δσV²,

    with ``W₁ = (I − γ Π P)⁻¹``, ``W₂ = (I − γ² Π² P2)⁻¹``, ``(δΠ Q)_s = Q(plus) − Q(minus)``
    and ``(δ(Π²) σQ²)_s = 2π(plus) σQ²(plus) − 2π(minus) σQ²(minus)``. (U is clipped at 0
    only against rounding: where its spread Σ p(1 − p) d² vanishes, so does its derivative.)

    Args:
        prep: The prepared estimate.
        pi: Shape ``(n,)``; the policy ``values`` belong to.
        gamma: γ.
        values: The diagonal evaluation of ``pi``.
        plus: Shape ``(m,)``; rows receiving mass.
        minus: Shape ``(m,)``; rows giving it, in the same states.
        rows: The rows of Q and σQ² to return.

    Returns:
        ``(dq, dvar_q)``, each of shape ``(len(rows), m)``.
    """
    s = prep.n_states
    est = prep.estimate
    state, cols, dq_move = _mean_directions(prep, values, plus, minus)
    rhs = np.zeros((s, plus.size))
    rhs[state, cols] = dq_move
    dv_ext = _extend_rows(solve_columns(prep, prep.P, pi, gamma, rhs, name="value"))
    v_ext = prep.extend(values.v)
    v_dv = v_ext[:, None] * dv_ext
    need = np.union1d(np.flatnonzero(pi > 0.0), rows)  # where δU is used (_pi2_per_state)
    du = 2.0 * gamma * (_rows(prep.PR, need, dv_ext) - _rows(prep.P2R, need, dv_ext))
    du += 2.0 * gamma**2 * (_rows(prep.P, need, v_dv) - _rows(prep.P2, need, v_dv))
    du *= est.cov_scale[need, None]
    rhs2 = _pi2_per_state(prep, pi, need, du)
    rhs2[state, cols] += 2.0 * (pi[plus] * values.var_q[plus] - pi[minus] * values.var_q[minus])
    dvar_v = solve_columns(prep, prep.P2, pi**2, gamma**2, rhs2, name="variance")
    at = np.searchsorted(need, rows)  # positions of ``rows`` in ``need``
    dq = gamma * _rows(prep.P, rows, dv_ext)
    dvar_q = du[at] + gamma**2 * _rows(prep.P2, rows, _extend_rows(dvar_v))
    return np.asarray(dq), np.asarray(dvar_q)


def full_sensitivity(
    prep: Prepared,
    pi: NDArray[np.float64],
    gamma: float,
    values: Values,
    plus: NDArray[np.int64],
    minus: NDArray[np.int64],
    rows: NDArray[np.int64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Derivatives of the full-matrix evaluation's Q and σQ² at ``rows`` (module docstring).

    With ``G = γ P W`` and ``g_i = G[i, s_i]`` the evaluation is (``_evaluation``)
    ``σQ²_i = U_i (1 + 2 π_i g_i) + Σ_s G_is² D_s``, ``D_s = Σ_a π_sa² U_sa``,
    ``U = c ∘ (Σp d² − q²) + Σp² σR²``. A move in state σ changes row σ of ``Π P`` by
    ``ΔP_σ = P[plus] − P[minus]``, hence ``δW = γ W e_σ ⊗ z`` with ``z = ΔP_σ W`` and
    ``δG = γ G[:, σ] ⊗ z`` (rank one), and

        δσQ²_i = δU_i (1 + 2 π_i g_i) + 2 U_i (δπ_i g_i + π_i γ G[i, σ] z[s_i])
                 + 2γ G[i, σ] Σ_s G_is z_s D_s + Σ_s G_is² δD_s,
        δU = c ∘ (2γ PR δV + 2γ² P (V ∘ δV) − 2 q ∘ δQ),
        δD_s = Σ_a π_sa² δU_sa + [s = σ] 2 (π U)(plus) − 2 (π U)(minus).

    Only the ``rows`` of G are formed (``len(rows) × S``), plus one ``W`` (``S × S``, the
    inverse the evaluation computed, reused from ``prep.inverse``) and a few ``S × m``
    products.

    Args:
        prep: The prepared estimate.
        pi: Shape ``(n,)``; the policy ``values`` belong to.
        gamma: γ.
        values: The full-matrix evaluation of ``pi``.
        plus: Shape ``(m,)``; rows receiving mass.
        minus: Shape ``(m,)``; rows giving it, in the same states.
        rows: The rows of Q and σQ² to return.

    Returns:
        ``(dq, dvar_q)``, each of shape ``(len(rows), m)``.
    """
    est = prep.estimate
    s = prep.n_states
    state, cols, dq_move = _mean_directions(prep, values, plus, minus)
    w = policy_inverse(prep, pi, gamma)
    w_ext = _extend_rows(w)
    dv_ext = _extend_rows(w[:, state] * dq_move)
    v_ext = prep.extend(values.v)
    u = full_pair_variance(prep, values.q, v_ext, gamma)
    need = np.union1d(np.flatnonzero(pi > 0.0), rows)  # where δU is used (_pi2_per_state)
    dq = gamma * _rows(prep.P, need, dv_ext)
    du = 2.0 * gamma * _rows(prep.PR, need, dv_ext)
    du += 2.0 * gamma**2 * _rows(prep.P, need, v_ext[:, None] * dv_ext)
    du = est.cov_scale[need, None] * (du - 2.0 * values.q[need, None] * dq)
    d = prep.per_state(pi**2 * u)
    dd = _pi2_per_state(prep, pi, need, du)
    dd[state, cols] += 2.0 * (pi[plus] * u[plus] - pi[minus] * u[minus])
    at = np.searchsorted(need, rows)  # positions of ``rows`` in ``need``
    # z_j = ΔP_σj W, (m, S): the sparse rows' difference times W, plus the rank-one part.
    z = _rows(prep.P, plus, w_ext) - _rows(prep.P, minus, w_ext)
    zd_t = (z * d[None, :]).T
    dvar_q = np.empty((rows.size, plus.size))
    # Rows of G in blocks of at most _BLOCK_BYTES (G[rows] alone is len(rows) × S).
    step = max(1, _BLOCK_BYTES // (8 * max(s, plus.size, 1)))
    for lo in range(0, rows.size, step):
        block = rows[lo : lo + step]
        g_rows = gamma * _rows(prep.P, block, w_ext)  # G[block], (k, S)
        row_state = prep.state_of_row[block]
        g_own = g_rows[np.arange(block.size), row_state][:, None]
        g_sigma = g_rows[:, state]  # G[block, σ_j], (k, m)
        dpi = (block[:, None] == plus[None, :]).astype(np.float64)
        dpi -= block[:, None] == minus[None, :]
        p_rows, u_rows = pi[block][:, None], u[block][:, None]
        out = du[at[lo : lo + step]] * (1.0 + 2.0 * p_rows * g_own)
        out += 2.0 * u_rows * (dpi * g_own + p_rows * gamma * g_sigma * z[:, row_state].T)
        out += 2.0 * gamma * g_sigma * (g_rows @ zd_t)
        out += (g_rows**2) @ dd
        dvar_q[lo : lo + step] = out
    return np.asarray(dq[at]), np.asarray(dvar_q)
