"""The selection correction of SigmaQ's bound: a simultaneous (max-t) ξ over the candidates.

SigmaQ scores K candidates by ``E_k − ξ_K σ_k`` and keeps the best. The claim of the one kept
holds with probability Φ(ξ) if *all* K bounds hold together, i.e. if
``max_k Z_k ≤ ξ_K`` with ``Z_k = (ΔV̂_k − ΔV_k)/σ_k``. To first order the Z_k are jointly normal
with correlation R, so the exact correction is the Φ(ξ)-quantile of their maximum (the "max-t"
of simultaneous inference; Hothorn, Bretz & Westfall 2008). The union bound
``Φ⁻¹(1 − (1 − Φ(ξ))/K)`` is its worst case over R and is far too loose for SigmaQ's ladder of
nested Π≤b-SPIBB policies on one model, whose errors are nearly the same error.

Cov(ΔV_j, ΔV_k) is the bilinear form of what :func:`~core.improvement._adjoint.improvement_moments`
sums for one candidate: per pair, the Dirichlet part ``c (Σ p x_j x_k − Σ p x_j · Σ p x_k)`` with
the successor gradients ``x = w d − w_b d^b``, the reward part ``(w_j − w_b)(w_k − w_b) Σ p² σR²``,
per cell the π̂_b estimate's multinomial part, and per pair the unseen mass's Beta part
``exposure_j exposure_k Var m``. O(K² nnz), no solves beyond those already made.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.special import ndtr, ndtri

from core import Estimate
from core.improvement._adjoint import PolicyValues, cross_moment

__all__ = ["ClaimTerms", "improvement_covariance", "max_t_xi", "union_bound_xi"]

MAX_T_DRAWS = 1 << 16
"""Normal vectors drawn for the max-t quantile: its Monte-Carlo error is ~0.003 in ξ_K."""

_SAME = 1.0 - 1e-9
"""Correlation above which two candidates' errors are taken as one (the same variable)."""


@dataclass(frozen=True, eq=False)
class ClaimTerms:
    """What one candidate's first-order ΔV error is made of.

    Attributes:
        new: The acting policy's values on the scoring model (deferred rows = π̂_b).
        deferred: Shape ``(S,)``; cells where the candidate hands control to the operators.
        exposure: Shape ``(S*A,)``; the ΔV gradient with respect to each pair's unseen mass
            (:func:`~core.improvement._allowance.unseen_allowance`; reward units).
    """

    new: PolicyValues
    deferred: NDArray[np.bool_]
    exposure: NDArray[np.float64]


