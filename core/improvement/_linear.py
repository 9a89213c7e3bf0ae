"""The linear systems of policy evaluation, ``(I − γ P_π) x = b``, and how each is solved.

Three ways, by size and shape (figures: bench/README.md, "Solver tuning"):

* up to :data:`_DENSE_MAX_STATES` cells, dense algebra;
* a sparse LU where its fill stays small: on a chain or a 2-D grid it is exact to rounding and
  faster than any iteration;
* BiCGSTAB otherwise. On grids of three or more dimensions the LU fills in: on 10⁴ cells of a
  4-D grid one factorisation took 4.9 s against 0.11 s for BiCGSTAB's two solves, and the
  improvement method factorises hundreds of such systems (its 3-ξ sweep took 18 min).

Which one pays is predicted from the model's cell graph alone (:func:`model_direct`), so that
the choice, and the result, is a function of the model.
"""

from __future__ import annotations

import threading
import weakref

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray
from scipy.sparse.csgraph import reverse_cuthill_mckee

from core import Estimate

__all__ = ["PolicySystem", "direct_pays", "model_direct", "policy_matrix"]

_DENSE_MAX_STATES = 200
_DIRECT_MAX_STATES = 20_000
"""Never an LU beyond this many cells (core.solvers' evaluation has the same limit)."""
_ITERATION_RTOL = 1e-11
_DECIDED: weakref.WeakKeyDictionary[Estimate, dict[float, bool]] = weakref.WeakKeyDictionary()
_DECIDED_LOCK = threading.Lock()

_DIRECT_COST_RATIO = 5_000.0
"""The LU is used while its predicted cost ``S b²`` (b the bandwidth after reverse
Cuthill–McKee ordering: the fill of a banded factorisation) is at most this many times
BiCGSTAB's ``nnz / √(1 − γ)`` (its iterations grow like the square root of the condition
number, at most ``(1 + γ)/(1 − γ)``). Measured on plant grids of 2–4 dimensions, γ = 0.95
and 0.99: the LU was faster up to a ratio of ~2,000–3,600 and 3.6–44× slower from 29,000
(bench/README.md, "Solver tuning")."""


def model_direct(estimate: Estimate, gamma: float) -> bool:
    """:func:`direct_pays` for the cell graph of a model (every action's moves).

    Decided once per model and γ (~1 ms each; the policies' systems share the structure),
    and forgotten with the model.
    """
    with _DECIDED_LOCK:
        known = _DECIDED.setdefault(estimate, {})
        if gamma in known:
            return known[gamma]
    s, a = estimate.n_states, estimate.n_actions
    # The system of the uniform policy has every move of every action.
    cells = sp.csr_array((policy_matrix(np.ones((s, a))) @ estimate.P.sparse)[:, :s])
    decided = direct_pays(cells, gamma)
    with _DECIDED_LOCK:
        known[gamma] = decided
    return decided


def direct_pays(sparse: sp.csr_array, gamma: float) -> bool:
    """Whether a sparse LU of ``I − γ M`` is predicted to be cheaper than BiCGSTAB."""
    s = sparse.shape[0]
    pattern = sp.csr_matrix(sparse + sparse.T)
    order = reverse_cuthill_mckee(pattern, symmetric_mode=True)
    rank = np.empty(s, dtype=np.int64)
    rank[order] = np.arange(s)
    coo = pattern.tocoo()
    band = int(np.abs(rank[coo.row] - rank[coo.col]).max(initial=0)) + 1
    return bool(s * band**2 <= _DIRECT_COST_RATIO * max(sparse.nnz, s) / np.sqrt(1.0 - gamma))


