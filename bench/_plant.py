"""A synthetic plant-like MDP on a d-dimensional grid, and logs sampled from it.

The state is a point of ``{0 .. n−1}^d`` (cell index row-major, dimension 0 slowest). Two
dimensions are *controlled*: action ``2k`` pushes dimension ``k`` up, action ``2k + 1`` pushes
it down (k = 0, 1); any further actions (the fifth in ``large.py``) hold. A pushed dimension
moves one cell in the pushed direction w.p. 0.7, stays w.p. 0.2 and moves against the push
w.p. 0.1; every other dimension drifts: down, stay, up w.p. 0.1, 0.8, 0.1. Moves are local (at
most one cell per dimension) and clipped at the borders, so a pair has at most 3^d
successors, like a process variable that moves a little per sampling interval.

The reward is ``−Σ_i |x_i − c| / (d (n − 1)) + N(0, 0.1²)`` with ``c`` the grid's centre cell
index ``(n − 1) // 2`` in every dimension: keep the process at its set point. The drifting
dimensions cost too but cannot be steered, as in a plant with disturbances.

Logs: the behaviour policy is uniformly random and the states are drawn uniformly over the
grid (explicit-transition logs from scattered operating points), so that ``n_transitions``
samples cover the grid evenly; generation is vectorised and chunked.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from core import TransitionCounts

_P_PUSH = (0.1, 0.2, 0.7)  # against, stay, with the push
_P_DRIFT = (0.1, 0.8, 0.1)  # down, stay, up
_NOISE_SD = 0.1


@dataclass(frozen=True)
class PlantGrid:
    side: int
    dims: int
    n_actions: int

    @property
    def n_states(self) -> int:
        return self.side**self.dims

    def sample(
        self, n: int, rng: np.random.Generator
    ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], NDArray[np.int64]]:
        """``n`` transitions ``(state, action, reward, next_state)``."""
        coords = rng.integers(0, self.side, size=(n, self.dims))
        action = rng.integers(0, self.n_actions, size=n)
        u = rng.random((n, self.dims))
        step = np.where(u < _P_DRIFT[0], -1, np.where(u < _P_DRIFT[0] + _P_DRIFT[1], 0, 1))
        for k in range(min(2, self.dims)):
            pushed = (action // 2 == k) & (action < 4)
            sign = np.where(action % 2 == 0, 1, -1)
            uk = u[:, k]
            push_step = np.where(uk < _P_PUSH[0], -1, np.where(uk < _P_PUSH[0] + _P_PUSH[1], 0, 1))
            step[:, k] = np.where(pushed, sign * push_step, step[:, k])
        nxt = np.clip(coords + step, 0, self.side - 1)
        centre = (self.side - 1) // 2
        cost = np.abs(coords - centre).sum(axis=1) / (self.dims * (self.side - 1))
        reward = -cost + rng.normal(0.0, _NOISE_SD, n)
        return self._index(coords), action, reward, self._index(nxt)

    def chunks(
        self, n: int, chunk: int, rng: np.random.Generator
    ) -> Iterator[
        tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], NDArray[np.int64]]
    ]:
        done = 0
        while done < n:
            m = min(chunk, n - done)
            yield self.sample(m, rng)
            done += m

    def counts(self, n: int, rng: np.random.Generator, chunk: int = 1_000_000) -> TransitionCounts:
        """Counts of ``n`` sampled transitions, reduced chunk by chunk and added up."""
        total = TransitionCounts.empty(self.n_states, self.n_actions)
        for s, a, r, ns in self.chunks(n, chunk, rng):
            total = total + self._count(s, a, r, ns)
        return total

    def _count(
        self,
        s: NDArray[np.int64],
        a: NDArray[np.int64],
        r: NDArray[np.float64],
        ns: NDArray[np.int64],
    ) -> TransitionCounts:
        return TransitionCounts.from_transitions(
            s,
            a,
            ns,
            r,
            np.zeros(s.size, dtype=bool),
            n_states=self.n_states,
            n_actions=self.n_actions,
        )

    def _index(self, coords: NDArray[np.int64]) -> NDArray[np.int64]:
        idx = np.zeros(coords.shape[0], dtype=np.int64)
        for i in range(self.dims):
            idx = idx * self.side + coords[:, i]
        return idx
