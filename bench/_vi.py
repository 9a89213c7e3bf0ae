"""Plain value iteration on sparse models: the baseline the uncertainty solvers are timed against.

Our own scipy.sparse implementation, independent of :mod:`core.solvers`: it only reads the mean
model, ``Q = r̄ + γ P V`` with ``V = max_a Q`` (the terminal column has value 0), iterated until
the sup-norm change of V is below ``tol`` (absolute, in reward units).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray


@dataclass(frozen=True)
class ValueIterationResult:
    q: NDArray[np.float64]  # (S, A)
    v: NDArray[np.float64]  # (S,)
    nit: int
    converged: bool


def value_iteration(
    p: sp.csr_array,
    r_mean: NDArray[np.float64],
    *,
    n_actions: int,
    gamma: float,
    p_low_rank: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
    allowed: NDArray[np.bool_] | None = None,
    tol: float = 1e-6,
    max_iter: int = 100_000,
) -> ValueIterationResult:
    """Optimal Q of the mean model.

    Args:
        p: Transition probabilities, CSR of shape ``(S*A, S+1)`` (last column terminal).
        r_mean: Expected reward per row, shape ``(S*A,)``.
        n_actions: A.
        gamma: Discount in (0, 1).
        p_low_rank: Optional ``(row_weight (S*A,), col_support (S+1,))``: the rank-one part of
            a sparse-plus-rank-one P (the Dirichlet posterior mean), applied without densifying.
        allowed: Optional ``(S, A)`` mask; V maximises over these actions only.
        tol: Stop when ``max |V_new - V| < tol``.
        max_iter: Give up after this many sweeps.
    """
    n_pairs, n_cols = p.shape
    n_states = n_pairs // n_actions
    v_ext = np.zeros(n_cols)
    q = r_mean.copy()
    penalty = None if allowed is None else np.where(allowed, 0.0, -np.inf)
    for nit in range(1, max_iter + 1):
        pv = p @ v_ext
        if p_low_rank is not None:
            pv += p_low_rank[0] * (p_low_rank[1] @ v_ext)
        q = r_mean + gamma * pv
        q_sa = q.reshape(n_states, n_actions)
        v_new = (q_sa if penalty is None else q_sa + penalty).max(axis=1)
        delta = float(np.max(np.abs(v_new - v_ext[:n_states])))
        v_ext[:n_states] = v_new
        if delta < tol:
            return ValueIterationResult(q.reshape(n_states, n_actions), v_new, nit, True)
    return ValueIterationResult(q.reshape(n_states, n_actions), v_ext[:n_states], max_iter, False)


def default_allowed(supported: NDArray[np.bool_], n_actions: int) -> NDArray[np.bool_]:
    """The solvers' default action mask: supported pairs, every action where none is.

    Shape ``(S, A)`` from the estimate's ``supported`` of shape ``(S*A,)``; passed explicitly
    to both the baseline and the solver so that they solve the same problem.
    """
    mask = supported.reshape(-1, n_actions).copy()
    mask[~mask.any(axis=1)] = True
    return mask
