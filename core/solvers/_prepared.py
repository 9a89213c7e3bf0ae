"""Per-solve precomputation of an :class:`Estimate`'s operators and policy-weighted matrices.

Everything a solve needs many times (the successor operators restricted to the non-terminal
columns, the row → state map, the entry → state map) is derived once here, so that one policy
evaluation costs a handful of vectorised passes over the ``nnz`` stored entries and no scipy
object construction on small problems.

Shapes: rows ``r = s * A + a`` (``n = S*A``); successor columns ``0 .. S`` with ``S`` the
absorbing terminal state. Value vectors of shape ``(S,)`` are extended by a terminal 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from core.estimate import Estimate, SparseRankOne

__all__ = ["DENSE_SOLVE_MAX_STATES", "Factorisation", "InverseCache", "Prepared", "prepare"]

# Up to this many states, S×S policy matrices are formed densely and solved by LAPACK (on
# small problems building scipy objects would dominate); beyond it a sparse LU wins
# (figures: bench/README.md, "Solver tuning").
DENSE_SOLVE_MAX_STATES = 200

# Operators with at most this many entries (S·A × (S+1)) are also held densely: one BLAS
# product replaces the sparse gathers and the rank-one update, whose numpy call overheads
# dominate problems of RiverSwim's size re-solved in an online loop.
_DENSE_OPERATOR_MAX_ENTRIES = 4096

# Up to this many stored entries a matrix-vector product is one numpy gather + bincount,
# which avoids scipy's per-call overhead that dominates tiny problems (RiverSwim solved in
# an online loop); beyond it scipy's CSR kernel is faster.
_BINCOUNT_MAX_NNZ = 20_000


@dataclass(eq=False)
class InverseCache:
    """The last policy inverse ``W = (I − γ Π P)⁻¹`` of a solve, for the π and γ it belongs to.

    Newton's method takes the derivatives of the full-matrix evaluation right after
    evaluating the same π, and both need W: the second use is free. One W at a time, so
    the memory budget of ``FULL_EVALUATION_MAX_STATES`` holds. ``dense`` records that a
    sparse LU of this model's policy matrix filled in too much to beat LAPACK, so later
    inverses skip the attempt (the fill depends on the successor structure, which every
    policy of a solve shares up to the support of π).

    Attributes:
        entry: ``(π, γ, W)`` of the last inverse, or None.
        dense: Whether the sparse LU was found to fill in too much.
    """

    entry: tuple[NDArray[np.float64], float, NDArray[np.float64]] | None = None
    dense: bool = False


@dataclass(frozen=True, eq=False)
class Factorisation:
    """A sparse LU of ``I − factor·sparse`` for the operator ``op`` weighted by ``weight``.

    ``a0_u`` is the LU's solution for the rank-one part's column ``u`` (None without one) and
    ``c`` its row, for Sherman–Morrison. Kept because the derivatives of an evaluation solve
    its two systems again for the same π.
    """

    op: Operator
    weight: NDArray[np.float64]
    factor: float
    lu: spla.SuperLU
    a0_u: NDArray[np.float64] | None
    c: NDArray[np.float64]

    def solve(self, rhs: NDArray[np.float64]) -> NDArray[np.float64]:
        """``x`` of ``(I − factor·(sparse + u cᵀ)) x = rhs``, ``rhs`` ``(S,)`` or ``(S, k)``.

        The LU solves the sparse part; Sherman–Morrison adds the rank-one part's correction
        in place, so a solve for the identity holds one ``S × S`` array.
        """
        x = np.asarray(self.lu.solve(rhs), dtype=np.float64)
        if self.a0_u is not None:
            scale = self.factor * (self.c @ x) / (1.0 - self.factor * float(self.c @ self.a0_u))
            x += np.multiply.outer(self.a0_u, scale)
        return x


@dataclass(frozen=True, eq=False)
class Operator:
    """A :class:`SparseRankOne` with what policy weighting needs of it (internal).

    Attributes:
        source: The operator itself.
        entry_row: Shape ``(nnz,)``; the row ``s*A + a`` of each stored entry.
        dense: The whole matrix ``(n, S+1)`` (sparse part plus rank one) when it has at most
            ``_DENSE_OPERATOR_MAX_ENTRIES`` entries, else None.
    """

    source: SparseRankOne
    entry_row: NDArray[np.int64]
    dense: NDArray[np.float64] | None

    @property
    def data(self) -> NDArray[np.float64]:
        """Shape ``(nnz,)``; stored entries of the sparse part."""
        return self.source.data

    @property
    def col(self) -> NDArray[np.int64]:
        """Shape ``(nnz,)``; their successor columns in ``[0, S]``."""
        return self.source.indices

    @property
    def row_weight(self) -> NDArray[np.float64]:
        """Shape ``(n,)``; the rank-one part's row weights."""
        return self.source.row_weight

    @property
    def col_support(self) -> NDArray[np.float64]:
        """Shape ``(S+1,)``; the rank-one part's columns."""
        return self.source.col_support

    @property
    def sparse(self) -> sp.csr_array:
        """The sparse part, a CSR array of shape ``(n, S+1)`` (built on first use)."""
        return self.source.sparse

    def matvec(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """``M @ x`` for ``x`` of shape ``(S+1,)`` or ``(S+1, k)``."""
        if self.dense is not None:
            return np.asarray(self.dense @ x)
        if x.ndim == 1 and self.data.size <= _BINCOUNT_MAX_NNZ:
            sparse = np.bincount(
                self.entry_row, weights=self.data * x[self.col], minlength=self.n_rows
            )
            return np.asarray(sparse + self.row_weight * (self.col_support @ x))
        return self.source.matvec(x)

    @property
    def n_rows(self) -> int:
        """Number of rows ``S*A``."""
        return int(self.row_weight.size)


@dataclass(frozen=True, eq=False)
class Prepared:
    """An estimate's data in the form the solvers iterate on (internal).

    Attributes:
        estimate: The estimate itself (row reductions are read from it).
        n_states: S.
        n_actions: A.
        state_of_row: Shape ``(n,)``; ``r // A``.
        P: The mean transition operator.
        P2: The squared-probability operator (DUIPI's ``Σ p² x``).
        PR: The ``p * R`` operator.
        P2R: The ``p² * R`` operator.
        warm: The last solution of each iteratively solved policy system, by name: the
            start of the next solve of that system (a cache; results depend on it only
            within the iteration's tolerance).
        inverse: The last full-matrix policy inverse (see :class:`InverseCache`).
        factors: The last sparse LU of each directly solved policy system, by name (see
            :class:`Factorisation`).
    """

    estimate: Estimate
    n_states: int
    n_actions: int
    state_of_row: NDArray[np.int64]
    P: Operator
    P2: Operator
    PR: Operator
    P2R: Operator
    warm: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    inverse: InverseCache = field(default_factory=InverseCache)
    factors: dict[str, Factorisation] = field(default_factory=dict)

    @cached_property
    def sparse_rows(self) -> tuple[NDArray[np.int64], sp.csr_array]:
        """P's sparse part on its rows with a non-terminal entry and on the S non-terminal columns.

        Returns the rows and that part (CSR). Only the full-matrix evaluation uses it, hence
        formed on first use (building it is a noticeable part of a small DUIPI step;
        bench/README.md, "Solver tuning").
        """
        op, s = self.P, self.n_states
        keep = op.col < s
        rows, local = np.unique(op.entry_row[keep], return_inverse=True)
        sub = sp.csr_array((op.data[keep], (local.ravel(), op.col[keep])), shape=(rows.size, s))
        return rows.astype(np.int64), sub

    @cached_property
    def identity(self) -> NDArray[np.float64]:
        """The ``(S, S)`` identity of the dense policy systems (read-only)."""
        eye = np.eye(self.n_states)
        eye.flags.writeable = False
        return eye

    def extend(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        """Append the terminal state's 0 to a value vector, ``(S,) -> (S+1,)``."""
        out = np.zeros(self.n_states + 1)
        out[: self.n_states] = v
        return out

    def per_state(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Sum a row vector ``(n,)`` over the actions of each state, giving ``(S,)``."""
        return np.asarray(x.reshape(self.n_states, self.n_actions).sum(axis=1))

    def dense_policy_matrix(self, op: Operator, weight: NDArray[np.float64]) -> NDArray[np.float64]:
        """``Σ_a weight(s,a) · op[(s,a), s']`` as a dense ``(S, S)`` array (terminal dropped).

        Args:
            op: The operator to weight (``P`` with ``π``, ``P2`` with ``π²``).
            weight: Shape ``(n,)``; per-row weights.

        Returns:
            The dense ``(S, S)`` policy matrix; only for ``S <= DENSE_SOLVE_MAX_STATES`` and
            the full method's size limit (an O(S²) array).
        """
        s = self.n_states
        if op.dense is not None:
            a = self.n_actions
            weighted = weight.reshape(s, a, 1) * op.dense.reshape(s, a, s + 1)
            return np.asarray(weighted.sum(axis=1)[:, :s])
        keys = self.state_of_row[op.entry_row] * (s + 1) + op.col
        flat = np.bincount(keys, weights=op.data * weight[op.entry_row], minlength=s * (s + 1))
        out: NDArray[np.float64] = flat.astype(np.float64).reshape(s, s + 1)[:, :s]
        low = self.per_state(weight * op.row_weight)
        if np.any(low):
            out = out + np.outer(low, op.col_support[:s])
        return np.asarray(out)

    def sparse_policy_matrix(
        self, op: Operator, weight: NDArray[np.float64]
    ) -> tuple[sp.csr_array, NDArray[np.float64], NDArray[np.float64]]:
        """The policy matrix of :meth:`dense_policy_matrix` as sparse plus rank one.

        The sparse part is ``Π @ op`` with ``Π`` the ``(S, S·A)`` weight matrix, one sparse
        product: only the rows with a non-zero weight enter (a deterministic π keeps one row
        per state, so the product stores ``nnz / A`` entries), far faster than assembling
        the same matrix from coordinates (bench/README.md, "Solver tuning").

        Returns:
            ``(sparse, u, c)`` with the matrix ``sparse + outer(u, c)``, ``sparse`` of shape
            ``(S, S)``, ``u`` and ``c`` of shape ``(S,)``.
        """
        s = self.n_states
        used = np.flatnonzero(weight)
        pi_mat = sp.csr_array(
            (weight[used], (self.state_of_row[used], used)), shape=(s, self.state_of_row.size)
        )
        sparse = sp.csr_array((pi_mat @ op.sparse)[:, :s])
        return sparse, self.per_state(weight * op.row_weight), op.col_support[:s].copy()


def _operator(op: SparseRankOne, entry_row: NDArray[np.int64]) -> Operator:
    n_rows, n_cols = op.shape
    dense = None
    if n_rows * n_cols <= _DENSE_OPERATOR_MAX_ENTRIES:
        dense = np.outer(op.row_weight, op.col_support)
        dense[entry_row, op.indices] += op.data  # canonical CSR: no repeated entry
    return Operator(source=op, entry_row=entry_row, dense=dense)


def prepare(estimate: Estimate) -> Prepared:
    """Derive the per-solve structures of ``estimate`` (O(nnz + S·A))."""
    n_actions = estimate.n_actions
    # A fit's four operators share one CSR layout (core.estimate), hence one entry → row map.
    p_rows = estimate.P.entry_rows

    def operator(op: SparseRankOne) -> Operator:
        return _operator(op, p_rows if op.indptr is estimate.P.indptr else op.entry_rows)

    return Prepared(
        estimate=estimate,
        n_states=estimate.n_states,
        n_actions=n_actions,
        state_of_row=np.arange(estimate.n_pairs, dtype=np.int64) // n_actions,
        P=operator(estimate.P),
        P2=operator(estimate.P2),
        PR=operator(estimate.PR),
        P2R=operator(estimate.P2R),
    )
