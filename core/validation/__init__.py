"""Checks of a recommended policy on the log itself (issue 11, item 3).

Entry points, each taking plain arrays, a :class:`~core.improvement.Batch` and an
:class:`~core.estimate.Estimate`::

    from core.validation import default_horizon, holdout, validate

    split = holdout(batch, default_horizon(gamma), rng)      # train / held-out units
    estimate = fit(split.train.counts(), transitions, rewards)
    ...                                                       # choose a policy on split.train
    result = validate(estimate, policy, split, gamma=gamma, xi=2.0, rng=rng)
    result.status, result.description, result.model_check.passed

Prefer :func:`claim_on_units` (the model's ΔV over exactly the held-out units' starts and
horizons) to an infinite-horizon claim from the start distribution when calling
:func:`improvement_status`: the off-policy estimate measures the former. For a start
distribution ``d0`` over cells, ``predict(est, [pi], gamma, np.arange(S), np.full(S, h),
weights=d0)`` is its ``h``-step value.

The pieces: :func:`predict` (finite-horizon prediction of a policy, or of a contrast such as
ΔV, with its first-order σ), :func:`check_model` (the model check of the behaviour policy on
truncated returns), :func:`off_policy_value` (PDWIS / DR with a bootstrap interval),
:func:`improvement_status` (validated / not-validated / contradicted), :func:`segment` and
:func:`holdout` (episodes and segments of a log). Decisions: docs/decisions.md, section
"Validation".
"""

from core.validation._check import MIN_UNITS, Z_CRITICAL, ModelCheck, check_model
from core.validation._horizon import Prediction, logged_values, predict, value_sequence
from core.validation._offpolicy import (
    N_BOOTSTRAP,
    OffPolicyValue,
    off_policy_value,
    smoothed_behaviour,
)
from core.validation._segments import Segments, Split, default_horizon, holdout, segment
from core.validation._status import (
    MIN_EFFECTIVE_UNITS,
    Claim,
    Validation,
    claim_on_units,
    improvement_status,
    validate,
)

__all__ = [
    "MIN_EFFECTIVE_UNITS",
    "MIN_UNITS",
    "N_BOOTSTRAP",
    "Z_CRITICAL",
    "Claim",
    "ModelCheck",
    "OffPolicyValue",
    "Prediction",
    "Segments",
    "Split",
    "Validation",
    "check_model",
    "claim_on_units",
    "default_horizon",
    "holdout",
    "improvement_status",
    "logged_values",
    "off_policy_value",
    "predict",
    "segment",
    "smoothed_behaviour",
    "validate",
    "value_sequence",
]
