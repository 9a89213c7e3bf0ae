"""Reward estimators: the distribution of the mean reward R(s, a, s') of every triple.

Each estimator is one class deriving from :class:`RewardModel` and implementing
:meth:`RewardModel.posterior`; :func:`core.estimate.fit` only calls it, so a new estimator is
one new class. The models here are the sample mean of eq. 24, a normal posterior with known
noise (the model of the paper's Table 1) and the conjugate normal-gamma posterior (section 5,
with the uninformed prior of section 8.4 as default). Rewards are always per (s, a, s').
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from core.counts import TransitionCounts
from core.estimate._checks import require_at_least_zero, require_finite, require_positive

__all__ = [
    "MeanRewards",
    "NormalGammaRewards",
    "NormalRewards",
    "RewardModel",
    "RewardPosterior",
    "sample_mean_variances",
]


@dataclass(frozen=True, eq=False)
class RewardPosterior:
    """The distribution of the mean reward R(s, a, s') of every observed triple.

    Each mean reward is either normal (``dof`` infinite) or Student-t with ``dof`` > 2 degrees
    of freedom, location ``mean`` and variance ``var`` (scale² = ``var·(dof − 2)/dof``).
    Unobserved triples share one background distribution; it is also the reward of the
    self-loop of an unsupported pair (see :func:`fit`).

    Attributes:
        mean: Shape ``(nnz,)``, aligned with the counts' entries; posterior mean reward.
        var: Shape ``(nnz,)``; variance of the mean reward (≥ 0).
        dof: Shape ``(nnz,)``; degrees of freedom (``inf`` for a normal).
        background_mean: Mean reward of an unobserved (s, a, s').
        background_var: Its variance (≥ 0).
        background_dof: Its degrees of freedom (``inf`` for a normal).
    """

    mean: NDArray[np.float64]
    var: NDArray[np.float64]
    dof: NDArray[np.float64]
    background_mean: float
    background_var: float
    background_dof: float


class RewardModel(ABC):
    """A reward estimator (a frozen dataclass of its parameters)."""

    @property
    @abstractmethod
    def description(self) -> str:
        """Short human-readable name."""

    @abstractmethod
    def posterior(self, counts: TransitionCounts) -> RewardPosterior:
        """Distribution of the mean reward of every observed (s, a, s') and of unobserved ones.

        Args:
            counts: Non-empty counts.

        Returns:
            The per-entry and background distributions (see :class:`RewardPosterior`).
        """


@dataclass(frozen=True)
class MeanRewards(RewardModel):
    """Frequentist sample-mean rewards per (s, a, s') with the variance of eq. 24."""

    @property
    def description(self) -> str:
        """Short human-readable name."""
        return "sample-mean rewards"

    def posterior(self, counts: TransitionCounts) -> RewardPosterior:
        """Eq. 24 with the small-count and background fallbacks of :func:`sample_mean_variances`."""
        n = counts.count
        mean_var, background_mean, background_var = sample_mean_variances(counts)
        return RewardPosterior(
            counts.reward_sum / n,
            mean_var,
            np.full(n.size, np.inf),
            background_mean,
            background_var,
            math.inf,
        )


@dataclass(frozen=True)
class NormalRewards(RewardModel):
    """Normal rewards with known noise and a normal prior on the mean (the Table 1 model).

    Attributes:
        noise_sd: Known standard deviation σ₀ of a single reward around its mean, > 0.
        prior_mean: Mean of the normal prior on the mean reward.
        prior_sd: Standard deviation of that prior, > 0 (finite: an unobserved successor's
            reward takes this prior, so an infinite one would have no finite variance).
    """

    noise_sd: float
    prior_mean: float = 0.0
    prior_sd: float = 1.0

    def __post_init__(self) -> None:
        require_positive("noise_sd", self.noise_sd)
        require_finite("prior_mean", self.prior_mean)
        require_positive("prior_sd", self.prior_sd)

    @property
    def description(self) -> str:
        """Short human-readable name, e.g. ``"normal rewards (σ₀=1, prior N(0, 1²))"``."""
        return (
            f"normal rewards (σ₀={self.noise_sd:g}, "
            f"prior N({self.prior_mean:g}, {self.prior_sd:g}²))"
        )

    def posterior(self, counts: TransitionCounts) -> RewardPosterior:
        """The conjugate normal update with known noise; unobserved triples take the prior."""
        n = counts.count
        prior_precision = 1.0 / self.prior_sd**2
        noise_precision = 1.0 / self.noise_sd**2
        tau = prior_precision + n * noise_precision
        mean = (self.prior_mean * prior_precision + counts.reward_sum * noise_precision) / tau
        return RewardPosterior(
            mean,
            1.0 / tau,
            np.full(n.size, np.inf),
            float(self.prior_mean),
            float(self.prior_sd**2),
            math.inf,
        )


@dataclass(frozen=True)
class NormalGammaRewards(RewardModel):
    """Normal rewards with unknown mean and precision under the conjugate normal-gamma prior.

    The prior is ``μ | τ ~ N(mu0, 1/(kappa0 τ))``, ``τ ~ Gamma(alpha0, rate=beta0)``. The
    defaults (all 0) are the paper's uninformed prior of section 8.4 (σ = ∞, α = β = 0).

    Attributes:
        mu0: Prior location of the mean reward.
        kappa0: Prior pseudo-count of the mean, ≥ 0.
        alpha0: Prior shape of the precision, ≥ 0.
        beta0: Prior rate of the precision, ≥ 0.
    """

    mu0: float = 0.0
    kappa0: float = 0.0
    alpha0: float = 0.0
    beta0: float = 0.0

    def __post_init__(self) -> None:
        require_finite("mu0", self.mu0)
        require_at_least_zero("kappa0", self.kappa0)
        require_at_least_zero("alpha0", self.alpha0)
        require_at_least_zero("beta0", self.beta0)

    @property
    def description(self) -> str:
        """Short human-readable name."""
        return (
            f"normal-gamma rewards (μ₀={self.mu0:g}, κ₀={self.kappa0:g}, "
            f"α₀={self.alpha0:g}, β₀={self.beta0:g})"
        )

    def posterior(self, counts: TransitionCounts) -> RewardPosterior:
        """The conjugate normal-gamma update, with the :class:`MeanRewards` fallbacks.

        The marginal of the mean is Student-t with ``2 αn`` degrees of freedom, location ``μn``
        and variance ``βn / ((αn − 1) κn)``, finite only for αn > 1 (κn ≥ n ≥ 1 > 0 for an
        observed triple). Decision: where it is infinite (n ≤ 2 under the uninformed prior) the
        entry keeps its posterior mean μn but takes the sample-mean variance of eq. 24 and its
        fallbacks, treated as normal. An unobserved triple takes the prior's marginal (μ₀,
        β₀/((α₀ − 1) κ₀)) when that variance is defined; otherwise the prior carries no usable
        location or scale (κ₀ = 0 or α₀ ≤ 1), and it takes the empirical-Bayes background of
        :class:`MeanRewards` as a whole (mean and variance).
        """
        n = counts.count
        ss = counts.reward_m2  # sum of squared deviations from each group's mean
        mean_var, background_mean, background_var = sample_mean_variances(counts)
        s1 = counts.reward_sum
        xbar = s1 / n
        kappa_n = self.kappa0 + n
        mu_n = (self.kappa0 * self.mu0 + s1) / kappa_n
        alpha_n = self.alpha0 + n / 2.0
        beta_n = self.beta0 + ss / 2.0 + self.kappa0 * n * (xbar - self.mu0) ** 2 / (2.0 * kappa_n)
        defined = alpha_n > 1.0
        var = mean_var.copy()
        var[defined] = beta_n[defined] / ((alpha_n[defined] - 1.0) * kappa_n[defined])
        dof = np.where(defined, 2.0 * alpha_n, np.inf)
        if self.alpha0 > 1.0 and self.kappa0 > 0.0:
            return RewardPosterior(
                mu_n,
                var,
                dof,
                float(self.mu0),
                self.beta0 / ((self.alpha0 - 1.0) * self.kappa0),
                2.0 * self.alpha0,
            )
        return RewardPosterior(mu_n, var, dof, background_mean, background_var, math.inf)


def sample_mean_variances(
    counts: TransitionCounts,
) -> tuple[NDArray[np.float64], float, float]:
    """Eq. 24 with its small-count fallbacks: per-entry variance of the mean, background.

    Decisions (docs/decisions.md#d6): the variance in eq. 24 is the maximum-likelihood one, so the
    variance of the mean is ``Var_ML / (n − 1)``, defined for n ≥ 2. A group with n = 1 takes
    the pooled within-group variance of a single reward, ``Σ ss / Σ (n − 1)`` over groups with
    n ≥ 2 (the noise level the data shows elsewhere); without such groups the sample variance
    of all rewards, and 0 if even that is undefined (a single reward in all).

    Empirical-Bayes fallback for an unobserved (s, a, s') (reachable only with α > 0) and for
    the self-loop of an unsupported pair: mean = the mean of all rewards in the counts,
    variance = their sample variance, i.e. an unseen transition's mean reward is as uncertain
    as a single reward drawn from the whole log.
    """
    n = counts.count
    ss = counts.reward_m2
    total_n = float(n.sum())
    total_sum = float(counts.reward_sum.sum())
    background_mean = total_sum / total_n
    if total_n >= 2:
        between = counts.reward_sum / n - background_mean
        total_ss = float(ss.sum() + (n * between * between).sum())
        background_var = total_ss / (total_n - 1.0)
    else:
        background_var = 0.0
    many = n >= 2
    pooled_dof = float((n[many] - 1.0).sum())
    single_var = float(ss[many].sum()) / pooled_dof if pooled_dof > 0 else background_var
    mean_var = np.full(n.size, single_var)
    mean_var[many] = ss[many] / n[many] / (n[many] - 1.0)
    return mean_var, background_mean, background_var
