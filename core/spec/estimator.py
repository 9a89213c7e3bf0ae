"""The estimator: which transition and reward models turn the counts into an estimate."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import (
    Field,
)

from core.estimate.rewards import MeanRewards, NormalGammaRewards, NormalRewards
from core.estimate.transitions import DirichletTransitions, FrequentistTransitions
from core.spec._base import SpecModel

__all__ = [
    "DirichletSpec",
    "EstimatorSpec",
    "FrequentistSpec",
    "MeanRewardsSpec",
    "NormalGammaRewardsSpec",
    "NormalRewardsSpec",
    "RewardsSpec",
    "TransitionsSpec",
]


class DirichletSpec(SpecModel):
    """Dirichlet posterior of the transition probabilities (paper eqs. 20–22)."""

    kind: Literal["dirichlet"] = Field(description="Estimator kind.", examples=["dirichlet"])
    alpha: float = Field(
        default=1.0,
        ge=0.0,
        description=(
            "Prior count per successor: 1 is the maximum-entropy prior, 0 the deterministic "
            "prior (only observed successors)."
        ),
        examples=[1.0],
    )

    def to_core(self) -> DirichletTransitions:
        """The matching :class:`core.estimate.DirichletTransitions`."""
        return DirichletTransitions(alpha=self.alpha)


class FrequentistSpec(SpecModel):
    """Frequentist (maximum-likelihood) transition probabilities (paper eqs. 23–24)."""

    kind: Literal["frequentist"] = Field(description="Estimator kind.", examples=["frequentist"])

    def to_core(self) -> FrequentistTransitions:
        """The matching :class:`core.estimate.FrequentistTransitions`."""
        return FrequentistTransitions()


class MeanRewardsSpec(SpecModel):
    """Rewards by sample mean per (s, a, s'), with the standard error as uncertainty."""

    kind: Literal["mean"] = Field(description="Estimator kind.", examples=["mean"])

    def to_core(self) -> MeanRewards:
        """The matching :class:`core.estimate.MeanRewards`."""
        return MeanRewards()


class NormalRewardsSpec(SpecModel):
    """Normal rewards of known noise with a normal prior on the mean (conjugate posterior)."""

    kind: Literal["normal"] = Field(description="Estimator kind.", examples=["normal"])
    noise_sd: float = Field(
        gt=0.0, description="Known standard deviation of one reward.", examples=[1.0]
    )
    prior_mean: float = Field(default=0.0, description="Prior mean of the mean.", examples=[0.0])
    prior_sd: float = Field(
        default=1.0, gt=0.0, description="Prior standard deviation of the mean.", examples=[1.0]
    )

    def to_core(self) -> NormalRewards:
        """The matching :class:`core.estimate.NormalRewards`."""
        return NormalRewards(
            noise_sd=self.noise_sd, prior_mean=self.prior_mean, prior_sd=self.prior_sd
        )


class NormalGammaRewardsSpec(SpecModel):
    """Normal rewards of unknown mean and precision with a normal-gamma prior.

    The defaults (all 0) are the uninformed prior of the paper's section 8 (σ = ∞, α = β = 0).
    """

    kind: Literal["normal-gamma"] = Field(description="Estimator kind.", examples=["normal-gamma"])
    mu0: float = Field(default=0.0, description="Prior mean.", examples=[0.0])
    kappa0: float = Field(
        default=0.0, ge=0.0, description="Prior pseudo-count of the mean.", examples=[0.0]
    )
    alpha0: float = Field(
        default=0.0, ge=0.0, description="Prior shape of the precision.", examples=[0.0]
    )
    beta0: float = Field(
        default=0.0, ge=0.0, description="Prior rate of the precision.", examples=[0.0]
    )

    def to_core(self) -> NormalGammaRewards:
        """The matching :class:`core.estimate.NormalGammaRewards`."""
        return NormalGammaRewards(
            mu0=self.mu0, kappa0=self.kappa0, alpha0=self.alpha0, beta0=self.beta0
        )


TransitionsSpec = Annotated[DirichletSpec | FrequentistSpec, Field(discriminator="kind")]
RewardsSpec = Annotated[
    MeanRewardsSpec | NormalRewardsSpec | NormalGammaRewardsSpec, Field(discriminator="kind")
]


class EstimatorSpec(SpecModel):
    """How transition probabilities and rewards are estimated, with their uncertainty."""

    transitions: TransitionsSpec = Field(
        default_factory=lambda: DirichletSpec(kind="dirichlet"),
        description="Estimator of P(s'|s,a).",
        examples=[{"kind": "dirichlet", "alpha": 1.0}],
    )
    rewards: RewardsSpec = Field(
        default_factory=lambda: MeanRewardsSpec(kind="mean"),
        description="Estimator of R(s,a,s').",
        examples=[{"kind": "mean"}],
    )

    def to_core(
        self,
    ) -> tuple[
        DirichletTransitions | FrequentistTransitions,
        MeanRewards | NormalRewards | NormalGammaRewards,
    ]:
        """The ``(transitions, rewards)`` estimator dataclasses of :mod:`core.estimate`."""
        return self.transitions.to_core(), self.rewards.to_core()
