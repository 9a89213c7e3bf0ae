"""Safe policy improvement on the literature's benchmarks: true values of each method's policy.

For a benchmark (Wet Chicken, the SPIBB gridworld, Garnets), each data size and N seeded data
sets: log the behaviour policy, run every method on the log, evaluate the returned policy
EXACTLY on the true MDP (:func:`core.simulators.exact_value`), and print per method and size
the mean, 1 %- and 10 %-CVaR (mean of the worst 1 % / 10 % of runs, at least one run), the
worst run, the runs below π_b (true value < V^πb − 1e-9) and, for methods that make a claim
(``Improvement.guaranteed`` / ``probability`` / ``verdict``), its frequentist check. The
published numbers (``shared/benchmarks/safe-policy-improvement.md``) are printed beside.

A method may *defer* cells to the operators (``Improvement.deferred``; SigmaQ's method does, in
every cell where its policy is the operators' distribution, and in all cells when it keeps
today's operation). In the product the operators act there (``act`` answers "defer to the
operator"), so the deployed policy is evaluated with the TRUE π_b in its deferred rows
(:meth:`~core.improvement.Improvement.acting`), whatever estimate π̂_b the method was given;
keeping today's operation is then ΔV = 0 exactly. The reference methods defer nothing: their
policy is evaluated as returned.

Garnets are random MDPs: each data set draws its own Garnet (and baseline), so values are
printed normalised, ``(V^π − V^πb) / (V* − V^πb)`` (0 = the baseline, 1 = optimal), as in the
Soft-SPIBB paper.

Methods come from one registry: every ``*_METHODS`` dict exported by ``core.improvement``
(``REFERENCE_METHODS`` and whatever is added beside it), so a new method is one entry there.

Run from the repository root::

    nice .venv/bin/python bench/spi.py --benchmark wet-chicken --datasets 100 --jobs 2
    nice .venv/bin/python bench/spi.py --benchmark gridworld --sizes 10,100,1000
    nice .venv/bin/python bench/spi.py --benchmark garnet --known-behaviour
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

import core.improvement
from bench._common import print_environment, timed
from core.improvement import Batch, Improvement
from core.simulators import (
    Garnet,
    SpibbGridworld,
    WetChicken,
    exact_value,
    optimal_policy,
    sample_batch,
    spibb_gridworld_behaviour,
    wet_chicken_behaviour,
)


def method_registry() -> dict[str, Callable[..., Improvement]]:
    """Every ``*_METHODS`` registry exported by ``core.improvement``, merged by name."""
    out: dict[str, Callable[..., Improvement]] = {}
    for name in getattr(core.improvement, "__all__", []):
        if name.endswith("_METHODS"):
            out.update(getattr(core.improvement, name))
    return out


DEFAULT_METHODS = ("basic-rl", "ramdp", "pi-b-spibb", "pi-leq-b-spibb", "soft-spibb")


@dataclass(frozen=True)
class Benchmark:
    """How to build one run's MDP, baseline and log, and the literature's parameters."""

    name: str
    sizes: tuple[int, ...]
    unit: str  # "steps" (one continuing trajectory) or "episodes"
    params: dict[str, float]
    normalised: bool = False
    published: dict[int, str] = field(default_factory=dict)


# N∧: the reference code's N∧ = k bootstraps n ≤ k, our n < k + 1 (docs/decisions.md).
BENCHMARKS = {
    "wet-chicken": Benchmark(
        "wet-chicken",
        (1000, 10000),
        "steps",
        {"n_wedge": 8, "kappa": 0.1, "epsilon": 1.0},
        published={
            1000: "basic RL 32.7 (worst 28.2); Π_b-SPIBB 29.76; Lower-SPIBB 30.34; RaMDP 32.8 "
            "(28.2); DUIPI 29.72 — Scholl et al. 2022, N∧ = 7, κ = 0.1",
            10000: "basic RL 31.7 (worst 23.3); Π_b-SPIBB 36.7; Lower-SPIBB 38.3; RaMDP 31.8 "
            "(23.3); DUIPI ξ=0.5 31.7 — Scholl et al. 2022",
        },
    ),
    "gridworld": Benchmark(
        "gridworld",
        (10, 100, 1000),
        "episodes",
        {"n_wedge": 21, "kappa": 0.003, "epsilon": 1.0},
        published={
            10: "basic RL 0.541 (worst 0.201); Π_b-SPIBB 0.402 (0.402); Π≤b-SPIBB 0.403 "
            "(0.395) — reference code, 20 data sets, N∧ = 20",
            100: "basic RL 0.579 (0.446); Π_b-SPIBB 0.563 (0.547); Π≤b-SPIBB 0.585 (0.578)",
            1000: "basic RL 0.569 (0.307); Π_b-SPIBB 0.593 (0.590); Π≤b-SPIBB 0.596 (0.593)",
        },
    ),
    "garnet": Benchmark(
        "garnet",
        (10, 100, 1000),
        "episodes",
        {"n_wedge": 11, "kappa": 0.003, "epsilon": 1.0, "ratio": 0.5},
        normalised=True,
        published={},
    ),
}

GAMMA = 0.95


def _world(bench: Benchmark, rng: np.random.Generator, ratio: float) -> tuple[Any, np.ndarray]:
    if bench.name == "wet-chicken":
        return WetChicken(), wet_chicken_behaviour(0.1)
    if bench.name == "gridworld":
        return SpibbGridworld(), spibb_gridworld_behaviour()
    sim = Garnet(rng, ratio=ratio)
    return sim, sim.behaviour


@dataclass
class Record:
    """One method's result on one data set."""

    method: str
    value: float
    baseline: float
    optimal: float
    expected: float | None
    guaranteed: float | None
    probability: float | None
    verdict: str | None


