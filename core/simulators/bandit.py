"""The bandit of the paper's Fig. 2 (left): one state, two actions, noisy rewards.

The bandit is a one-state continuing MDP: every pull returns to the single state, so with a
discount γ its value is ``E[r] / (1 − γ)``, which is how the paper's percentile performance
(normalised by ``1 − γ``) reads it. The paper does not give the arms' parameters; they are
constructor arguments here. Two reward families are offered:

* ``"normal"``: ``r ~ N(mean_a, noise_sd²)``. This is the family of the paper's §8.1 prior
  (fixed noise σ₀ = 1, mean prior N(0, 1)); :meth:`Bandit.sample_prior` draws the arms' means
  from that prior.
* ``"bernoulli"``: ``r ~ Bernoulli(mean_a)`` (rewards 0 or 1, means in [0, 1]).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np

from core.simulators._tabular import TabularSimulator

__all__ = ["Bandit"]

RewardFamily = Literal["normal", "bernoulli"]


class Bandit(TabularSimulator):
    """A one-state, multi-armed bandit as a continuing MDP.

    Args:
        means: Expected reward of each arm, shape ``(A,)`` (the paper's bandit has two).
        rewards: ``"normal"`` or ``"bernoulli"`` (see the module docstring).
        noise_sd: Standard deviation of normal rewards (ignored for Bernoulli), > 0.
    """

    def __init__(
        self,
        means: Sequence[float],
        *,
        rewards: RewardFamily = "normal",
        noise_sd: float = 1.0,
    ) -> None:
        mu = np.asarray(means, dtype=np.float64)
        if mu.ndim != 1 or mu.size < 1:
            msg = f"means must be a non-empty 1-d sequence, got shape {mu.shape}"
            raise ValueError(msg)
        if rewards not in ("normal", "bernoulli"):
            msg = f"rewards must be 'normal' or 'bernoulli', got {rewards!r}"
            raise ValueError(msg)
        if rewards == "bernoulli" and (np.any(mu < 0) or np.any(mu > 1)):
            msg = f"Bernoulli means must lie in [0, 1], got {mu.tolist()!r}"
            raise ValueError(msg)
        if rewards == "normal" and not noise_sd > 0:
            msg = f"noise_sd must be positive, got {noise_sd!r}"
            raise ValueError(msg)
        n_arms = mu.size
        super().__init__(np.ones((n_arms, 1, 1)), mu.reshape(n_arms, 1, 1), np.ones(1))
        self._family: RewardFamily = rewards
        self._noise_sd = float(noise_sd)

    @classmethod
    def sample_prior(
        cls, rng: np.random.Generator, n_arms: int = 2, *, noise_sd: float = 1.0
    ) -> Bandit:
        """A normal bandit with arm means drawn from the paper's prior N(0, 1)."""
        return cls(rng.normal(0.0, 1.0, n_arms).tolist(), rewards="normal", noise_sd=noise_sd)

    @property
    def reward_family(self) -> RewardFamily:
        """``"normal"`` or ``"bernoulli"``."""
        return self._family

    @property
    def noise_sd(self) -> float:
        """Standard deviation of a normal reward (the Bernoulli one follows from the mean)."""
        return self._noise_sd

    def _sample_reward(
        self, state: int, action: int, next_state: int, rng: np.random.Generator
    ) -> float:
        mean = float(self._r[action, 0, 0])
        if self._family == "bernoulli":
            return float(rng.random() < mean)
        return float(rng.normal(mean, self._noise_sd))
