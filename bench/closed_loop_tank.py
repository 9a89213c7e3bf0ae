"""Closed loop on the tank: is the pipeline's verdict right on a second plant that is not Markov?

The level-controlled tank of :mod:`core.simulators.tank` (continuous level, inflow and valve;
operators ε-greedy around a dead-band level controller; reward with an offset of +10 a step),
gridded 8 × 4 × 5 = 160 cells, hence not Markov on the grid. For each ``--runs`` size and each
of ``--logs`` seeded logs of that many operator runs (≤ 200 steps each), the whole pipeline
runs with the default solve (objective "improvement", SigmaQ's method, held-out validation)
at ξ = 0 and ξ = 1 (γ = 0.95). Each recommendation then runs in closed loop for
``--episodes`` fresh runs (the action sampled from π(·|cell); the operators act in deferred
cells, and everywhere unless the verdict is ``deploy``), against the operators on the same
seeds (common random numbers).

Printed per log: the ξ = 1 verdict, its claim (E[ΔV], guaranteed) and held-out status, the
closed-loop Δ (policy − operators, discounted return, mean ± s.e.) of the ξ = 1 and the ξ = 0
recommendation. Per size: of the ξ = 1 deploys, how many beat the operators (Δ > 2 s.e.) or
lost (Δ < −2 s.e.); of the ξ = 1 non-deploys, how often the ξ = 0 recommendation (the
method's best candidate when it makes no guarantee) was truly better (Δ > 2 s.e.): a better
policy withheld.

Run from the repository root::

    nice .venv/bin/python bench/closed_loop_tank.py [--runs 10 30 100] [--logs 10] [--episodes 100]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
import pandas as pd

from bench._common import mean_se, print_environment
from core.fitted import FittedModel
from core.logs import read_log
from core.pipeline import fit_model, solve_model
from core.report import Report
from core.serving import PolicyLookup
from core.simulators.tank import Tank, TankPolicy, TankState, pipeline_spec
from core.spec import PipelineSpec

GAMMA = 0.95
SPEC = pipeline_spec([0.0, 1.0], GAMMA)


def _return(run: pd.DataFrame) -> float:
    return float((run["reward"] * GAMMA ** np.arange(len(run))).sum())


def _policy(tank: Tank, lookup: PolicyLookup, deploy: bool) -> TankPolicy:
    """The recommendation in closed loop: the operators act where it defers, or everywhere
    unless the verdict is deploy."""

    def act(g: np.random.Generator, state: TankState) -> int:
        (s,) = lookup.lookup([list(state)])
        if s.deferred or not deploy:
            return tank.operators(g, state)
        k = int(g.choice(len(s.probs), p=np.asarray(s.probs) / sum(s.probs)))
        return round(lookup.action_values[k])

    return act


def _closed_loop(tank: Tank, policy: TankPolicy, episodes: int) -> tuple[float, float]:
    """Δ = return(policy) − return(operators) on common seeds: (mean, s.e.)."""
    diffs = []
    for e in range(episodes):
        mine = _return(tank.run(np.random.default_rng([7, e]), e, policy))
        theirs = _return(tank.run(np.random.default_rng([7, e]), e))
        diffs.append(mine - theirs)
    return mean_se(diffs)


def _solve(log: pd.DataFrame, spec: PipelineSpec) -> tuple[Report, FittedModel]:
    """The log as a plant's CSV, through the pipeline (what ``sigmaq solve`` runs)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "tank.csv"
        log.to_csv(path, index=False)
        model = fit_model(lambda: read_log(path, spec.log), spec.log, spec.grid, spec.estimator)
    return solve_model(model, spec.solve), model


def main() -> None:
    """Fit, solve, run closed loop and print the tables (module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, nargs="+", default=[10, 30, 100])
    parser.add_argument("--logs", type=int, default=10)
    parser.add_argument("--episodes", type=int, default=100)
    args = parser.parse_args()
    print_environment("bench/closed_loop_tank.py")
    tank = Tank()
    spec = PipelineSpec.model_validate(SPEC)
    base = [_return(tank.run(np.random.default_rng([7, e]), e)) for e in range(args.episodes)]
    m, s = mean_se(base)
    print(f"# operators in closed loop: {m:.4g} ± {s:.2g} ({args.episodes} runs, γ = {GAMMA})")
    print("\n| runs | log | verdict ξ=1 | E[ΔV] | guaranteed | held-out | Δ ξ=1 | Δ ξ=0 |")
    print("|---|---|---|---|---|---|---|---|")
    for runs in args.runs:
        right = wrong = kept = withheld = 0
        for seed in range(args.logs):
            rng = np.random.default_rng([runs, seed])
            log = pd.concat([tank.run(rng, r) for r in range(runs)], ignore_index=True)
            report, model = _solve(log, spec)
            cells = []
            for xi in (1.0, 0.0):
                imp = report.solution(xi).improvement
                lookup = PolicyLookup.from_report(report, model.grid, xi=xi)
                deploy = imp.verdict == "deploy"
                # Not deploying leaves the operators in control: Δ = 0 exactly.
                d, se = (
                    _closed_loop(tank, _policy(tank, lookup, deploy), args.episodes)
                    if deploy
                    else (0.0, 0.0)
                )
                cells.append((imp, deploy, d, se))
            (imp, deploy, d, se), (imp0, deploy0, d0, se0) = cells
            if deploy:
                right += d > 2 * se
                wrong += d < -2 * se
            else:
                kept += 1
                withheld += deploy0 and d0 > 2 * se0
            print(
                f"| {runs} | {seed} | {imp.verdict} | {imp.expected:+.4g} | {imp.guaranteed:+.4g} "
                f"| {imp.validated} | {d:+.3g} ± {se:.2g} "
                f"| {d0:+.3g} ± {se0:.2g} ({imp0.verdict}) |"
            )
        deploys = args.logs - kept
        print(
            f"\n# {runs} runs: ξ=1 deploy {deploys} of {args.logs}: {right} beat the operators "
            f"(Δ > 2 s.e.), {wrong} lost (Δ < −2 s.e.); kept {kept}: a truly better ξ=0 policy "
            f"withheld in {withheld}\n"
        )


if __name__ == "__main__":
    main()
