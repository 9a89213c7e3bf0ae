"""Closed loop on the boiler: is the pipeline's verdict right on a plant that is not Markov?

The boiler generator of ``examples/make_boiler.py`` (continuous state, gridded by
``examples/boiler.json``: 1,080 cells, hence not Markov on the grid). For each of ``--logs``
seeded logs of ``--runs`` operator runs, the whole pipeline runs with the example's defaults
(objective "improvement", SigmaQ's method, ξ = 1). A ``deploy`` is then run in closed loop
on the simulator for ``--episodes`` fresh runs (the recommended action sampled from π(·|cell);
in deferred cells, and with any other verdict everywhere, the operators act), against the
operators on the same seeds. Printed per log: verdict, the claim (E[ΔV], guarantee) and the
closed-loop discounted return (γ = 0.99) of both with its standard error.

Run from the repository root::

    .venv/bin/python bench/closed_loop.py [--logs 6] [--runs 30] [--episodes 40]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))

import numpy as np
import pandas as pd
from make_boiler import STEPS, Policy, operators, simulate

from bench._common import mean_se, print_environment
from core.logs import read_log
from core.pipeline import fit_model, solve_model
from core.serving import PolicyLookup
from core.spec import parse_spec

ROOT = Path(__file__).resolve().parents[1]
GAMMA = 0.99
State = tuple[float, float, float, float]


def _return(run: pd.DataFrame) -> float:
    return float((run["reward"] * GAMMA ** np.arange(len(run))).sum())


def _policy(lookup: PolicyLookup, deploy: bool) -> Policy:
    """The recommendation in closed loop: the operators act where it defers, or everywhere
    unless the verdict is deploy."""

    def act(g: np.random.Generator, state: State) -> int:
        (s,) = lookup.lookup([list(state)])
        if s.deferred or not deploy:
            return operators(g, state)
        k = int(g.choice(len(s.probs), p=np.asarray(s.probs) / sum(s.probs)))
        return int(lookup.action_values[k])

    return act


def main() -> None:
    """Fit, solve, run closed loop and print the table (module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--logs", type=int, default=6)
    parser.add_argument("--runs", type=int, default=30)
    parser.add_argument("--episodes", type=int, default=40)
    args = parser.parse_args()
    print_environment("bench/closed_loop.py")
    spec = parse_spec(json.loads((ROOT / "examples" / "boiler.json").read_text()))
    head = f"# {args.logs} logs of {args.runs} runs × ≤ {STEPS} steps"
    print(f"{head}; {args.episodes} closed-loop runs")
    print("| log | verdict | E[ΔV] | guaranteed | held-out | closed loop: policy | operators | Δ |")
    print("|---|---|---|---|---|---|---|---|")
    for seed in range(args.logs):
        rng = np.random.default_rng(1000 + seed)
        log = pd.concat(
            [simulate(rng, r, r * STEPS * 20.0) for r in range(args.runs)], ignore_index=True
        )
        path = Path(f"/tmp/closed-loop-{seed}.csv")
        log.to_csv(path, index=False)
        model = fit_model(lambda p=path: read_log(p, spec.log), spec.log, spec.grid, spec.estimator)
        report = solve_model(model, spec.solve)
        imp = report.solution().improvement
        lookup = PolicyLookup.from_report(report, model.grid)

        policy = _policy(lookup, imp.verdict == "deploy")

        mine, theirs = [], []
        for e in range(args.episodes):
            mine.append(_return(simulate(np.random.default_rng(e), e, 0.0, policy)))
            theirs.append(_return(simulate(np.random.default_rng(e), e, 0.0)))
        (m, ms), (t, ts) = mean_se(mine), mean_se(theirs)
        d, ds = mean_se([a - b for a, b in zip(mine, theirs, strict=True)])
        print(
            f"| {seed} | {imp.verdict} | {imp.expected:+.4g} | {imp.guaranteed:+.4g} | "
            f"{imp.validated} | {m:.4g} ± {ms:.2g} | {t:.4g} ± {ts:.2g} | {d:+.4g} ± {ds:.2g} |"
        )


if __name__ == "__main__":
    main()
