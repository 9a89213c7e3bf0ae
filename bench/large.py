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

DUIPI runs in a forked child (it inherits the estimate) and prints its progress, one line per
outer iteration (a policy evaluation); a solve still running after ``--duipi-timeout``
seconds is stopped and reported as such, and ``--max-iter`` caps its iterations, so that the
script always ends with figures.

Run from the repository root (``--transitions``, ``--side``, ``--dims`` scale it down)::

    .venv/bin/python bench/large.py [--transitions 10000000] [--side 10] [--dims 5]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import sys
import time
from multiprocessing.queues import Queue
from pathlib import Path
from queue import Empty
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from bench._common import peak_rss_mib, print_environment, timed, timed2
from bench._plant import PlantGrid
from bench._vi import default_allowed, value_iteration
from core import Estimate, TransitionCounts
from core.estimate import DirichletTransitions, MeanRewards, fit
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


def _duipi_child(
    est: Estimate, mask: np.ndarray, xi: float, max_iter: int | None, out: Queue
) -> None:
    c0, t0 = time.process_time(), time.perf_counter()

    def progress(it: int, residual: float) -> None:
        print(
            f"#   DUIPI xi={xi:g} iteration {it}: residual {residual:.3g}, "
            f"{time.perf_counter() - t0:.1f} s",
            flush=True,
        )

    res = solve(
        est,
        xi=xi,
        gamma=GAMMA,
        method="diagonal",
        policy="deterministic",
        tol=TOL,
        allowed=mask,
        report_evaluation="diagonal",
        max_iter=max_iter,
        callback=progress,
    )
    out.put(
        {
            "wall": time.perf_counter() - t0,
            "cpu": time.process_time() - c0,
            "nit": res.nit,
            "message": res.message,
            "q": np.asarray(res.q),
            "action": np.asarray(res.policy).argmax(axis=1),
        }
    )


def _duipi_in_child(
    est: Estimate, mask: np.ndarray, xi: float, max_iter: int | None, timeout: float
) -> tuple[dict[str, Any] | None, float, float]:
    """DUIPI in a forked child (it inherits the estimate), stopped after ``timeout`` seconds.

    Returns the child's figures (None if it was stopped), its wall time and its CPU time (the
    elapsed wall time and NaN when stopped).
    """
    ctx = mp.get_context("fork")
    queue = ctx.Queue()
    t0 = time.perf_counter()
    proc = ctx.Process(target=_duipi_child, args=(est, mask, xi, max_iter, queue))
    proc.start()
    try:
        fig = queue.get(timeout=timeout)
    except Empty:
        fig = None
    proc.terminate()
    proc.join()
    if fig is None:
        return None, time.perf_counter() - t0, float("nan")
    return fig, fig["wall"], fig["cpu"]


def _note(fig: dict[str, Any] | None, timeout: float) -> str:
    if fig is None:
        return f"stopped after {timeout:g} s without a result"
    return f"nit={fig['nit']} {fig['message']}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--transitions", type=float, default=1e7)
    ap.add_argument("--side", type=int, default=10)
    ap.add_argument("--dims", type=int, default=5)
    ap.add_argument("--actions", type=int, default=5)
    ap.add_argument("--chunk", type=int, default=1_000_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--duipi-timeout", type=float, default=300.0, help="seconds before a DUIPI solve is stopped"
    )
    ap.add_argument(
        "--max-iter",
        type=int,
        default=None,
        help="cap on DUIPI's outer iterations (default: solver's)",
    )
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

    d0, t_d0, c_d0 = _duipi_in_child(est, mask, 0.0, args.max_iter, args.duipi_timeout)
    d1, t_d1, c_d1 = _duipi_in_child(est, mask, 1.0, args.max_iter, args.duipi_timeout)
    dq = float(np.max(np.abs(d0["q"] - vi.q))) if d0 else float("nan")
    vi_action = np.where(mask, vi.q, -np.inf).argmax(axis=1)
    dpi = int(np.sum(d0["action"] != vi_action)) if d0 else -1

    rows = [
        ("generate transitions (not a target)", t_gen, None, "", ""),
        ("count: one pass", t_one, None, "", f"nnz={counts.nnz}"),
        (f"count: streamed, chunks of {args.chunk}", t_stream, None, "", f"same counts: {same}"),
        ("fit Dirichlet(alpha=1/S) + mean rewards", t_fit, c_fit, "", ""),
        ("plain sparse value iteration (baseline)", t_vi, c_vi, "", f"sweeps={vi.nit}"),
        ("DUIPI xi=0", t_d0, c_d0, "<= 30 s", _note(d0, args.duipi_timeout)),
        ("DUIPI xi=1", t_d1, c_d1, "<= 30 s", _note(d1, args.duipi_timeout)),
    ]
    print(f"{'step':<44} {'wall s':>8} {'CPU s':>8}  {'target':<9} notes")
    for name, sec, cpu, target, note in rows:
        cpu_s = f"{cpu:8.2f}" if cpu is not None and cpu == cpu else f"{'':8}"
        print(f"{name:<44} {sec:8.2f} {cpu_s}  {target:<9} {note}")
    print(
        f"DUIPI(xi=0) / value iteration: wall {t_d0 / t_vi:.2f}, CPU {c_d0 / c_vi:.2f} "
        "(target <= 1.5; a lower bound when DUIPI was stopped)"
    )
    print(f"max |Q_DUIPI(xi=0) - Q_VI| = {dq:.3g}; states whose greedy action differs: {dpi}")
    peak = peak_rss_mib()
    print(f"peak RSS of this process: {peak:.0f} MiB")


if __name__ == "__main__":
    main()
