"""Model-free estimates of a new policy's truncated return on logged units, with intervals.

Estimators (for units ``e`` of horizons ``h_e``, see :mod:`core.validation._segments`), with
``ρ_{e,t} = Π_{t'≤t} π(a_t'|s_t') / π̂_b(a_t'|s_t')`` and the per-decision normalisation
``w̃_{e,t} = ρ_{e,t} / mean_{e' ∈ K_t} ρ_{e',t}`` over the units ``K_t = {e : h_e > t}`` that
are still within their horizon at step t (a unit that terminated stays in ``K_t`` with
reward 0 until its horizon):

* PDWIS (per-decision weighted importance sampling, Precup, Sutton & Singh 2000):
  ``V̂ = (1/n) Σ_e Σ_t γ^t w̃_{e,t} r_{e,t}``; with ``weighted=False`` the plain per-decision IS
  ``(1/n) Σ_e Σ_t γ^t ρ_{e,t} r_{e,t}``, which is unbiased.
* DR (weighted doubly robust, Jiang & Li 2016; Thomas & Brunskill 2016), the model's
  finite-horizon ``Q̂``, ``V̂ = Σ_a π Q̂`` with the unit's remaining horizon as control variate:
  ``(1/n) Σ_e Σ_t γ^t [w̃_{e,t} (r_{e,t} − Q̂(s_t, a_t)) + w̃_{e,t−1} V̂(s_t)]``, ``w̃_{e,−1} = 1``.
  When the model is exact and the plant deterministic the sum telescopes to the model's value.

The operators' return over the same units is the observed on-policy mean ``Ḡ``, so
``ΔV̂ = V̂ − Ḡ``. Interval: percentile bootstrap over units (docs/decisions.md, "Validation:
interval"), the estimate and ``Ḡ`` recomputed on the same resample, so that their
correlation is kept.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from core.errors import SpecError
from core.estimate import Estimate
from core.improvement import Batch
from core.validation._horizon import logged_values
from core.validation._segments import Segments

__all__ = [
    "N_BOOTSTRAP",
    "OffPolicyValue",
    "off_policy_value",
    "smoothed_behaviour",
    "supported_horizon",
]

N_BOOTSTRAP = 2000
"""Bootstrap resamples: the 5 %/95 % percentiles to about ±0.01 in probability."""


@dataclass(frozen=True)
class OffPolicyValue:
    """An off-policy estimate of a policy's truncated return and of its gain over the log.

    Attributes:
        method: ``"pdwis"``, ``"pdis"`` (unweighted) or ``"dr"``.
        value: ``V̂^π``, the mean truncated return the policy would have earned from the units'
            starts over their horizons (reward units).
        behaviour_value: ``Ḡ``, what the operators did earn there (observed mean).
        delta: ``ΔV̂ = value − behaviour_value``.
        delta_low: Lower end of the interval of ``ΔV`` at ``level``.
        delta_high: Upper end.
        level: Two-sided coverage of the interval (0.9: each end is a one-sided 95 % bound).
        units: Units used.
        horizon: The longest unit horizon (steps).
        effective_units: The smallest over the steps of Kish's effective sample size
            ``(Σ ρ)² / Σ ρ²`` of the weights: how many units the estimate really rests on.

    ``value`` and ``delta`` are NaN, and the interval infinite, when at some step no unit
    has a positive weight (the data never show the policy's action there).
    """

    method: Literal["pdwis", "pdis", "dr"]
    value: float
    behaviour_value: float
    delta: float
    delta_low: float
    delta_high: float
    level: float
    units: int
    horizon: int
    effective_units: float


def smoothed_behaviour(batch: Batch) -> NDArray[np.float64]:
    """``π̂_b(a|s) = (n(s, a) + u(a)) / (n(s) + 1)``, never 0, for importance weights.

    ``u(a) = (N(a) + 1) / (N + A)`` are the pooled action frequencies with one pseudo-count
    each: one pseudo-observation per cell, spread as the operators act on average. A logged
    action that the training part never shows in its cell gets a small but finite
    probability instead of an infinite weight (docs/decisions.md, "Validation: π̂_b zeros").

    Returns:
        Shape ``(S, A)``; rows sum to 1.
    """
    n = batch.action_counts()
    pooled = (n.sum(axis=0) + 1.0) / (batch.n_transitions + batch.n_actions)
    out: NDArray[np.float64] = (n + pooled) / (n.sum(axis=1, keepdims=True) + 1.0)
    return out


def _padded(units: Segments, values: NDArray[np.float64]) -> NDArray[np.float64]:
    out = np.zeros((units.n_units, int(units.horizon.max(initial=1))))
    out[units.owner, units.step] = values
    return out


def _weights(
    units: Segments, pi: NDArray[np.float64], b: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Cumulative ratios ``ρ`` and the in-horizon mask (1.0/0.0), both ``(E, max h_e)``."""
    b_logged = b[units.state, units.action]
    if np.any(b_logged <= 0.0):
        msg = "the behaviour policy gives probability 0 to a logged action; smooth it first"
        raise SpecError(msg, pairs=int((b_logged <= 0).sum()))
    ratio = _padded(units, pi[units.state, units.action] / b_logged - 1.0) + 1.0
    rho = np.cumprod(ratio, axis=1, dtype=np.float64)
    in_horizon = np.asarray(np.arange(rho.shape[1])[None, :] < units.horizon[:, None], float)
    return rho, in_horizon


def _step_effective_units(
    rho: NDArray[np.float64], in_horizon: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Kish's ``(Σ ρ)² / Σ ρ²`` over the units within their horizon, per step ``(W,)``."""
    total = (in_horizon * rho).sum(axis=0)
    squares = (in_horizon * rho**2).sum(axis=0)
    out: NDArray[np.float64] = np.divide(
        total**2, squares, out=np.zeros_like(total), where=squares > 0
    )
    return out


def supported_horizon(
    units: Segments, policy: ArrayLike, behaviour: ArrayLike, *, min_effective: float
) -> int:
    """The longest horizon over which the weights keep ``min_effective`` effective units.

    Importance weights of a policy that often differs from the operators' collapse over a
    long horizon; beyond this one the held-out data say next to nothing about the policy
    (docs/decisions.md, "Validation: off-policy horizon"). Uses the actions only, never
    the rewards.

    Returns:
        ``h`` in ``[0, max h_e]``: every step ``t < h`` has ``min_effective`` or more.
    """
    if units.n_units == 0:
        return 0
    pi = np.asarray(policy, dtype=np.float64)
    rho, in_horizon = _weights(units, pi, np.asarray(behaviour, dtype=np.float64))
    short = _step_effective_units(rho, in_horizon) < min_effective
    return int(np.argmax(short)) if short.any() else int(rho.shape[1])


def off_policy_value(
    units: Segments,
    policy: ArrayLike,
    behaviour: ArrayLike,
    *,
    gamma: float,
    rng: np.random.Generator,
    estimate: Estimate | None = None,
    weighted: bool = True,
    level: float = 0.9,
    n_bootstrap: int = N_BOOTSTRAP,
) -> OffPolicyValue:
    """PDWIS (or DR, given ``estimate``) of ``policy`` on ``units`` with a bootstrap interval.

    Args:
        units: Held-out episodes or segments.
        policy: Shape ``(S, A)``; the evaluated policy π.
        behaviour: Shape ``(S, A)``; ``π̂_b``, positive at every logged (s, a) (e.g.
            :func:`smoothed_behaviour` of the training part).
        gamma: Discount γ in (0, 1).
        rng: Source of the bootstrap resamples.
        estimate: The fitted model; given, the estimator is DR with its Q̂ as control variate.
        weighted: Normalise the weights per step (PDWIS/weighted DR); ``False`` gives the
            unbiased, higher-variance per-decision IS (DR requires ``True``).
        level: Two-sided coverage of the interval, in (0, 1).
        n_bootstrap: Bootstrap resamples (≥ 1).

    Returns:
        The estimate; see the module docstring.

    Raises:
        SpecError: Empty units, a behaviour probability 0 at a logged pair, or bad options.
    """
    pi = np.asarray(policy, dtype=np.float64)
    b = np.asarray(behaviour, dtype=np.float64)
    n = units.n_units
    if n == 0 or not 0.0 < level < 1.0 or n_bootstrap < 1 or (estimate and not weighted):
        msg = (
            f"need ≥ 1 unit, level in (0, 1), ≥ 1 resample and weights normalised for DR; got "
            f"{n} units, level {level!r}, {n_bootstrap!r} resamples, weighted={weighted!r}"
        )
        raise SpecError(msg)
    rho, in_horizon = _weights(units, pi, b)
    width = rho.shape[1]
    discount = gamma ** np.arange(width, dtype=np.float64)
    counts = np.vstack([np.ones(n), rng.multinomial(n, np.full(n, 1.0 / n), size=n_bootstrap)])

    reach = counts @ in_horizon
    if weighted:
        mean_rho = np.divide(
            counts @ (in_horizon * rho), reach, out=np.zeros_like(reach), where=reach > 0
        )
    else:
        mean_rho = np.ones_like(reach)
    scale = np.divide(discount / n, mean_rho, out=np.zeros_like(mean_rho), where=mean_rho > 0)
    reward = _padded(units, units.reward)
    if estimate is None:
        value = ((counts @ (rho * reward)) * scale).sum(axis=1)
        method: Literal["pdwis", "pdis", "dr"] = "pdwis" if weighted else "pdis"
    else:
        remaining = units.horizon[units.owner] - units.step
        q, v = logged_values(estimate, pi, gamma, units.state, units.action, remaining)
        previous = np.hstack([np.ones((n, 1)), rho[:, :-1]])
        # Step t's carried term has γ^t / mean ρ_{t−1}: the previous step's scale times γ.
        scale_previous = np.hstack([np.full((n_bootstrap + 1, 1), 1.0 / n), gamma * scale[:, :-1]])
        current = (counts @ (rho * (reward - _padded(units, q)))) * scale
        carried = (counts @ (previous * _padded(units, v))) * scale_previous
        value = (current + carried).sum(axis=1)
        method = "dr"
    # A step within some unit's horizon where every weight is 0 leaves the policy's reward
    # there unestimated: such an estimate is undefined, not 0 (docs/decisions.md).
    undefined = np.asarray(((reach > 0) & ~(mean_rho > 0)).any(axis=1))
    observed = counts @ units.returns(gamma) / n
    delta = np.where(undefined, np.nan, value - observed)
    # Undefined resamples count as −∞ for the lower end and +∞ for the upper one.
    q_low, q_high = (1.0 - level) / 2.0, (1.0 + level) / 2.0
    low = np.quantile(np.where(undefined, -np.inf, delta)[1:], q_low, method="inverted_cdf")
    high = np.quantile(np.where(undefined, np.inf, delta)[1:], q_high, method="inverted_cdf")
    ess = _step_effective_units(rho, in_horizon)
    return OffPolicyValue(
        method,
        float(np.where(undefined[0], np.nan, value[0])),
        float(observed[0]),
        float(delta[0]),
        float(low),
        float(high),
        level,
        n,
        int(units.horizon.max()),
        float(ess.min()),
    )
