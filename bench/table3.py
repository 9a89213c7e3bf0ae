"""The paper's Table 3: wall time of the 5000-step online RiverSwim loop per method.

One trial per method of the Table 2 loop (``_online.py``: re-fit and re-solve after every
observation, γ = 0.95, the Table 2 parameters), timed end to end (wall and process CPU time; the
machine is shared, so CPU time is the steadier figure), beside the paper's Table 3
(one core of a Core 2 Quad Q9550) and our targets. R-Max and MBIE-EB are printed as the
baseline of the same loop without uncertainty propagation. ``--repeats N`` runs the same
trial N times and shows the fastest (the shared machine's noise only ever adds time).
``--profile METHOD`` prints the top of a cProfile of that method's run (where the time goes).

Run from the repository root::

    .venv/bin/python bench/table3.py [--steps 5000] [--repeats 1] [--profile full]
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench._common import print_environment
from bench._online import AgentSpec, run_trial
from bench.table2 import GAMMA, LABELS, PAPER

# Paper Table 3 (seconds) and the targets set for this project (full matrix and DUIPI; none
# for DUIPI-QM), for the 5000-step loop.
PAPER_SECONDS = {"full": 7 * 60.0, "diagonal": 14.0, "diagonal-qm": 14.0}
TARGET_SECONDS = {"full": 8.0, "diagonal": 2.0}
METHODS = ("rmax", "mbie-eb", "full", "diagonal", "diagonal-qm")


def _params(method: str, qm_max_sweeps: int) -> dict[str, float]:
    params = PAPER["riverswim"][method][0]
    return {**params, "max_iter": qm_max_sweeps} if method == "diagonal-qm" else params


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument(
        "--repeats",
        type=int,
        default=1,
        help="runs of the same trial per method (the fastest by CPU time is shown)",
    )
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument(
        "--qm-max-sweeps", type=int, default=500, help="cap on DUIPI-QM sweeps per solve"
    )
    ap.add_argument("--methods", nargs="*", choices=METHODS, default=list(METHODS))
    ap.add_argument("--profile", choices=METHODS)
    args = ap.parse_args()
    print_environment("table3: wall time of the online RiverSwim loop (paper Table 3)")
    print(f"# steps={args.steps}, gamma={GAMMA}, best of {args.repeats}, seed={args.seed}")
    print(
        f"{'method':<15} {'parameters':<32} {'wall s':>8} {'CPU s':>8} {'paper s':>8} "
        f"{'target s':>9} {'CPU ms/step':>11} {'reward':>10} {'unconverged':>12}"
    )
    for method in args.methods:
        params = _params(method, args.qm_max_sweeps)
        spec = AgentSpec(LABELS[method], method, params)
        runs = [
            run_trial("riverswim", spec, steps=args.steps, gamma=GAMMA, seed=args.seed, trial=0)
            for _ in range(args.repeats)
        ]
        best = min(runs, key=lambda r: r.cpu_seconds)
        par = ", ".join(f"{k}={v:g}" for k, v in params.items())
        paper = f"{PAPER_SECONDS[method]:8.0f}" if method in PAPER_SECONDS else f"{'-':>8}"
        target = f"{TARGET_SECONDS[method]:9.1f}" if method in TARGET_SECONDS else f"{'-':>9}"
        print(
            f"{LABELS[method]:<15} {par:<32} {best.seconds:8.2f} {best.cpu_seconds:8.2f} {paper} "
            f"{target} {1e3 * best.cpu_seconds / args.steps:11.3f} {best.total_reward:10.0f} "
            f"{best.not_converged:>12}",
            flush=True,
        )
    if args.profile:
        params = _params(args.profile, args.qm_max_sweeps)
        spec = AgentSpec(LABELS[args.profile], args.profile, params)
        prof = cProfile.Profile()
        prof.runcall(
            run_trial, "riverswim", spec, steps=args.steps, gamma=GAMMA, seed=args.seed, trial=0
        )
        print(
            f"\n# cProfile of {LABELS[args.profile]} ({args.steps} steps), top by cumulative time"
        )
        pstats.Stats(prof, stream=sys.stdout).sort_stats("cumulative").print_stats(25)


if __name__ == "__main__":
    main()
