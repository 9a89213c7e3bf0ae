"""Wet Chicken, the discrete 5×5 benchmark of safe policy improvement.

Hans & Udluft (2009), "Efficient uncertainty propagation for reinforcement learning with
limited data" (ICANN), in the discrete form used by Scholl, Dietrich, Otte & Udluft (2022),
"Safe policy improvement approaches and their limitations" (ICAART). The definition followed
here is ``shared/benchmarks/safe-policy-improvement.md``:

* State ``(x, y)``, ``x`` along the river ``0 .. 4`` (5 is the waterfall), ``y`` across
  ``0 .. 4``; state id ``s = 5x + y``; start ``(0, 0)``; γ = 0.95; continuing.
* Actions ``(dx, dy)``: drift ``(0, 0)``, neutral ``(−1, 0)``, max ``(−2, 0)``, left
  ``(0, −1)``, right ``(0, +1)``.
* Velocity ``v = 3y/5``, turbulence ``t = 3.5 − v``; ``x̂ = x + dx + v + u·t`` with
  ``u ~ U(−1, 1)``, rounded to the nearest integer; ``ŷ = y + dy`` clipped to ``[0, 4]``.
  ``x̂ ≥ 5``: the waterfall returns the canoe to ``(0, 0)``; ``x̂ < 0``: ``x = 0``.
* Reward: the ``x`` of the next state (0 after the waterfall).

The transition matrix is exact: ``x̂`` is uniform on ``[c − t, c + t]`` with
``c = x + dx + v``, and the probability of the rounded value ``k`` is the length of that
interval's overlap with ``[k − ½, k + ½)`` divided by ``2t``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from core.simulators._tabular import TabularSimulator

__all__ = ["WET_CHICKEN_ACTIONS", "WetChicken", "wet_chicken_behaviour"]

_SIZE = 5
_N_STATES = _SIZE * _SIZE
#: ``(dx, dy)`` of the actions drift, neutral, max, left, right.
WET_CHICKEN_ACTIONS: tuple[tuple[int, int], ...] = ((0, 0), (-1, 0), (-2, 0), (0, -1), (0, 1))
_DRIFT, _NEUTRAL, _MAX, _LEFT, _RIGHT = range(5)


def _state(x: int, y: int) -> int:
    return _SIZE * x + y


def _rounded_distribution(low: float, high: float) -> dict[int, float]:
    """P(round(U(low, high)) = k) for every k hit, rounding half up (a null set anyway)."""
    out: dict[int, float] = {}
    for k in range(int(np.floor(low + 0.5)), int(np.floor(high + 0.5)) + 1):
        overlap = min(high, k + 0.5) - max(low, k - 0.5)
        if overlap > 0:
            out[k] = overlap / (high - low)
    return out


class WetChicken(TabularSimulator):
    """The discrete 5×5 Wet Chicken river; see the module docstring for its dynamics."""

    def __init__(self) -> None:
        n_actions = len(WET_CHICKEN_ACTIONS)
        p = np.zeros((n_actions, _N_STATES, _N_STATES))
        r = np.zeros((n_actions, _N_STATES, _N_STATES))
        for x in range(_SIZE):
            for y in range(_SIZE):
                s = _state(x, y)
                velocity = 3.0 * y / _SIZE
                turbulence = 3.5 - velocity
                for a, (dx, dy) in enumerate(WET_CHICKEN_ACTIONS):
                    centre = x + dx + velocity
                    y_next = min(max(y + dy, 0), _SIZE - 1)
                    for k, prob in _rounded_distribution(
                        centre - turbulence, centre + turbulence
                    ).items():
                        if k >= _SIZE:  # the waterfall
                            nxt, x_next = _state(0, 0), 0
                        else:
                            x_next = max(k, 0)
                            nxt = _state(x_next, y_next)
                        p[a, s, nxt] += prob
                        r[a, s, nxt] = float(x_next)
        start = np.zeros(_N_STATES)
        start[_state(0, 0)] = 1.0
        # Overlap lengths are sums of a few floats: renormalise the last ulp away.
        p /= p.sum(axis=-1, keepdims=True)
        super().__init__(p, r, start)

    @property
    def gamma(self) -> float:
        """The benchmark's discount factor, 0.95."""
        return 0.95


def wet_chicken_behaviour(epsilon: float = 0.1) -> NDArray[np.float64]:
    """The operators' policy ``π_b = (1 − ε)·π_h + ε/5`` around the heuristic ``π_h``.

    ``π_h``: ``x > 2`` → max; else ``y < 2`` → right, ``y > 2`` → left; on ``y = 2``:
    ``x = 2`` → max, ``x = 1`` → neutral, ``x = 0`` → drift.

    Args:
        epsilon: Exploration mass spread uniformly over the five actions, in ``[0, 1]``.

    Returns:
        Shape ``(25, 5)``; rows sum to 1.
    """
    if not 0.0 <= epsilon <= 1.0:
        msg = f"epsilon must lie in [0, 1], got {epsilon!r}"
        raise ValueError(msg)
    n_actions = len(WET_CHICKEN_ACTIONS)
    heuristic = np.zeros((_N_STATES, n_actions))
    for x in range(_SIZE):
        for y in range(_SIZE):
            if x > 2:
                a = _MAX
            elif y < 2:
                a = _RIGHT
            elif y > 2:
                a = _LEFT
            else:
                a = (_DRIFT, _NEUTRAL, _MAX)[x]
            heuristic[_state(x, y), a] = 1.0
    out: NDArray[np.float64] = (1.0 - epsilon) * heuristic + epsilon / n_actions
    return out
