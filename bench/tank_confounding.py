"""Why a validated deploy loses on the tank: operators acting on what the grid does not show.

The tank's operators (:mod:`core.simulators.tank`) switch the valve at levels 0.92 and 1.08,
inside the grid's level cells [0.8, 1.0) and [1.0, 1.2). Within such a cell, *which* action
they took says *where* in the cell the plant was. So the cell model's P(s' | cell, a) is that
of the sub-cell positions where the operators chose a. A policy that chooses a everywhere in
the cell meets other positions: the model is confounded there, and neither its σ nor the
held-out check (weighted by the same cell-level π̂_b) can see it.

Per seeded log (the same logs as ``bench/closed_loop_tank.py``), this script:

- flags the cells where the operators' action depends on the position within the cell: a
  one-way ANOVA of the within-cell fractional coordinate across the actions tried ≥ 5 times
  there, per grid dimension, p < 0.01 / D;
- reports how many of the cells the ξ = 1 recommendation changes are flagged;
- runs the recommendation in closed loop against the operators on common seeds twice: as
  the pipeline deploys it, and with the flagged cells handed back to the operators.

The second run is a diagnosis, not a method: its policy has no guarantee of its own. It
showed the wrong deploy to be the grid's confounding (docs/decisions.md, "The tank's wrong
deploy"). The pipeline now runs the same test at fit time (:mod:`core.within_cell`) and
keeps the operators in the flagged cells, so "of them flagged" is 0 for any deploy it makes.
This script keeps the check of that, with its own ANOVA on the raw log.

    nice .venv/bin/python bench/tank_confounding.py [--runs 30] [--logs 4] [--episodes 40]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from scipy.stats import f_oneway

from bench._common import print_environment
from bench.closed_loop_tank import _closed_loop, _policy, _solve
from core.serving import PolicyLookup
from core.simulators.tank import Tank, TankPolicy, TankState, pipeline_spec
from core.spec import PipelineSpec

MIN_VISITS = 5
"""Transitions of an action in a cell before its positions enter the test."""
LEVEL = 0.01
"""Family-wise level per cell (Bonferroni over the grid's dimensions)."""


SPEC = PipelineSpec.model_validate(pipeline_spec([1.0]))
"""The tank's pipeline spec (its uniform 8 × 4 × 5 grid), solved at ξ = 1."""


def _dims() -> list[tuple[str, int, float, float]]:
    dims = SPEC.grid.dims if SPEC.grid is not None else []
    return [(d.name, d.bins, d.low, d.high) for d in dims]


def _cells_and_positions(
    states: NDArray[np.float64],
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Cell index (row-major over the dims) and fractional position within it, per row."""
    cell = np.zeros(len(states), dtype=np.int64)
    frac = np.empty_like(states)
    for d, (_, bins, low, high) in enumerate(_dims()):
        u = (states[:, d] - low) / (high - low) * bins
        i = np.clip(np.floor(u), 0, bins - 1).astype(np.int64)
        cell = cell * bins + i
        frac[:, d] = u - i
    return cell, frac


def confounded_cells(log: pd.DataFrame) -> set[int]:
    """Cells where the operators' action depends on the position within the cell."""
    names = [name for name, *_ in _dims()]
    cell, frac = _cells_and_positions(log[names].to_numpy(dtype=np.float64))
    action = log["valve_step"].to_numpy()
    out = set()
    for c in np.unique(cell):
        here = cell == c
        tried = [a for a in np.unique(action[here]) if (action[here] == a).sum() >= MIN_VISITS]
        if len(tried) < 2:
            continue
        for d in range(frac.shape[1]):
            groups = [frac[here & (action == a), d] for a in tried]
            if min(np.ptp(g) for g in groups) > 0 and (
                f_oneway(*groups).pvalue < LEVEL / frac.shape[1]
            ):
                out.add(int(c))
                break
    return out


def _deferring(tank: Tank, policy: TankPolicy, flagged: set[int]) -> TankPolicy:
    def act(g: np.random.Generator, state: TankState) -> int:
        (c,), _ = _cells_and_positions(np.array([state], dtype=np.float64))
        return tank.operators(g, state) if int(c) in flagged else policy(g, state)

    return act


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=30, help="operator runs per log")
    parser.add_argument("--logs", type=int, default=4)
    parser.add_argument("--episodes", type=int, default=40, help="closed-loop runs")
    args = parser.parse_args()
    print_environment("bench/tank_confounding.py")
    tank = Tank()
    spec = SPEC
    print(
        "\n| log | verdict ξ=1 | cells changed | of them flagged | flagged in all "
        "| Δ as deployed | Δ flagged cells deferred |"
    )
    print("|---|---|---|---|---|---|---|")
    for seed in range(args.logs):
        rng = np.random.default_rng([args.runs, seed])
        log = pd.concat([tank.run(rng, r) for r in range(args.runs)], ignore_index=True)
        report, model = _solve(log, spec)
        flagged = confounded_cells(log)
        imp = report.solution(1.0).improvement
        lookup = PolicyLookup.from_report(report, model.grid, xi=1.0)
        names = [name for name, *_ in _dims()]
        firsts = log.groupby(_cells_and_positions(log[names].to_numpy(np.float64))[0]).first()
        changed = {
            int(c)
            for c, row in firsts.iterrows()
            if not lookup.lookup([[row[n] for n in names]])[0].deferred
        }
        if imp.verdict == "deploy":
            policy = _policy(tank, lookup, deploy=True)
            d, se = _closed_loop(tank, policy, args.episodes)
            d2, se2 = _closed_loop(tank, _deferring(tank, policy, flagged), args.episodes)
            loops = f"{d:+.2f} ± {se:.2f} | {d2:+.2f} ± {se2:.2f}"
        else:
            loops = "operators keep control | –"
        print(
            f"| {seed} | {imp.verdict} | {len(changed)} | {len(changed & flagged)} "
            f"| {len(flagged)} | {loops} |"
        )


if __name__ == "__main__":
    main()
