"""Episodic tabular simulators: a terminal set whose transitions end the episode.

:class:`~core.simulators._tabular.TabularSimulator` models continuing tasks. The benchmarks
of the safe-policy-improvement literature (the SPIBB gridworld, Garnets) end an episode when
a goal is reached. Here a transition *into* a terminal state is ``terminated``; the terminal
state's own row is never used (it is a self-loop only so that every row stays a
distribution), and exact evaluation gives terminal states the value 0
(:func:`core.simulators.exact.exact_value`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from core.simulators._tabular import TabularSimulator

__all__ = ["EpisodicTabularSimulator"]


class EpisodicTabularSimulator(TabularSimulator):
    """A tabular MDP whose transitions into ``terminal`` states end the episode.

    Args:
        transitions: ``P[a, s, s']``, shape ``(A, S, S)``, rows summing to 1 (the rows of
            terminal states are replaced by self-loops).
        rewards: Expected reward ``R[a, s, s']``, shape ``(A, S, S)``.
        start: Start-state distribution, shape ``(S,)``; no mass on terminal states.
        terminal: Ids of the terminal states.
    """

    def __init__(
        self,
        transitions: NDArray[np.float64],
        rewards: NDArray[np.float64],
        start: NDArray[np.float64],
        terminal: ArrayLike,
    ) -> None:
        p = np.array(transitions, dtype=np.float64)
        n_states = p.shape[1] if p.ndim == 3 else 0
        ids = np.unique(np.asarray(terminal, dtype=np.int64))
        if ids.size == 0 or ids.min() < 0 or ids.max() >= n_states:
            msg = f"terminal must name states in [0, {n_states}), got {ids.tolist()!r}"
            raise ValueError(msg)
        p[:, ids, :] = 0.0
        p[:, ids, ids] = 1.0
        mask = np.zeros(n_states, dtype=bool)
        mask[ids] = True
        if np.any(np.asarray(start)[mask] > 0):
            msg = f"the start distribution puts mass on terminal states {ids.tolist()!r}"
            raise ValueError(msg)
        r = np.array(rewards, dtype=np.float64)
        r[:, ids, :] = 0.0
        super().__init__(p, r, start)
        mask.setflags(write=False)
        self._terminal = mask

    @property
    def terminal_states(self) -> NDArray[np.bool_]:
        """Shape ``(S,)``; true for terminal states (read-only)."""
        return self._terminal

    def step(self, state: int, action: int, rng: np.random.Generator) -> tuple[int, float, bool]:
        """Sample ``(next_state, reward, terminated)``; ends at a terminal ``next_state``."""
        nxt, reward, _ = super().step(state, action, rng)
        return nxt, reward, bool(self._terminal[nxt])
