"""SigmaQ's safe policy improvement: the policy with the best *guaranteed* gain over today.

The method, in four steps (decisions and measurements: docs/decisions.md, bench/README.md):

1. **Model.** :func:`~core.improvement._model.fit_observed`: a Dirichlet prior on the observed
   successors only, rewards per (s, a, s'), untried pairs a pessimistic equivariant self-loop.
2. **Candidates** (:mod:`~core.improvement._family`). Π≤b-SPIBB policies for a ladder of
   thresholds N∧ (pairs seen fewer than N∧ times keep at most the operators' probability),
   the same built on the allowance's pessimistic model (they give up a thin pair where its
   gain does not survive step 3's allowance), and optionally Approx-Soft-SPIBB for a ladder of
   budgets ε (off by default: measured, it never had the best bound on Wet Chicken).
3. **Score.** Each candidate's improvement ``ΔV = V^π(d0) − V^πb(d0)`` is scored by its
   lower confidence bound ``E[ΔV] − ξ_K σ(ΔV)``, with the first-order σ of one adjoint solve
   (:mod:`~core.improvement._adjoint`) including the error of the estimated behaviour policy.
   E[ΔV] is the model's less an *unseen-successor allowance* (:mod:`~core.improvement._allowance`):
   a pair seen N times may hide successors of mass ~ β/(N + β) (Good–Turing's less one
   standard error where that is larger), charged at their worst on the occupancy the new
   policy adds; that mass's own uncertainty enters σ. This is what keeps the bound honest
   after the choice (the optimizer's curse feeds on thin pairs).
   ξ_K corrects for choosing among K candidates (:mod:`~core.improvement._simultaneous`):
   the union bound ``Φ⁻¹(1 − (1 − Φ(ξ))/K)`` or the simultaneous max-t quantile of the
   candidates' jointly normal errors (``correction=``); with ``spread`` a candidate's σ is at
   least the spread of its bootstrap gaps, the within-candidate selection error that a fixed
   policy's σ misses (:mod:`~core.improvement._optimism`). With ``holdout > 0`` the
   candidates are built on one part of the log and scored on the rest (time blocks or whole
   episodes); measured honest but weaker, hence off by default.
4. **Verdict.** ``deploy`` if some candidate's bound is positive: of those, the one expected
   to gain most (``choose="expected"``, the default; the correction makes the bounds hold
   simultaneously, so the choice keeps the guarantee) or the one with the best bound
   (``"bound"``); otherwise keep today's
   operation (ΔV = 0 exactly) with ``collect-more-data`` when the best candidate is expected
   to improve but cannot guarantee it (with the pairs whose data would raise its bound most),
   else ``not-better``.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from core.improvement._adjoint import improvement_moments, policy_values
from core.improvement._allowance import successor_tallies, unseen_allowance, unseen_mass
from core.improvement._batch import Batch, Improvement, empirical_behaviour
from core.improvement._choice import Candidate, Choice, GuaranteedImprovement, decide
from core.improvement._family import Pessimism, candidate_family
from core.improvement._model import fallback_reward, fit_observed
from core.improvement._optimism import optimism
from core.improvement._simultaneous import (
    ClaimTerms,
    improvement_covariance,
    max_t_xi,
    union_bound_xi,
)

__all__ = [
    "DEFAULT_ALPHA",
    "DEFAULT_BOOTSTRAP",
    "DEFAULT_CHOICE",
    "DEFAULT_CORRECTION",
    "DEFAULT_EPSILONS",
    "DEFAULT_PESSIMISM",
    "DEFAULT_PESSIMISTIC_THRESHOLDS",
    "DEFAULT_SPREAD",
    "DEFAULT_THRESHOLDS",
    "Candidate",
    "Choice",
    "Correction",
    "GuaranteedImprovement",
    "guaranteed_improvement",
    "guaranteed_improvements",
]

DEFAULT_THRESHOLDS: tuple[int, ...] = (1, 2, 3, 5, 10, 20, 50, 100, 200)
"""The N∧ ladder of the candidate family (counts of a pair below which π ≤ π_b there)."""

DEFAULT_EPSILONS: tuple[float, ...] = ()
"""The ε ladder of the Approx-Soft-SPIBB candidates (error budget per cell); none by default
(measured, docs/decisions.md: they only raised ξ_K)."""

DEFAULT_PESSIMISTIC_THRESHOLDS: tuple[int, ...] = (1, 2, 3, 5, 10)
"""The N∧ ladder of the Π≤b-SPIBB candidates built on the pessimistic model
(:mod:`~core.improvement._pessimistic`); 0 constrains no pair."""

DEFAULT_ALPHA = 0.5
"""Prior concentration per observed successor (measured: docs/decisions.md)."""

DEFAULT_PESSIMISM = 0.25
"""β of the unseen-successor allowance (measured: docs/decisions.md)."""

DEFAULT_BOOTSTRAP = 8
"""Redrawn logs per candidate for the optimizer's-curse correction (docs/decisions.md)."""

