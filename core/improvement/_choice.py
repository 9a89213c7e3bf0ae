"""SigmaQ's choice among scored candidates: the result types and the verdict for one ξ."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy.special import ndtr

from core.improvement._batch import Improvement

__all__ = ["Candidate", "Choice", "GuaranteedImprovement", "decide", "top_pairs"]

Choice = Literal["expected", "bound"]
"""Which candidate is deployed among those whose bound is positive: ``"expected"`` the one
with the largest corrected E[ΔV], ``"bound"`` the one with the largest bound. The selection
correction makes every candidate's bound hold *simultaneously* (at the corrected ξ_K), so
any rule that looks only at the bounds and the estimates keeps each reported guarantee."""

_TOP_PAIRS = 10


@dataclass(frozen=True)
class Candidate:
    """One candidate's score.

    Attributes:
        threshold: Its N∧ (a Π≤b-SPIBB candidate), 0 for an Approx-Soft-SPIBB one.
        expected: E[ΔV] on the scoring model, less the unseen-successor allowance.
        allowance: That allowance (what thin data may still hide; ≥ 0).
        optimism: The bootstrap's optimizer's-curse correction, also subtracted (≥ 0).
        sigma: σ(ΔV).
        guaranteed: ``expected − ξ_K · sigma``.
    """

    threshold: int
    expected: float
    allowance: float
    optimism: float
    sigma: float
    guaranteed: float
    epsilon: float | None = None
    """The error budget ε of an Approx-Soft-SPIBB candidate (None otherwise)."""
    family: str = "pi-leq-b-spibb"
    """``"pi-leq-b-spibb"``, ``"pessimistic-spibb"`` (built on the allowance's pessimistic
    model) or ``"approx-soft-spibb"``."""


@dataclass(frozen=True, eq=False)
class GuaranteedImprovement:
    """SigmaQ's answer for one ξ: the policy to run and its claim about ΔV over today.

    Attributes:
        policy: Shape ``(S, A)``; the recommended policy. In ``deferred`` cells it is the
            operators' estimated distribution π̂_b and means "let the operators act".
        expected: E[ΔV] of the recommendation (0 when today's operation is kept).
        sigma: σ(ΔV) (0 when kept).
        guaranteed: The lower bound ``expected − ξ_K σ`` (0 when kept).
        probability: P(ΔV > 0) ``= Φ(expected/σ)``; 0 when kept (ΔV = 0 exactly).
        verdict: ``"deploy"``, ``"not-better"`` or ``"collect-more-data"``.
        xi: The requested ξ.
        xi_corrected: ξ_K, the ξ the bound uses after the selection correction.
        threshold: N∧ of the recommendation, 0 for an Approx-Soft-SPIBB one (None when
            today's operation is kept).
        deferred: Shape ``(S,)``; cells where the policy defers to the operators.
        visits: Shape ``(S, A)``; logged transitions per pair (whole log).
        best: The deployed candidate's score; when today's operation is kept, the score of
            the candidate with the best bound (None if no candidate differs from π_b).
        collect_more_data: Up to 10 ``(cell, action, share)`` with the largest shares of the
            best candidate's Var ΔV: where more data would raise its bound most.
        candidates: Every candidate's score.
    """

    policy: NDArray[np.float64]
    expected: float
    sigma: float
    guaranteed: float
    probability: float
    verdict: str
    xi: float
    xi_corrected: float
    threshold: int | None
    deferred: NDArray[np.bool_]
    visits: NDArray[np.float64]
    best: Candidate | None
    collect_more_data: list[tuple[int, int, float]] = field(default_factory=list)
    candidates: list[Candidate] = field(default_factory=list)

    def to_improvement(self) -> Improvement:
        """The shared :class:`~core.improvement.Improvement` contract."""
        return Improvement(
            policy=self.policy,
            expected=self.expected,
            sigma=self.sigma,
            guaranteed=self.guaranteed,
            probability=self.probability,
            verdict=self.verdict,
            deferred=self.deferred,
        )


def decide(
    scored: list[tuple[Candidate, NDArray[np.float64], NDArray[np.bool_], NDArray[np.float64]]],
    xi: float,
    xi_k: float,
    behaviour: NDArray[np.float64],
    visits: NDArray[np.float64],
    *,
    n_states: int,
    choose: Choice = "expected",
) -> GuaranteedImprovement:
    """Score each candidate at ``xi_k``; deploy one whose bound is positive, if any.

    Args:
        scored: Per candidate its score (``guaranteed`` not yet set), policy, deferred
            cells and per-pair shares of Var ΔV.
        xi: The requested ξ.
        xi_k: ξ after the selection correction.
        behaviour: Shape ``(S, A)``; what the operators run (the policy when kept).
        visits: Shape ``(S, A)``; logged transitions per pair.
        n_states: S.
        choose: Which of the candidates with a positive bound is deployed (:data:`Choice`).

    Returns:
        The answer for this ξ.
    """
    ranked = [
        (
            replace(c, guaranteed=c.expected - xi_k * c.sigma),
            policy,
            deferred,
            pair,
        )
        for c, policy, deferred, pair in scored
    ]
    candidates = [r[0] for r in ranked]
    keep = GuaranteedImprovement(
        policy=behaviour,
        expected=0.0,
        sigma=0.0,
        guaranteed=0.0,
        probability=0.0,
        verdict="not-better",
        xi=xi,
        xi_corrected=xi_k,
        threshold=None,
        deferred=np.ones(n_states, dtype=bool),
        visits=visits,
        best=None,
        candidates=candidates,
    )
    if not ranked:
        return keep
    best, policy, deferred, pair = max(ranked, key=lambda r: (r[0].guaranteed, *_closer(r[0])))
    if best.guaranteed > 0:
        if choose == "expected":
            best, policy, deferred, pair = max(
                (r for r in ranked if r[0].guaranteed > 0),
                key=lambda r: (r[0].expected, *_closer(r[0])),
            )
        return GuaranteedImprovement(
            policy=np.where(deferred[:, None], behaviour, policy),
            expected=best.expected,
            sigma=best.sigma,
            guaranteed=best.guaranteed,
            probability=float(ndtr(best.expected / best.sigma)) if best.sigma > 0 else 1.0,
            verdict="deploy",
            xi=xi,
            xi_corrected=xi_k,
            threshold=best.threshold,
            deferred=deferred,
            visits=visits,
            best=best,
            candidates=candidates,
        )
    # More data helps when the model expects a gain that thin data (the allowance) or the
    # spread (σ) keeps from being guaranteed.
    model_gain = best.expected + best.allowance + best.optimism
    verdict = "collect-more-data" if model_gain > 0 else "not-better"
    top = top_pairs(pair) if verdict == "collect-more-data" else []
    return replace(keep, verdict=verdict, best=best, collect_more_data=top)


def _closer(c: Candidate) -> tuple[int, float]:
    """Tie-break: the candidate closer to the operators ranks higher (larger N∧, smaller ε)."""
    return c.threshold, -(c.epsilon or 0.0)


def top_pairs(pair: NDArray[np.float64]) -> list[tuple[int, int, float]]:
    """Up to 10 ``(cell, action, share)`` with the largest shares of ``pair``'s total."""
    total = float(pair.sum())
    if total <= 0:
        return []
    flat = np.argsort(-pair, axis=None, kind="stable")[:_TOP_PAIRS]
    a = pair.shape[1]
    return [
        (int(i // a), int(i % a), float(pair.flat[i] / total)) for i in flat if pair.flat[i] > 0
    ]
