"""Scale: 10⁵ cells × 5 actions from 10⁷ transitions — counting, DUIPI, plain value iteration.

Data: the synthetic plant of ``_plant.py`` on a 10⁵-cell grid (side 10, 5 dimensions),
5 actions, 10⁷ uniformly scattered transitions. Estimator: Dirichlet transitions with
α = 1/S (total prior concentration 1 per pair, spread over all cells: the data, about 20
transitions per pair, dominate, and the rank-one structure is exercised at full size) and
sample-mean rewards.

Printed, all in one run:

* counting time: one vectorised pass over all rows, and the streaming form (chunks of 10⁶
  reduced and added up, as the ingest does);
* fit time of the estimate;
* DUIPI (``method="diagonal"``) at ξ = 0 and ξ = 1, deterministic policies (target ≤ 30 s);
* plain sparse value iteration on the same mean model (``_vi.py``) and the ratio
  DUIPI(ξ = 0) / VI (target ≤ 1.5), with the max |ΔQ| between the two as a correctness check.

Both solve the same problem: the solvers' default action mask (supported pairs) is passed to
both explicitly, and DUIPI reports its own (diagonal) evaluation, as full-matrix evaluation
of 5·10⁵ pairs is out of reach by design.

Run from the repository root (``--transitions``, ``--side``, ``--dims`` scale it down)::

    .venv/bin/python bench/large.py [--transitions 10000000] [--side 10] [--dims 5]
"""

from __future__ import annotations

import argparse
import resource
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from bench._common import print_environment, timed, timed2
from bench._plant import PlantGrid
from bench._vi import default_allowed, value_iteration
from core import TransitionCounts
from core.estimators import DirichletTransitions, MeanRewards, fit
from core.solvers import solve

GAMMA = 0.95
TOL = 1e-6


def _count(
    plant: PlantGrid, data: tuple[np.ndarray, ...], chunk: int
) -> tuple[TransitionCounts, float, float, bool]:
    """Count in one pass and streamed; return the counts, both times and whether they agree."""
    s, a, r, ns = data
    term = np.zeros(s.size, dtype=bool)
    kw = {"n_states": plant.n_states, "n_actions": plant.n_actions}
    counts, t_one = timed(lambda: TransitionCounts.from_transitions(s, a, ns, r, term, **kw))

    def streamed() -> TransitionCounts:
        total = TransitionCounts.empty(plant.n_states, plant.n_actions)
        for i in range(0, s.size, chunk):
            j = i + chunk
            part = TransitionCounts.from_transitions(
                s[i:j], a[i:j], ns[i:j], r[i:j], term[i:j], **kw
            )
            total = total + part
        return total

    counts2, t_stream = timed(streamed)
    same = np.array_equal(counts.indices, counts2.indices) and np.array_equal(
        counts.count, counts2.count
    )
    return counts, t_one, t_stream, same


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--transitions", type=float, default=1e7)
    ap.add_argument("--side", type=int, default=10)
    ap.add_argument("--dims", type=int, default=5)
    ap.add_argument("--actions", type=int, default=5)
    ap.add_argument("--chunk", type=int, default=1_000_000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    n = int(args.transitions)
    plant = PlantGrid(args.side, args.dims, args.actions)
    print_environment("large: counting, DUIPI and plain value iteration at scale")
    print(
        f"# {plant.n_states} cells x {plant.n_actions} actions, {n} transitions, "
        f"gamma={GAMMA}, tol={TOL}, seed={args.seed}"
    )

    rng = np.random.default_rng(args.seed)
    data, t_gen = timed(lambda: plant.sample(n, rng))
    counts, t_one, t_stream, same = _count(plant, data, args.chunk)
    del data

    alpha = 1.0 / plant.n_states
    est, t_fit, c_fit = timed2(lambda: fit(counts, DirichletTransitions(alpha), MeanRewards()))
    mask = default_allowed(est.supported, plant.n_actions)
    vi, t_vi, c_vi = timed2(
        lambda: value_iteration(
            est.P.sparse,
            est.r_mean,
            n_actions=plant.n_actions,
            gamma=GAMMA,
            p_low_rank=(est.P.row_weight, est.P.col_support),
            allowed=mask,
            tol=TOL,
        )
    )

    def duipi(xi: float):
        return solve(
            est,
            xi=xi,
            gamma=GAMMA,
            method="diagonal",
            policy="deterministic",
            tol=TOL,
            allowed=mask,
            report_evaluation="diagonal",
        )

    d0, t_d0, c_d0 = timed2(lambda: duipi(0.0))
    d1, t_d1, c_d1 = timed2(lambda: duipi(1.0))
    dq = float(np.max(np.abs(np.asarray(d0.q) - vi.q)))
    dpi = int(np.sum(np.asarray(d0.policy).argmax(axis=1) != vi.q.argmax(axis=1)))

    rows = [
        ("generate transitions (not a target)", t_gen, None, "", ""),
        ("count: one pass", t_one, None, "", f"nnz={counts.nnz}"),
        (f"count: streamed, chunks of {args.chunk}", t_stream, None, "", f"same counts: {same}"),
        ("fit Dirichlet(alpha=1/S) + mean rewards", t_fit, c_fit, "", ""),
        ("plain sparse value iteration (baseline)", t_vi, c_vi, "", f"sweeps={vi.nit}"),
        ("DUIPI xi=0", t_d0, c_d0, "<= 30 s", f"nit={d0.nit} converged={d0.converged}"),
        ("DUIPI xi=1", t_d1, c_d1, "<= 30 s", f"nit={d1.nit} converged={d1.converged}"),
    ]
    print(f"{'step':<44} {'wall s':>8} {'CPU s':>8}  {'target':<9} notes")
    for name, sec, cpu, target, note in rows:
        cpu_s = f"{cpu:8.2f}" if cpu is not None else f"{'':8}"
        print(f"{name:<44} {sec:8.2f} {cpu_s}  {target:<9} {note}")
    print(
        f"DUIPI(xi=0) / value iteration: wall {t_d0 / t_vi:.2f}, CPU {c_d0 / c_vi:.2f} "
        "(target <= 1.5)"
    )
    print(f"max |Q_DUIPI(xi=0) - Q_VI| = {dq:.3g}; states whose greedy action differs: {dpi}")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak RSS of this process: {peak:.0f} MiB")


if __name__ == "__main__":
    main()
