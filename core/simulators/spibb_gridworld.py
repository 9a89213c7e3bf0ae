"""The 5×5 maze of SPIBB (Laroche, Trichelair & Tachet des Combes, ICML 2019, §3.1).

Read from the authors' public reference code (not copied):

* 25 states ``s = x + 5y`` on a 5×5 grid, start ``(0, 0)`` (state 0), goal ``(4, 4)``
  (state 24, terminal); γ = 0.95; reward 1 on reaching the goal, 0 otherwise. (The reference
  code's ``Player`` pays −10 for hitting a wall, but the experiments evaluate with the goal
  reward only, which is what gives their π* its value 0.5977.)
* Actions north (y+1), east (x+1), south (y−1), west (x−1): the intended move w.p. 0.75,
  each perpendicular move w.p. 0.10, the opposite move w.p. 0.05. A move blocked by the border
  or a wall leaves the agent in place.
* Two vertical walls: at x = 2.5 between columns 2 and 3 for rows y = 0, 1, 2, and at
  x = 3.5 between columns 3 and 4 for rows y = 2, 3.
* Data: trajectories from the start, at most 50 steps each.

The baseline. The authors' π_b is a softmax over a stored Q table that we do not ship. Ours
follows their Garnet construction's softmax step: ``π_b = softmax(τ·Q*)`` over the exact
optimal action values Q* of the maze, with the inverse temperature τ found by bisection so
that the exact value of π_b is the published 0.4023 (see :func:`spibb_gridworld_behaviour`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from core.simulators._episodic import EpisodicTabularSimulator
from core.simulators.exact import exact_value, optimal_policy

__all__ = [
    "SPIBB_BASELINE_VALUE",
    "SPIBB_MAX_EPISODE_STEPS",
    "SpibbGridworld",
    "spibb_gridworld_behaviour",
]

_SIZE = 5
_GOAL = _SIZE * _SIZE - 1
#: Exact value of the authors' baseline, the target of our own construction.
SPIBB_BASELINE_VALUE = 0.4023
#: The reference code truncates every trajectory at 50 steps.
SPIBB_MAX_EPISODE_STEPS = 50
# (dx, dy) of north, east, south, west.
_MOVES = ((0, 1), (1, 0), (0, -1), (-1, 0))
# Probability of each move (north, east, south, west) for each action (same order).
_NOISE = np.array(
    [
        [0.75, 0.10, 0.05, 0.10],
        [0.10, 0.75, 0.10, 0.05],
        [0.05, 0.10, 0.75, 0.10],
        [0.10, 0.05, 0.10, 0.75],
    ]
)
# Vertical walls: (x of the wall, rows it blocks).
_WALLS = ((2.5, frozenset({0, 1, 2})), (3.5, frozenset({2, 3})))


def _blocked(x: int, y: int, dx: int, dy: int) -> bool:
    nx, ny = x + dx, y + dy
    if not (0 <= nx < _SIZE and 0 <= ny < _SIZE):
        return True
    return dx != 0 and any(
        min(x, nx) < wall_x < max(x, nx) and y in rows for wall_x, rows in _WALLS
    )


class SpibbGridworld(EpisodicTabularSimulator):
    """The SPIBB maze; see the module docstring."""

    def __init__(self) -> None:
        n = _SIZE * _SIZE
        p = np.zeros((4, n, n))
        for x in range(_SIZE):
            for y in range(_SIZE):
                s = x + _SIZE * y
                for m, (dx, dy) in enumerate(_MOVES):
                    nxt = s if _blocked(x, y, dx, dy) else (x + dx) + _SIZE * (y + dy)
                    p[:, s, nxt] += _NOISE[:, m]
        r = np.zeros_like(p)
        r[:, :, _GOAL] = 1.0
        start = np.zeros(n)
        start[0] = 1.0
        super().__init__(p, r, start, terminal=[_GOAL])

    @property
    def gamma(self) -> float:
        """The benchmark's discount factor, 0.95."""
        return 0.95


def _softmax(q: NDArray[np.float64], tau: float) -> NDArray[np.float64]:
    z = np.exp(tau * (q - q.max(axis=1, keepdims=True)))
    out: NDArray[np.float64] = z / z.sum(axis=1, keepdims=True)
    return out


def spibb_gridworld_behaviour(target: float = SPIBB_BASELINE_VALUE) -> NDArray[np.float64]:
    """The baseline ``softmax(τ·Q*)`` whose exact value from the start is ``target``.

    The value rises monotonically with τ here, from the uniform policy's (τ = 0) to π*'s
    (τ → ∞); 100 bisection steps on ``log τ`` pin it to rounding.

    Args:
        target: Exact start value wanted, between the uniform policy's and π*'s.

    Returns:
        Shape ``(25, 4)``; rows sum to 1.
    """
    sim = SpibbGridworld()
    _, q_star = optimal_policy(sim, sim.gamma)
    low, high = -10.0, 10.0  # log τ
    lo_value = exact_value(sim, _softmax(q_star, float(np.exp(low))), sim.gamma)[1]
    hi_value = exact_value(sim, _softmax(q_star, float(np.exp(high))), sim.gamma)[1]
    if not lo_value < target < hi_value:
        msg = f"target must lie in ({lo_value:.4f}, {hi_value:.4f}), got {target!r}"
        raise ValueError(msg)
    for _ in range(100):
        mid = 0.5 * (low + high)
        if exact_value(sim, _softmax(q_star, float(np.exp(mid))), sim.gamma)[1] < target:
            low = mid
        else:
            high = mid
    return _softmax(q_star, float(np.exp(0.5 * (low + high))))
