"""Cost of the pipeline's improvement objective on issue 11's cost-target log.

The log of ``bench/validation.py`` (12³ = 1728 cells × 3 actions, one continuing trajectory of
``--steps`` steps, γ = 0.95), read through the real pipeline: ``fit_model`` on a canonical
table, then ``solve_model`` with the default solve (objective "improvement", SigmaQ's method,
hold-out of one segment in 5, validation, exact per-cell evaluation) for a 3-ξ sweep
ξ = 0, 1, 2. Printed: wall and CPU seconds of the solve, and per ξ the verdict, E[ΔV], σ,
the guarantee and the held-out status. Target (issue 11): ≤ 10 s for the 3-ξ sweep.

Run from the repository root::

    .venv/bin/python bench/pipeline_improve.py [--steps 10000] [--evaluation auto|diagonal]
"""

from __future__ import annotations

import argparse
import sys
from functools import partial
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
import pandas as pd

from bench._common import print_environment, timed2
from bench.validation import DIMS, SIDE, log
from core.pipeline import fit_model, solve_model
from core.spec import PipelineSpec


def _frame(steps: int, seed: int) -> pd.DataFrame:
    batch = log(steps, np.random.default_rng(seed))
    shape = (SIDE,) * DIMS
    s = np.array(np.unravel_index(batch.state, shape)).T.astype(float)
    ns = np.array(np.unravel_index(batch.next_state, shape)).T.astype(float)
    columns = {"episode": np.zeros(steps, np.int64), "step": np.arange(steps), "time": np.nan}
    columns |= {f"s.x{i}": s[:, i] for i in range(DIMS)}
    columns |= {"action": batch.action.astype(float), "reward": batch.reward}
    columns |= {f"ns.x{i}": ns[:, i] for i in range(DIMS)}
    columns |= {"terminated": False, "truncated": np.arange(steps) == steps - 1}
    return pd.DataFrame(columns)


def main() -> None:
    """Fit, solve and print the figures (module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--evaluation", default="auto", choices=["auto", "full", "diagonal"])
    args = parser.parse_args()
    print_environment("bench/pipeline_improve.py")
    values = list(range(SIDE))
    spec = PipelineSpec.model_validate(
        {
            "log": {"format": "csv", "state": [f"x{i}" for i in range(DIMS)], "action": "a",
                    "reward": "r"},
            "grid": {"dims": [{"name": f"x{i}", "kind": "discrete", "values": values}
                              for i in range(DIMS)]},
            "solve": {"xi": [0.0, 1.0, 2.0], "gamma": 0.95, "evaluation": args.evaluation},
        }
    )  # fmt: skip
    frame = _frame(args.steps, seed=0)
    model = fit_model(lambda: iter([frame]), spec.log, spec.grid, spec.estimator)
    report, wall, cpu = timed2(partial(solve_model, model, spec.solve))
    cells = SIDE**DIMS
    print(f"# {args.steps} steps, {cells} cells × {DIMS} actions, evaluation {args.evaluation}")
    print(f"solve_model (3-ξ sweep): {wall:.2f} s wall, {cpu:.2f} s CPU")
    print("| ξ | verdict | E[ΔV] | σ(ΔV) | guaranteed | ξ′ | held-out |")
    print("|---|---|---|---|---|---|---|")
    for sol in report.solutions:
        i = sol.improvement
        print(
            f"| {sol.xi:g} | {i.verdict} | {i.expected:+.4g} | {i.sigma:.3g} | "
            f"{i.guaranteed:+.4g} | {i.xi_corrected:.3g} | {i.validated} |"
        )
    print(f"model check: {report.model_check.description}")


if __name__ == "__main__":
    main()
