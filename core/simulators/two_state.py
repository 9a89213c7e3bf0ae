"""The class of two-state, two-action MDPs of the paper's §8.1 (Table 1, Fig. 1, Fig. 2 right).

The paper defines the class by its prior, not by one MDP: each transition distribution
``P(·|s, a)`` is Beta(1, 1) (uniform), each reward is normal with a fixed noise σ₀ = 1 around a
mean with prior N(0, 1), all pairs independent. Following docs/decisions.md#d13, the reward
means are per (s, a, s') (as eqs. 6, 9 and 24 write them): per (s, a) means cannot reproduce
Table 1.
:meth:`TwoStateMDP.sample_prior` draws a member of the class; :func:`table1_transitions`
returns the ten observations of eqs. (32)–(34) that Table 1 was computed from. States and
actions are 0-based here (the paper's state 1 is our 0). The start state is 0, the state whose
value the paper's "percentile performance" column reports.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from core.simulators._tabular import TabularSimulator

__all__ = ["TwoStateMDP", "table1_transitions"]

_SHAPE = (2, 2, 2)


class TwoStateMDP(TabularSimulator):
    """One member of the two-state class: given transitions, reward means and noise.

    Args:
        transitions: ``P[a, s, s']``, shape ``(2, 2, 2)``.
        reward_means: ``R[a, s, s']``, shape ``(2, 2, 2)``.
        noise_sd: Standard deviation of the normal reward noise (the paper's σ₀ = 1), > 0.
    """

    def __init__(
        self,
        transitions: NDArray[np.float64],
        reward_means: NDArray[np.float64],
        *,
        noise_sd: float = 1.0,
    ) -> None:
        p = np.asarray(transitions, dtype=np.float64)
        r = np.asarray(reward_means, dtype=np.float64)
        if p.shape != _SHAPE or r.shape != _SHAPE:
            msg = f"transitions and reward_means must have shape {_SHAPE}, got {p.shape}, {r.shape}"
            raise ValueError(msg)
        if not noise_sd > 0:
            msg = f"noise_sd must be positive, got {noise_sd!r}"
            raise ValueError(msg)
        super().__init__(p, r, np.array([1.0, 0.0]))
        self._noise_sd = float(noise_sd)

    @classmethod
    def sample_prior(cls, rng: np.random.Generator, *, noise_sd: float = 1.0) -> TwoStateMDP:
        """Draw a member of the class from the paper's prior (Beta(1, 1), N(0, 1) means)."""
        stay = rng.random((2, 2))
        p = np.stack([stay, 1.0 - stay], axis=-1)
        return cls(p, rng.normal(0.0, 1.0, _SHAPE), noise_sd=noise_sd)

    @property
    def noise_sd(self) -> float:
        """Standard deviation of the reward noise."""
        return self._noise_sd

    def _sample_reward(
        self, state: int, action: int, next_state: int, rng: np.random.Generator
    ) -> float:
        return float(rng.normal(self._r[action, state, next_state], self._noise_sd))


def table1_transitions() -> tuple[
    NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], NDArray[np.int64]
]:
    """The ten observed transitions of eqs. (32)–(34), 0-based.

    Returns:
        ``(state, action, reward, next_state)``, each of shape ``(10,)``. The paper lists
        eleven states and ten actions and rewards: transition ``t`` goes from ``s[t]`` to
        ``s[t+1]`` (docs/decisions.md#d13).
    """
    s = np.array([1, 1, 1, 1, 1, 2, 2, 2, 2, 2, 2], dtype=np.int64) - 1
    a = np.array([1, 1, 2, 2, 1, 1, 1, 2, 2, 2], dtype=np.int64) - 1
    r = np.array([1.35, 1, 1, 1, 1, 1, 0, 0, 1, -1], dtype=np.float64)
    return s[:-1], a, r, s[1:]
