"""SigmaQ's improvement with its scored candidates: what the diagnostics in bench/ inspect.

The candidates' policies are not in the public result, so :func:`scored_improvements` wraps
the one call of ``core.improvement._choice.decide`` that ``guaranteed_improvements`` makes per
ξ and keeps what it was given.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import core.improvement._guaranteed as guaranteed
from core.improvement import Batch
from core.improvement._guaranteed import GuaranteedImprovement

__all__ = ["Scored", "scored_improvements"]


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
