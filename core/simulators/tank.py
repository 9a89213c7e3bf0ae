"""A level-controlled tank: a second continuous-state plant for closed-loop checks (issue 11).

A toy, not a physical model; one step is one control interval:

* ``inflow`` q [m³/step, scaled] is a disturbance: a mean-reverting random walk in
  [0.1, 0.9] around 0.5.
* ``valve`` u ∈ [0, 1] is the outlet valve's opening; the action ``valve_step`` ∈ {−1, 0, 1}
  closes it, holds it or opens it by 0.1 (clipped to [0, 1]).
* ``level`` h [m] integrates inflow minus outflow, ``h' = h + 0.1 (q − 0.7 u' √h) + noise``:
  at the set point h = 1 the valve must sit at ``q / 0.7`` (0.71 at mean inflow), which the
  level alone does not show.
* ``reward = OFFSET − ((h − 1) / 0.2)²``, with an arbitrary offset (a plant's reward often is a
  cost shifted by a constant). A level outside [0.2, 1.8] (overflow / pump cavitation) trips
  the tank: that step also costs ``TRIP_PENALTY``, is ``terminated`` and the run ends; a run
  that reaches ``STEPS`` rows is ``truncated`` at its last row.

The operators (:meth:`Tank.operators`) run a decent heuristic — a dead-band level controller
that opens the outlet above 1.08 m and closes it below 0.92 m, blind to the valve position and
the inflow, so it overshoots — and with probability ``epsilon`` a uniformly random step (so
every action is tried in most cells). Gridded, the state is not Markov: the grid's cells hide
the continuous level, valve and inflow within them.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd

__all__ = ["Tank", "TankPolicy", "TankState", "pipeline_spec"]

TankState = tuple[float, float, float]
"""``(level, inflow, valve)``."""

TankPolicy = Callable[[np.random.Generator, TankState], int]
"""A policy: ``(rng, state) → valve_step`` in {−1, 0, 1}."""

STEPS = 200
OFFSET = 10.0
TRIP_PENALTY = 100.0
LEVEL_LIMITS = (0.2, 1.8)


def pipeline_spec(xis: list[float], gamma: float = 0.95) -> dict[str, object]:
    """The tank's log as a plant's CSV (:meth:`Tank.run`'s columns) on its 8 × 4 × 5 grid."""
    return {
        "log": {
            "format": "csv", "state": ["level", "inflow", "valve"], "action": "valve_step",
            "reward": "reward", "episode": "run_id", "time": "step",
            "terminated": "terminated", "truncated": "truncated",
        },
        "grid": {
            "dims": [
                {"name": "level", "kind": "uniform", "bins": 8, "low": 0.2, "high": 1.8},
                {"name": "inflow", "kind": "uniform", "bins": 4, "low": 0.1, "high": 0.9},
                {"name": "valve", "kind": "uniform", "bins": 5, "low": 0.0, "high": 1.0},
            ]
        },
        "solve": {"xi": xis, "gamma": gamma},
    }  # fmt: skip


class Tank:
    """The tank of the module docstring.

    Args:
        epsilon: The operators' probability of a uniformly random valve step, in [0, 1].
    """

    def __init__(self, epsilon: float = 0.3) -> None:
        if not 0.0 <= epsilon <= 1.0:
            msg = f"epsilon must lie in [0, 1], got {epsilon!r}"
            raise ValueError(msg)
        self.epsilon = epsilon

    @staticmethod
    def reset(rng: np.random.Generator) -> TankState:
        """A start state near the set point, the valve near its balance for the inflow."""
        inflow = rng.uniform(0.3, 0.7)
        valve = float(np.clip(inflow / 0.7 + rng.normal(0.0, 0.1), 0.0, 1.0))
        return rng.uniform(0.85, 1.15), inflow, valve

    @staticmethod
    def step(
        state: TankState, action: int, rng: np.random.Generator
    ) -> tuple[TankState, float, bool]:
        """One interval: ``(next_state, reward, terminated)``; the reward is the state's."""
        if action not in (-1, 0, 1):
            msg = f"action must be -1, 0 or 1, got {action!r}"
            raise ValueError(msg)
        level, inflow, valve = state
        reward = OFFSET - ((level - 1.0) / 0.2) ** 2
        valve = float(np.clip(valve + 0.1 * action, 0.0, 1.0))
        level = level + 0.1 * (inflow - 0.7 * valve * np.sqrt(level)) + rng.normal(0.0, 0.01)
        tripped = not LEVEL_LIMITS[0] <= level <= LEVEL_LIMITS[1]
        if tripped:
            reward -= TRIP_PENALTY
            level = float(np.clip(level, *LEVEL_LIMITS))
        inflow = float(np.clip(inflow + 0.05 * (0.5 - inflow) + rng.normal(0.0, 0.05), 0.1, 0.9))
        return (float(level), inflow, valve), float(reward), tripped

    @staticmethod
    def heuristic(state: TankState) -> int:
        """The operators' rule without its random steps: a dead-band level controller."""
        level = state[0]
        return 1 if level > 1.08 else -1 if level < 0.92 else 0

    def operators(self, rng: np.random.Generator, state: TankState) -> int:
        """The behaviour policy: the heuristic, or w.p. ``epsilon`` a random step."""
        if rng.random() < self.epsilon:
            return int(rng.integers(-1, 2))
        return self.heuristic(state)

    def run(
        self, rng: np.random.Generator, run: int, policy: TankPolicy | None = None
    ) -> pd.DataFrame:
        """One run of at most ``STEPS`` steps under ``policy`` (default the operators').

        Returns:
            One row per step: ``run_id, step, level, inflow, valve, valve_step, reward,
            terminated, truncated`` (the time-series layout of a plant log).
        """
        act = self.operators if policy is None else policy
        state = self.reset(rng)
        rows = []
        for k in range(STEPS):
            action = act(rng, state)
            nxt, reward, tripped = self.step(state, action, rng)
            rows.append((run, k, *state, action, reward, tripped, k == STEPS - 1 and not tripped))
            if tripped:
                break
            state = nxt
        columns = ["run_id", "step", "level", "inflow", "valve", "valve_step", "reward"]
        return pd.DataFrame(rows, columns=[*columns, "terminated", "truncated"])
