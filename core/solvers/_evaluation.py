"""Exact evaluation of a fixed stochastic policy: Q^π with full-matrix or diagonal σQ^π.

Full matrix (appendix eqs. 41–42). With ``Π`` the ``(S, S·A)`` policy matrix, ``P`` the mean
transitions without the terminal column and ``M = (I − γ P Π)⁻¹``, the fixed point of
``C = D C Dᵀ`` restricted to Q is ``Cov(Q) = M U Mᵀ``, where ``U = D_QP Cov(P) D_QPᵀ +
D_QR Cov(R) D_QRᵀ`` is *diagonal* because Cov(P) and Cov(R) are block-diagonal per (s, a):
``U = c · (Σp d² − (Σp d)²) + Σp² σR²`` with ``d = R + γV``. By Woodbury
``M = I + G Π`` with ``W = (I_S − γ Π P)⁻¹`` and ``G = γ P W`` (``S·A × S``), hence

    σQ²_i = U_i + 2 G[i, s_i] π_i U_i + Σ_s G[i, s]² D_s,   D_s = Σ_a π(s, a)² U(s, a),

and ``Cov(V) = Π Cov(Q) Πᵀ = W diag(D) Wᵀ`` (because ``Π M = W Π``). Only ``W`` (S×S) and
row blocks of ``G`` are ever formed; ``P`` stays sparse plus rank one.

Diagonal (DUIPI, eqs. 27–30): ``σQ² = U_diag + γ² P2 σV²`` with ``σV² = Σ_a π² σQ²`` (eq. 30)
and ``U_diag = c · (Σp d² − Σp² d²) + Σp² σR²``. For a fixed π both lines are linear, so the
fixed point of the iteration is the solution of ``(I − γ² Π² P2) σV² = Π² U_diag``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.linalg.lapack
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from core.solvers._prepared import DENSE_SOLVE_MAX_STATES, Factorisation, Operator, Prepared

__all__ = [
    "FULL_EVALUATION_MAX_STATES",
    "ITERATIVE_MIN_STATES",
    "Values",
    "diagonal_pair_variance",
    "diagonal_values",
    "full_pair_variance",
    "full_values",
    "policy_inverse",
    "solve_columns",
]

# The full-matrix evaluation holds three dense S×S float64 arrays (I − γP_π, its inverse W
# and W·diag(√D) / W²) plus one 128 MB row block of P·W: at S = 8000 that is
# 3 · 512 MB + 128 MB ≈ 1.7 GB, inside the ~2 GB budget. Beyond it only the diagonal
# evaluation is available.
FULL_EVALUATION_MAX_STATES = 8000

_G_BLOCK_BYTES = 128 * 2**20

# Above this fill of the sparse LU (entries of L + U per S²) its solve for the identity is
# slower than LAPACK's dense inverse (BLAS-3 kernels against SuperLU's column-by-column
# triangular solves); the crossover figures are in bench/README.md, "Solver tuning".
_SPARSE_INVERSE_MAX_FILL = 0.05

# From this many states on, the diagonal method's policy systems are solved iteratively
# (:func:`_iterate`) instead of by sparse LU, whose fill grows with the grid's dimension
# (figures: bench/README.md, "Solver tuning"). Below it, the exact LU solve keeps the
# evaluation exact to rounding (what the tests against dense algebra check).
ITERATIVE_MIN_STATES = 20_000
_COLUMNS_RTOL = 1e-9

_gesv = scipy.linalg.lapack.dgesv


@dataclass(frozen=True, eq=False)
class Values:
    """Internal result of one exact policy evaluation (flat ``(S*A,)`` rows).

    Attributes:
        q: Shape ``(n,)``; Q^π.
        var_q: Shape ``(n,)``; σQ² (zeros when σ was not requested).
        v: Shape ``(S,)``; V^π.
        var_v: Shape ``(S,)``; σV².
        start_var: Variance of ``d0ᵀ V`` (0 without a start distribution).
        residual: ``‖V − Π(r + γ P V)‖∞`` of the linear solve.
    """

    q: NDArray[np.float64]
    var_q: NDArray[np.float64]
    v: NDArray[np.float64]
    var_v: NDArray[np.float64]
    start_var: float
    residual: float


def _backup(
    prep: Prepared, pi: NDArray[np.float64], v: NDArray[np.float64], gamma: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """Q = r + γ P V, the terminal-extended V, and the evaluation residual."""
    v_ext = prep.extend(v)
    q = prep.estimate.r_mean + gamma * prep.P.matvec(v_ext)
    residual = float(np.abs(v - prep.per_state(pi * q)).max())
    return q, v_ext, residual


def _second_moment(
    prep: Prepared, v_ext: NDArray[np.float64], v2_ext: NDArray[np.float64], gamma: float
) -> NDArray[np.float64]:
    """``Σ_k p_k d_k²`` per row, with ``d = R + γV`` (``v2_ext`` is ``v_ext²``)."""
    est = prep.estimate
    return np.asarray(
        est.r2_mean + 2.0 * gamma * prep.PR.matvec(v_ext) + gamma**2 * prep.P.matvec(v2_ext)
    )


def full_pair_variance(
    prep: Prepared, q: NDArray[np.float64], v_ext: NDArray[np.float64], gamma: float
) -> NDArray[np.float64]:
    """U of the full method per row: ``c·(Σp d² − q²) + Σp² σR²``, ``d = R + γV``, ``q = Σp d``.

    The Dirichlet part ``c·(Σp d² − (Σp d)²)`` is ≥ 0 exactly; rounding can make it a few
    ulps negative, which would poison the square roots downstream, hence the clip at 0.
    """
    est = prep.estimate
    spread = est.cov_scale * (_second_moment(prep, v_ext, v_ext**2, gamma) - q**2)
    return np.asarray(np.maximum(spread, 0.0) + est.p2_var_r)


def diagonal_pair_variance(
    prep: Prepared, v_ext: NDArray[np.float64], gamma: float
) -> NDArray[np.float64]:
    """U of DUIPI per row: ``c·(Σp d² − Σp² d²) + Σp² σR²`` with ``d = R + γV`` (eq. 27).

    ``Σp d² − Σp² d² = Σ p(1 − p) d² ≥ 0``; the rounding is clipped as in
    :func:`full_pair_variance`.
    """
    est = prep.estimate
    v2_ext = v_ext**2
    p2d2 = est.p2r2 + 2.0 * gamma * prep.P2R.matvec(v_ext) + gamma**2 * prep.P2.matvec(v2_ext)
    spread = est.cov_scale * (_second_moment(prep, v_ext, v2_ext, gamma) - p2d2)
    return np.asarray(np.maximum(spread, 0.0) + est.p2_var_r)


def full_values(
    prep: Prepared,
    pi: NDArray[np.float64],
    gamma: float,
    *,
    tol: float,
    start: NDArray[np.float64] | None = None,
    need_sigma: bool = True,
) -> Values:
    """Full-matrix evaluation of the flat policy ``pi`` (shape ``(S*A,)``).

    Cost O(S³ + nnz·S); only for ``S <= FULL_EVALUATION_MAX_STATES`` (the caller checks), so
    every solve is direct (``tol``, the accuracy of an iterative solve, does not arise).
    """
    est = prep.estimate
    s = prep.n_states
    r_pi = prep.per_state(pi * est.r_mean)
    if not need_sigma:
        v = _solve_policy_system(prep, prep.P, pi, gamma, r_pi, name="value", tol=tol)
        q, _, residual = _backup(prep, pi, v, gamma)
        return Values(q, np.zeros_like(q), v, np.zeros(s), 0.0, residual)
    w = policy_inverse(prep, pi, gamma)
    v = w @ r_pi
    q, v_ext, residual = _backup(prep, pi, v, gamma)
    u = full_pair_variance(prep, q, v_ext, gamma)
    d = prep.per_state(pi**2 * u)
    var_q = u * (1.0 + 2.0 * pi * _own_g(prep, w, gamma)) + _g2_times(prep, w, gamma, d)
    var_v = (w**2) @ d
    start_var = 0.0 if start is None else float(d @ (w.T @ start) ** 2)
    return Values(q, np.maximum(var_q, 0.0), v, var_v, start_var, residual)


def policy_inverse(prep: Prepared, pi: NDArray[np.float64], gamma: float) -> NDArray[np.float64]:
    """``W = (I − γ Π P)⁻¹`` as a dense ``(S, S)`` array, reused for the same π and γ.

    Where the sparse LU of the policy matrix's sparse part (SuperLU, COLAMD order) stores at
    most ``_SPARSE_INVERSE_MAX_FILL · S²`` entries in L + U (state-local data with few
    successors per pair), ``W`` is that LU's solution for the identity plus the
    Sherman–Morrison term of the rank-one prior part, which is exact; otherwise LAPACK's
    dense inverse. A sparse fill is cheaper than the dense inverse and gives the same ``W``
    to rounding; a dense fill is not, and the factorisation spent to find that out is paid
    once per solve (``prep.inverse.dense``). Figures: bench/README.md, "Solver tuning".
    """
    cache = prep.inverse
    entry = cache.entry
    if entry is not None and entry[1] == gamma and np.array_equal(entry[0], pi):
        return entry[2]
    # Drop the old W before the new one is allocated: one S×S inverse at a time.
    cache.entry = entry = None
    w = _sparse_inverse(prep, pi, gamma) if not cache.dense else None
    if w is None:
        cache.dense = True
        w = _dense_inverse(prep, pi, gamma)
    cache.entry = (pi.copy(), gamma, w)
    return w


def _sparse_inverse(
    prep: Prepared, pi: NDArray[np.float64], gamma: float
) -> NDArray[np.float64] | None:
    """W from the sparse LU and Sherman–Morrison, or None if the LU fills in too much."""
    s = prep.n_states
    if s <= DENSE_SOLVE_MAX_STATES:
        return None
    factors = _factorisation(prep, prep.P, pi, gamma)
    if factors.lu.L.nnz + factors.lu.U.nnz > _SPARSE_INVERSE_MAX_FILL * s * s:
        return None
    return factors.solve(np.eye(s))


def _factorisation(
    prep: Prepared, op: Operator, weight: NDArray[np.float64], factor: float
) -> Factorisation:
    """A new sparse LU of the policy system of ``op`` weighted by ``weight``."""
    sparse, u, c = prep.sparse_policy_matrix(op, weight)
    lu = _factorise(sparse, factor)
    a0_u = np.asarray(lu.solve(u), dtype=np.float64) if np.any(u) else None
    return Factorisation(op, weight.copy(), factor, lu, a0_u, c)


def _factorise(sparse: sp.csr_array, factor: float) -> spla.SuperLU:
    """SuperLU of ``I − factor · sparse`` without pivoting, ordered symmetrically.

    ``sparse`` is substochastic and ``factor < 1``, so every row of the matrix is strictly
    diagonally dominant (its diagonal exceeds the rest of the row by at least 1 − factor),
    and so is every symmetric permutation of it: Gaussian elimination needs no pivoting
    (growth factor at most 2). Symmetric mode keeps the diagonal as pivots, which is faster
    with the same values to rounding (bench/README.md, "Solver tuning").
    """
    s = sparse.shape[0]
    matrix = sp.csc_array(sp.eye_array(s, format="csc") - factor * sparse)
    return spla.splu(matrix, diag_pivot_thresh=0.0, options={"SymmetricMode": True})


def _dense_inverse(prep: Prepared, pi: NDArray[np.float64], gamma: float) -> NDArray[np.float64]:
    """``(I − γ Π P)⁻¹`` by LAPACK from the dense policy matrix, ``(S, S)``."""
    a_mat = np.eye(prep.n_states) - gamma * prep.dense_policy_matrix(prep.P, pi)
    return np.asarray(scipy.linalg.inv(a_mat, overwrite_a=True, check_finite=False))


def _own_g(prep: Prepared, w: NDArray[np.float64], gamma: float) -> NDArray[np.float64]:
    """``G[i, s_i]`` for every row i, with ``G = γ P W`` (shape ``(n,)``)."""
    # (P W)[i, s_i] = Σ_k P[i, k] W[k, s_i]: gather W's column s_i for the stored entries.
    op = prep.P
    s = prep.n_states
    row_state = prep.state_of_row[op.entry_row]
    keep = op.col < s
    vals = np.zeros(op.data.size)
    vals[keep] = op.data[keep] * w[op.col[keep], row_state[keep]]
    n = prep.n_states * prep.n_actions
    sparse_part = np.bincount(op.entry_row, weights=vals, minlength=n)
    low = op.col_support[:s] @ w  # (S,): Σ_k c_k W[k, s'] for every s'
    return np.asarray(gamma * (sparse_part + op.row_weight * low[prep.state_of_row]))


def _g2_times(
    prep: Prepared, w: NDArray[np.float64], gamma: float, d: NDArray[np.float64]
) -> NDArray[np.float64]:
    """``Σ_s G[i, s]² d_s`` for every row i, without forming G.

    With row i of P split as ``s_i + w_i c`` (sparse part, rank-one part) and
    ``Y = W diag(√d)``, the sum is ``γ² ‖(s_i + w_i c) Y‖²
    = γ² (‖s_i Y‖² + 2 w_i (s_i Y)·(c Y) + w_i² ‖c Y‖²)``: O(nnz·S + S²) work beyond W,
    and only the rows with stored entries are multiplied, in blocks of ``_G_BLOCK_BYTES``.
    """
    op = prep.P
    y = w * np.sqrt(d)[None, :]
    z = op.col_support[: prep.n_states] @ y
    norm2 = np.zeros(op.n_rows)
    cross = np.zeros(op.n_rows)
    rows, sub = prep.sparse_rows
    step = max(1, _G_BLOCK_BYTES // (8 * max(prep.n_states, 1)))
    for lo in range(0, rows.size, step):
        block = np.asarray(sub[lo : lo + step] @ y) if rows.size > step else np.asarray(sub @ y)
        norm2[rows[lo : lo + step]] = np.einsum("ij,ij->i", block, block)
        cross[rows[lo : lo + step]] = block @ z
    return np.asarray(gamma**2 * (norm2 + 2.0 * op.row_weight * cross + op.row_weight**2 * (z @ z)))


def _solve_policy_system(
    prep: Prepared,
    op: Operator,
    weight: NDArray[np.float64],
    factor: float,
    rhs: NDArray[np.float64],
    *,
    name: str,
    tol: float,
    sqrt_accuracy: bool = False,
) -> NDArray[np.float64]:
    """Solve ``(I − factor · Σ_a weight·op) x = rhs`` over the S non-terminal states.

    Small problems: dense LAPACK. Medium ones: the matrix is ``A₀ − factor·u cᵀ`` with
    ``A₀ = I − factor·sparse`` an M-matrix; a sparse LU of ``A₀`` (SuperLU, COLAMD order)
    and Sherman–Morrison for the rank-one part of a Dirichlet prior give the exact solution,
    far faster than value iteration or Krylov methods on a chain. Beyond
    ``ITERATIVE_MIN_STATES`` states: fixed-point iteration (see :func:`_iterate`), because
    the LU's fill grows with the dimension of the grid. Figures: bench/README.md, "Solver
    tuning".

    Args:
        prep: The prepared estimate (its ``warm`` cache holds the iteration's start).
        op: The operator to weight.
        weight: Shape ``(n,)``; per-row weights (π, or π² for the variance system).
        factor: γ or γ², below 1.
        rhs: Shape ``(S,)``.
        name: Key of this system in ``prep.warm``.
        tol: Accuracy of an iterative solve (absolute; see :func:`_iterate`).
        sqrt_accuracy: ``tol`` bounds the error of ``√x`` instead of ``x`` (variances,
            whose square roots are what the solvers use).
    """
    s = prep.n_states
    if s < ITERATIVE_MIN_STATES:
        return _solve_direct(prep, op, weight, factor, rhs, name=name)
    sparse, u, c = prep.sparse_policy_matrix(op, weight)
    x0 = prep.warm.get(name, np.zeros(s))
    x = _iterate(sparse, u, c, factor, rhs, x0, tol=tol, sqrt_accuracy=sqrt_accuracy)
    prep.warm[name] = x
    return x


def solve_columns(
    prep: Prepared,
    op: Operator,
    weight: NDArray[np.float64],
    factor: float,
    rhs: NDArray[np.float64],
    *,
    name: str,
) -> NDArray[np.float64]:
    """The policy system for several right-hand sides ``(S, k)``, without warm starts.

    Exact below ``ITERATIVE_MIN_STATES`` states (reusing the factorisation of the system
    ``name`` if the last one was for the same weights); beyond, iterated from 0 to
    ``_COLUMNS_RTOL`` of the largest possible entry, ``‖rhs‖∞ / (1 − factor)`` (what the
    derivatives of the evaluation need, which only steer Newton's method).
    """
    if prep.n_states < ITERATIVE_MIN_STATES:
        return _solve_direct(prep, op, weight, factor, rhs, name=name)
    sparse, u, c = prep.sparse_policy_matrix(op, weight)
    tol = _COLUMNS_RTOL * max(float(np.max(np.abs(rhs), initial=0.0)) / (1.0 - factor), 1e-300)
    return _iterate(sparse, u, c, factor, rhs, np.zeros_like(rhs), tol=tol, sqrt_accuracy=False)


def _solve_direct(
    prep: Prepared,
    op: Operator,
    weight: NDArray[np.float64],
    factor: float,
    rhs: NDArray[np.float64],
    *,
    name: str,
) -> NDArray[np.float64]:
    """The system of :func:`_solve_policy_system` solved exactly; ``rhs`` ``(S,)`` or ``(S, k)``.

    Dense LAPACK up to ``DENSE_SOLVE_MAX_STATES`` states, else sparse LU of the sparse part and
    Sherman–Morrison for the rank-one part. The LU is kept under ``name`` in
    ``prep.factors``: the derivatives of an evaluation solve the same two systems again.
    """
    s = prep.n_states
    if s <= DENSE_SOLVE_MAX_STATES:
        a_mat = prep.identity - factor * prep.dense_policy_matrix(op, weight)
        # LAPACK's gesv directly: numpy.linalg.solve's checks cost a good part of a small
        # evaluation (bench/README.md, "Solver tuning"). The matrix is strictly diagonally
        # dominant (I − γ·substochastic), so it is never singular.
        _, _, solution, info = _gesv(a_mat, rhs)
        if info != 0:
            msg = f"LAPACK gesv failed on a policy system (info = {info})"
            raise RuntimeError(msg)
        return np.asarray(solution, dtype=np.float64)
    cached = prep.factors.get(name)
    if (
        cached is None
        or cached.op is not op
        or cached.factor != factor
        or not np.array_equal(cached.weight, weight)
    ):
        cached = prep.factors[name] = _factorisation(prep, op, weight, factor)
    return cached.solve(rhs)


def _iterate(
    sparse: sp.csr_array,
    u: NDArray[np.float64],
    c: NDArray[np.float64],
    factor: float,
    rhs: NDArray[np.float64],
    x0: NDArray[np.float64],
    *,
    tol: float,
    sqrt_accuracy: bool,
) -> NDArray[np.float64]:
    """Iterate ``x ← rhs + factor (sparse x + u cᵀx)`` from ``x0`` to accuracy ``tol``.

    The policy matrix is substochastic (its rows sum to at most 1), so the map contracts by
    ``factor`` in the ∞-norm and converges from any start; started from the solution of the
    previous policy (the warm start), a policy-iteration step costs a few dozen sweeps
    instead of hundreds. Each sweep is one product with the ``(S, S)`` policy matrix, which
    stores about ``1/A`` of the model's entries.

    Stopping rule: for values, the sweep's change, which is the residual
    ``‖x − (rhs + factor·M x)‖∞`` of the iterate (the caller reports the residual of its
    backup, so the inexactness is never hidden); for variances (``sqrt_accuracy``), the
    change of ``√x`` times ``factor / (1 − factor)``, the geometric bound on the distance
    to the limit, so that σ is accurate to ``tol`` even though the caller cannot see it.
    The number of sweeps is bounded by the contraction (a NaN ends the loop at once).
    """
    x = np.asarray(x0, dtype=np.float64)
    has_low_rank = bool(np.any(u))
    # In exact arithmetic the change of x falls by ``factor`` per sweep, so it is below
    # ``needed`` after ``1 + log(needed / first) / log(factor)`` sweeps (for √x it suffices
    # that the change of x is below tol², as |√a − √b| ≤ √|a − b|); rounding can keep the
    # change above a tol below the noise floor, so that bound also ends the loop.
    target = tol * (1.0 - factor) / factor if sqrt_accuracy else tol
    needed = target**2 if sqrt_accuracy else target
    limit = None
    sweeps = 0
    diff = np.empty_like(x)
    while True:
        # In place where possible: at 10⁵ states the vector passes cost as much as the
        # product with the policy matrix.
        new = sparse @ x
        if has_low_rank:
            new += np.multiply.outer(u, c @ x)
        new *= factor
        new += rhs
        if sqrt_accuracy:
            np.subtract(np.sqrt(np.maximum(new, 0.0)), np.sqrt(np.maximum(x, 0.0)), out=diff)
            measured = max(float(diff.max(initial=0.0)), -float(diff.min(initial=0.0)))
        np.subtract(new, x, out=diff)
        change = max(float(diff.max(initial=0.0)), -float(diff.min(initial=0.0)))
        if not sqrt_accuracy:
            measured = change
        x = new
        sweeps += 1
        if not measured > target:  # converged, or NaN
            return x
        if limit is None:
            limit = 1 + math.log(needed / change) / math.log(factor) if change > needed else 1
        if sweeps > limit + 1:
            return x


def diagonal_values(
    prep: Prepared,
    pi: NDArray[np.float64],
    gamma: float,
    *,
    tol: float,
    start: NDArray[np.float64] | None = None,
    need_sigma: bool = True,
) -> Values:
    """DUIPI evaluation of the flat policy ``pi``: the fixed point of eqs. 26–30.

    Cost: two linear solves with ``S×S`` sparse-plus-rank-one matrices (dense LAPACK up to
    ``DENSE_SOLVE_MAX_STATES`` states, sparse LU beyond, warm-started iteration to ``tol``
    from ``ITERATIVE_MIN_STATES`` on) and O(nnz + S·A) products.
    """
    est = prep.estimate
    r_pi = prep.per_state(pi * est.r_mean)
    v = _solve_policy_system(prep, prep.P, pi, gamma, r_pi, name="value", tol=tol)
    q, v_ext, residual = _backup(prep, pi, v, gamma)
    if not need_sigma:
        return Values(q, np.zeros_like(q), v, np.zeros_like(v), 0.0, residual)
    u = diagonal_pair_variance(prep, v_ext, gamma)
    pi2 = pi**2
    var_v = _solve_policy_system(
        prep,
        prep.P2,
        pi2,
        gamma**2,
        prep.per_state(pi2 * u),
        name="variance",
        tol=tol,
        sqrt_accuracy=True,
    )
    var_v = np.maximum(var_v, 0.0)
    var_q = u + gamma**2 * prep.P2.matvec(prep.extend(var_v))
    start_var = 0.0 if start is None else float(start**2 @ var_v)
    return Values(q, var_q, v, var_v, start_var, residual)
