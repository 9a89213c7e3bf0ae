"""Literal harmonic schedule vs the fast scheme of the joint iteration (stochastic policies).

The joint iteration of eqs. 17–18 moves π by 1/t towards the greedy action (Algorithm 1), so
it reaches a stochastic limit only like 1/t (docs/decisions.md#d5); the solvers' ``fast`` schedule
gets to the same fixed point by policy iteration and Newton on the indifference equations.
Both are run here, in one process, on

* Table 1's data (eqs. 32–34): Dirichlet(α = 1) transitions, normal rewards with σ₀ = 1 and an
  N(0, 1) prior on the mean, γ = 0.975 (docs/decisions.md#d13), full-matrix UP, Table 1's ξ values;
* RiverSwim data: ``--riverswim-samples`` transitions of a uniformly random policy from the
  simulator (seeded), Dirichlet(α = 0.3) transitions and sample-mean rewards, γ = 0.95,
  full-matrix UP and DUIPI at ξ ∈ {0.5, 1, 2}.

Printed per row: sweeps (outer iterations: harmonic steps, or policy evaluations of the fast
scheme) and seconds of each schedule, whether each converged to ``--tol``, the speed-up, and
max |Δπ| between the two policies.

One row differs by design: Table 1 at ξ = −4 (max |Δπ| = 1). Both schedules converge, to two
deterministic fixed points (docs/decisions.md#d4): the harmonic schedule on exact evaluations stays
at its tie start's, π = (1, 0) in both states (start value 74.197); the fast scheme's rule,
the larger start value of its two starts, gives π(s₀) = (0, 1), π(s₁) = (1, 0) (74.383),
which is Table 1's row.

Run from the repository root::

    .venv/bin/python bench/joint_speedup.py [--tol 1e-6] [--max-iter 100000]
        [--riverswim-samples 400]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from bench._common import print_environment
from core import Estimate, TransitionCounts
from core.estimate import DirichletTransitions, MeanRewards, NormalRewards, fit
from core.simulators import RiverSwim, table1_transitions
from core.solvers import solve

TABLE1_XI = (4.0, 3.0, 2.0, 1.0, 2 / 3, 0.0, -2 / 3, -1.0, -2.0, -3.0, -4.0)
RIVERSWIM_XI = (0.5, 1.0, 2.0)


def table1_estimate() -> Estimate:
    s, a, r, ns = table1_transitions()
    counts = TransitionCounts.from_transitions(
        s, a, ns, r, np.zeros(s.size, dtype=bool), n_states=2, n_actions=2
    )
    return fit(counts, DirichletTransitions(1.0), NormalRewards(1.0, 0.0, 1.0))


def riverswim_estimate(n: int, seed: int) -> Estimate:
    sim, rng = RiverSwim(), np.random.default_rng(seed)
    rows: list[tuple[int, int, float, int]] = []
    state = sim.reset(rng)
    for _ in range(n):
        action = int(rng.integers(sim.n_actions))
        nxt, reward, _ = sim.step(state, action, rng)
        rows.append((state, action, reward, nxt))
        state = nxt
    s, a, r, ns = (np.array(col) for col in zip(*rows, strict=True))
    counts = TransitionCounts.from_transitions(
        s, a, ns, r, np.zeros(n, dtype=bool), n_states=sim.n_states, n_actions=sim.n_actions
    )
    return fit(counts, DirichletTransitions(0.3), MeanRewards())


def _run(est: Estimate, schedule: str, **kw: object):  # type: ignore[no-untyped-def]
    t0 = time.perf_counter()
    res = solve(est, policy="stochastic", schedule=schedule, **kw)  # type: ignore[arg-type]
    return res, time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--tol", type=float, default=1e-6)
    ap.add_argument("--max-iter", type=int, default=100_000, help="cap on harmonic steps")
    ap.add_argument("--riverswim-samples", type=int, default=400)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print_environment("joint_speedup: harmonic schedule vs fast scheme (stochastic policies)")
    print(f"# tol={args.tol:g}, harmonic max_iter={args.max_iter}, seed={args.seed}")
    cases = [("table1", table1_estimate(), 0.975, "full", xi) for xi in TABLE1_XI]
    river = riverswim_estimate(args.riverswim_samples, args.seed)
    cases += [
        ("riverswim", river, 0.95, m, xi) for m in ("full", "diagonal") for xi in RIVERSWIM_XI
    ]
    print(
        f"{'data':<10} {'method':<9} {'xi':>6} | {'harmonic sweeps':>15} {'s':>7} {'conv':>5} | "
        f"{'fast sweeps':>11} {'s':>7} {'conv':>5} | {'speed-up':>8} {'max|dpi|':>9}"
    )
    total_h = total_f = 0.0
    for data, est, gamma, method, xi in cases:
        kw = {"xi": xi, "gamma": gamma, "method": method, "tol": args.tol}
        harm, t_h = _run(est, "harmonic", max_iter=args.max_iter, **kw)
        fast, t_f = _run(est, "fast", **kw)
        total_h, total_f = total_h + t_h, total_f + t_f
        dpi = float(np.max(np.abs(np.asarray(harm.policy) - np.asarray(fast.policy))))
        print(
            f"{data:<10} {method:<9} {xi:6.3g} | {harm.nit:15d} {t_h:7.3f} {harm.converged!s:>5} | "
            f"{fast.nit:11d} {t_f:7.4f} {fast.converged!s:>5} | {t_h / t_f:8.1f} {dpi:9.2e}",
            flush=True,
        )
    print(f"total seconds: harmonic {total_h:.2f}, fast {total_f:.3f} ({total_h / total_f:.0f}x)")


if __name__ == "__main__":
    main()
