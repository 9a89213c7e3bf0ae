"""Why a validated deploy loses on the tank: operators acting on what the grid does not show.

The tank's operators (:mod:`core.simulators.tank`) switch the valve at levels 0.92 and 1.08,
inside the grid's level cells [0.8, 1.0) and [1.0, 1.2). Within such a cell, *which* action
they took says *where* in the cell the plant was. So the cell model's P(s' | cell, a) is that
of the sub-cell positions where the operators chose a. A policy that chooses a everywhere in
the cell meets other positions: the model is confounded there, and neither its σ nor the
held-out check (weighted by the same cell-level π̂_b) can see it.

Per seeded log (the same logs as ``bench/closed_loop_tank.py``), this script:

- flags the cells where the operators' action depends on the position within the cell
  (:meth:`core.fitted.FittedModel.confounded_cells`: a one-way ANOVA of the within-cell
  fractional coordinate across the actions tried ≥ 5 times there, per grid dimension,
  p < 0.01 / D; :mod:`core.within_cell`);
- reports how many of the cells the ξ = 1 recommendation changes are flagged;
- runs the recommendation in closed loop against the operators on common seeds twice: as
  the pipeline deploys it, and with the flagged cells handed back to the operators.

The second run is a diagnosis, not a method: its policy has no guarantee of its own. It
showed the wrong deploy to be the grid's confounding (docs/decisions.md, "The tank's wrong
deploy"). The figures in bench/README.md were taken before the pipeline ran this test
itself; since it does, and keeps the operators in the flagged cells, "of them flagged" is 0
for any deploy it makes.

    nice .venv/bin/python bench/tank_confounding.py [--runs 30] [--logs 4] [--episodes 40]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
import pandas as pd

from bench._common import print_environment
from bench.closed_loop_tank import _closed_loop, _policy, _solve
from core.grid import Grid
from core.serving import PolicyLookup
from core.simulators.tank import Tank, TankPolicy, TankState, pipeline_spec
from core.spec import PipelineSpec

SPEC = PipelineSpec.model_validate(pipeline_spec([1.0]))
"""The tank's pipeline spec (its uniform 8 × 4 × 5 grid), solved at ξ = 1."""


def _deferring(tank: Tank, policy: TankPolicy, grid: Grid, flagged: set[int]) -> TankPolicy:
    def act(g: np.random.Generator, state: TankState) -> int:
        (cell,), _ = grid.locate([state])
        return tank.operators(g, state) if int(cell) in flagged else policy(g, state)

    return act


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=30, help="operator runs per log")
    parser.add_argument("--logs", type=int, default=4)
    parser.add_argument("--episodes", type=int, default=40, help="closed-loop runs")
    args = parser.parse_args()
    print_environment("bench/tank_confounding.py")
    tank = Tank()
    print(
        "\n| log | verdict ξ=1 | cells changed | of them flagged | flagged in all "
        "| Δ as deployed | Δ flagged cells deferred |"
    )
    print("|---|---|---|---|---|---|---|")
    for seed in range(args.logs):
        rng = np.random.default_rng([args.runs, seed])
        log = pd.concat([tank.run(rng, r) for r in range(args.runs)], ignore_index=True)
        report, model = _solve(log, SPEC)
        flagged = {int(c) for c in np.flatnonzero(model.confounded_cells())}
        solution = report.solution(1.0)
        imp = solution.improvement
        changed = {c.cell for c in solution.cells if not c.deferred}
        lookup = PolicyLookup.from_report(report, model.grid, xi=1.0)
        if imp.verdict == "deploy":
            policy = _policy(tank, lookup, deploy=True)
            d, se = _closed_loop(tank, policy, args.episodes)
            deferring = _deferring(tank, policy, model.grid, flagged)
            d2, se2 = _closed_loop(tank, deferring, args.episodes)
            loops = f"{d:+.2f} ± {se:.2f} | {d2:+.2f} ± {se2:.2f}"
        else:
            loops = "operators keep control | –"
        print(
            f"| {seed} | {imp.verdict} | {len(changed)} | {len(changed & flagged)} "
            f"| {len(flagged)} | {loops} |"
        )


if __name__ == "__main__":
    main()
