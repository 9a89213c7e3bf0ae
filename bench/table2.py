"""The paper's Table 2: cumulative reward of online exploration over 5000 steps.

Every agent re-fits and re-solves after every observation (``_online.py``), γ = 0.95, with the
paper's parameters per domain: full-matrix UP, DUIPI and DUIPI-QM with Dirichlet priors α and
optimistic ξ ≤ 0 (deterministic policies, greedy on the returned π), R-Max (C) and MBIE-EB
(β). Each cell runs trials until ``--trials`` are done or its ``--budget`` seconds are spent
(at least one), with seeds ``(--seed, trial)``, and prints mean ± standard error beside the
paper's figure (50 trials for full-matrix UP, 1000 for the others there).

The Trap layout is ours (the paper's figure is not available; see ``core/simulators/trap.py``),
so Trap figures are comparable in range only.

Run from the repository root::

    .venv/bin/python bench/table2.py [--trials 1000] [--budget 20] [--steps 5000]
        [--workers 1] [--domains riverswim trap] [--methods rmax mbie-eb full diagonal diagonal-qm]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench._common import mean_se, print_environment
from bench._online import AgentSpec, run_trials

GAMMA = 0.95
METHODS = ("rmax", "mbie-eb", "full", "diagonal", "diagonal-qm")
LABELS = {
    "rmax": "R-Max",
    "mbie-eb": "MBIE-EB",
    "full": "full-matrix UP",
    "diagonal": "DUIPI",
    "diagonal-qm": "DUIPI-QM",
}
# Parameters and results of the paper's Table 2 (mean, s.e.).
PAPER: dict[str, dict[str, tuple[dict[str, float], float, float]]] = {
    "riverswim": {
        "rmax": ({"c": 16}, 3.02e6, 0.03e6),
        "mbie-eb": ({"beta": 0.01}, 3.13e6, 0.03e6),
        "full": ({"alpha": 0.3, "xi": -1.0}, 2.59e6, 0.08e6),
        "diagonal": ({"alpha": 0.3, "xi": -2.0}, 0.62e6, 0.03e6),
        "diagonal-qm": ({"alpha": 0.3, "xi": -0.049}, 3.16e6, 0.03e6),
    },
    "trap": {
        "rmax": ({"c": 1}, 469, 3),
        "mbie-eb": ({"beta": 0.01}, 558, 3),
        "full": ({"alpha": 0.3, "xi": -0.05}, 521, 20),
        "diagonal": ({"alpha": 0.1, "xi": -0.1}, 554, 10),
        "diagonal-qm": ({"alpha": 0.1, "xi": -0.049}, 565, 11),
    },
}


def _fmt(mean: float, se: float, big: bool) -> str:
    if big:
        return f"{mean / 1e6:6.2f} ± {se / 1e6:4.2f} e6"
    return f"{mean:7.1f} ± {se:5.1f}   "


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--trials", type=int, default=1000, help="maximum trials per cell")
    ap.add_argument("--budget", type=float, default=20.0, help="seconds per cell (>= 1 trial)")
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--workers", type=int, default=1, help="worker processes")
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument(
        "--qm-max-sweeps", type=int, default=500, help="cap on DUIPI-QM sweeps per solve"
    )
    ap.add_argument("--domains", nargs="*", choices=tuple(PAPER), default=list(PAPER))
    ap.add_argument("--methods", nargs="*", choices=METHODS, default=list(METHODS))
    args = ap.parse_args()
    print_environment("table2: cumulative online reward (paper Table 2)")
    print(
        f"# steps={args.steps}, gamma={GAMMA}, max trials={args.trials}, budget={args.budget:g} s "
        f"per cell, workers={args.workers}, seed={args.seed}"
    )
    header = (
        f"{'domain':<10} {'method':<15} {'parameters':<32} {'ours (mean ± s.e.)':>20} "
        f"{'n':>5}  {'paper':>20}  {'CPU s/trial':>11} {'unconverged solves':>19}"
    )
    print(header)
    for domain in args.domains:
        for method in args.methods:
            params, paper_mean, paper_se = PAPER[domain][method]
            if method == "diagonal-qm":
                params = {**params, "max_iter": args.qm_max_sweeps}
            spec = AgentSpec(LABELS[method], method, params)
            results = run_trials(
                domain,
                spec,
                trials=args.trials,
                steps=args.steps,
                gamma=GAMMA,
                seed=args.seed,
                workers=args.workers,
                budget_s=args.budget,
            )
            mean, se = mean_se([r.total_reward for r in results])
            big = domain == "riverswim"
            per_trial = sum(r.cpu_seconds for r in results) / len(results)
            unconverged = sum(r.not_converged for r in results)
            par = ", ".join(f"{k}={v:g}" for k, v in params.items())
            print(
                f"{domain:<10} {LABELS[method]:<15} {par:<32} {_fmt(mean, se, big):>20} "
                f"{len(results):>5}  {_fmt(paper_mean, paper_se, big):>20}  {per_trial:11.2f} "
                f"{unconverged:>19}",
                flush=True,
            )


if __name__ == "__main__":
    main()
