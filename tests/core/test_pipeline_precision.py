"""The verdict through the product path on known MDPs: ``deploy`` is right, the bound is honest.

Small Garnets (12 states, 3 actions, the baseline 80 % of the way from uniform to optimal,
10 episodes: a mix of deploy and collect-more-data verdicts) are logged, written as a plant's
transition CSV, solved by :func:`core.pipeline.run` with the default solve, and the
recommended policy (the true π_b in deferred cells) is evaluated exactly.
The full-size measurement is ``bench/pipeline_spi.py``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from core.pipeline import run
from core.simulators import (
    Garnet,
    deployed_policy,
    exact_value,
    sample_batch,
    transition_log,
    transition_log_spec,
)

GAMMA = 0.95
DATASETS = 20
XI = 1.0
NOMINAL = 1 - 0.8413447460685429  # 1 − Φ(1)


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory: pytest.TempPathFactory) -> list[tuple[str, float, float]]:
    """(verdict, true ΔV, reported guaranteed ΔV) per data set at ξ = 1."""
    out = []
    tmp: Path = tmp_path_factory.mktemp("precision")
    for i in range(DATASETS):
        rng = np.random.default_rng([11, i])
        sim = Garnet(rng, n_states=12, n_actions=3, n_successors=3, ratio=0.8)
        batch = sample_batch(sim, sim.behaviour, episodes=10, rng=rng, max_episode_steps=50)
        path = tmp / f"log-{i}.csv"
        transition_log(batch).to_csv(path, index=False)
        report = run(path, transition_log_spec(sim.n_states, {"xi": XI, "gamma": GAMMA}))
        sol = report.solution()
        v = exact_value(sim, deployed_policy(report, sol, sim.behaviour), GAMMA)[1]
        v_b = exact_value(sim, sim.behaviour, GAMMA)[1]
        out.append((sol.improvement.verdict, v - v_b, sol.improvement.guaranteed))
    return out


def test_deploys_are_right(outcomes: list[tuple[str, float, float]]) -> None:
    """At least a few deploys (else the test says nothing), ≥ 95 % of them truly better.

    One bad deploy is sampling tolerance at this count (the target is a rate); two fail.
    """
    deltas = [d for verdict, d, _ in outcomes if verdict == "deploy"]
    assert len(deltas) >= 3, outcomes
    assert sum(d > 0 for d in deltas) >= math.ceil(0.95 * len(deltas)) - 1, outcomes


def test_never_below_operators_beyond_the_stated_rate(
    outcomes: list[tuple[str, float, float]],
) -> None:
    """The true ΔV falls below the guaranteed ΔV in at most 1 − Φ(ξ) of runs (+ 2 s.e.)."""
    below = sum(d < g - 1e-9 for _, d, g in outcomes)
    allowed = DATASETS * NOMINAL + 2 * math.sqrt(DATASETS * NOMINAL * (1 - NOMINAL))
    assert below <= allowed, outcomes
    # What keeps today's operation is today's operation: ΔV = 0 exactly, never below.
    assert all(abs(d) < 1e-9 for v, d, _ in outcomes if v != "deploy"), outcomes
