"""Generate ``boiler.csv``: a small time-series log of a simulated drum boiler.

The plant (a toy, not a physical model; one step is 10 s):

* ``steam_flow`` [t/h] is the load demand, a bounded random walk in [5, 95].
* ``drum_level`` [m, deviation from set point] falls with steam flow above 50 t/h and rises
  with the feed-water valve position; it is damped towards 0 and noisy.
* ``feedwater_temp`` [°C] relaxes towards 210 °C with noise.
* ``drum_pressure`` [bar] follows the load and the feed-water temperature towards about
  110 bar.
* The action ``valve_step`` ∈ {−1, 0, 1} moves the feed-water valve down, holds it, or moves
  it up (the valve position itself is folded into the level dynamics).
* ``reward`` = −(level / 0.1)² − ((pressure − 110) / 20)²: keep the level and the pressure
  at their set points.
* A level beyond ±0.35 m trips the boiler: the step costs an extra 100, is ``terminated``
  and the run ends.
  A run that reaches its length is ``truncated`` at its last row.

The operators (behaviour policy) act like a noisy level controller: mostly the step that
moves the level towards 0, otherwise a random step, so every action is tried in most cells.

Run ``python examples/make_boiler.py`` to rewrite ``examples/boiler.csv`` (seeded: the output
is the same every time). The log pairs with ``examples/boiler.json``.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

RUNS = 8
STEPS = 500
"""Rows per run: 500 steps make γ^T = 0.99^500 < 0.01, so the model check can use the runs."""

TRIP_PENALTY = 100.0
"""Cost of a trip, charged on the tripping step (without it, ending the run would pay)."""

DT = 10.0
"""Seconds per step."""


def operators(rng: np.random.Generator, state: tuple[float, float, float, float]) -> int:
    """The operators' valve step in ``state`` = (pressure, level, flow, temperature)."""
    level = state[1]
    toward = -int(np.sign(level)) if abs(level) > 0.03 else 0
    return toward if rng.random() < 0.7 else int(rng.integers(-1, 2))


Policy = Callable[[np.random.Generator, tuple[float, float, float, float]], int]


def simulate(
    rng: np.random.Generator, run: int, start_time: float, policy: Policy = operators
) -> pd.DataFrame:
    """One run of the plant under ``policy`` (default the operators'), one row per step."""
    p, level, flow, temp = 110.0, 0.0, rng.uniform(30, 70), rng.normal(210, 3)
    rows = []
    for k in range(STEPS):
        action = policy(rng, (p, level, flow, temp))
        reward = 0.0 - (level / 0.1) ** 2 - ((p - 110.0) / 20.0) ** 2
        next_level = 0.9 * level + 0.04 * action - 0.001 * (flow - 50.0) + rng.normal(0, 0.02)
        tripped = abs(next_level) > 0.35
        if tripped:
            reward -= TRIP_PENALTY
        rows.append(
            {
                "run_id": f"run-{run:02d}",
                "timestamp": start_time + k * DT,
                "drum_pressure": p,
                "drum_level": level,
                "steam_flow": flow,
                "feedwater_temp": temp,
                "valve_step": action,
                "reward": reward,
                "terminated": tripped,
                "truncated": k == STEPS - 1 and not tripped,
            }
        )
        if tripped:
            break
        p += 0.2 * (110.0 + 0.3 * (flow - 50.0) - 0.2 * (210.0 - temp) - p) + rng.normal(0, 1.0)
        flow = float(np.clip(flow + rng.normal(0, 2.0), 5.0, 95.0))
        temp += 0.1 * (210.0 - temp) + rng.normal(0, 1.0)
        level = next_level
    return pd.DataFrame(rows)


def main() -> None:
    """Write the log (default ``boiler.csv`` next to this script)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).with_name("boiler.csv"))
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    runs = [simulate(rng, r, r * STEPS * DT * 2) for r in range(RUNS)]
    log = pd.concat(runs, ignore_index=True)
    log.to_csv(args.out, index=False, float_format="%.6g")


if __name__ == "__main__":
    main()
