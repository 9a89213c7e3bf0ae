"""The unseen-successor allowance of SigmaQ's improvement bound (what thin data may hide)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from core import Estimate
from core.improvement._adjoint import ImprovementMoments

__all__ = ["unseen_allowance", "unseen_mass"]

_GOOD_TURING_MAX_VISITS = 2
"""Pairs seen at most this often get the Good–Turing unseen mass (measured: docs/decisions.md)."""


def unseen_mass(
    visits: NDArray[np.float64], singletons: NDArray[np.float64] | None, pessimism: float
) -> NDArray[np.float64]:
    """The successor mass a pair may still hide: β/(N + β), Good–Turing where N ≤ 2.

    A pair seen N ≤ 2 times says little about its successors: there the Good–Turing estimate
    ``(n₁ + β)/(N + β)`` (``n₁`` successors seen exactly once) is used where it is larger.
    Beyond, singletons are mostly the tail of a spread distribution that the Dirichlet
    already covers, and Good–Turing there cost Wet Chicken (docs/decisions.md).

    Args:
        visits: Shape ``(P,)``; N per pair.
        singletons: Shape ``(P,)``; n₁ per pair, or None for β/(N + β) alone.
        pessimism: β ≥ 0.

    Returns:
        Shape ``(P,)``; in [0, 1], 0 for untried pairs (they have their own fallback).
    """
    n = np.asarray(visits, dtype=np.float64)
    denominator = np.maximum(n + pessimism, 1e-300)
    out: NDArray[np.float64] = np.where(n > 0, pessimism / denominator, 0.0)
    if singletons is not None:
        thin = (n > 0) & (n <= _GOOD_TURING_MAX_VISITS)
        out = np.where(thin, np.maximum(out, (singletons + pessimism) / denominator), out)
    return out


def unseen_allowance(
    estimate: Estimate,
    mom: ImprovementMoments,
    pessimism: float,
    gamma: float,
    r_min: float,
    singletons: NDArray[np.float64] | None = None,
) -> tuple[float, NDArray[np.float64]]:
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
        return 0.0, np.zeros_like(mom.pair_variance)
    new = mom.new
    s = estimate.n_states
    acted = estimate.visits.reshape(s, -1).sum(axis=1) > 0
    floor = float(new.v[acted].min()) if acted.any() else float(new.v.min())
    worst = r_min + gamma * floor
    n = estimate.visits
    unseen = unseen_mass(n, singletons, pessimism)
    gap = np.maximum(new.q - worst, 0.0)
    extra = np.maximum(new.weight - mom.old.weight, 0.0)
    # The unseen mass is itself uncertain, Beta(β, N): variance m (1 − m)/(N + β + 1). A pair
    # seen 3 times with one successor has no Dirichlet spread at all, but this one. Its
    # exposure in ΔV is the difference of the two policies' (w · gap): symmetric, so leaving
    # a thin pair is as uncertain as entering it.
    exposure = new.weight * gap - mom.old.weight * np.maximum(mom.old.q - worst, 0.0)
    var = exposure**2 * unseen * (1.0 - unseen) / (n + pessimism + 1.0)
    return float((extra * unseen * gap).sum()), var.reshape(s, -1)
