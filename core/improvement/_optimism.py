"""The optimizer's curse of a candidate, measured by a parametric bootstrap of the log.

A candidate built greedily on the fitted model picks the actions whose values the noise of
*this* log happened to raise; its model ΔV is biased upwards by an amount no σ of a fixed
policy contains. The bootstrap repeats the construction on logs drawn from the fitted model
itself (each pair's N transitions redrawn over its observed successors, each triple's mean
reward redrawn with the pooled noise) and measures, per draw, how much the redrawn model
believes of its own greedy candidate beyond what the fitted model gives that candidate:
``E*[ΔV*(π*) − ΔV(π*)]`` (Efron's optimism). It is subtracted from the candidate's E[ΔV], and
the gaps' standard deviation is a floor under its σ (the selection within the candidate adds
error that a fixed policy's σ does not contain).

Row totals N(s, a) are kept, so a candidate's N∧ bootstraps the same pairs in every draw.
Draws use a fixed seed: the result is a function of the log (and shift/scale-equivariant,
as the redrawn rewards are the fitted means plus noise in the rewards' own units).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from core import Estimate, TransitionCounts
from core.improvement._adjoint import policy_values
from core.improvement._model import fit_observed, pooled_noise

__all__ = ["Optimism", "optimism", "resample_counts"]


class Optimism(NamedTuple):
    """The bootstrap gaps ``ΔV*(π*) − ΔV(π*)`` of a candidate, summarised (reward units).

    Attributes:
        mean: Their mean, Efron's optimism (may be < 0).
        sd: Their standard deviation (ddof 1; 0 with fewer than two draws): the spread of the
            claim's whole error in the bootstrap world, fixed-policy noise and selection within
            the candidate together.
    """

    mean: float
    sd: float


def resample_counts(
    counts: TransitionCounts, *, alpha: float, rng: np.random.Generator
) -> TransitionCounts:
    """A log of the same pair totals drawn from the observed-successor model of ``counts``."""
    rows = counts.rows()
    n_pairs = counts.n_pairs
    starts = counts.indptr[:-1]
    width = np.diff(counts.indptr)
    pos = np.arange(rows.size) - starts[rows]
    total = counts.pair_counts()
    p = np.zeros((n_pairs, max(int(width.max(initial=0)), 1)))
    p[rows, pos] = (counts.count + alpha) / (total + width * alpha)[rows]
    tried = np.flatnonzero(total > 0)
    drawn = np.zeros_like(p)
    drawn[tried] = rng.multinomial(total[tried].astype(np.int64), p[tried])
    new_count = drawn[rows, pos]
    noise = pooled_noise(counts)
    mean = counts.reward_sum / counts.count
    jitter = rng.standard_normal(rows.size) * np.sqrt(noise / np.maximum(new_count, 1.0))
    keep = new_count > 0
    kept_rows = rows[keep]
    indptr = np.zeros(n_pairs + 1, dtype=np.int64)
    np.cumsum(np.bincount(kept_rows, minlength=n_pairs), out=indptr[1:])
    c = new_count[keep]
    return TransitionCounts(
        counts.n_states,
        counts.n_actions,
        indptr,
        counts.indices[keep].copy(),
        c,
        c * (mean[keep] + jitter[keep]),
        noise * (c - 1.0),
    )


def optimism(
    counts: TransitionCounts,
    fitted: Estimate,
    build: Callable[[Estimate], NDArray[np.float64]],
    behaviour: NDArray[np.float64],
    *,
    alpha: float,
    gamma: float,
    start: NDArray[np.float64],
    draws: int,
    seed: int = 0,
) -> Optimism:
    """Mean and spread over ``draws`` redrawn logs of ``ΔV*(π*) − ΔV(π*)``.

    Args:
        counts: The log's counts.
        fitted: The model fitted to them (:func:`fit_observed` with ``alpha``).
        build: The candidate's construction from a model (same N∧, same behaviour).
        behaviour: Shape ``(S, A)``; the operators' policy the improvement is measured against.
        alpha: The prior of :func:`fit_observed`.
        gamma: Discount in (0, 1).
        start: Shape ``(S,)``; d0.
        draws: Number of bootstrap logs.
        seed: Seed of the draws.
    """
    rng = np.random.default_rng(seed)
    base_old = policy_values(fitted, behaviour, gamma=gamma, start=start).start_value
    gaps = []
    for _ in range(draws):
        model = fit_observed(
            resample_counts(counts, alpha=alpha, rng=rng), alpha=alpha, gamma=gamma
        )
        policy = build(model)
        own = (
            policy_values(model, policy, gamma=gamma, start=start).start_value
            - policy_values(model, behaviour, gamma=gamma, start=start).start_value
        )
        true = policy_values(fitted, policy, gamma=gamma, start=start).start_value - base_old
        gaps.append(own - true)
    if not gaps:
        return Optimism(0.0, 0.0)
    sd = float(np.std(gaps, ddof=1)) if len(gaps) > 1 else 0.0
    return Optimism(float(np.mean(gaps)), sd)
