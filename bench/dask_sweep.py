"""An 8-ξ certain-optimal sweep on the 1,296-cell plant grid: local, and Dask with 1 and 2 workers.

Data and estimator as ``plant_grid.py``: the synthetic plant of ``_plant.py`` (6⁴ cells × 4
actions), 10⁴ transitions, Dirichlet α = 1/S, sample-mean rewards, γ = 0.95. Each ξ is one
:func:`core.sweep.solve_xi` (the spec's method, DUIPI by default), with d0 uniform over the
cells. Local: the sweep in this process, one ξ after the other (what a job does without a
cluster). Dask: :class:`service.dask_sweep.DaskSweep` on a ``LocalCluster`` of 1 and then 2
single-threaded worker processes (started before the clock runs; each worker solves one
small warm-up problem first, as a long-lived service worker has). Every distributed result
must equal the local one exactly (policies, Q, σQ), or the script fails.

Figures: wall seconds of the whole sweep (scatter, 8 tasks, gather), the speed-up over local,
and the CPU seconds of the 8 solves summed over the processes that ran them (the same work
everywhere; a machine shared with other jobs inflates wall times, CPU times much less). Run
from the repository root::

    .venv/bin/python bench/dask_sweep.py [--method diagonal|full] [--xis 8] [--repeat 1]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import dask
import numpy as np
from distributed import Client, LocalCluster

from bench._common import print_environment
from bench._plant import PlantGrid
from core.estimate import DirichletTransitions, Estimate, MeanRewards, fit
from core.solvers import SolveResult
from core.spec import SolveSpec
from core.sweep import solve_xi
from service.dask_sweep import DaskSweep
from service.dask_worker import WORKER_CONFIG

GAMMA = 0.95


def _estimate(side: int, transitions: int, seed: int) -> Estimate:
    plant = PlantGrid(side, 4, 4)
    counts = plant.counts(transitions, np.random.default_rng(seed))
    return fit(counts, DirichletTransitions(1.0 / plant.n_states), MeanRewards())


def _timed_solve(xi: float, **shared: object) -> tuple[SolveResult, float]:
    """One ξ's solve and the CPU seconds of the process that ran it (load-independent)."""
    c0 = time.process_time()
    result = solve_xi(xi, **shared)  # type: ignore[arg-type]
    return result, time.process_time() - c0


def _sweep_local(xis: list[float], shared: dict[str, object]) -> list[tuple[SolveResult, float]]:
    return [_timed_solve(x, **shared) for x in xis]


def _same(a: SolveResult, b: SolveResult) -> bool:
    return all(
        np.array_equal(np.asarray(getattr(a, f)), np.asarray(getattr(b, f)))
        for f in ("policy", "q", "sigma_q", "v")
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--method", choices=("diagonal", "full"), default="diagonal")
    ap.add_argument("--xis", type=int, default=8, help="number of ξ values (0.25 … 2)")
    ap.add_argument("--repeat", type=int, default=1, help="timed runs per configuration")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    print_environment("dask_sweep: an 8-ξ sweep on the plant grid, local vs Dask")
    estimate = _estimate(6, 10_000, args.seed)
    xis = [0.25 * (k + 1) for k in range(args.xis)]
    solve = SolveSpec(
        xi=xis, gamma=GAMMA, objective="certain-optimal", method=args.method, tolerance=1e-6
    )
    start = np.full(estimate.n_states, 1.0 / estimate.n_states)
    shared: dict[str, object] = {"estimate": estimate, "solve": solve, "start": start}
    warm = {"estimate": _estimate(4, 2000, 1), "solve": solve, "start": np.full(256, 1 / 256)}
    _sweep_local([1.0], warm)
    print(f"# {estimate.n_states} cells x {estimate.n_actions} actions, method {args.method}")
    print(f"# xi = {xis}")

    rows: list[tuple[str, float, float]] = []
    local: list[SolveResult] = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        timed = _sweep_local(xis, shared)
        rows.append(("local (this process)", time.perf_counter() - t0, sum(c for _, c in timed)))
        local = [r for r, _ in timed]
    nit = [r.nit for r in local]
    print(f"# outer iterations per xi: {nit}")

    dask.config.set(WORKER_CONFIG)
    for workers in (1, 2):
        with (
            LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0"
            ) as cluster,
            Client(cluster) as client,
        ):
            sweep = DaskSweep(client)
            sweep(_timed_solve, [1.0], warm, lambda i, r: None, lambda: None)
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                out = sweep(_timed_solve, xis, shared, lambda i, r: None, lambda: None)
                wall = time.perf_counter() - t0
                rows.append((f"dask, {workers} worker(s)", wall, sum(c for _, c in out)))
                same = (_same(a, b) for (a, _), b in zip(out, local, strict=True))
                if not all(same):
                    sys.exit(f"dask with {workers} worker(s) differs from the local sweep")

    base = min(s for name, s, _ in rows if name.startswith("local"))
    print(f"{'run':<24} {'wall s':>8} {'speed-up':>9} {'solve CPU s':>12}")
    for name, seconds, cpu in rows:
        print(f"{name:<24} {seconds:8.2f} {base / seconds:8.2f}x {cpu:12.2f}")
    print("# every distributed result equals the local one exactly")


if __name__ == "__main__":
    main()
