"""The interface every benchmark simulator offers: sampling plus the exact model.

A simulator is a continuing finite MDP with integer states ``0 .. n_states - 1`` and integer
actions ``0 .. n_actions - 1``. Sampling takes an injected :class:`numpy.random.Generator`
so that a run is reproducible from its seed and nothing hides a global random state. The
exact model (dense arrays) is there for exact evaluation of policies and for tests; the
benchmarks here are tiny, so dense ``(A, S, S)`` arrays are fine.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

__all__ = ["Simulator"]


@runtime_checkable
class Simulator(Protocol):
    """A finite MDP that can be sampled and that knows its own exact model."""

    @property
    def n_states(self) -> int:
        """Number of states S."""
        ...

    @property
    def n_actions(self) -> int:
        """Number of actions A."""
        ...

    def reset(self, rng: np.random.Generator) -> int:
        """Draw a start state from :meth:`start_distribution`."""
        ...

    def step(self, state: int, action: int, rng: np.random.Generator) -> tuple[int, float, bool]:
        """Sample one transition: ``(next_state, reward, terminated)``."""
        ...

    def transition_matrix(self) -> NDArray[np.float64]:
        """``P[a, s, s']``, shape ``(A, S, S)``; every row ``P[a, s]`` sums to 1."""
        ...

    def reward_matrix(self) -> NDArray[np.float64]:
        """Expected reward ``R[a, s, s']`` of each transition, shape ``(A, S, S)``."""
        ...

    def start_distribution(self) -> NDArray[np.float64]:
        """Probability of each start state, shape ``(S,)``."""
        ...