def policy_matrix(policy: NDArray[np.float64]) -> sp.csr_array:
    """``π`` as the sparse ``(S, S*A)`` matrix that maps pair rows to cell rows (``Π P = P_π``)."""
    s, a = policy.shape
    flat = policy.ravel()
    used = np.flatnonzero(flat)
    return sp.csr_array((flat[used], (used // a, used)), shape=(s, s * a))


class PolicySystem:
    """``A = I − γ P_π`` over the S cells (terminal dropped), as sparse plus rank one."""

    def __init__(
        self,
        sparse: sp.csr_array,
        u: NDArray[np.float64],
        c: NDArray[np.float64],
        gamma: float,
        *,
        direct: bool,
    ) -> None:
        """``direct``: whether a sparse LU pays for this structure (:func:`model_direct`)."""
        s = sparse.shape[0]
        self.gamma = gamma
        self.sparse = sparse
        self.u, self.c = u, c
        self.low_rank = bool(np.any(u) and np.any(c))
        self.lu: spla.SuperLU | None = None
        self.dense: NDArray[np.float64] | None = None
        if s <= _DENSE_MAX_STATES:
            # Small models: scipy's sparse objects cost more than the dense algebra.
            self.dense = np.eye(s) - gamma * (sparse.toarray() + np.outer(u, c))
        elif s <= _DIRECT_MAX_STATES and direct:
            a0 = sp.csc_array(sp.eye_array(s, format="csc") - gamma * sparse)
            # Strictly diagonally dominant rows (γ < 1, substochastic): no pivoting needed.
            self.lu = spla.splu(a0, diag_pivot_thresh=0.0, options={"SymmetricMode": True})

    @classmethod
    def of(cls, estimate: Estimate, policy: NDArray[np.float64], gamma: float) -> PolicySystem:
        """The system of ``policy`` on the model ``estimate``."""
        s = estimate.n_states
        op = estimate.P
        sparse = sp.csr_array((policy_matrix(policy) @ op.sparse)[:, :s])
        u = (policy.ravel() * op.row_weight).reshape(s, -1).sum(axis=1)
        return cls(
            sparse, u, op.col_support[:s].copy(), gamma, direct=model_direct(estimate, gamma)
        )

    def solve(self, b: NDArray[np.float64], *, transpose: bool) -> NDArray[np.float64]:
        """``A x = b`` or ``Aᵀ x = b`` for ``b`` of shape ``(S,)``."""
        if self.dense is not None:
            return np.asarray(
                np.linalg.solve(self.dense.T if transpose else self.dense, b), dtype=np.float64
            )
        if self.lu is None:
            return self._iterate(b, transpose=transpose)
        x = self._lu_solve(self.lu, b, transpose=transpose)
        if self.low_rank:
            # Sherman–Morrison for A = A0 − γ u cᵀ (Aᵀ = A0ᵀ − γ c uᵀ).
            left, right = (self.c, self.u) if transpose else (self.u, self.c)
            z = self._lu_solve(self.lu, left, transpose=transpose)
            x += self.gamma * z * (right @ x) / (1.0 - self.gamma * (right @ z))
        return x

    @staticmethod
    def _lu_solve(
        lu: spla.SuperLU, b: NDArray[np.float64], *, transpose: bool
    ) -> NDArray[np.float64]:
        # SuperLU.solve takes trans="T" (scipy's documented API; the stubs omit the keyword).
        solve = lu.solve
        x = solve(b, trans="T") if transpose else solve(b)  # type: ignore[call-overload]
        return np.asarray(x, dtype=np.float64)

    def _iterate(self, b: NDArray[np.float64], *, transpose: bool) -> NDArray[np.float64]:
        """Jacobi-preconditioned BiCGSTAB on ``A x = b`` (or ``Aᵀ``), then sweeps if it stalls.

        ``A = I − γ M`` with M substochastic is an M-matrix with condition number at most
        ``(1 + γ)/(1 − γ)``; BiCGSTAB needs a hundred-odd products where the fixed-point
        iteration ``x ← b + γ M x`` needs ``log(rtol)/log(γ)`` (~600 at γ = 0.95, rtol
        1e-13), for the same solution. The preconditioner (the diagonal, where a plant grid's
        self-loops sit) is what makes it converge on the adjoint systems ``Aᵀ g = d0``:
        without it BiCGSTAB broke down on every one measured and the sweeps did the work.
        ``_ITERATION_RTOL`` = 1e-11 of the residual keeps σ exact to the printed digits
        (figures: bench/README.md, "Solver tuning").
        """
        m = self.sparse.T if transpose else self.sparse
        left, right = (self.c, self.u) if transpose else (self.u, self.c)
        gamma, low_rank = self.gamma, self.low_rank

        def product(x: NDArray[np.float64]) -> NDArray[np.float64]:
            out = np.asarray(m @ x, dtype=np.float64)
            if low_rank:
                out += left * (right @ x)
            return out

        s = b.size
        system = spla.LinearOperator(
            (s, s), matvec=lambda x: x - gamma * product(x), dtype=np.float64
        )
        diagonal = 1.0 - gamma * (m.diagonal() + (left * right if low_rank else 0.0))
        jacobi = spla.LinearOperator((s, s), matvec=lambda x: x / diagonal, dtype=np.float64)
        x, info = spla.bicgstab(system, b, rtol=_ITERATION_RTOL, atol=0.0, M=jacobi)
        x = np.asarray(x, dtype=np.float64)
        if info == 0:
            return x
        # Not converged: the contraction ends the job from BiCGSTAB's iterate.
        scale = float(np.abs(b).max()) / (1.0 - gamma)
        for _ in range(10 + int(np.log(_ITERATION_RTOL) / np.log(gamma))):
            new = b + gamma * product(x)
            change = float(np.abs(new - x).max())
            x = new
            if change <= _ITERATION_RTOL * scale:
                break
        return x