Correction = Literal["max-t", "union"]
"""How ξ is raised for the choice among K candidates (:mod:`~core.improvement._simultaneous`):
``"max-t"`` the simultaneous quantile under the candidates' joint normal errors, ``"union"``
the union bound."""

DEFAULT_CORRECTION: Correction = "union"
"""The selection correction: the union bound (max-t measured: it let runs below π_b through at
ξ = 1; docs/decisions.md, "Selection correction")."""

DEFAULT_SPREAD = True
"""A candidate's σ is at least the spread of its bootstrap gaps: measured to meet the ξ = 2
honesty target on Wet Chicken that the union bound alone missed (docs/decisions.md)."""

DEFAULT_CHOICE: Choice = "expected"
"""Deploy the largest expected gain among the guaranteed candidates (measured on 400 Wet
Chicken logs: a higher mean and fewer bounds above the truth than the best bound;
docs/decisions.md, "Which guaranteed candidate is deployed")."""

_HOLDOUT_BLOCKS = 10


def _split(batch: Batch, holdout: float) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Masks (build, score) of the transitions: whole episodes, else time blocks.

    Every ``1/holdout``-th unit goes to scoring, spread over the log so that both parts see
    the same drift of operation; a single continuing episode is cut into
    ``_HOLDOUT_BLOCKS`` consecutive time blocks (the cut breaks only ~10 transitions' worth
    of dependence).
    """
    n = batch.n_transitions
    episodes = np.unique(batch.episode)
    if episodes.size >= 2 * _HOLDOUT_BLOCKS:
        unit = np.searchsorted(episodes, batch.episode)
        n_units = episodes.size
    else:
        n_units = _HOLDOUT_BLOCKS
        unit = np.arange(n) * n_units // max(n, 1)
    period = max(2, round(1.0 / holdout))
    score = (unit % period) == period - 1
    return ~score, score


def _deferred_cells(
    policy: NDArray[np.float64], behaviour: NDArray[np.float64]
) -> NDArray[np.bool_]:
    """Cells where ``policy`` is the operators' own distribution: control goes back to them."""
    return np.asarray(np.all(np.abs(policy - behaviour) <= 1e-12, axis=1))