def run_one(
    bench_name: str,
    size: int,
    index: int,
    seed: int,
    methods: tuple[str, ...],
    known_behaviour: bool,
    params: dict[str, float],
) -> list[Record]:
    """All methods on the ``index``-th data set of ``size`` (a process-pool job)."""
    bench = BENCHMARKS[bench_name]
    registry = method_registry()
    rng = np.random.default_rng(np.random.SeedSequence([seed, size, index]))
    sim, pi_b = _world(bench, rng, params.get("ratio", 0.5))
    if bench.unit == "steps":
        batch: Batch = sample_batch(sim, pi_b, steps=size, rng=rng)
    else:
        batch = sample_batch(sim, pi_b, episodes=size, rng=rng, max_episode_steps=50)
    v_b = exact_value(sim, pi_b, GAMMA)[1]
    v_star = exact_value(sim, optimal_policy(sim, GAMMA)[0], GAMMA)[1]
    out = []
    for name in methods:
        imp = registry[name](
            batch, gamma=GAMMA, behaviour=pi_b if known_behaviour else None, **params
        )
        # Deferred cells are run by the operators: their TRUE π_b acts there (module docstring).
        value = exact_value(sim, imp.acting(pi_b), GAMMA)[1]
        out.append(
            Record(
                name,
                value,
                v_b,
                v_star,
                imp.expected,
                imp.guaranteed,
                imp.probability,
                imp.verdict,
            )
        )
    return out


def _cvar(x: np.ndarray, q: float) -> float:
    k = max(1, math.ceil(q * x.size))
    return float(np.sort(x)[:k].mean())


def _fraction(hits: int, total: int) -> str:
    return f"{hits}/{total}" if total else "–"


