"""SigmaQ's improvement with its scored candidates: what the diagnostics in bench/ inspect.

The candidates' policies are not in the public result, so :func:`scored_improvements` wraps
the one call of ``core.improvement._choice.decide`` that ``guaranteed_improvements`` makes per
ξ and keeps what it was given; :func:`true_gains` evaluates those candidates exactly.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

import core.improvement._guaranteed as guaranteed
from core.improvement import Batch
from core.improvement._guaranteed import GuaranteedImprovement
from core.simulators import Simulator, exact_value

__all__ = ["Scored", "scored_improvements", "true_gains"]


class Scored(NamedTuple):
    """One ξ's answer, with every candidate ``(score, policy, deferred, pair shares)`` and ξ_K."""

    result: GuaranteedImprovement
    candidates: list[Any]
    xi_corrected: float


def scored_improvements(batch: Batch, **kwargs: Any) -> list[Scored]:
    """:func:`~core.improvement.guaranteed_improvements` with the scored candidates per ξ."""
    seen: list[tuple[list[Any], float]] = []
    decide = guaranteed.decide

    def spy(scored: Any, xi: float, xi_k: float, *rest: Any, **kw: Any) -> Any:
        seen.append((scored, xi_k))
        return decide(scored, xi, xi_k, *rest, **kw)

    guaranteed.decide = spy
    try:
        results = guaranteed.guaranteed_improvements(batch, **kwargs)
    finally:
        guaranteed.decide = decide
    return [Scored(r, s, k) for r, (s, k) in zip(results, seen, strict=True)]


def true_gains(
    scored: Scored, sim: Simulator, behaviour: NDArray[np.float64], gamma: float
) -> list[float]:
    """Each candidate's true ΔV on ``sim`` (exact; the operators act in its deferred cells)."""
    v_b = exact_value(sim, behaviour, gamma)[1]
    return [
        exact_value(sim, np.where(deferred[:, None], behaviour, policy), gamma)[1] - v_b
        for _, policy, deferred, _ in scored.candidates
    ]
