"""Cost of SigmaQ's improvement solve: 1,728 cells × 3 actions from 10⁴ transitions, 3 ξ.

The synthetic plant of ``_plant.py`` on a 12³ grid with 3 actions (push dimension 0 up or
down, push dimension 1 up), 10⁴ transitions from uniformly scattered operating points under a
uniformly random behaviour (each transition its own episode), start distribution uniform over
the cells, γ = 0.95. Printed: the wall and CPU time of ``guaranteed_improvements`` for the
sweep ξ ∈ {0.5, 1, 2} (target ≤ 10 s; issue 11 measured 210 CPU-s and 3 GB for a full-matrix
3-ξ sweep on such a log), the candidates it scored and each ξ's verdict.

Run from the repository root::

    .venv/bin/python bench/improve_cost.py [--transitions 10000] [--side 12] [--dims 3]
        [--correction max-t|union] [--spread on|off]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from bench._common import peak_rss_mib, print_environment, timed2
from bench._plant import PlantGrid
from core.improvement import Batch, guaranteed_improvements
from core.improvement._guaranteed import DEFAULT_CORRECTION, DEFAULT_SPREAD


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--transitions", type=int, default=10_000)
    parser.add_argument("--side", type=int, default=12)
    parser.add_argument("--dims", type=int, default=3)
    parser.add_argument("--correction", choices=["max-t", "union"], default=DEFAULT_CORRECTION)
    parser.add_argument(
        "--spread",
        choices=["on", "off"],
        default="on" if DEFAULT_SPREAD else "off",
        help="σ at least the bootstrap gaps' spread",
    )
    args = parser.parse_args()
    print_environment("SigmaQ improvement solve, 3-ξ sweep")
    plant = PlantGrid(side=args.side, dims=args.dims, n_actions=3)
    s, a, r, ns = plant.sample(args.transitions, np.random.default_rng(0))
    n = args.transitions
    batch = Batch.from_arrays(s, a, r, ns, None, np.arange(n), n_states=plant.n_states, n_actions=3)
    start = np.full(plant.n_states, 1.0 / plant.n_states)
    xis = [0.5, 1.0, 2.0]
    results, wall, cpu = timed2(
        lambda: guaranteed_improvements(
            batch,
            gamma=0.95,
            xis=xis,
            start=start,
            correction=args.correction,
            spread=args.spread == "on",
        )
    )
    print(f"{plant.n_states} cells × 3 actions, {n} transitions")
    print(f"3-ξ sweep: {wall:.2f} s wall, {cpu:.2f} s CPU, peak RSS {peak_rss_mib():.0f} MiB")
    print(f"correction {args.correction}, spread {args.spread}")
    print(f"candidates scored: {len(results[0].candidates)}")
    for xi, res in zip(xis, results, strict=True):
        print(
            f"ξ = {xi}: {res.verdict}, N∧ = {res.threshold}, E[ΔV] = {res.expected:.4f}, "
            f"σ = {res.sigma:.4f}, guaranteed = {res.guaranteed:.4f} (ξ_K = {res.xi_corrected:.2f})"
        )
        if res.best is not None:
            b = res.best
            print(
                f"    best candidate N∧ = {b.threshold}: E[ΔV] = {b.expected:.4f} after an "
                f"allowance of {b.allowance:.4f}, σ = {b.sigma:.4f}, bound {b.guaranteed:.4f}"
            )


if __name__ == "__main__":
    main()