def guaranteed_improvements(
    batch: Batch,
    *,
    gamma: float,
    xis: list[float],
    behaviour: NDArray[np.float64] | None = None,
    start: NDArray[np.float64] | None = None,
    alpha: float = DEFAULT_ALPHA,
    thresholds: tuple[int, ...] = DEFAULT_THRESHOLDS,
    holdout: float = 0.0,
    pessimism: float = DEFAULT_PESSIMISM,
    bootstrap: int = DEFAULT_BOOTSTRAP,
    epsilons: tuple[float, ...] = DEFAULT_EPSILONS,
    pessimistic_thresholds: tuple[int, ...] = DEFAULT_PESSIMISTIC_THRESHOLDS,
    correction: Correction = DEFAULT_CORRECTION,
    spread: bool = DEFAULT_SPREAD,
    choose: Choice = DEFAULT_CHOICE,
    confounded: NDArray[np.bool_] | None = None,
) -> list[GuaranteedImprovement]:
    """SigmaQ's safe improvement over the operators for several ξ (one candidate family).

    The entry point for a pipeline: give the log as a :class:`Batch` on a grid of S cells,
    γ, the start distribution and the list of ξ; one answer per ξ, in that order. The
    candidates and their moments are computed once and scored for every ξ.

    Args:
        batch: The logged transitions.
        gamma: Discount in (0, 1).
        xis: Confidence levels ξ ≥ 0 (the bound holds with probability Φ(ξ) nominally).
        behaviour: Shape ``(S, A)``; the operators' policy if known exactly (then its
            estimation error is 0 where the log covers it, see :func:`_operators`);
            default π̂_b from the log.
        start: Shape ``(S,)``; the start distribution d0 (default: the cells where the log's
            episodes start, by frequency).
        alpha: The prior's concentration per observed successor (:func:`fit_observed`).
        thresholds: The N∧ ladder of the Π≤b-SPIBB candidates.
        holdout: Fraction of the log held out for scoring, in [0, 0.5]; 0 scores on the
            whole log (the default: the allowance below keeps it calibrated, and holding
            out halves the data behind the policy; measured in docs/decisions.md).
        pessimism: β of the unseen-successor allowance (:mod:`~core.improvement._allowance`),
            ≥ 0.
        bootstrap: Number of redrawn logs measuring each candidate's optimizer's curse
            (:func:`~core.improvement._optimism.optimism`; 0: none; unused with a hold-out).
        epsilons: The ε ladder of the Approx-Soft-SPIBB candidates (empty: none).
        pessimistic_thresholds: The N∧ ladder of the candidates built on the pessimistic
            model (empty: none).
        correction: The selection correction of ξ (:data:`Correction`).
        spread: Take each candidate's σ as at least the sd of its bootstrap gaps (needs
            ``bootstrap ≥ 2``; the within-candidate selection that a fixed policy's σ misses).
        choose: Which candidate with a positive bound is deployed (:data:`Choice`).
        confounded: Shape ``(S,)``; cells where the operators act on what the grid does not
            show (:func:`core.within_cell.confounded_cells`): every candidate leaves them to
            the operators. None: no cell.

    Returns:
        One :class:`GuaranteedImprovement` per ξ.
    """
    if not 0.0 < gamma < 1.0:
        msg = f"gamma must lie in (0, 1), got {gamma!r}"
        raise ValueError(msg)
    if not 0.0 <= holdout <= 0.5:
        msg = f"holdout must lie in [0, 0.5], got {holdout!r}"
        raise ValueError(msg)
    d0 = _start_distribution(batch) if start is None else np.asarray(start, dtype=np.float64)
    build, score = (
        _split(batch, holdout) if holdout > 0 else (np.ones(batch.n_transitions, bool),) * 2
    )
    build_batch, score_batch = batch.select(build), batch.select(score)
    pi_build, _ = _operators(build_batch, behaviour)
    pi_score, cell_visits = _operators(score_batch, behaviour)

    score_counts = score_batch.counts()
    r_min = fallback_reward(score_counts, gamma)
    model_build = fit_observed(build_batch.counts(), alpha=alpha, gamma=gamma)
    model_score = (
        fit_observed(score_counts, alpha=alpha, gamma=gamma) if holdout > 0 else model_build
    )
    n_build = model_build.visits.reshape(batch.n_states, batch.n_actions)
    tallies = successor_tallies(score_counts)
    old = policy_values(model_score, pi_score, gamma=gamma, start=d0)
    build_counts = build_batch.counts()
    base = policy_values(model_build, pi_build, gamma=gamma, start=d0)
    acted = n_build.sum(axis=1) > 0
    pessimistic = Pessimism(
        unseen_mass(model_build.visits, successor_tallies(build_counts), pessimism),
        fallback_reward(build_counts, gamma) + gamma * float(base.v[acted].min()),
    )

    scored: list[tuple[Candidate, NDArray[np.float64], NDArray[np.bool_], NDArray[np.float64]]]
    scored = []
    terms: list[ClaimTerms] = []
    mass_variance = np.zeros(batch.n_states * batch.n_actions)
    seen: list[NDArray[np.float64]] = []
    for family, threshold, epsilon, construct in candidate_family(
        thresholds,
        epsilons,
        pessimistic_thresholds,
        pi_build,
        n_build,
        pessimistic,
        gamma=gamma,
        confounded=confounded,
    ):
        policy = construct(model_build)
        deferred = _deferred_cells(policy, pi_build)
        if deferred.all() or any(np.array_equal(policy, p) for p in seen):
            continue
        seen.append(policy)
        acting = np.where(deferred[:, None], pi_score, policy)
        mom = improvement_moments(
            model_score,
            acting,
            pi_score,
            gamma=gamma,
            start=d0,
            behaviour_visits=cell_visits,
            deferred=deferred,
            old=old,
        )
        charge = unseen_allowance(model_score, mom, pessimism, gamma, r_min, tallies)
        mass_variance = charge.mass_variance
        terms.append(ClaimTerms(mom.new, deferred, charge.exposure))
        pair_var = mom.pair_variance + charge.pair_variance(batch.n_states)
        sigma = math.sqrt(float(pair_var.sum() + mom.behaviour_variance.sum()))
        curse = 0.0
        if holdout == 0 and bootstrap > 0:
            gaps = optimism(
                score_counts,
                model_score,
                construct,
                pi_score,
                alpha=alpha,
                gamma=gamma,
                start=d0,
                draws=bootstrap,
            )
            curse = max(gaps.mean, 0.0)
            if spread:
                sigma = max(sigma, gaps.sd)
        expected = mom.expected - charge.allowance - curse
        cand = Candidate(
            threshold, expected, charge.allowance, curse, sigma, math.nan, epsilon, family
        )
        scored.append((cand, policy, deferred, pair_var))

    # In deferred cells the operators act: their given policy, else the log's estimate of it.
    full_behaviour = empirical_behaviour(batch) if behaviour is None else np.asarray(behaviour)
    visits = batch.action_counts()
    if correction == "max-t" and len(terms) > 1:
        cov = improvement_covariance(
            model_score,
            terms,
            old,
            gamma=gamma,
            behaviour_visits=cell_visits,
            unseen_variance=mass_variance,
        )
        corrected = [max_t_xi(xi, cov) for xi in xis]
    else:
        corrected = [union_bound_xi(xi, len(scored)) for xi in xis]
    return [
        decide(scored, xi, xi_k, full_behaviour, visits, n_states=batch.n_states, choose=choose)
        for xi, xi_k in zip(xis, corrected, strict=True)
    ]


