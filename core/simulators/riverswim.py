"""RiverSwim (Strehl & Littman 2008), the first exploration benchmark of the paper (§8.2).

Dynamics as docs/decisions.md#d16 records them (the paper's own Fig. 3 and the original
figure of Strehl & Littman were not available to check them against; the numbers below are
the commonly cited ones):

* Six states ``0 .. 5`` in a row (0 is the leftmost), two actions ``LEFT = 0``,
  ``RIGHT = 1``.
* ``LEFT`` always succeeds: from state ``s > 0`` to ``s - 1``; in state 0 it stays and pays
  reward 5.
* ``RIGHT`` from an inner state ``0 < s < 5``: to ``s + 1`` w.p. 0.3, stay w.p. 0.6, drift to
  ``s - 1`` w.p. 0.1.
* ``RIGHT`` from state 0: to state 1 w.p. 0.3, stay w.p. 0.7.
* ``RIGHT`` from state 5: stay w.p. 0.3 with reward 10 000, drift to state 4 w.p. 0.7.
* Every other transition pays 0; the start state is uniform over states 0 and 1.

The optimal policy (γ = 0.95) is to swim right everywhere; left in state 0 is the tempting
small reward that a poorly exploring agent settles for.
"""

from __future__ import annotations

import numpy as np

from core.simulators._tabular import TabularSimulator

__all__ = ["LEFT", "RIGHT", "RiverSwim"]

LEFT = 0
RIGHT = 1
_N = 6
_SMALL_REWARD = 5.0
_LARGE_REWARD = 10_000.0


class RiverSwim(TabularSimulator):
    """The six-state RiverSwim chain; see the module docstring for its dynamics."""

    def __init__(self) -> None:
        p = np.zeros((2, _N, _N))
        r = np.zeros((2, _N, _N))
        for s in range(_N):
            p[LEFT, s, max(s - 1, 0)] = 1.0
        r[LEFT, 0, 0] = _SMALL_REWARD
        p[RIGHT, 0, 0], p[RIGHT, 0, 1] = 0.7, 0.3
        for s in range(1, _N - 1):
            p[RIGHT, s, s - 1], p[RIGHT, s, s], p[RIGHT, s, s + 1] = 0.1, 0.6, 0.3
        p[RIGHT, _N - 1, _N - 2], p[RIGHT, _N - 1, _N - 1] = 0.7, 0.3
        r[RIGHT, _N - 1, _N - 1] = _LARGE_REWARD
        start = np.zeros(_N)
        start[:2] = 0.5
        super().__init__(p, r, start)

    @property
    def max_reward(self) -> float:
        """The largest reward of any transition (R_max for R-Max), 10 000."""
        return _LARGE_REWARD
