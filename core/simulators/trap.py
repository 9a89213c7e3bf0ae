"""Trap (Dearden et al. 1999), the second exploration benchmark of the paper (§8.2, Figs 4, 6).

The paper's Fig. 4 (the maze layout) is not available, so the layout is **ours**, chosen to be
consistent with the text: 18 cells, a start S, a flag F, a goal G and a trap T, four moves.
We use an open 3 × 6 grid (walls only at the border)::

    col:   0  1  2  3  4  5
    row 0  .  .  .  .  .  .
    row 1  S  .  .  F  T  .
    row 2  G  .  .  .  .  .

Cell index ``c = 6 * row + col``. The shortest delivery cycle S → F → G is 3 + 4 = 7 moves;
the trap sits right behind the flag, where an exploring agent that has not yet seen it goes
looking, but off the delivery routes. With γ = 0.95 the optimal policy (exact value iteration)
earns about 612 in expectation over 5000 steps from S, which puts the paper's Table 2 figures
(469–565, including the cost of exploring) in range. A layout with the trap beside the route
instead makes the optimal agent detour and earn about 100–480, below the paper's figures.

Dynamics:

* Actions ``UP = 0``, ``RIGHT = 1``, ``DOWN = 2``, ``LEFT = 3``. The intended move happens
  w.p. 0.9; each of the two perpendicular moves w.p. 0.05. A move into the border leaves the
  agent where it is.
* The MDP state is ``c + 18 * flag`` (36 states) where ``flag`` says whether the agent carries
  the flag. Arriving at F without the flag picks it up.
* Arriving at G with the flag delivers it: reward 1 and the agent is at S without the flag
  (the delivery and the transfer to S are one step). G without the flag is an ordinary cell.
* Every transition whose successor cell is T pays −10, including a move into the border
  while standing on T (we read "entering" as "arriving", the simplest reading that keeps
  rewards a function of (s, a, s')). The trap is not absorbing and the flag is kept.
* Every other transition pays 0; the agent starts at S without the flag.
"""

from __future__ import annotations

import numpy as np

from core.simulators._tabular import TabularSimulator

__all__ = ["DOWN", "LEFT", "RIGHT", "UP", "Trap"]

UP, RIGHT, DOWN, LEFT = 0, 1, 2, 3
_ROWS, _COLS = 3, 6
_CELLS = _ROWS * _COLS
_START, _FLAG, _TRAP, _GOAL = 6, 9, 10, 12
_MOVES = {UP: (-1, 0), RIGHT: (0, 1), DOWN: (1, 0), LEFT: (0, -1)}
# The two directions perpendicular to each action.
_PERPENDICULAR = {UP: (LEFT, RIGHT), DOWN: (LEFT, RIGHT), LEFT: (UP, DOWN), RIGHT: (UP, DOWN)}
_P_INTENDED = 0.9
_DELIVERY_REWARD = 1.0
_TRAP_REWARD = -10.0


class Trap(TabularSimulator):
    """The 36-state flag-and-trap maze; see the module docstring for layout and dynamics."""

    start_cell = _START
    flag_cell = _FLAG
    trap_cell = _TRAP
    goal_cell = _GOAL
    n_cells = _CELLS

    def __init__(self) -> None:
        n = 2 * _CELLS
        p = np.zeros((4, n, n))
        r = np.zeros((4, n, n))
        for flag in (0, 1):
            for cell in range(_CELLS):
                s = cell + _CELLS * flag
                for action in range(4):
                    moves = [(action, _P_INTENDED)]
                    moves += [(d, (1 - _P_INTENDED) / 2) for d in _PERPENDICULAR[action]]
                    for direction, prob in moves:
                        nxt, reward = _arrive(_move(cell, direction), flag)
                        p[action, s, nxt] += prob
                        r[action, s, nxt] = reward
        start = np.zeros(n)
        start[_START] = 1.0
        super().__init__(p, r, start)

    @property
    def max_reward(self) -> float:
        """The largest reward of any transition (R_max for R-Max), 1."""
        return _DELIVERY_REWARD

    @staticmethod
    def cell_of(state: int) -> int:
        """Grid cell of an MDP state, ``state mod 18``."""
        return state % _CELLS

    @staticmethod
    def has_flag(state: int) -> bool:
        """Whether the agent carries the flag in this MDP state."""
        return state >= _CELLS


def _move(cell: int, direction: int) -> int:
    row, col = divmod(cell, _COLS)
    d_row, d_col = _MOVES[direction]
    row2, col2 = row + d_row, col + d_col
    if 0 <= row2 < _ROWS and 0 <= col2 < _COLS:
        return row2 * _COLS + col2
    return cell


def _arrive(cell: int, flag: int) -> tuple[int, float]:
    """MDP successor state and reward of arriving at ``cell`` carrying ``flag``.

    The reward depends only on the arrival (cell, flag), never on which of the three moves
    produced it, so ``R[a, s, s']`` is well defined even when two moves end in one cell.
    """
    if cell == _GOAL and flag:
        return _START, _DELIVERY_REWARD
    if cell == _FLAG:
        return cell + _CELLS, 0.0
    reward = _TRAP_REWARD if cell == _TRAP else 0.0
    return cell + _CELLS * flag, reward
