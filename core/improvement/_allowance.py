"""The unseen-successor allowance of SigmaQ's improvement bound (what thin data may hide)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from core import Estimate, TransitionCounts
from core.improvement._adjoint import ImprovementMoments

__all__ = ["UnseenCharge", "successor_tallies", "unseen_allowance", "unseen_mass"]

_CONFIDENCE = 1.0
"""Standard errors taken off the Good–Turing estimate before it may replace β/(N + β)."""


@dataclass(frozen=True, eq=False)
class UnseenCharge:
    """The allowance of one candidate and the uncertainty of the mass it charges.

    Attributes:
        allowance: The first-order loss subtracted from E[ΔV] (reward units, ≥ 0).
        exposure: Shape ``(S*A,)``; ∂ΔV/∂m per pair (reward units).
        mass_variance: Shape ``(S*A,)``; the Beta variance of each pair's unseen mass m.
    """

    allowance: float
    exposure: NDArray[np.float64]
    mass_variance: NDArray[np.float64]

    def pair_variance(self, n_states: int) -> NDArray[np.float64]:
        """Shape ``(S, A)``; each pair's share of Var ΔV through its unseen mass."""
        return (self.exposure**2 * self.mass_variance).reshape(n_states, -1)


def successor_tallies(counts: TransitionCounts) -> NDArray[np.float64]:
    """Per pair, the successors seen exactly once and exactly twice: shape ``(P, 2)``."""
    rows = counts.rows()
    out = np.zeros((counts.n_pairs, 2))
    for k in (1, 2):
        out[:, k - 1] = np.bincount(rows[counts.count == k], minlength=counts.n_pairs)
    return out


def unseen_mass(
    visits: NDArray[np.float64], tallies: NDArray[np.float64] | None, pessimism: float
) -> NDArray[np.float64]:
    """The successor mass a pair may still hide, per pair.

    ``β/(N + β)``, or where larger the Good–Turing estimate ``n₁/N`` less one standard
    error, ``√(n₁(1 − n₁/N) + 2 n₂)/N`` (Esty 1983; ``n₁``, ``n₂`` successors seen once,
    twice). Where N ≤ 2 the error is 0 and the rule is plain Good–Turing; where a pair's
    singletons are the tail of a spread, well-sampled distribution (many doubletons) the
    error swallows the estimate and β/(N + β) stays. One rule for every pair, no cut-off.

    Args:
        visits: Shape ``(P,)``; N per pair.
        tallies: Shape ``(P, 2)``; ``(n₁, n₂)`` per pair (:func:`successor_tallies`), or
            None for β/(N + β) alone.
        pessimism: β ≥ 0.

    Returns:
        Shape ``(P,)``; in [0, 1], 0 for untried pairs (they have their own fallback).
    """
    n = np.asarray(visits, dtype=np.float64)
    tried = n > 0
    safe = np.where(tried, n, 1.0)
    out: NDArray[np.float64] = np.where(tried, pessimism / np.maximum(n + pessimism, 1e-300), 0.0)
    if tallies is not None:
        n1, n2 = tallies[:, 0], tallies[:, 1]
        error = np.sqrt(np.maximum(n1 * (1.0 - n1 / safe) + 2.0 * n2, 0.0)) / safe
        good_turing = np.where(tried, n1 / safe - _CONFIDENCE * error, 0.0)
        out = np.clip(np.maximum(out, good_turing), 0.0, 1.0)
    return out


def unseen_allowance(
    estimate: Estimate,
    mom: ImprovementMoments,
    pessimism: float,
    gamma: float,
    r_min: float,
    tallies: NDArray[np.float64] | None = None,
) -> UnseenCharge:
    """First-order loss if the new policy's *extra* visits met unseen successors at their worst.

    A pair tried N times may still have successors never seen, with mass ~ β/(N + β)
    (a Good–Turing-like allowance; β = ``pessimism``). Sent to the worst cell the log acts in
    at the worst continuing reward (``r_min + γ min V^π``, the untried pairs' fallback), the
    pair's backup ``Q^π(s, a)`` would drop by ``β/(N + β) (Q^π(s, a) − r_min − γ min V^π)``.
    Only the occupancy the new policy adds over the operators', ``(w_π − w_b)⁺``, is charged:
    the operators' own visits are what the log measured, and avoiding a thin pair must not
    count as an improvement. Both terms of the difference move alike under a reward shift
    (by ``c/(1−γ)``, terminating steps included) and scale with the rewards: the allowance
    is shift-invariant and scale-equivariant.
    """
    if pessimism == 0:
        zero = np.zeros(mom.pair_variance.size)
        return UnseenCharge(0.0, zero, zero)
    new = mom.new
    s = estimate.n_states
    acted = estimate.visits.reshape(s, -1).sum(axis=1) > 0
    floor = float(new.v[acted].min()) if acted.any() else float(new.v.min())
    worst = r_min + gamma * floor
    n = estimate.visits
    unseen = unseen_mass(n, tallies, pessimism)
    gap = np.maximum(new.q - worst, 0.0)
    extra = np.maximum(new.weight - mom.old.weight, 0.0)
    # The unseen mass is itself uncertain, Beta(β, N): variance m (1 − m)/(N + β + 1). A pair
    # seen 3 times with one successor has no Dirichlet spread at all, but this one. Its
    # exposure in ΔV is the difference of the two policies' (w · gap): symmetric, so leaving
    # a thin pair is as uncertain as entering it.
    exposure = new.weight * gap - mom.old.weight * np.maximum(mom.old.q - worst, 0.0)
    mass_variance = unseen * (1.0 - unseen) / (n + pessimism + 1.0)
    return UnseenCharge(float((extra * unseen * gap).sum()), exposure, mass_variance)
