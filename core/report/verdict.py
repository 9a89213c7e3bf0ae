"""The verdict on a recommended policy, and the sentences that explain it.

Rules (docs/decisions.md, "The verdict"), with the claim's guaranteed ΔV ``G`` at ξ (after
the selection correction where the method makes one) and the held-out status:

* ``"deploy"`` iff ``G > 0`` and the status is not ``"contradicted"``. A ``"not-validated"``
  status does not block it (the reason then says "not validated"): the held-out check is too
  weak to demand agreement. On the random-MDP calibration (bench/README.md, "Calibration",
  300 logs of 5,000 steps) it validated 97 of 158 true gains, called 55 not-validated and
  6 contradicted; on the 1,728-cell plant-size log its horizon fell to 2–4 steps. Requiring
  "validated" would throw away a third or more of the true gains at long logs and nearly all
  at plant sizes, while the guarantee itself is what is calibrated. A contradiction blocks:
  the data rule the claim out (false contradictions: 6 of 158 true gains, 3.8 %).
* ``G > 0`` but ``"contradicted"``: ``"not-better"``; the data rule out the claim.
* ``ξ < 0`` (certain-optimal solves only): never ``"deploy"``; the bound is optimistic.
* ``G ≤ 0``: the method's own verdict if it gives one (SigmaQ's: ``"collect-more-data"`` when
  a gain is expected but not guaranteed), else ``"collect-more-data"`` when ``E[ΔV] > 0``,
  else ``"not-better"``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

if TYPE_CHECKING:
    from core.improvement_stage import Outcome

__all__ = ["Verdict", "verdict"]

Verdict = Literal["deploy", "not-better", "collect-more-data"]
Status = Literal["validated", "not-validated", "contradicted"]


def _status(outcome: Outcome) -> tuple[Status, str]:
    if outcome.validation is None:
        return "not-validated", (
            "Nothing to check on held-out data: the recommendation is today's operation."
        )
    return outcome.validation.status, outcome.validation.description


def verdict(outcome: Outcome) -> tuple[Verdict, str, Status, str]:
    """The verdict, its reason, the validation status and the validation sentence.

    Args:
        outcome: A choice of the improvement stage with its held-out validation.

    Returns:
        ``(verdict, verdict_reason, validated, validation)``.
    """
    c = outcome.choice
    status, text = _status(outcome)
    bound = f"guaranteed ΔV {c.guaranteed:+.4g} at ξ = {c.xi_corrected:.3g}"
    if not c.corrected:
        bound += " (not corrected for choosing the policy on the same data)"
    claim = f"E[ΔV] = {c.expected:+.4g} ± {c.sigma:.3g}, P(ΔV > 0) = {c.probability:.3f}"
    if c.xi < 0:
        # Only a certain-optimal solve takes ξ < 0: its "bound" lies above the expectation.
        chosen: Verdict = "collect-more-data" if c.expected > 0 else "not-better"
        return (
            chosen,
            f"ξ < 0 is optimistic and guarantees nothing ({claim}); solve with ξ ≥ 0 for a "
            "guarantee. Keep today's operation.",
            status,
            text,
        )
    if c.guaranteed > 0 and not c.keeps_today:
        if status == "contradicted":
            return (
                "not-better",
                f"The model claimed a gain ({claim}; {bound}), but the held-out data "
                "contradict it: the claim is rejected and today's operation kept (ΔV = 0); "
                "check the grid and the log.",
                status,
                text,
            )
        checked = (
            "and the held-out data confirm it"
            if status == "validated"
            else "not validated: the held-out data can neither confirm nor refute it"
        )
        return (
            "deploy",
            f"Better than today's operation ({claim}; {bound}), {checked}. Cells without "
            "support are left to the operators.",
            status,
            text,
        )
    if c.best is not None:
        e, s, g, raw = c.best
        candidate = (
            f"the best candidate policy gains {raw:+.4g} on the fitted model, "
            f"{e:+.4g} ± {s:.3g} after the corrections for thin data and for choosing it on "
            f"the same data, guaranteed only {g:+.4g} at ξ = {c.xi_corrected:.3g}"
        )
    else:
        candidate = f"the policy would gain {claim}; {bound}"
    if c.method_verdict is not None:
        chosen = "collect-more-data" if c.method_verdict == "collect-more-data" else "not-better"
    else:
        chosen = "collect-more-data" if c.expected > 0 else "not-better"
    if chosen == "collect-more-data":
        reason = (
            f"Not guaranteed better than today's operation: {candidate}. Keep today's "
            "operation and log more of the (cell, action) pairs listed in collect_more, "
            "then solve again."
        )
    else:
        reason = (
            f"Not better than today's operation: {candidate}. Keep today's operation; the "
            "log shows no change that would pay."
        )
    return chosen, reason, status, text
