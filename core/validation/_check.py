"""The model check, redone: do the log's truncated returns agree with the model's prediction?

Test (docs/decisions.md, "Validation: the model check"). For the checked units ``e`` (episodes
or segments, see :mod:`core.validation._segments`), with observed truncated returns ``G_e`` and
the model's prediction ``V̂_e = V̂^{πb}_{h_e}(s_e)`` for the behaviour policy, start ``s_e`` and
horizon ``h_e``:

* residuals ``ε_e = G_e − V̂_e``, their mean ``ε̄`` and standard error ``se`` (sample standard
  deviation / √n);
* the model's σ of the mean prediction, ``σ`` (delta method, :func:`predict`);
* ``z = ε̄ / sqrt(σ² + se²)``; the model fails when ``|z| > z_critical``.

Residuals rather than returns: given its start state, a unit's return has expectation
``V_{h_e}(s_e)`` under a Markov model whatever came before, so the residuals of consecutive
segments of one trajectory are uncorrelated (a martingale difference sequence) and ``se`` is
valid for them; subtracting the prediction also removes the spread of the start states.
There is no truncation allowance: prediction and observation are the same truncated sum, and
a reward offset ``c`` moves both by the same ``c (1 − γ^h)/(1 − γ)`` on every unit that did not
terminate.

Held-out units make ``σ`` (from the training data) and ``se`` (from the held-out ones)
independent. In-sample the fit has seen the checked transitions, so the residuals are smaller
than they would be for the true model and ``σ² + se²`` over-counts: the test is conservative
there, and says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from numpy.typing import ArrayLike

from core.estimate import Estimate
from core.validation._horizon import predict
from core.validation._segments import Segments

__all__ = ["MIN_UNITS", "Z_CRITICAL", "ModelCheck", "check_model"]

Z_CRITICAL = 3.0
"""Tolerance in combined standard deviations (a false alarm rate of 0.27 % if normal)."""

MIN_UNITS = 2
"""The standard error of the residuals needs at least two units."""


@dataclass(frozen=True)
class ModelCheck:
    """The outcome of :func:`check_model`.

    Attributes:
        applicable: Whether there were at least :data:`MIN_UNITS` units to compare.
        passed: ``None`` when not applicable, else whether the model agrees with the log.
        sample: ``"held-out"`` or ``"in-sample"``.
        units: Units (episodes or segments) compared.
        observed_mean: Mean observed truncated return ``Ḡ`` (reward units).
        predicted_mean: The model's mean prediction for the same starts and horizons.
        residual_se: Standard error of the mean residual.
        predicted_sigma: The model's σ of its mean prediction.
        z: ``(Ḡ − V̂) / sqrt(σ² + se²)`` (``None`` when undefined).
        z_critical: The tolerance used.
        description: The test in words, with its figures.
    """

    applicable: bool
    passed: bool | None
    sample: Literal["held-out", "in-sample"]
    units: int
    observed_mean: float | None
    predicted_mean: float | None
    residual_se: float | None
    predicted_sigma: float | None
    z: float | None
    z_critical: float
    description: str


def check_model(
    estimate: Estimate,
    behaviour: ArrayLike,
    units: Segments,
    *,
    gamma: float,
    sample: Literal["held-out", "in-sample"],
    z_critical: float = Z_CRITICAL,
) -> ModelCheck:
    """Compare the log's truncated returns with the model's prediction for the behaviour policy.

    Args:
        estimate: The fitted model (on the training part when ``sample`` is held-out).
        behaviour: Shape ``(S, A)``; the operators' policy (estimated from the training part).
        units: The checked episodes or segments.
        gamma: Discount γ in (0, 1).
        sample: Whether ``units`` were left out of the fit.
        z_critical: The tolerance in combined standard deviations.

    Returns:
        The check; see the module docstring for the test.
    """
    n = units.n_units
    if n < MIN_UNITS:
        text = f"not applicable: {n} {sample} episode(s)/segment(s), the check needs {MIN_UNITS}"
        return ModelCheck(False, None, sample, n, None, None, None, None, None, z_critical, text)
    observed = units.returns(gamma)
    prediction = predict(estimate, [behaviour], gamma, units.start, units.horizon)
    residual = observed - prediction.per_start
    mean_residual = float(residual.mean())
    se = float(residual.std(ddof=1) / math.sqrt(n))
    spread = math.hypot(prediction.sigma, se)
    z = mean_residual / spread if spread > 0 else None
    passed = abs(mean_residual) <= z_critical * spread
    verdict = "agrees with" if passed else "DISAGREES with"
    text = (
        f"the model {verdict} the log: observed mean truncated return {observed.mean():.6g} vs "
        f"the model's {prediction.mean:.6g} for the behaviour policy from the same {n} {sample} "
        f"start states and horizons; difference {mean_residual:.3g} ± {spread:.3g} "
        f"(model σ {prediction.sigma:.3g}, residual s.e. {se:.3g}), test |z| ≤ {z_critical:g}"
    )
    if sample == "in-sample":
        text += " (in-sample: conservative)"
    if not passed:
        text += "; a grid too coarse to be Markov (a hidden state variable) is the usual cause"
    return ModelCheck(
        True,
        passed,
        sample,
        n,
        float(observed.mean()),
        prediction.mean,
        se,
        prediction.sigma,
        z,
        z_critical,
        text,
    )
