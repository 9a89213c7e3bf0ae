"""A plant-sized offline problem: 6⁴ = 1296 cells × 4 actions from 10⁴ transitions.

Data: the synthetic plant of ``_plant.py`` (local moves on a 4-d grid, two controlled
dimensions, random exploration), 10⁴ transitions, about two per state-action pair. Estimator:
Dirichlet transitions with α = 1/S (total prior concentration 1 per pair, spread over all
cells; with two observations per pair a larger α would let the prior outweigh the data) and
sample-mean rewards. γ = 0.95. Actions: the solvers' default mask (supported pairs, every
action in a state with none), passed explicitly to the baseline too.

Measurements, each in its own subprocess so that peak memory figures do not mix (peak RSS
from the child's VmHWM, ``_common.peak_rss_mib``; the "data + fit only" row is
the part of every figure that is not the solver's). Each child first runs its measurement
once on a 256-cell grid, so that one-time first-call costs are not timed (see ``_child``):

* data + fit only (the floor of every other row's memory),
* plain value iteration on the mean model (``_vi.py``, the baseline),
* DUIPI, stochastic certain-optimal at ξ = 1, reporting its own (diagonal) evaluation
  (target ≤ 0.5 s),
* the same DUIPI solve with the default report, the full-matrix evaluation of the returned
  policy (the guarantee that holds, docs/decisions.md#d9): the difference is that one evaluation,
* full-matrix UP, stochastic certain-optimal at ξ = 1 (target ≤ 10 s, peak memory ≤ 2 GB).

The solvers' outer iterations (policy evaluations) are capped by ``--max-iter`` (default
200, several times what the solves need) so that the script finishes in minutes whatever
the solver does; the notes give the number of iterations, CPU seconds per iteration and
whether the solve converged. Plain value iteration counts sweeps instead.

Run from the repository root::

    .venv/bin/python bench/plant_grid.py [--side 6] [--dims 4] [--transitions 10000] [--xi 1]
        [--max-iter 200]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from bench._common import peak_rss_mib, print_environment
from bench._plant import PlantGrid
from bench._vi import default_allowed, value_iteration
from core.estimate import DirichletTransitions, Estimate, MeanRewards, fit
from core.solvers import solve

GAMMA = 0.95
TOL = 1e-6
MEASUREMENTS = ("fit", "vi", "diagonal", "diagonal-full-report", "full")


def _estimate(
    side: int, dims: int, args: argparse.Namespace, transitions: int
) -> tuple[Estimate, int]:
    """The synthetic plant's estimate and its number of stored count entries."""
    plant = PlantGrid(side, dims, args.actions)
    counts = plant.counts(transitions, np.random.default_rng(args.seed))
    return fit(counts, DirichletTransitions(1.0 / plant.n_states), MeanRewards()), counts.nnz


def _run(what: str, est: Estimate, args: argparse.Namespace) -> dict[str, object]:
    """Measurement ``what`` on ``est``, untimed; returns its notes."""
    mask = default_allowed(est.supported, est.n_actions)
    if what == "vi":
        vi = value_iteration(
            est.P.sparse,
            est.r_mean,
            n_actions=est.n_actions,
            gamma=GAMMA,
            p_low_rank=(est.P.row_weight, est.P.col_support),
            allowed=mask,
            tol=TOL,
        )
        return {"nit": vi.nit, "converged": vi.converged, "mean_v": float(vi.v.mean())}
    if what == "fit":
        return {}
    res = solve(
        est,
        xi=args.xi,
        gamma=GAMMA,
        method="full" if what == "full" else "diagonal",
        policy="stochastic",
        tol=TOL,
        allowed=mask,
        max_iter=args.max_iter,
        report_evaluation="diagonal" if what == "diagonal" else "auto",
    )
    pi = np.asarray(res.policy)
    return {
        "nit": res.nit,
        "converged": res.converged,
        "message": res.message,
        "stochastic_states": int(np.sum(pi.max(axis=1) < 1 - 1e-9)),
        "mean_v": float(np.asarray(res.v).mean()),
    }


