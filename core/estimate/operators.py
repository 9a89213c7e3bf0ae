"""The fitted MDP model with its uncertainty, in the form the solvers consume.

An :class:`Estimate` holds the posterior (or frequentist) means of P(s'|s,a) and R(s,a,s') and
the second moments the uncertainty propagation needs, all as row-wise reductions or as
:class:`SparseRankOne` operators over the successor axis. Nothing here is ever a dense
``(S*A, S)`` array: a Dirichlet prior α > 0 puts mass on every successor, which makes each
operator *sparse plus rank one*, and every product stays O(nnz + S).

Shapes: rows are state-action pairs ``r = s * A + a`` (``S*A`` of them); columns are successor
states ``0 .. S`` where ``S`` is the absorbing terminal state (value 0). The covariance of P is
block-diagonal per row: ``Cov(p_r) = cov_scale[r] * (diag(p_r) - p_r p_rᵀ)``; rewards are
independent per (s, a, s') with variance ``var_r`` and independent of P.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

__all__ = ["Estimate", "SparseRankOne"]


@dataclass(frozen=True, eq=False)
class SparseRankOne:
    """A matrix ``sparse + outer(row_weight, col_support)`` of shape ``(n_rows, n_cols)``.

    The sparse part is held as canonical CSR arrays (column indices sorted and unique within
    each row); the scipy array :attr:`sparse` is built from them on first use. Deterministic
    solves of small models never need it, and building the four operators' scipy arrays
    is a large part of a small fit (bench/README.md, "Solver tuning").

    Attributes:
        data: Shape ``(nnz,)``; stored entries of the sparse part.
        indices: Shape ``(nnz,)``; their columns.
        indptr: Shape ``(n_rows + 1,)``; row ``r``'s entries are ``indptr[r]:indptr[r+1]``.
        row_weight: Shape ``(n_rows,)``; weight of the rank-one part in each row.
        col_support: Shape ``(n_cols,)``, 0/1; the columns the rank-one part covers.
    """

    data: NDArray[np.float64]
    indices: NDArray[np.int64]
    indptr: NDArray[np.int64]
    row_weight: NDArray[np.float64]
    col_support: NDArray[np.float64]

    @classmethod
    def from_sparse(
        cls, sparse: sp.csr_array, row_weight: NDArray[np.float64], col_support: NDArray[np.float64]
    ) -> SparseRankOne:
        """The operator with sparse part ``sparse`` (copied and made canonical)."""
        csr = sp.csr_array(sparse).copy()  # sum_duplicates works in place
        csr.sum_duplicates()
        return cls(
            np.asarray(csr.data, dtype=np.float64),
            np.asarray(csr.indices, dtype=np.int64),
            np.asarray(csr.indptr, dtype=np.int64),
            np.asarray(row_weight, dtype=np.float64),
            np.asarray(col_support, dtype=np.float64),
        )

    @property
    def shape(self) -> tuple[int, int]:
        """``(n_rows, n_cols)``."""
        return int(self.row_weight.size), int(self.col_support.size)

    @property
    def entry_rows(self) -> NDArray[np.int64]:
        """Row of every stored entry, shape ``(nnz,)``."""
        return np.repeat(np.arange(self.indptr.size - 1, dtype=np.int64), np.diff(self.indptr))

    @cached_property
    def sparse(self) -> sp.csr_array:
        """The sparse part as a scipy CSR array of shape ``(n_rows, n_cols)``."""
        return sp.csr_array((self.data, self.indices, self.indptr), shape=self.shape)

    def matvec(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """``M @ x`` for ``x`` of shape ``(n_cols,)`` or ``(n_cols, k)``."""
        low_rank = self.col_support @ x
        if x.ndim == 1:
            return np.asarray(self.sparse @ x) + self.row_weight * low_rank
        return np.asarray(self.sparse @ x) + np.outer(self.row_weight, low_rank)

    def toarray(self) -> NDArray[np.float64]:
        """The dense matrix (tests and small problems only)."""
        out = np.zeros(self.shape)
        out[self.entry_rows, self.indices] = self.data
        return out + np.outer(self.row_weight, self.col_support)


@dataclass(frozen=True, eq=False)
class Estimate:
    """Means and uncertainties of an MDP's transitions and rewards, solver-ready.

    With ``p = p(·|s,a)``, ``R = R(s,a,·)`` and ``σR² = var_r(s,a,·)`` for row ``r = s*A + a``:

    Attributes:
        n_states: Number of grid cells S (the terminal state S is extra).
        n_actions: Number of actions A.
        P: Entries ``p``; each row sums to 1 (rows of unsupported pairs too, by the rule
            documented in :mod:`core.estimate`).
        PR: Entries ``p * R``.
        P2: Entries ``p²``.
        P2R: Entries ``p² * R``.
        r_mean: ``Σ p R`` per row, shape ``(S*A,)``.
        r2_mean: ``Σ p R²`` per row.
        p2r2: ``Σ p² R²`` per row.
        p2_var_r: ``Σ p² σR²`` per row (reward uncertainty contribution).
        cov_scale: Per row, the factor ``c`` in ``Cov(p) = c (diag p − p pᵀ)``:
            ``1 / (α₀ + 1)`` for a Dirichlet posterior with total concentration α₀,
            ``1 / (n − 1)`` for the frequentist estimate; 0 where p is known exactly.
        visits: Observed transitions per row, shape ``(S*A,)``.
        supported: Per row, whether the data supports the pair (see :mod:`core.estimate`).
        description: Human-readable summary of the estimator (for reports).
    """

    n_states: int
    n_actions: int
    P: SparseRankOne
    PR: SparseRankOne
    P2: SparseRankOne
    P2R: SparseRankOne
    r_mean: NDArray[np.float64]
    r2_mean: NDArray[np.float64]
    p2r2: NDArray[np.float64]
    p2_var_r: NDArray[np.float64]
    cov_scale: NDArray[np.float64]
    visits: NDArray[np.float64]
    supported: NDArray[np.bool_]
    description: str

    @property
    def n_pairs(self) -> int:
        """Number of state-action rows, ``S * A``."""
        return self.n_states * self.n_actions

    @classmethod
    def from_dense(
        cls,
        p: NDArray[np.float64],
        r: NDArray[np.float64],
        var_r: NDArray[np.float64],
        cov_scale: NDArray[np.float64],
        *,
        n_actions: int,
        visits: NDArray[np.float64] | None = None,
        supported: NDArray[np.bool_] | None = None,
        description: str = "dense",
    ) -> Estimate:
        """Build an estimate from dense arrays (the reference meaning of every field).

        For tests, simulators and small problems. ``p``, ``r`` and ``var_r`` have shape
        ``(S*A, S+1)`` (last column: the terminal state); ``cov_scale`` has shape ``(S*A,)``.
        """
        n_pairs, n_cols = p.shape
        if r.shape != p.shape or var_r.shape != p.shape or cov_scale.shape != (n_pairs,):
            msg = (
                f"p, r and var_r must share shape (S*A, S+1) and cov_scale be (S*A,), got "
                f"{p.shape}, {r.shape}, {var_r.shape}, {cov_scale.shape}"
            )
            raise ValueError(msg)
        n_states = n_cols - 1
        if n_pairs != n_states * n_actions:
            msg = f"p has {n_pairs} rows, expected S*A = {n_states}*{n_actions}"
            raise ValueError(msg)
        zeros = np.zeros(n_pairs)
        ones = np.ones(n_cols)

        def op(m: NDArray[np.float64]) -> SparseRankOne:
            return SparseRankOne.from_sparse(sp.csr_array(m), zeros, ones)

        return cls(
            n_states=n_states,
            n_actions=n_actions,
            P=op(p),
            PR=op(p * r),
            P2=op(p * p),
            P2R=op(p * p * r),
            r_mean=(p * r).sum(axis=1),
            r2_mean=(p * r * r).sum(axis=1),
            p2r2=(p * p * r * r).sum(axis=1),
            p2_var_r=(p * p * var_r).sum(axis=1),
            cov_scale=np.asarray(cov_scale, dtype=np.float64),
            visits=np.zeros(n_pairs) if visits is None else visits,
            supported=np.ones(n_pairs, dtype=bool) if supported is None else supported,
            description=description,
        )
