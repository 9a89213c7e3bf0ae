"""The verdict where users meet it: the literature's benchmarks through the real pipeline.

``bench/spi.py`` runs the improvement methods on a :class:`~core.improvement.Batch`; this runs
what ``sigmaq solve`` runs. Per data set (the same seeded data sets as ``bench/spi.py``): the
behaviour policy's log is written as a transition CSV (``core.simulators.transition_log``,
cell = state id), read and solved by :func:`core.pipeline.run` with the default solve
(objective "improvement", SigmaQ's method, 1-in-5 hold-out, validation) at ξ = 1 and 2, and
the recommended policy, with the TRUE π_b in its deferred cells (what ``act`` serves), is
evaluated exactly on the true MDP (:func:`core.simulators.exact_value`).

Printed per size and ξ: verdict counts; of the ``deploy`` verdicts how many truly improve
(ΔV > 1e-9; target ≥ 95 %) and their held-out statuses; how often the true ΔV fell below the
reported guaranteed ΔV, over all runs (nominal ≤ 1 − Φ(ξ) plus 2 standard errors, printed
beside); runs below π_b; the mean, 1 %-CVaR and worst of the deployed value (Garnet:
normalised (V − V_b)/(V* − V_b), a fresh MDP per data set).

Run from the repository root::

    nice .venv/bin/python bench/pipeline_spi.py --benchmark wet-chicken --datasets 100 --jobs 2
    nice .venv/bin/python bench/pipeline_spi.py --benchmark gridworld --sizes 10,100
    nice .venv/bin/python bench/pipeline_spi.py --benchmark garnet --sizes 10,100
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
from scipy.stats import norm

from bench._common import print_environment, timed
from bench.spi import BENCHMARKS, GAMMA, _cvar, _world
from core.pipeline import run
from core.simulators import (
    deployed_policy,
    exact_value,
    optimal_policy,
    sample_batch,
    transition_log,
    transition_log_spec,
)

XIS = (1.0, 2.0)


@dataclass(frozen=True)
class Record:
    """One ξ's outcome on one data set."""

    xi: float
    verdict: str
    validated: str
    guaranteed: float
    probability: float
    delta: float  # true ΔV of what is deployed (0 when the verdict keeps today's operation)
    score: float  # V^π, or (V^π − V_b)/(V* − V_b) on Garnets


def run_one(bench_name: str, size: int, index: int, seed: int) -> list[Record]:
    """The pipeline on the ``index``-th data set of ``size`` (a process-pool job)."""
    bench = BENCHMARKS[bench_name]
    rng = np.random.default_rng(np.random.SeedSequence([seed, size, index]))
    sim, pi_b = _world(bench, rng, bench.params.get("ratio", 0.5))
    if bench.unit == "steps":
        batch = sample_batch(sim, pi_b, steps=size, rng=rng)
    else:
        batch = sample_batch(sim, pi_b, episodes=size, rng=rng, max_episode_steps=50)
    spec = transition_log_spec(sim.n_states, {"xi": list(XIS), "gamma": GAMMA})
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "log.csv"
        transition_log(batch).to_csv(path, index=False)
        report = run(path, spec)
    v_b = exact_value(sim, pi_b, GAMMA)[1]
    v_star = exact_value(sim, optimal_policy(sim, GAMMA)[0], GAMMA)[1] if bench.normalised else 0
    out = []
    for sol in report.solutions:
        imp = sol.improvement
        v = exact_value(sim, deployed_policy(report, sol, pi_b), GAMMA)[1]
        score = (v - v_b) / (v_star - v_b) if bench.normalised else v
        out.append(
            Record(sol.xi, imp.verdict, imp.validated, imp.guaranteed, imp.probability, v - v_b,
                   score)
        )  # fmt: skip
    return out


def summarise(records: list[Record], size: int, unit: str, baseline: float | None) -> None:
    """Print one size's rows, one per ξ."""
    for xi in XIS:
        rs = [r for r in records if r.xi == xi]
        n = len(rs)
        verdicts = Counter(r.verdict for r in rs)
        deploys = [r for r in rs if r.verdict == "deploy"]
        good = sum(r.delta > 1e-9 for r in deploys)
        statuses = Counter(r.validated for r in deploys)
        below_bound = sum(r.delta < r.guaranteed - 1e-9 for r in rs)
        nominal = 1 - float(norm.cdf(xi))
        allowed = nominal + 2 * math.sqrt(nominal * (1 - nominal) / n)
        below_b = sum(r.delta < -1e-9 for r in rs)
        score = np.array([r.score for r in rs])
        confident = [r for r in rs if r.probability >= 0.95]
        print(
            f"| {size} {unit} | {xi:g} | {n} | "
            + ", ".join(f"{k} {v}" for k, v in sorted(verdicts.items()))
            + f" | {good}/{len(deploys)} | "
            + (", ".join(f"{k} {v}" for k, v in sorted(statuses.items())) or "–")
            + f" | {below_bound}/{n} (≤ {allowed * n:.1f}) | {below_b}/{n} | "
            f"{score.mean():.4f} | {_cvar(score, 0.01):.4f} | {score.min():.4f} | "
            f"{sum(r.delta > 1e-9 for r in confident)}/{len(confident)} |"
        )
    if baseline is not None:
        print(f"|  | π_b {baseline:.4f} |  |  |  |  |  |  |  |  |  |  |")


def main() -> None:
    """Run the data sets and print the table (module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--benchmark", choices=sorted(BENCHMARKS), default="wet-chicken")
    ap.add_argument("--sizes", help="comma-separated data sizes (steps or trajectories)")
    ap.add_argument("--datasets", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    bench = BENCHMARKS[args.benchmark]
    sizes = tuple(int(s) for s in args.sizes.split(",")) if args.sizes else bench.sizes
    print_environment(f"bench/pipeline_spi.py — {bench.name} through core.pipeline.run")
    print(f"# γ = {GAMMA}; default solve at ξ = {list(XIS)}; seed {args.seed}; "
          f"{args.datasets} data sets per size; {args.jobs} processes")  # fmt: skip
    score = "normalised ΔV" if bench.normalised else "V^π"
    print(
        f"\n| data | ξ | runs | verdicts | deploy: truly better | deploy: held-out "
        f"| true ΔV < guaranteed (allowed) | below π_b | mean {score} | 1%-CVaR | worst "
        f"| P≥0.95: improved |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")

    def run_all() -> None:
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            for size in sizes:
                futures = [
                    pool.submit(run_one, bench.name, size, i, args.seed)
                    for i in range(args.datasets)
                ]
                records = [r for f in futures for r in f.result()]
                baseline = None
                if not bench.normalised:
                    sim, pi_b = _world(bench, np.random.default_rng(0), 0.5)
                    baseline = exact_value(sim, pi_b, GAMMA)[1]
                summarise(records, size, bench.unit, baseline)

    _, wall = timed(run_all)
    print(f"\n# wall time {wall:.1f} s")


if __name__ == "__main__":
    main()
