"""Transition estimators: how transition counts become P(·|s, a) and its covariance.

Each estimator is one class deriving from :class:`TransitionModel` and implementing its
methods; :func:`core.estimate.fit` only calls them, so a new estimator is one new class. The
models here are the Dirichlet posterior of eqs. 20–22 and the frequentist relative
frequencies of eq. 23.

Decision (unsupported pairs): a pair without enough data takes the prior where there is one
(Dirichlet α > 0: uniform over the support, background rewards). Without a prior nothing
defines P(·|s, a), so the pair stays in its own cell with probability 1 and ``cov_scale`` 0,
at the fallback reward with the fallback variance: its value is "the fallback reward
forever", and the reward uncertainty is still propagated.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from core.counts import TransitionCounts
from core.estimate._checks import require_at_least_zero

__all__ = ["DirichletTransitions", "FrequentistTransitions", "TransitionModel", "TransitionRows"]


@dataclass(frozen=True, eq=False)
class TransitionRows:
    """Per-row transition parameters: ``p = n / z + weight`` on the support (non-loop rows).

    Attributes:
        z: Shape ``(S*A,)``; the normaliser of the observed counts.
        weight: Shape ``(S*A,)``; the prior mass of each successor in the support.
        cov_scale: Shape ``(S*A,)``; ``Cov(p_r) = cov_scale[r] * (diag p_r − p_r p_rᵀ)``.
        loop: Shape ``(S*A,)``; pairs modelled as a certain self-loop.
    """

    z: NDArray[np.float64]
    weight: NDArray[np.float64]
    cov_scale: NDArray[np.float64]
    loop: NDArray[np.bool_]

    @classmethod
    def empty(cls, loop: NDArray[np.bool_]) -> TransitionRows:
        """Rows with ``z = 1``, no prior mass and no covariance, to be filled by a model."""
        n = loop.size
        return cls(np.ones(n), np.zeros(n), np.zeros(n), loop)


class TransitionModel(ABC):
    """A transition estimator (a frozen dataclass of its parameters)."""

    @property
    @abstractmethod
    def description(self) -> str:
        """Short human-readable name."""

    @abstractmethod
    def supported(self, counts: TransitionCounts) -> NDArray[np.bool_]:
        """Which pairs the data supports, shape ``(S*A,)``."""

    @abstractmethod
    def self_loops(self, counts: TransitionCounts) -> NDArray[np.bool_]:
        """Pairs modelled as a certain self-loop at the fallback reward, shape ``(S*A,)``."""

    @abstractmethod
    def rows(self, counts: TransitionCounts, n_support: float) -> TransitionRows:
        """The per-row parameters, given the number of successors in the support."""


@dataclass(frozen=True)
class DirichletTransitions(TransitionModel):
    """Dirichlet posterior of P(·|s, a) with the symmetric prior α on every successor (eq. 20).

    Attributes:
        alpha: Prior concentration per successor, ≥ 0. ``0`` is the paper's "deterministic
            prior" (the posterior mean is the relative frequency), ``1`` the "maximum entropy
            prior" (uniform over the simplex).
    """

    alpha: float = 1.0

    def __post_init__(self) -> None:
        require_at_least_zero("alpha", self.alpha)

    @property
    def description(self) -> str:
        """Short human-readable name, e.g. ``"Dirichlet(α=1) transitions"``."""
        return f"Dirichlet(α={self.alpha:g}) transitions"

    def supported(self, counts: TransitionCounts) -> NDArray[np.bool_]:
        """N(s, a) ≥ 1: one observation already moves the posterior."""
        return counts.pair_counts() >= 1.0

    def self_loops(self, counts: TransitionCounts) -> NDArray[np.bool_]:
        """None with α > 0 (an unsupported pair takes the prior: uniform over the support)."""
        if self.alpha > 0:
            return np.zeros(counts.n_pairs, dtype=bool)
        return ~self.supported(counts)

    def rows(self, counts: TransitionCounts, n_support: float) -> TransitionRows:
        """Eq. 21: α_k = α + n_k on the support, α₀ = N + Kα; eq. 22: Cov scale 1/(α₀ + 1)."""
        out = TransitionRows.empty(self.self_loops(counts))
        active = ~out.loop
        alpha0 = counts.pair_counts()[active] + n_support * self.alpha
        out.z[active] = alpha0
        out.weight[active] = self.alpha / alpha0
        out.cov_scale[active] = 1.0 / (alpha0 + 1.0)
        return out


@dataclass(frozen=True)
class FrequentistTransitions(TransitionModel):
    """Relative frequencies with the covariance of eq. 23 (defined for N(s, a) ≥ 2 only)."""

    @property
    def description(self) -> str:
        """Short human-readable name."""
        return "frequentist transitions"

    def supported(self, counts: TransitionCounts) -> NDArray[np.bool_]:
        """N(s, a) ≥ 2: eq. 23 divides by N − 1."""
        return counts.pair_counts() >= 2.0

    def self_loops(self, counts: TransitionCounts) -> NDArray[np.bool_]:
        """Every unsupported pair: one transition defines neither a frequency nor its variance."""
        return ~self.supported(counts)

    def rows(self, counts: TransitionCounts, n_support: float) -> TransitionRows:
        """Eq. 23: p = n / N, Cov scale 1/(N − 1); active rows have N ≥ 2."""
        out = TransitionRows.empty(self.self_loops(counts))
        active = ~out.loop
        visits = counts.pair_counts()
        out.z[active] = visits[active]
        out.cov_scale[active] = 1.0 / (visits[active] - 1.0)
        return out
