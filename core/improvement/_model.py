"""The model SigmaQ's improvement method fits: a Dirichlet prior on the *observed* successors.

A symmetric prior α over all S cells (``core.DirichletTransitions``) puts ``S·α`` pseudo-counts
on every pair: on Wet Chicken (25 cells, α = 1) that spreads a quarter of a 100-visit pair's
mass uniformly, and on a 6⁴ grid 1,300 pseudo-counts swamp ~40 visits, so every policy looks
alike (issue 11). Here the prior lives on the successors seen from each pair only:
``p_k = (n_k + α) / (N + m α)`` over the ``m`` observed successors, with the Dirichlet
covariance ``(diag p − p pᵀ) / (N + m α + 1)``. Rewards are per (s, a, s'): the sample mean
with the variance of the mean from the pooled within-triple noise.

A pair never tried (N = 0) is a certain self-loop at the *smallest* observed per-triple mean
reward of a non-terminating step (``(1 − γ)`` times the smallest terminating one if no step
continues): pessimistic, and equivariant under reward shifts and scalings that preserve the
decision problem (an absolute 0 would not be; issue 11's cart-pole lost 479 of 498 to that).
SigmaQ's method never moves probability onto such pairs; they matter only in cells the model
cannot leave (unvisited, or seen only as a successor).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from core import Estimate, SparseRankOne, TransitionCounts

__all__ = ["fallback_reward", "fit_observed", "pooled_noise"]


def pooled_noise(counts: TransitionCounts) -> float:
    """Variance of one reward around its triple's mean, pooled over triples seen ≥ 2 times.

    Falls back to the spread of the triples' means (then 0): with every triple seen once the
    log shows no repeated measurement, and the spread between triples bounds the noise.
    """
    many = counts.count >= 2
    dof = float((counts.count[many] - 1.0).sum())
    if dof > 0:
        return float(counts.reward_m2[many].sum()) / dof
    means = counts.reward_sum / counts.count
    return float(np.var(means, ddof=1)) if means.size > 1 else 0.0


def fallback_reward(counts: TransitionCounts, gamma: float) -> float:
    """The per-step reward of an untried pair's self-loop (see the module docstring)."""
    means = counts.reward_sum / counts.count
    going_on = counts.indices != counts.terminal
    if going_on.any():
        return float(means[going_on].min())
    return float((1.0 - gamma) * means.min())


def fit_observed(counts: TransitionCounts, *, alpha: float, gamma: float) -> Estimate:
    """Fit the observed-successor Dirichlet model (module docstring) from sparse counts.

    Args:
        counts: Counts with at least one transition.
        alpha: Prior concentration per *observed* successor, ≥ 0 (0: relative frequencies
            with the covariance ``(diag p − p pᵀ)/(N + 1)``).
        gamma: Discount in (0, 1) (only for the fallback of a log that always terminates).

    Returns:
        The estimate (no rank-one part: every operator is sparse, O(nnz + S·A)).
    """
    counts.require_data()
    if not (np.isfinite(alpha) and alpha >= 0):
        msg = f"alpha must be a finite number ≥ 0, got {alpha!r}"
        raise ValueError(msg)
    n_pairs, n_cols = counts.n_pairs, counts.n_states + 1
    visits = counts.pair_counts()
    m = np.bincount(counts.rows(), minlength=n_pairs).astype(np.float64)
    z = visits + m * alpha
    untried = np.flatnonzero(visits == 0)
    r_fb = fallback_reward(counts, gamma)
    # Entries: the observed triples, then one certain self-loop per untried pair.
    rows = np.concatenate([counts.rows(), untried])
    cols = np.concatenate([counts.indices, untried // counts.n_actions])
    p = np.concatenate([(counts.count + alpha) / z[counts.rows()], np.ones(untried.size)])
    r = np.concatenate([counts.reward_sum / counts.count, np.full(untried.size, r_fb)])
    var = np.concatenate([pooled_noise(counts) / counts.count, np.zeros(untried.size)])
    zeros_rows, zeros_cols = np.zeros(n_pairs), np.zeros(n_cols)

    def op(values: NDArray[np.float64]) -> SparseRankOne:
        matrix = sp.csr_array((values, (rows, cols)), shape=(n_pairs, n_cols))
        return SparseRankOne.from_sparse(matrix, zeros_rows, zeros_cols)

    def reduce(values: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.bincount(rows, weights=values, minlength=n_pairs).astype(np.float64)

    return Estimate(
        n_states=counts.n_states,
        n_actions=counts.n_actions,
        P=op(p),
        PR=op(p * r),
        P2=op(p**2),
        P2R=op(p**2 * r),
        r_mean=reduce(p * r),
        r2_mean=reduce(p * r**2),
        p2r2=reduce(p**2 * r**2),
        p2_var_r=reduce(p**2 * var),
        cov_scale=np.where(visits > 0, 1.0 / (z + 1.0), 0.0),
        visits=visits,
        supported=visits > 0,
        description=(
            f"Dirichlet(α={alpha:g}) on observed successors, sample-mean rewards, "
            f"untried pairs: self-loop at {r_fb:g}"
        ),
    )
