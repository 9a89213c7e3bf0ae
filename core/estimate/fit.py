"""Estimators: from sparse transition counts to an :class:`~core.estimate.Estimate`.

The transition models are the Dirichlet posterior of eqs. 20–22 and the frequentist relative
frequencies of eq. 23; the reward models are the sample mean of eq. 24, a normal posterior
with known noise (the model of the paper's Table 1) and the conjugate normal-gamma posterior
(section 5, with the uninformed prior of section 8.4 as default).

Everything is computed from the sparse counts in O(nnz + S·A) time and memory. A Dirichlet
prior α > 0 gives every successor in the support the background mass ``w = α / Z``, so each
operator is stored as ``sparse + outer(row_weight, col_support)``: the rank-one part holds the
value of an *unobserved* successor, the sparse part the correction at the observed ones.

Rows are state-action pairs ``r = s * A + a``; successor columns are ``0 .. S`` with ``S`` the
absorbing terminal state (see :mod:`core.counts`).

Where the paper leaves a choice open, the decision is documented where it is made:
the successor support (:func:`successor_support`), which pairs count as supported
(:func:`supported_pairs`), what an unsupported pair becomes (:func:`self_loop_pairs`), the
small-count and unobserved-successor reward fallbacks (:func:`reward_posterior` and its
helpers). Rewards are always modelled per (s, a, s').
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from core.counts import TransitionCounts
from core.estimate.operators import Estimate, SparseRankOne

__all__ = [
    "DirichletTransitions",
    "FrequentistTransitions",
    "MeanRewards",
    "NormalGammaRewards",
    "NormalRewards",
    "RewardModel",
    "RewardPosterior",
    "TransitionModel",
    "check_models",
    "fit",
    "reward_posterior",
    "self_loop_pairs",
    "successor_support",
    "supported_pairs",
]


def _require_finite(name: str, value: float) -> None:
    if not math.isfinite(value):
        msg = f"{name} must be a finite number, got {value!r}"
        raise ValueError(msg)


def _require_at_least_zero(name: str, value: float) -> None:
    if not (math.isfinite(value) and value >= 0):
        msg = f"{name} must be a finite number ≥ 0, got {value!r}"
        raise ValueError(msg)


def _require_positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0):
        msg = f"{name} must be a finite number > 0, got {value!r}"
        raise ValueError(msg)


@dataclass(frozen=True)
class DirichletTransitions:
    """Dirichlet posterior of P(·|s, a) with the symmetric prior α on every successor (eq. 20).

    Attributes:
        alpha: Prior concentration per successor, ≥ 0. ``0`` is the paper's "deterministic
            prior" (the posterior mean is the relative frequency), ``1`` the "maximum entropy
            prior" (uniform over the simplex).
    """

    alpha: float = 1.0

    def __post_init__(self) -> None:
        _require_at_least_zero("alpha", self.alpha)

    @property
    def description(self) -> str:
        """Short human-readable name, e.g. ``"Dirichlet(α=1) transitions"``."""
        return f"Dirichlet(α={self.alpha:g}) transitions"


@dataclass(frozen=True)
class FrequentistTransitions:
    """Relative frequencies with the covariance of eq. 23 (defined for N(s, a) ≥ 2 only)."""

    @property
    def description(self) -> str:
        """Short human-readable name."""
        return "frequentist transitions"


@dataclass(frozen=True)
class MeanRewards:
    """Frequentist sample-mean rewards per (s, a, s') with the variance of eq. 24."""

    @property
    def description(self) -> str:
        """Short human-readable name."""
        return "sample-mean rewards"


@dataclass(frozen=True)
class NormalRewards:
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
        _require_positive("noise_sd", self.noise_sd)
        _require_finite("prior_mean", self.prior_mean)
        _require_positive("prior_sd", self.prior_sd)

    @property
    def description(self) -> str:
        """Short human-readable name, e.g. ``"normal rewards (σ₀=1, prior N(0, 1²))"``."""
        return (
            f"normal rewards (σ₀={self.noise_sd:g}, "
            f"prior N({self.prior_mean:g}, {self.prior_sd:g}²))"
        )


@dataclass(frozen=True)
class NormalGammaRewards:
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
        _require_finite("mu0", self.mu0)
        _require_at_least_zero("kappa0", self.kappa0)
        _require_at_least_zero("alpha0", self.alpha0)
        _require_at_least_zero("beta0", self.beta0)

    @property
    def description(self) -> str:
        """Short human-readable name."""
        return (
            f"normal-gamma rewards (μ₀={self.mu0:g}, κ₀={self.kappa0:g}, "
            f"α₀={self.alpha0:g}, β₀={self.beta0:g})"
        )


TransitionModel = DirichletTransitions | FrequentistTransitions
RewardModel = MeanRewards | NormalRewards | NormalGammaRewards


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


def check_models(transitions: object, rewards: object) -> None:
    """Raise :class:`TypeError` unless both models are estimator dataclasses of this module."""
    if not isinstance(transitions, DirichletTransitions | FrequentistTransitions):
        msg = (
            "transitions must be DirichletTransitions or FrequentistTransitions, "
            f"got {transitions!r}"
        )
        raise TypeError(msg)
    _check_reward_model(rewards)


def _check_reward_model(rewards: object) -> None:
    if not isinstance(rewards, MeanRewards | NormalRewards | NormalGammaRewards):
        msg = f"rewards must be MeanRewards, NormalRewards or NormalGammaRewards, got {rewards!r}"
        raise TypeError(msg)


def successor_support(counts: TransitionCounts) -> NDArray[np.float64]:
    """The successors that a Dirichlet prior gives mass to, 0/1 of shape ``(S+1,)``.

    Decision: the S grid cells always, the terminal state S only if some transition in the
    counts terminated. A log that never terminates gives no evidence that ending is possible,
    and prior mass on the zero-value terminal state would bias every value towards 0.
    """
    support = np.ones(counts.n_states + 1)
    support[counts.terminal] = 1.0 if counts.has_terminal else 0.0
    return support


def supported_pairs(counts: TransitionCounts, transitions: TransitionModel) -> NDArray[np.bool_]:
    """Which pairs the data supports, shape ``(S*A,)``.

    Decision: N(s, a) ≥ 1 for a Dirichlet posterior (one observation already moves the
    posterior), N(s, a) ≥ 2 for the frequentist estimate (eq. 23 divides by N − 1).
    """
    minimum = 2.0 if isinstance(transitions, FrequentistTransitions) else 1.0
    return counts.pair_counts() >= minimum


def self_loop_pairs(counts: TransitionCounts, transitions: TransitionModel) -> NDArray[np.bool_]:
    """Pairs modelled as a certain self-loop at the fallback reward, shape ``(S*A,)``.

    Decision: an unsupported pair takes the prior where there is one (Dirichlet α > 0: uniform
    over the support, background rewards). Without a prior (α = 0 or frequentist) nothing
    defines P(·|s, a), so the pair stays in its own cell with probability 1 and ``cov_scale``
    0, at the fallback reward with the fallback variance: its value is "the fallback reward
    forever", and the reward uncertainty is still propagated. Any observation of a frequentist
    pair with N = 1 is ignored: one transition defines neither a frequency nor its variance.
    """
    has_prior = isinstance(transitions, DirichletTransitions) and transitions.alpha > 0
    if has_prior:
        return np.zeros(counts.n_pairs, dtype=bool)
    return ~supported_pairs(counts, transitions)


def reward_posterior(counts: TransitionCounts, rewards: RewardModel) -> RewardPosterior:
    """Distribution of the mean reward of every observed (s, a, s') and of unobserved ones.

    Args:
        counts: Non-empty counts.
        rewards: The reward model.

    Returns:
        The per-entry and background distributions (see :class:`RewardPosterior`).
    """
    _check_reward_model(rewards)
    n = counts.count
    s1 = counts.reward_sum
    ss = counts.reward_m2  # sum of squared deviations from each group's mean
    if isinstance(rewards, NormalRewards):
        prior_precision = 1.0 / rewards.prior_sd**2
        noise_precision = 1.0 / rewards.noise_sd**2
        tau = prior_precision + n * noise_precision
        mean = (rewards.prior_mean * prior_precision + s1 * noise_precision) / tau
        return RewardPosterior(
            mean,
            1.0 / tau,
            np.full(n.size, np.inf),
            float(rewards.prior_mean),
            float(rewards.prior_sd**2),
            math.inf,
        )
    mean_var, background_mean, background_var = _sample_mean_variances(counts, ss)
    if isinstance(rewards, MeanRewards):
        return RewardPosterior(
            s1 / n,
            mean_var,
            np.full(n.size, np.inf),
            background_mean,
            background_var,
            math.inf,
        )
    return _normal_gamma_posterior(counts, rewards, ss, mean_var, background_mean, background_var)


def _sample_mean_variances(
    counts: TransitionCounts, ss: NDArray[np.float64]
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


def _normal_gamma_posterior(
    counts: TransitionCounts,
    rewards: NormalGammaRewards,
    ss: NDArray[np.float64],
    mean_var: NDArray[np.float64],
    background_mean: float,
    background_var: float,
) -> RewardPosterior:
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
    s1 = counts.reward_sum
    xbar = s1 / n
    kappa_n = rewards.kappa0 + n
    mu_n = (rewards.kappa0 * rewards.mu0 + s1) / kappa_n
    alpha_n = rewards.alpha0 + n / 2.0
    beta_n = (
        rewards.beta0 + ss / 2.0 + rewards.kappa0 * n * (xbar - rewards.mu0) ** 2 / (2.0 * kappa_n)
    )
    defined = alpha_n > 1.0
    var = mean_var.copy()
    var[defined] = beta_n[defined] / ((alpha_n[defined] - 1.0) * kappa_n[defined])
    dof = np.where(defined, 2.0 * alpha_n, np.inf)
    if rewards.alpha0 > 1.0 and rewards.kappa0 > 0.0:
        return RewardPosterior(
            mu_n,
            var,
            dof,
            float(rewards.mu0),
            rewards.beta0 / ((rewards.alpha0 - 1.0) * rewards.kappa0),
            2.0 * rewards.alpha0,
        )
    return RewardPosterior(mu_n, var, dof, background_mean, background_var, math.inf)


@dataclass(frozen=True, eq=False)
class _Rows:
    """Per-row transition parameters: ``p = n / z + weight`` on the support (non-loop rows)."""

    z: NDArray[np.float64]
    weight: NDArray[np.float64]
    cov_scale: NDArray[np.float64]
    loop: NDArray[np.bool_]


def _transition_rows(
    counts: TransitionCounts, transitions: TransitionModel, n_support: float
) -> _Rows:
    n_pairs = counts.n_pairs
    visits = counts.pair_counts()
    loop = self_loop_pairs(counts, transitions)
    active = ~loop
    z = np.ones(n_pairs)
    weight = np.zeros(n_pairs)
    cov_scale = np.zeros(n_pairs)
    if isinstance(transitions, DirichletTransitions):
        # Eq. 21: α_k = α + n_k on the support; α₀ = N + Kα; eq. 22: Cov = (diag p − ppᵀ)/(α₀+1).
        alpha0 = visits[active] + n_support * transitions.alpha
        z[active] = alpha0
        weight[active] = transitions.alpha / alpha0
        cov_scale[active] = 1.0 / (alpha0 + 1.0)
    else:
        # Eq. 23: p = n / N, Cov = (diag p − ppᵀ)/(N − 1); active rows have N ≥ 2.
        z[active] = visits[active]
        cov_scale[active] = 1.0 / (visits[active] - 1.0)
    return _Rows(z, weight, cov_scale, loop)


@dataclass(frozen=True, eq=False)
class _Layout:
    """CSR layout of the operators' sparse parts: the kept observed entries plus self-loops.

    Rows of self-loop pairs lose their observed entries (frequentist N = 1) and get one entry
    at their own cell; every other row keeps its observed entries in the counts' order. Built
    in O(nnz + S·A) without sorting.
    """

    indptr: NDArray[np.int64]
    indices: NDArray[np.int64]
    kept: NDArray[np.bool_]
    kept_pos: NDArray[np.int64]
    loop_pos: NDArray[np.int64]

    @classmethod
    def build(cls, counts: TransitionCounts, loop: NDArray[np.bool_]) -> _Layout:
        if not loop.any():
            # No self-loop row (always so under a Dirichlet prior with α > 0): the counts'
            # own layout, shared.
            every = np.arange(counts.nnz, dtype=np.int64)
            kept_all = np.ones(counts.nnz, dtype=bool)
            return cls(counts.indptr, counts.indices, kept_all, every, np.zeros(0, np.int64))
        rows = counts.rows()
        kept = ~loop[rows]
        row_len = np.diff(counts.indptr)
        new_len = np.where(loop, 1, row_len)
        indptr = np.zeros(counts.n_pairs + 1, dtype=np.int64)
        np.cumsum(new_len, out=indptr[1:])
        kept_rows = rows[kept]
        offset = np.flatnonzero(kept) - counts.indptr[kept_rows]
        kept_pos = indptr[kept_rows] + offset
        loop_rows = np.flatnonzero(loop).astype(np.int64)
        loop_pos = indptr[loop_rows]
        indices = np.empty(int(indptr[-1]), dtype=np.int64)
        indices[kept_pos] = counts.indices[kept]
        indices[loop_pos] = loop_rows // counts.n_actions
        return cls(indptr, indices, kept, kept_pos, loop_pos)

    def operator(
        self,
        kept_values: NDArray[np.float64],
        loop_value: float,
        row_weight: NDArray[np.float64],
        col_support: NDArray[np.float64],
    ) -> SparseRankOne:
        """The operator with ``kept_values`` at kept entries and ``loop_value`` at loops.

        The layout is canonical CSR: the counts' columns are sorted and unique per row, and
        a self-loop row has its one entry.
        """
        data = np.empty(self.indices.size)
        data[self.kept_pos] = kept_values
        data[self.loop_pos] = loop_value
        return SparseRankOne(data, self.indices, self.indptr, row_weight, col_support)


def fit(counts: TransitionCounts, transitions: TransitionModel, rewards: RewardModel) -> Estimate:
    """Fit P(s'|s, a) and R(s, a, s') with their uncertainties from sparse counts.

    Rewards are modelled per (s, a, s') always: per-(s, a) rewards cannot reproduce the
    paper's Table 1 (docs/decisions.md#d13). Time and memory are O(nnz + S·A); no dense
    ``(S*A, S+1)`` array is built.

    Args:
        counts: Transition counts with at least one transition.
        transitions: The transition model.
        rewards: The reward model.

    Returns:
        The estimate; its rows of P sum to 1, ``cov_scale`` and ``p2_var_r`` are ≥ 0 and no
        field is NaN. ``supported`` marks pairs with enough data (see
        :func:`supported_pairs`), ``visits`` holds N(s, a).

    Raises:
        EstimationError: The counts hold no transition.
        TypeError: A model is not one of the estimator dataclasses.
    """
    check_models(transitions, rewards)
    counts.require_data()
    support = successor_support(counts)
    n_support = float(support.sum())
    rw = reward_posterior(counts, rewards)
    row = _transition_rows(counts, transitions, n_support)
    layout = _Layout.build(counts, row.loop)

    entry_rows = counts.rows()[layout.kept]
    w = row.weight[entry_rows]
    p = counts.count[layout.kept] / row.z[entry_rows] + w
    r = rw.mean[layout.kept]
    v = rw.var[layout.kept]
    r_bg, v_bg = rw.background_mean, rw.background_var

    # Rank-one part: the value at an unobserved successor (w, w·r_bg, w², w²·r_bg); sparse
    # part: the full value at an observed successor minus that background; self-loops: 1, r_bg.
    w2 = row.weight**2
    p_op = layout.operator(p - w, 1.0, row.weight.copy(), support)
    pr_op = layout.operator(p * r - w * r_bg, r_bg, row.weight * r_bg, support)
    p2_op = layout.operator(p * p - w * w, 1.0, w2, support)
    p2r_op = layout.operator(p * p * r - w * w * r_bg, r_bg, w2 * r_bg, support)

    # Unobserved successors in each row's support: K minus the observed ones (every observed
    # successor lies in the support; the terminal state only when some transition ended).
    n_obs = np.bincount(entry_rows, minlength=counts.n_pairs).astype(np.float64)
    unobserved = n_support - n_obs

    def reduce(
        entry: NDArray[np.float64], background: NDArray[np.float64], loop: float
    ) -> NDArray[np.float64]:
        out = np.bincount(entry_rows, weights=entry, minlength=counts.n_pairs) + background
        out[row.loop] = loop
        return out

    return Estimate(
        n_states=counts.n_states,
        n_actions=counts.n_actions,
        P=p_op,
        PR=pr_op,
        P2=p2_op,
        P2R=p2r_op,
        r_mean=reduce(p * r, unobserved * row.weight * r_bg, r_bg),
        r2_mean=reduce(p * r * r, unobserved * row.weight * r_bg**2, r_bg**2),
        p2r2=reduce(p * p * r * r, unobserved * w2 * r_bg**2, r_bg**2),
        p2_var_r=reduce(p * p * v, unobserved * w2 * v_bg, v_bg),
        cov_scale=row.cov_scale,
        visits=counts.pair_counts(),
        supported=supported_pairs(counts, transitions),
        description=f"{transitions.description}, {rewards.description}",
    )
