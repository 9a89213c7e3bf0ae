"""The improvement stage of the pipeline: a fitted log → one checked improvement per ξ.

Steps (docs/decisions.md, "The improvement stage"):

1. The log's transitions become a :class:`~core.improvement.Batch` (:meth:`FittedModel.batch`).
2. :func:`core.validation.holdout` keeps every k-th unit (episode, or segment of
   ``default_horizon(γ)`` steps of a continuing log) for the model-free check; the policy is
   chosen on the rest only.
3. The method named by ``solve.improvement.method`` (registry :data:`METHODS`, no if/else
   chain) runs on the training part. SigmaQ's method makes its own claim about
   ``ΔV = V^π − V^πb`` with the selection correction, and leaves to the operators the cells
   where they act on the position within the cell (:meth:`FittedModel.confounded_cells`,
   :mod:`core.within_cell`); for a reference method, and for a
   certain-optimal policy, the claim is the first-order ΔV of the same model (one adjoint
   solve), *uncorrected* — :attr:`Outcome.corrected` says which.
4. :func:`core.validation.validate` checks the policy on the held-out units (finite-horizon
   model check of the behaviour policy, DR/PDWIS off-policy ΔV and its status).

The verdict and every sentence about it are worded in :mod:`core.report.improvement`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from scipy.special import ndtr

from core.estimate import Estimate, fit
from core.improvement import (
    REFERENCE_METHODS,
    Batch,
    empirical_behaviour,
    fit_observed,
    guaranteed_improvements,
    improvement_moments,
)
from core.spec import ImprovementSpec, SolveSpec
from core.stages import CHECK, FIT, StageCallback, solve_stage
from core.validation import (
    ModelCheck,
    Split,
    Validation,
    check_model,
    default_horizon,
    holdout,
    smoothed_behaviour,
    validate,
)

if TYPE_CHECKING:
    from core.fitted import FittedModel

__all__ = ["METHODS", "Choice", "Outcome", "Stage", "claim_of", "improve"]

_TOP_PAIRS = 10


@dataclass(frozen=True, eq=False)
class Choice:
    """A method's policy for one ξ and its claim about ΔV (on the training part).

    Attributes:
        xi: The requested ξ.
        policy: Shape ``(S, A)``.
        deferred: Shape ``(S,)``; cells where the policy is the operators' distribution.
        expected: E[ΔV].
        sigma: σ(ΔV).
        guaranteed: The lower bound at ξ (after the correction when ``corrected``).
        probability: P(ΔV > 0) = Φ(E/σ).
        corrected: Whether the method corrected its bound for choosing on the same data.
        xi_corrected: The ξ the bound uses (``xi`` when uncorrected).
        keeps_today: Whether the method itself keeps today's operation everywhere.
        method_verdict: The method's own verdict, if it gives one (SigmaQ's method).
        best: ``(E[ΔV], σ, bound, model gain)`` of the best candidate when the method keeps
            today's operation (what it could not guarantee; the model gain is E[ΔV] before
            the corrections for thin data and for the choice), else None.
        collect_more: Up to 10 ``(cell, action, share of Var ΔV)``.
        confounded: Cells the method left to the operators because they act there on the
            position within the cell (:mod:`core.within_cell`), in increasing order.
    """

    xi: float
    policy: NDArray[np.float64]
    deferred: NDArray[np.bool_]
    expected: float
    sigma: float
    guaranteed: float
    probability: float
    corrected: bool
    xi_corrected: float
    keeps_today: bool = False
    method_verdict: str | None = None
    best: tuple[float, float, float, float] | None = None
    collect_more: list[tuple[int, int, float]] = field(default_factory=list)
    confounded: list[int] = field(default_factory=list)


@dataclass(frozen=True, eq=False)
class Outcome:
    """A choice with its held-out validation.

    ``validation`` is None when the choice keeps today's operation: nothing to check.
    """

    choice: Choice
    validation: Validation | None


@dataclass(frozen=True, eq=False)
class Stage:
    """Everything the report needs from the improvement stage.

    Attributes:
        split: The training / held-out split of the log.
        model: The model fitted on the training part (the one the claims and the per-cell
            values use).
        behaviour: Shape ``(S, A)``; π̂_b of the whole log (what "the operators" means in a
            deferred cell).
        model_check: core.validation's finite-horizon check of the behaviour policy on the
            held-out units.
        outcomes: One per ξ of the solve, in its order.
        method: The registry name of the method (or ``"certain-optimal"``).
    """

    split: Split
    model: Estimate
    behaviour: NDArray[np.float64]
    model_check: ModelCheck
    outcomes: list[Outcome]
    method: str


Method = Callable[
    [Batch, Estimate, NDArray[np.float64], SolveSpec, NDArray[np.bool_]], list[Choice]
]
"""``(train, model, start, solve, confounded cells) → one choice per ξ``."""


def _deferred(policy: NDArray[np.float64], behaviour: NDArray[np.float64]) -> NDArray[np.bool_]:
    return np.asarray(np.all(np.abs(policy - behaviour) <= 1e-12, axis=1))


def _top(pair: NDArray[np.float64]) -> list[tuple[int, int, float]]:
    total = float(pair.sum())
    if total <= 0:
        return []
    a = pair.shape[1]
    flat = np.argsort(-pair, axis=None, kind="stable")[:_TOP_PAIRS]
    return [(int(i // a), int(i % a), float(pair.flat[i] / total)) for i in flat if pair.flat[i]]


def claim_of(
    train: Batch,
    model: Estimate,
    policy: NDArray[np.float64],
    start: NDArray[np.float64],
    *,
    gamma: float,
    xis: list[float],
) -> list[Choice]:
    """The model's uncorrected claim about ``policy`` (one solve's worth), one per ξ.

    ΔV's first-order moments from one adjoint solve per policy, with the error of π̂_b
    (estimated from ``train``) included; cells whose row equals π̂_b defer to the operators.
    """
    pi_b = empirical_behaviour(train)
    visits = np.bincount(train.state, minlength=train.n_states).astype(np.float64)
    deferred = _deferred(policy, pi_b)
    mom = improvement_moments(
        model, policy, pi_b, gamma=gamma, start=start, behaviour_visits=visits, deferred=deferred
    )
    e, s = mom.expected, mom.sigma
    prob = float(ndtr(e / s)) if s > 0 else float(e > 0)
    top = _top(mom.pair_variance)
    return [
        Choice(xi, policy, deferred, e, s, e - xi * s, prob, False, xi, collect_more=top)
        for xi in xis
    ]


def _sigmaq(
    train: Batch,
    model: Estimate,
    start: NDArray[np.float64],
    solve: SolveSpec,
    confounded: NDArray[np.bool_],
) -> list[Choice]:
    p = solve.improvement
    held = [int(s) for s in np.flatnonzero(confounded)]
    results = guaranteed_improvements(
        train,
        gamma=solve.gamma,
        xis=solve.xis,
        start=start,
        alpha=p.alpha,
        pessimism=p.pessimism,
        bootstrap=p.bootstrap,
        confounded=confounded,
    )
    return [
        Choice(
            xi=r.xi,
            policy=r.policy,
            deferred=r.deferred,
            expected=r.expected,
            sigma=r.sigma,
            guaranteed=r.guaranteed,
            probability=r.probability,
            corrected=True,
            xi_corrected=r.xi_corrected,
            keeps_today=r.threshold is None,
            method_verdict=r.verdict,
            best=(
                None
                if r.best is None or r.threshold is not None
                else (
                    r.best.expected,
                    r.best.sigma,
                    r.best.guaranteed,
                    r.best.expected + r.best.allowance + r.best.optimism,
                )
            ),
            collect_more=list(r.collect_more_data),
            confounded=held,
        )
        for r in results
    ]


def _reference(name: str) -> Method:
    def method(
        train: Batch,
        model: Estimate,
        start: NDArray[np.float64],
        solve: SolveSpec,
        confounded: NDArray[np.bool_],
    ) -> list[Choice]:
        # A reference method runs as published: it does not know confounded cells.
        found = REFERENCE_METHODS[name](train, gamma=solve.gamma, **solve.improvement.params())
        policy = np.asarray(found.policy, dtype=np.float64)
        return claim_of(train, model, policy, start, gamma=solve.gamma, xis=solve.xis)

    method.__doc__ = f"The reference method {name!r} with the model's uncorrected claim."
    return method


METHODS: dict[str, Method] = {
    "sigmaq": _sigmaq,
    **{name: _reference(name) for name in REFERENCE_METHODS},
}
"""The improvement methods by their ``solve.improvement.method`` names."""


def _check(model: Estimate, split: Split, gamma: float) -> ModelCheck:
    return check_model(
        model,
        smoothed_behaviour(split.train),
        split.validation_units,
        gamma=gamma,
        sample="held-out",
    )


def improve(
    fitted: FittedModel,
    solve: SolveSpec,
    start: NDArray[np.float64],
    *,
    policies: list[NDArray[np.float64]] | None = None,
    stage: StageCallback | None = None,
) -> Stage:
    """Split the log, choose (or take) the policies, claim ΔV and validate.

    Args:
        fitted: The fitted model (its transitions).
        solve: The solve spec (γ, ξ, objective, improvement parameters).
        start: Shape ``(S,)``; the start distribution d0.
        policies: With objective ``"certain-optimal"``: the solved policy per ξ, whose
            claims are then the model's, uncorrected; None runs the improvement method.
        stage: Told ``fit``, ``solve ξ 1-n of n`` (the method's sweep) and ``check``.

    Returns:
        The stage's results.
    """
    spec: ImprovementSpec = solve.improvement
    rng = np.random.default_rng(spec.seed)
    batch = fitted.batch()
    split = holdout(batch, default_horizon(solve.gamma), rng, every=spec.validation_every)
    counts = split.train.counts()
    tell = stage or (lambda _: None)
    n = len(solve.xis)
    if policies is None:
        tell(FIT)
        model = fit_observed(counts, alpha=spec.alpha, gamma=solve.gamma)
        tell(solve_stage(1, n, n))
        choices = METHODS[spec.method](split.train, model, start, solve, fitted.confounded_cells())
        name: str = spec.method
    else:
        model = fit(counts, *fitted.estimator.to_core())
        choices = [
            claim_of(split.train, model, p, start, gamma=solve.gamma, xis=[xi])[0]
            for p, xi in zip(policies, solve.xis, strict=True)
        ]
        name = "certain-optimal"
    tell(CHECK)
    outcomes = []
    for c in choices:
        checked = None
        if not c.keeps_today:
            checked = validate(
                model, c.policy, split, gamma=solve.gamma, xi=c.xi_corrected, rng=rng
            )
            if checked.status == "contradicted" and policies is None:
                # The held-out data rule the claim out, and the verdict says "keep today's
                # operation": the operators keep every cell, so that `act` and the policy table
                # serve what the verdict says (docs/decisions.md, "The improvement stage").
                c = replace(c, deferred=np.ones_like(c.deferred))
        outcomes.append(Outcome(c, checked))
    behaviour = empirical_behaviour(batch)
    check = _check(model, split, solve.gamma)
    return Stage(split, model, behaviour, check, outcomes, name)
