"""Does the log bear out the model's claimed improvement? The validation status.

Rules (docs/decisions.md, "Validation: status rules"), with the model's claim ``(E[ΔV], σ(ΔV),
ΔV_guaranteed)`` and the off-policy interval ``[lo, hi]`` of ΔV on held-out units:

* ``"contradicted"``: ``hi < ΔV_guaranteed`` (the data rule out the value the model
  guarantees), or ``hi < 0 < E[ΔV]`` (the data show a loss where the model expects a gain);
* else ``"validated"``: ``lo > 0`` (the data alone show a gain, and, not being contradicted,
  they are consistent with the claim);
* else ``"not-validated"``: the interval holds 0 and the claim; the data are too thin to tell
  (also when there are fewer than two held-out units).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from core.estimate import Estimate
from core.validation._check import MIN_UNITS, ModelCheck, check_model
from core.validation._horizon import predict
from core.validation._offpolicy import (
    OffPolicyValue,
    off_policy_value,
    smoothed_behaviour,
    supported_horizon,
)
from core.validation._segments import Segments, Split, segment

__all__ = [
    "MIN_EFFECTIVE_UNITS",
    "Claim",
    "Validation",
    "claim_on_units",
    "improvement_status",
    "validate",
]

MIN_EFFECTIVE_UNITS = 30.0
"""Effective held-out units (Kish) the off-policy horizon keeps at every step."""

Status = Literal["validated", "not-validated", "contradicted"]


@dataclass(frozen=True)
class Claim:
    """The model's claim about ``ΔV = V^π − V^πb``.

    Attributes:
        expected: ``E[ΔV]`` (reward units).
        sigma: ``σ(ΔV)``.
        guaranteed: The reported lower bound, e.g. ``expected − ξ·sigma``.
    """

    expected: float
    sigma: float
    guaranteed: float


def claim_on_units(
    estimate: Estimate,
    policy: ArrayLike,
    behaviour: ArrayLike,
    units: Segments,
    *,
    gamma: float,
    xi: float,
) -> Claim:
    """The model's ΔV over exactly the units' starts and horizons, with its joint σ.

    What the off-policy estimate on those units measures, so that the two are comparable
    also for a continuing log whose segments start anywhere.
    """
    pred = predict(
        estimate, [policy, behaviour], gamma, units.start, units.horizon, coefficients=[1, -1]
    )
    return Claim(pred.mean, pred.sigma, pred.mean - xi * pred.sigma)


def improvement_status(claim: Claim, ope: OffPolicyValue) -> tuple[Status, str]:
    """The status of the claim against the off-policy estimate, and a sentence saying why.

    Returns:
        ``(status, description)``; see the module docstring for the rules.
    """
    pct = f"{100 * ope.level:.0f} %"
    seen = (
        f"on {ope.units} held-out stretches of the log (up to {ope.horizon} steps each) the new "
        f"policy would have earned "
        f"{ope.delta:+.4g} per stretch compared with today's operation ({pct} interval "
        f"{ope.delta_low:+.4g} to {ope.delta_high:+.4g})"
    )
    said = (
        f"the model claims {claim.expected:+.4g} ± {claim.sigma:.3g}, at least "
        f"{claim.guaranteed:+.4g}"
    )
    if ope.units < MIN_UNITS:
        return "not-validated", f"Not validated: only {ope.units} held-out stretch(es) of log."
    if not math.isfinite(ope.delta):
        return "not-validated", (
            f"Not validated: in the {ope.units} held-out stretches of the log the operators "
            "never took some of the new policy's actions, so the data cannot value it."
        )
    if ope.delta_high < claim.guaranteed or (ope.delta_high < 0.0 < claim.expected):
        return "contradicted", f"Contradicted: {seen}, while {said}; do not trust the claim."
    if ope.delta_low > 0.0:
        return "validated", f"Validated: {seen}, in line with the model ({said})."
    return (
        "not-validated",
        f"Not validated: {seen}, which cannot tell a gain from a loss; {said}. "
        "More logged data would settle it.",
    )


@dataclass(frozen=True)
class Validation:
    """Everything :func:`validate` checks about a recommended policy.

    Attributes:
        status: ``"validated"``, ``"not-validated"`` or ``"contradicted"``.
        description: One sentence a plant engineer can read.
        model_check: The held-out model check of the behaviour policy (horizon ``H``).
        horizon: The off-policy horizon: the held-out units re-cut to at most this many
            steps (:func:`supported_horizon`; 0 when the data never show the policy's
            actions).
        claim: The model's ΔV over those units (``None`` when ``horizon`` is 0).
        doubly_robust: The DR estimate that decides the status (``None`` likewise).
        importance_sampling: The model-free PDWIS estimate, for comparison.
    """

    status: Status
    description: str
    model_check: ModelCheck
    horizon: int
    claim: Claim | None
    doubly_robust: OffPolicyValue | None
    importance_sampling: OffPolicyValue | None


def _off_policy_horizon(
    split: Split, policy: ArrayLike, weights: ArrayLike, min_effective: float
) -> int:
    """The longest ``h ≤ H`` whose re-cut held-out units keep ``min_effective`` at every step.

    Shorter pieces are more numerous, so the effective sample size grows as ``h`` falls;
    bisection on ``h`` (docs/decisions.md, "Validation: off-policy horizon").
    """

    def supported(h: int) -> bool:
        pieces = segment(split.validation, h)
        return supported_horizon(pieces, policy, weights, min_effective=min_effective) >= h

    units = split.validation_units
    if units.n_units == 0 or not supported(1):
        return 0
    low, high = 1, int(units.horizon.max())
    while low < high:
        mid = (low + high + 1) // 2
        low, high = (mid, high) if supported(mid) else (low, mid - 1)
    return low


def validate(
    estimate: Estimate,
    policy: ArrayLike,
    split: Split,
    *,
    gamma: float,
    xi: float,
    rng: np.random.Generator,
    behaviour: ArrayLike | None = None,
    level: float = 0.9,
    min_effective: float = MIN_EFFECTIVE_UNITS,
) -> Validation:
    """Check a recommended policy on the held-out part of a log.

    The model check runs on the held-out units as cut by :func:`holdout`. The off-policy
    check re-cuts them to the longest horizon over which the importance weights of the
    re-cut units keep ``min_effective`` effective units at every step, and compares the
    estimate with the model's own ΔV over exactly those starts and horizons
    (:func:`claim_on_units`).

    Args:
        estimate: The model fitted on ``split.train`` only.
        policy: Shape ``(S, A)``; the recommended policy.
        split: From :func:`holdout`.
        gamma: Discount γ in (0, 1).
        xi: The ξ of the claim's guaranteed ΔV.
        rng: Source of the bootstrap.
        behaviour: Shape ``(S, A)``; the operators' policy for the model's predictions
            (default: :func:`smoothed_behaviour` of the training part, which is always
            used for the importance weights).
        level: Two-sided coverage of the off-policy intervals.
        min_effective: Effective units the off-policy horizon must keep.

    Returns:
        The validation; the status comes from the doubly robust estimate.
    """
    weights = smoothed_behaviour(split.train)
    pi_b = weights if behaviour is None else np.asarray(behaviour, dtype=np.float64)
    units = split.validation_units
    check = check_model(estimate, pi_b, units, gamma=gamma, sample="held-out")
    horizon = _off_policy_horizon(split, policy, weights, min_effective)
    if horizon == 0:
        text = (
            f"Not validated: in the {units.n_units} held-out stretches of the log the operators "
            f"too rarely act as the new policy would (fewer than {min_effective:g} effective "
            "stretches even for one step) to check it; log some of the new policy's actions."
        )
        return Validation("not-validated", text, check, 0, None, None, None)
    short = segment(split.validation, horizon)
    claim = claim_on_units(estimate, policy, pi_b, short, gamma=gamma, xi=xi)
    dr = off_policy_value(
        short, policy, weights, gamma=gamma, rng=rng, estimate=estimate, level=level
    )
    wis = off_policy_value(short, policy, weights, gamma=gamma, rng=rng, level=level)
    status, text = improvement_status(claim, dr)
    return Validation(status, text, check, horizon, claim, dr, wis)
