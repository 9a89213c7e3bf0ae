"""Small MDP builders for the solver tests (dense reference arrays plus Estimates)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from core.estimate import Estimate, SparseRankOne


@dataclass(frozen=True)
class DenseMDP:
    """Dense arrays of shape (S*A, S+1) (last column terminal) and the matching Estimate."""

    p: NDArray[np.float64]
    r: NDArray[np.float64]
    var_r: NDArray[np.float64]
    cov_scale: NDArray[np.float64]
    n_actions: int
    estimate: Estimate

    @property
    def n_states(self) -> int:
        return self.p.shape[1] - 1


def _op(x: NDArray[np.float64], w: NDArray[np.float64], c: NDArray[np.float64]) -> SparseRankOne:
    rest = x - np.outer(w, c)
    rest[np.abs(rest) < 1e-15] = 0.0
    return SparseRankOne.from_sparse(sp.csr_array(rest), w.copy(), c.copy())


def from_counts(
    counts: NDArray[np.float64],
    reward_mean: NDArray[np.float64],
    reward_var: NDArray[np.float64],
    *,
    n_actions: int,
    alpha: float = 0.0,
    prior_mean: float = 0.0,
    prior_var: float = 1.0,
) -> DenseMDP:
    """Dirichlet(α on non-terminal successors) transitions, given reward posterior moments.

    ``counts``, ``reward_mean`` and ``reward_var`` have shape (S*A, S+1); where a count is 0
    the reward is the prior (``prior_mean``, ``prior_var``). With α > 0 the estimate keeps
    the sparse-plus-rank-one structure: the rank-one part covers the non-terminal columns.
    """
    m = counts.shape[1]
    c = np.ones(m)
    c[-1] = 0.0
    total = counts.sum(axis=1) + alpha * c.sum()
    p = (counts + alpha * c) / total[:, None]
    seen = counts > 0
    r = np.where(seen, reward_mean, prior_mean)
    var_r = np.where(seen, reward_var, prior_var)
    # A successor that has prior mass only still needs r, var_r = prior (so the rank-one
    # parts of PR, P2R and the variance sum are constant over the unobserved columns).
    w = alpha / total
    cov_scale = 1.0 / (total + 1.0)
    est = Estimate(
        n_states=m - 1,
        n_actions=n_actions,
        P=_op(p, w, c),
        PR=_op(p * r, w * prior_mean, c),
        P2=_op(p * p, w * w, c),
        P2R=_op(p * p * r, w * w * prior_mean, c),
        r_mean=(p * r).sum(axis=1),
        r2_mean=(p * r * r).sum(axis=1),
        p2r2=(p * p * r * r).sum(axis=1),
        p2_var_r=(p * p * var_r).sum(axis=1),
        cov_scale=cov_scale,
        visits=counts.sum(axis=1),
        supported=counts.sum(axis=1) > 0,
        description="test counts",
    )
    return DenseMDP(p, r, var_r, cov_scale, n_actions, est)


def random_mdp(
    rng: np.random.Generator,
    n_states: int,
    n_actions: int,
    *,
    alpha: float = 0.0,
    terminal: bool = True,
    density: float = 0.6,
    max_count: int = 6,
) -> DenseMDP:
    """Random counts (every pair observed at least once), normal reward posteriors."""
    n, m = n_states * n_actions, n_states + 1
    counts = rng.integers(1, max_count + 1, size=(n, m)) * (rng.random((n, m)) < density)
    if not terminal:
        counts[:, -1] = 0
    empty = counts.sum(axis=1) == 0
    counts[empty, rng.integers(0, n_states, size=int(empty.sum()))] = 1
    reward_mean = rng.normal(size=(n, m))
    reward_var = 1.0 / (counts + 1.0)
    return from_counts(
        counts.astype(np.float64),
        reward_mean,
        reward_var,
        n_actions=n_actions,
        alpha=alpha,
        prior_mean=0.3,
    )


def dense_evaluation(
    mdp: DenseMDP, pi: NDArray[np.float64], gamma: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Independent reference: Q^π by a dense solve over S·A rows and Cov(Q) = M U Mᵀ."""
    p, r = mdp.p, mdp.r
    n, m = p.shape
    s_count = m - 1
    big_pi = np.zeros((s_count, n))
    for s in range(s_count):
        big_pi[s, s * mdp.n_actions : (s + 1) * mdp.n_actions] = pi[s]
    d_qq = gamma * p[:, :s_count] @ big_pi
    mmat = np.linalg.inv(np.eye(n) - d_qq)
    q = mmat @ (p * r).sum(axis=1)
    v = np.append(big_pi @ q, 0.0)
    d = r + gamma * v
    u = mdp.cov_scale * ((p * d * d).sum(axis=1) - (p * d).sum(axis=1) ** 2)
    u = u + (p * p * mdp.var_r).sum(axis=1)
    cov_q = mmat @ np.diag(u) @ mmat.T
    return q, cov_q, big_pi
