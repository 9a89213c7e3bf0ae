"""Plant-size solves on a logged trajectory: 6⁴ cells × 4 actions from one 10⁴-step walk.

The second plant-size problem beside ``plant_grid.py`` (whose scattered uniform data and
α = 1/S prior are a harder case for the joint iteration). Here the log is one trajectory, as
a plant records it: action ``a`` pushes dimension ``a mod d`` up (a < d) or down, w.p. 0.2 a
random dimension moves instead, and w.p. 0.02 the walk restarts at a random cell. The reward
is ``−Σ_i |x_i − side/2| / side + N(0, 0.5²)``. Estimator: Dirichlet α = 1, rewards normal
with σ₀ = 0.5 and prior N(0, 1); γ = 0.95.

Printed, one row per solve: wall and CPU seconds, outer iterations (policy evaluations),
convergence, number of stochastic states, and the process's peak RSS; the baseline row is
plain value iteration (``_vi.py``) on the same mean model. Targets: full-matrix stochastic
≤ 10 s and ≤ 2 GB, DUIPI ≤ 0.5 s.

Run from the repository root::

    .venv/bin/python bench/plant_walk.py [--xi 0.5 1 2]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from bench._common import peak_rss_mib, print_environment
from bench._vi import default_allowed, value_iteration
from core import DirichletTransitions, Estimate, NormalRewards, TransitionCounts, fit, solve

SIDE, DIMS, ACTIONS, STEPS, GAMMA = 6, 4, 4, 10_000, 0.95


def walk(rng: np.random.Generator) -> TransitionCounts:
    """Counts of one logged random walk (the dynamics in the module docstring)."""
    shape = (SIDE,) * DIMS
    n_states = SIDE**DIMS
    state = np.empty(STEPS, dtype=np.int64)
    nxt = np.empty(STEPS, dtype=np.int64)
    action = rng.integers(0, ACTIONS, STEPS)
    cur = int(rng.integers(0, n_states))
    for t in range(STEPS):  # a trajectory: each step starts where the last one ended
        state[t] = cur
        coords = np.array(np.unravel_index(cur, shape))
        dim, step = int(action[t] % DIMS), (1 if action[t] < DIMS else -1)
        if rng.random() < 0.2:
            dim, step = int(rng.integers(DIMS)), int(rng.choice([-1, 1]))
        coords[dim] = np.clip(coords[dim] + step, 0, SIDE - 1)
        cur = int(np.ravel_multi_index(tuple(coords), shape))
        nxt[t] = cur
        if rng.random() < 0.02:
            cur = int(rng.integers(0, n_states))
    centre = np.array(np.unravel_index(nxt, shape)).T
    reward = -np.abs(centre - SIDE / 2).sum(axis=1) / SIDE + rng.normal(size=STEPS) * 0.5
    return TransitionCounts.from_transitions(
        state,
        action,
        nxt,
        reward,
        np.zeros(STEPS, dtype=bool),
        n_states=n_states,
        n_actions=ACTIONS,
    )


def _row(name: str, wall: float, cpu: float, notes: str) -> None:
    print(f"{name:<32} {wall:8.2f} {cpu:8.2f} {peak_rss_mib():8.0f}  {notes}")


def _solve(estimate: Estimate, method: str, xi: float) -> None:
    t0, c0 = time.perf_counter(), time.process_time()
    res = solve(estimate, xi=xi, gamma=GAMMA, method=method)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    mixed = int(((res.policy > 0) & (res.policy < 1)).any(axis=1).sum())
    _row(
        f"{method} stochastic xi={xi:g}",
        wall,
        cpu,
        f"nit={res.nit} converged={res.converged} stochastic_states={mixed}",
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--xi", type=float, nargs="+", default=[0.5, 1.0, 2.0])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print_environment("plant_walk: plant-size solves on a logged trajectory")
    estimate = fit(
        walk(np.random.default_rng(args.seed)),
        DirichletTransitions(1.0),
        NormalRewards(0.5, 0.0, 1.0),
    )
    print(f"{'solve':<32} {'wall s':>8} {'CPU s':>8} {'RSS MiB':>8}  notes")
    t0, c0 = time.perf_counter(), time.process_time()
    vi = value_iteration(
        estimate.P.sparse,
        estimate.r_mean,
        n_actions=ACTIONS,
        gamma=GAMMA,
        p_low_rank=(estimate.P.row_weight, estimate.P.col_support),
        allowed=default_allowed(estimate.supported, ACTIONS),
    )
    _row(
        "plain value iteration (baseline)",
        time.perf_counter() - t0,
        time.process_time() - c0,
        f"sweeps={vi.nit} converged={vi.converged}",
    )
    for xi in args.xi:
        _solve(estimate, "diagonal", xi)
    for xi in args.xi:
        _solve(estimate, "full", xi)


if __name__ == "__main__":
    main()
