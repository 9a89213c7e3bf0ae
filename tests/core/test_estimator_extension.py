"""A new estimator is one class: fit uses whatever a RewardModel subclass says."""

import math
import re
from dataclasses import dataclass

import numpy as np
import pytest

from core import DirichletTransitions, TransitionCounts, fit
from core.estimate import RewardModel, RewardPosterior


@dataclass(frozen=True)
class KnownRewards(RewardModel):
    """Every mean reward is ``value``, known exactly."""

    value: float

    @property
    def description(self) -> str:
        return f"known rewards ({self.value:g})"

    def posterior(self, counts: TransitionCounts) -> RewardPosterior:
        n = counts.nnz
        return RewardPosterior(
            np.full(n, self.value), np.zeros(n), np.full(n, np.inf), self.value, 0.0, math.inf
        )


def _counts() -> TransitionCounts:
    s = np.array([0, 0, 1, 1, 1])
    a = np.array([0, 1, 0, 0, 1])
    s_next = np.array([1, 0, 1, 0, 1])
    r = np.array([3.0, -1.0, 2.0, 7.0, 0.5])
    terminated = np.zeros(5, dtype=bool)
    return TransitionCounts.from_transitions(s, a, s_next, r, terminated, n_states=2, n_actions=2)


def test_a_reward_model_subclass_decides_the_fitted_rewards() -> None:
    est = fit(_counts(), DirichletTransitions(1.0), KnownRewards(0.25))
    # Rows of P sum to 1 and every successor pays 0.25 with no spread, whatever was logged.
    np.testing.assert_allclose(est.r_mean, 0.25)
    np.testing.assert_allclose(est.r2_mean, 0.25**2)
    np.testing.assert_allclose(est.p2_var_r, 0.0)
    assert est.description == "Dirichlet(α=1) transitions, known rewards (0.25)"


def test_a_model_of_neither_kind_is_rejected_naming_the_built_in_ones() -> None:
    # KnownRewards is accepted (above) but not named: the message lists SigmaQ's own models.
    message = "rewards must be MeanRewards, NormalRewards or NormalGammaRewards, got 0.25"
    with pytest.raises(TypeError, match=re.escape(message)):
        fit(_counts(), DirichletTransitions(1.0), 0.25)  # type: ignore[arg-type]