def guaranteed_improvement(
    batch: Batch,
    *,
    gamma: float,
    xi: float,
    behaviour: NDArray[np.float64] | None = None,
    start: NDArray[np.float64] | None = None,
    alpha: float = DEFAULT_ALPHA,
    thresholds: tuple[int, ...] = DEFAULT_THRESHOLDS,
    holdout: float = 0.0,
    pessimism: float = DEFAULT_PESSIMISM,
    bootstrap: int = DEFAULT_BOOTSTRAP,
    epsilons: tuple[float, ...] = DEFAULT_EPSILONS,
    correction: Correction = DEFAULT_CORRECTION,
    spread: bool = DEFAULT_SPREAD,
    choose: Choice = DEFAULT_CHOICE,
) -> Improvement:
    """SigmaQ's method with the signature of the reference methods (one ξ).

    See :func:`guaranteed_improvements` for the arguments; returns the shared contract.
    """
    return guaranteed_improvements(
        batch,
        gamma=gamma,
        xis=[xi],
        behaviour=behaviour,
        start=start,
        alpha=alpha,
        thresholds=thresholds,
        holdout=holdout,
        pessimism=pessimism,
        bootstrap=bootstrap,
        epsilons=epsilons,
        correction=correction,
        spread=spread,
        choose=choose,
    )[0].to_improvement()


def _operators(
    batch: Batch, behaviour: NDArray[np.float64] | None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The operators' policy as the method uses it, and the visits its estimate rests on.

    A given ``behaviour`` is used in the cells where the log tried every action it uses
    (its estimation error there is 0: visits ``inf``); elsewhere, and without one, the log's
    frequencies π̂_b with their multinomial error. A known policy's mass on untried pairs
    would otherwise enter ΔV through values no data constrains: the model's pessimistic
    self-loop made moving away from them look like a gain (measured on the SPIBB gridworld
    at 10 trajectories: one run in ten deployed below π_b).

    Returns:
        ``(π, n)``: shapes ``(S, A)`` and ``(S,)``.
    """
    n = batch.action_counts()
    hat = empirical_behaviour(batch)
    visits = n.sum(axis=1)
    if behaviour is None:
        return hat, visits
    given = np.asarray(behaviour, dtype=np.float64)
    covered = np.all((given == 0) | (n > 0), axis=1)
    return np.where(covered[:, None], given, hat), np.where(covered, np.inf, visits)


def _start_distribution(batch: Batch) -> NDArray[np.float64]:
    """The cells where the log's episodes start, by frequency (shape ``(S,)``)."""
    first = np.ones(batch.n_transitions, dtype=bool)
    first[1:] = batch.episode[1:] != batch.episode[:-1]
    d0 = np.bincount(batch.state[first], minlength=batch.n_states).astype(np.float64)
    out: NDArray[np.float64] = d0 / d0.sum()
    return out