def _child(what: str, args: argparse.Namespace) -> dict[str, object]:
    """One measurement in this (child) process; returns the figures as a dict.

    The measurement runs once untimed on a 4⁴-cell grid first: the first call of a scipy or
    LAPACK routine in a process pays for loading and initialising it (~0.1 s in all on this
    machine), which a service worker pays once. 256 cells, above the dense-solve limit, take
    the same code paths as the plant grid.
    """
    est, nnz = _estimate(args.side, args.dims, args, args.transitions)
    _run(what, _estimate(4, 4, args, 2000)[0], args)
    t0, c0 = time.perf_counter(), time.process_time()
    out: dict[str, object] = {"nnz": nnz, **_run(what, est, args)}
    out["seconds"] = time.perf_counter() - t0
    out["cpu_seconds"] = time.process_time() - c0
    out["peak_rss_mib"] = peak_rss_mib()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--side", type=int, default=6)
    ap.add_argument("--dims", type=int, default=4)
    ap.add_argument("--actions", type=int, default=4)
    ap.add_argument("--transitions", type=int, default=10_000)
    ap.add_argument("--xi", type=float, default=1.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-iter", type=int, default=200, help="cap on outer iterations")
    ap.add_argument("--only", choices=MEASUREMENTS, nargs="*", default=list(MEASUREMENTS))
    ap.add_argument("--child", choices=MEASUREMENTS, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(_child(args.child, args)))
        return

    plant = PlantGrid(args.side, args.dims, args.actions)
    print_environment("plant_grid: full-matrix UP and DUIPI on a plant-sized grid")
    print(
        f"# {plant.n_states} cells x {plant.n_actions} actions, {args.transitions} transitions, "
        f"xi={args.xi}, gamma={GAMMA}, tol={TOL}, seed={args.seed}; one subprocess per row"
    )
    targets = {
        "fit": "",
        "vi": "(baseline)",
        "diagonal": "<= 0.5 s",
        "diagonal-full-report": "",
        "full": "<= 10 s, <= 2 GB",
    }
    names = {
        "fit": "data + fit only",
        "vi": "plain value iteration",
        "diagonal": f"DUIPI stochastic xi={args.xi:g}",
        "diagonal-full-report": "  + full-matrix report",
        "full": f"full-matrix UP stochastic xi={args.xi:g}",
    }
    print(
        f"{'measurement':<32} {'wall s':>8} {'CPU s':>8} {'peak RSS MiB':>13}  {'target':<17} notes"
    )
    passthrough = [
        f"--{k.replace('_', '-')}={getattr(args, k)}"
        for k in ("side", "dims", "actions", "transitions", "xi", "seed", "max_iter")
    ]
    for what in args.only:
        proc = subprocess.run(
            [sys.executable, __file__, f"--child={what}", *passthrough],
            capture_output=True,
            text=True,
            check=False,
        )
        if proc.returncode != 0:
            print(f"{names[what]:<32} failed: {proc.stderr.strip().splitlines()[-1:]}")
            continue
        fig = json.loads(proc.stdout.strip().splitlines()[-1])
        if "nit" in fig:
            fig["cpu_s_per_iter"] = fig["cpu_seconds"] / max(int(fig["nit"]), 1)
        keys = ("nit", "cpu_s_per_iter", "converged", "stochastic_states", "mean_v", "nnz")
        notes = " ".join(
            f"{k}={fig[k]:.4g}" if isinstance(fig[k], float) else f"{k}={fig[k]}"
            for k in keys
            if k in fig
        )
        print(
            f"{names[what]:<32} {fig['seconds']:8.3f} {fig['cpu_seconds']:8.3f} "
            f"{fig['peak_rss_mib']:13.0f}  "
            f"{targets[what]:<17} {notes}"
        )
        if "message" in fig and not fig.get("converged"):
            print(f"    solver message: {fig['message']}")


if __name__ == "__main__":
    main()