def summarise(bench: Benchmark, size: int, records: list[Record], methods: tuple[str, ...]) -> None:
    """Print one size's table."""
    unit = "normalised (V−V_b)/(V*−V_b)" if bench.normalised else "V^π(start)"
    baseline = np.array([r.baseline for r in records if r.method == methods[0]])
    optimal = np.array([r.optimal for r in records if r.method == methods[0]])
    print(f"\n### {bench.name}, {size} {bench.unit}, {baseline.size} data sets ({unit})")
    if not bench.normalised:
        print(f"π_b {baseline[0]:.4f}, π* {optimal[0]:.4f}")
    else:
        print(f"π_b mean {baseline.mean():.4f}, π* mean {optimal.mean():.4f} (per-run MDPs)")
    print(
        "\n| method | mean | 1%-CVaR | 10%-CVaR | worst | below π_b | true ΔV < guaranteed "
        "| P≥0.95: improved | 0.5≤P<0.95: improved | deploy: improved |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name in methods:
        rs = [r for r in records if r.method == name]
        v = np.array([r.value for r in rs])
        b = np.array([r.baseline for r in rs])
        o = np.array([r.optimal for r in rs])
        delta = v - b
        score = delta / (o - b) if bench.normalised else v
        below = int(np.sum(delta < -1e-9))
        improved = delta > 1e-9
        g = [(d, r.guaranteed) for d, r in zip(delta, rs, strict=True) if r.guaranteed is not None]
        viol = _fraction(sum(d < gv for d, gv in g), len(g))
        hi = [
            i
            for i, r in zip(improved, rs, strict=True)
            if r.probability is not None and r.probability >= 0.95
        ]
        mid = [
            i
            for i, r in zip(improved, rs, strict=True)
            if r.probability is not None and 0.5 <= r.probability < 0.95
        ]
        dep = [i for i, r in zip(improved, rs, strict=True) if r.verdict == "deploy"]
        print(
            f"| {name} | {score.mean():.4f} | {_cvar(score, 0.01):.4f} | {_cvar(score, 0.10):.4f} "
            f"| {score.min():.4f} | {below}/{len(rs)} | {viol} | {_fraction(sum(hi), len(hi))} "
            f"| {_fraction(sum(mid), len(mid))} | {_fraction(sum(dep), len(dep))} |"
        )
    if size in bench.published:
        print(f"\npublished: {bench.published[size]}")


def _params(pairs: list[str], defaults: dict[str, float]) -> dict[str, float]:
    out = dict(defaults)
    for pair in pairs:
        key, _, value = pair.partition("=")
        out[key] = float(value)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--benchmark", choices=sorted(BENCHMARKS), default="wet-chicken")
    ap.add_argument("--sizes", help="comma-separated data sizes (steps or trajectories)")
    ap.add_argument("--methods", help=f"comma-separated; default {','.join(DEFAULT_METHODS)}")
    ap.add_argument("--datasets", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument(
        "--known-behaviour",
        action="store_true",
        help="give the methods the true π_b (the literature) instead of π̂_b from the log",
    )
    ap.add_argument(
        "--param", action="append", default=[], help="method parameter KEY=VALUE (repeatable)"
    )
    args = ap.parse_args()
    bench = BENCHMARKS[args.benchmark]
    sizes = tuple(int(s) for s in args.sizes.split(",")) if args.sizes else bench.sizes
    methods = tuple(args.methods.split(",")) if args.methods else DEFAULT_METHODS
    registry = method_registry()
    unknown = [m for m in methods if m not in registry]
    if unknown:
        ap.error(f"unknown methods {unknown}; known: {sorted(registry)}")
    params = _params(args.param, bench.params)
    print_environment(f"bench/spi.py — safe policy improvement on {bench.name}")
    behaviour = "true π_b (known)" if args.known_behaviour else "π̂_b estimated from each log"
    print(f"# γ = {GAMMA}; behaviour given to the methods: {behaviour}; parameters {params}")
    print(f"# seed {args.seed}, {args.datasets} data sets per size, {args.jobs} processes")

    def run_all() -> None:
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            for size in sizes:
                futures = [
                    pool.submit(
                        run_one,
                        bench.name,
                        size,
                        i,
                        args.seed,
                        methods,
                        args.known_behaviour,
                        params,
                    )
                    for i in range(args.datasets)
                ]
                records = [r for f in futures for r in f.result()]
                summarise(bench, size, records, methods)

    _, wall = timed(run_all)
    print(f"\n# wall time {wall:.1f} s")


if __name__ == "__main__":
    main()
