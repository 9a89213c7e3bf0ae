"""Shared machinery: a simulator defined by dense ``(A, S, S)`` arrays.

Each concrete simulator states its dynamics once, as the arrays; :meth:`TabularSimulator.step`
samples from them. Sampling uses one uniform draw and a search in the row's cumulative
distribution, which is exact (no successor of probability 0 can be drawn, see
:func:`_cumulative`) and costs a few microseconds, so online loops of thousands of steps stay
cheap.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["TabularSimulator"]

# Rows of P must sum to 1 up to rounding of sums of a few decimal probabilities.
_ROW_SUM_TOL = 1e-12


class TabularSimulator:
    """A continuing MDP given by dense arrays; rewards are their expected value unless noisy.

    Subclasses with random rewards override :meth:`_sample_reward`; everything else (start
    state, successor) is sampled from the arrays given here.

    Args:
        transitions: ``P[a, s, s']``, shape ``(A, S, S)``, rows summing to 1.
        rewards: Expected reward ``R[a, s, s']``, shape ``(A, S, S)``.
        start: Start-state distribution, shape ``(S,)``, summing to 1.
    """

    def __init__(
        self,
        transitions: NDArray[np.float64],
        rewards: NDArray[np.float64],
        start: NDArray[np.float64],
    ) -> None:
        p = np.array(transitions, dtype=np.float64)
        r = np.array(rewards, dtype=np.float64)
        mu = np.array(start, dtype=np.float64)
        if p.ndim != 3 or p.shape[1] != p.shape[2] or r.shape != p.shape:
            msg = (
                f"transitions and rewards must share a shape (A, S, S), got {p.shape} and {r.shape}"
            )
            raise ValueError(msg)
        if mu.shape != (p.shape[1],):
            msg = f"start must have shape ({p.shape[1]},), got {mu.shape}"
            raise ValueError(msg)
        _check_distribution("transitions", p)
        _check_distribution("start", mu)
        if not np.all(np.isfinite(r)):
            msg = "rewards must be finite"
            raise ValueError(msg)
        self._p = p
        self._r = r
        self._start = mu
        self._cdf = _cumulative(p)
        self._start_cdf = _cumulative(mu)

    @property
    def n_states(self) -> int:
        """Number of states S."""
        return int(self._p.shape[1])

    @property
    def n_actions(self) -> int:
        """Number of actions A."""
        return int(self._p.shape[0])

    def reset(self, rng: np.random.Generator) -> int:
        """Draw a start state from :meth:`start_distribution`."""
        return int(np.searchsorted(self._start_cdf, rng.random(), side="right"))

    def step(self, state: int, action: int, rng: np.random.Generator) -> tuple[int, float, bool]:
        """Sample ``(next_state, reward, terminated)``; these tasks never terminate."""
        if not (0 <= state < self.n_states and 0 <= action < self.n_actions):
            msg = (
                f"state must lie in [0, {self.n_states}) and action in [0, {self.n_actions}), "
                f"got state={state!r}, action={action!r}"
            )
            raise ValueError(msg)
        nxt = int(np.searchsorted(self._cdf[action, state], rng.random(), side="right"))
        return nxt, self._sample_reward(state, action, nxt, rng), False

    def transition_matrix(self) -> NDArray[np.float64]:
        """``P[a, s, s']``, shape ``(A, S, S)`` (a copy)."""
        return self._p.copy()

    def reward_matrix(self) -> NDArray[np.float64]:
        """Expected reward ``R[a, s, s']``, shape ``(A, S, S)`` (a copy)."""
        return self._r.copy()

    def start_distribution(self) -> NDArray[np.float64]:
        """Start-state probabilities, shape ``(S,)`` (a copy)."""
        return self._start.copy()

    def _sample_reward(
        self, state: int, action: int, next_state: int, rng: np.random.Generator
    ) -> float:
        """Reward of one sampled transition; deterministic here (``rng`` unused)."""
        return float(self._r[action, state, next_state])


def _check_distribution(name: str, p: NDArray[np.float64]) -> None:
    if np.any(p < 0) or not np.all(np.isfinite(p)):
        msg = (
            f"{name} must hold finite non-negative probabilities, found minimum {float(p.min())!r}"
        )
        raise ValueError(msg)
    sums = p.sum(axis=-1)
    worst = float(np.max(np.abs(sums - 1.0)))
    if worst > _ROW_SUM_TOL:
        msg = f"{name} must sum to 1 over the last axis, found a deviation of {worst:.3g}"
        raise ValueError(msg)


def _cumulative(p: NDArray[np.float64]) -> NDArray[np.float64]:
    """Cumulative sums along the last axis, set to exactly 1 from the last positive entry on.

    With ``searchsorted(cdf, u, side="right")`` for ``u`` in [0, 1) this never returns an
    outcome of probability 0: such an outcome repeats its predecessor's cumulative value, and
    forcing the tail to 1 removes the rounding gap that could otherwise select a trailing one.
    """
    cdf = np.cumsum(p, axis=-1)
    n = p.shape[-1]
    last_positive = n - 1 - np.argmax(p[..., ::-1] > 0, axis=-1)
    cdf[np.arange(n) >= last_positive[..., None]] = 1.0
    return cdf