def improvement_covariance(
    estimate: Estimate,
    terms: list[ClaimTerms],
    old: PolicyValues,
    *,
    gamma: float,
    behaviour_visits: NDArray[np.float64] | None,
    unseen_variance: NDArray[np.float64],
) -> NDArray[np.float64]:
    """First-order covariance of the candidates' ``ΔV_k = V^πk(d0) − V^πb(d0)`` on one model.

    Args:
        estimate: The scoring model.
        terms: One :class:`ClaimTerms` per candidate (K of them).
        old: The behaviour's values on the same model, γ and d0 (its policy is π̂_b).
        gamma: Discount in (0, 1).
        behaviour_visits: Shape ``(S,)``; transitions behind π̂_b per cell (``inf`` where it
            is known); None: π̂_b is treated as known.
        unseen_variance: Shape ``(S*A,)``; ``Var m`` of each pair's unseen mass (0: none).

    Returns:
        Shape ``(K, K)``; its diagonal is each candidate's Var ΔV as
        :func:`~core.improvement._adjoint.improvement_moments` plus the unseen part give it.
    """
    s, a = estimate.n_states, estimate.n_actions
    k = len(terms)
    w_b = old.weight
    m_bb = cross_moment(estimate, old.v, old.v, gamma)
    m_jb = [cross_moment(estimate, t.new.v, old.v, gamma) for t in terms]
    # Σ p x_j: the first moment of each candidate's successor gradient, per pair.
    first = [t.new.weight * t.new.q - w_b * old.q for t in terms]
    behaviour = old.policy
    grads = []
    for t in terms:
        grad = -old.occupancy[:, None] * old.q.reshape(s, a)
        grad = grad + np.where(t.deferred[:, None], t.new.occupancy[:, None], 0.0) * (
            t.new.q.reshape(s, a)
        )
        grads.append(grad - (behaviour * grad).sum(axis=1)[:, None])
    per_cell = np.zeros(s) if behaviour_visits is None else 1.0 / np.maximum(behaviour_visits, 1.0)
    out = np.zeros((k, k))
    for i, ti in enumerate(terms):
        w_i = ti.new.weight
        for j in range(i, k):
            tj = terms[j]
            w_j = tj.new.weight
            m_ij = cross_moment(estimate, ti.new.v, tj.new.v, gamma)
            second = w_i * w_j * m_ij - w_i * w_b * m_jb[i] - w_j * w_b * m_jb[j] + w_b**2 * m_bb
            pair = estimate.cov_scale * (second - first[i] * first[j])
            pair = pair + (w_i - w_b) * (w_j - w_b) * estimate.p2_var_r
            pair = pair + ti.exposure * tj.exposure * unseen_variance
            cell = (behaviour * grads[i] * grads[j]).sum(axis=1) * per_cell
            out[i, j] = out[j, i] = float(pair.sum() + cell.sum())
    return out


def union_bound_xi(xi: float, k: int) -> float:
    """``Φ⁻¹(1 − (1 − Φ(ξ))/K)``: each of K bounds at the level that keeps their union at ξ."""
    if k <= 1:
        return xi
    return float(-ndtri(ndtr(-xi) / k))


def max_t_xi(
    xi: float, covariance: NDArray[np.float64], *, draws: int = MAX_T_DRAWS, seed: int = 0
) -> float:
    """The c with ``P(max_k Z_k ≤ c) = Φ(ξ)`` for ``Z ~ N(0, R)``, R from ``covariance``.

    A seeded Monte Carlo (the same normal draws for every call of the same K): deterministic,
    exact for K = 1, and it accepts the singular R of nearly nested candidates, which Genz's
    integration behind ``scipy.stats.multivariate_normal.cdf`` needs a root search around
    (tens of noisy integrations per ξ). Candidates whose errors correlate above ``1 − 1e-9``
    count once; the result is clipped to ``[ξ, union bound]``, the exact range of the max-t
    quantile for any R (identical candidates and the Bonferroni inequality), so the
    Monte-Carlo error never puts it outside.

    Args:
        xi: The requested ξ (the claim's nominal confidence is Φ(ξ)).
        covariance: Shape ``(K, K)``; the candidates' ΔV covariance (symmetric PSD).
        draws: Monte-Carlo draws.
        seed: Their seed.

    Returns:
        ξ_K; ``xi`` itself when fewer than two distinct candidates remain.
    """
    sd = np.sqrt(np.maximum(np.diag(covariance), 0.0))
    live = np.flatnonzero(sd > 0)
    if live.size == 0:
        return xi
    corr = covariance[np.ix_(live, live)] / np.outer(sd[live], sd[live])
    keep: list[int] = []
    for i in range(corr.shape[0]):
        if all(corr[i, j] < _SAME for j in keep):
            keep.append(i)
    k = len(keep)
    if k <= 1:
        return xi
    corr = corr[np.ix_(keep, keep)]
    # A symmetric square root tolerates the rank deficiency of near-nested candidates.
    values, vectors = np.linalg.eigh((corr + corr.T) / 2.0)
    root = vectors * np.sqrt(np.maximum(values, 0.0))
    z = np.random.default_rng(seed).standard_normal((draws, k)) @ root.T
    c = float(np.quantile(z.max(axis=1), ndtr(xi)))
    return min(max(c, xi), union_bound_xi(xi, k))
