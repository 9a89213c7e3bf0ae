"""Cost of the start-state guarantee with the full covariance by one adjoint solve.

``core.improvement._adjoint.start_variance`` gives the first-order Var of ``d0ᵀ V^π`` with the
*full* posterior covariance (exactly the full-matrix number of appendix eqs. 41–42) from two
sparse solves and O(nnz) products. Printed, for a fixed stochastic policy on the synthetic
plant grid of ``_plant.py`` (Dirichlet α = 1/S over all cells, so the rank-one prior part is
exercised, and sample-mean rewards):

* at ``--side``/``--dims`` (default 10⁵ cells): the adjoint guarantee against a DUIPI
  evaluation (``evaluate(method="diagonal")``) of the same policy — target ratio ≤ 2;
* at ``--small-side``/``--small-dims`` (default 6⁴ = 1,296 cells): the adjoint guarantee
  against ``evaluate(method="full")``, with the relative difference of the two variances.

Run from the repository root::

    .venv/bin/python bench/adjoint.py [--transitions 2000000] [--side 10] [--dims 5]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from bench._common import print_environment, timed2
from bench._plant import PlantGrid
from core import DirichletTransitions, MeanRewards, evaluate, fit
from core.improvement._adjoint import start_variance

GAMMA = 0.95


def _case(side: int, dims: int, transitions: int, *, full: bool) -> None:
    plant = PlantGrid(side=side, dims=dims, n_actions=5)
    rng = np.random.default_rng(0)
    counts = plant.counts(transitions, rng)
    s = plant.n_states
    est = fit(counts, DirichletTransitions(1.0 / s), MeanRewards())
    policy = rng.dirichlet(np.ones(5), size=s)
    d0 = np.full(s, 1.0 / s)
    print(f"\n{s} cells × 5 actions, {transitions} transitions, {est.P.data.size} stored entries")
    (e, var), wall, cpu = timed2(lambda: start_variance(est, policy, gamma=GAMMA, start=d0))
    print(
        f"adjoint (full covariance): E = {e:.6f}, σ = {np.sqrt(var):.6e}: "
        f"{wall:.2f} s wall, {cpu:.2f} s CPU"
    )
    other = "full" if full else "diagonal"
    ev, wall2, cpu2 = timed2(lambda: evaluate(est, policy, gamma=GAMMA, method=other, start=d0))
    print(
        f"evaluate(method={other!r}): E = {ev.start_expected:.6f}, σ = {ev.start_sigma:.6e}: "
        f"{wall2:.2f} s wall, {cpu2:.2f} s CPU"
    )
    print(f"ratio adjoint / {other}: {wall / wall2:.2f} wall, {cpu / cpu2:.2f} CPU")
    if full:
        print(f"relative difference of Var: {abs(var / ev.start_sigma**2 - 1):.2e}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--transitions", type=int, default=2_000_000)
    parser.add_argument("--side", type=int, default=10)
    parser.add_argument("--dims", type=int, default=5)
    parser.add_argument("--small-side", type=int, default=6)
    parser.add_argument("--small-dims", type=int, default=4)
    parser.add_argument("--small-transitions", type=int, default=50_000)
    args = parser.parse_args()
    print_environment("adjoint start-state guarantee vs DUIPI and full-matrix evaluation")
    _case(args.small_side, args.small_dims, args.small_transitions, full=True)
    _case(args.side, args.dims, args.transitions, full=False)


if __name__ == "__main__":
    main()
