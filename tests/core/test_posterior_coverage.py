"""core.calibration: posterior coverage of Q − ξσQ, in chunks that may run anywhere."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any, TypeVar

import numpy as np
import pytest

from core.calibration import exact_q, posterior_coverage
from core.counts import TransitionCounts
from core.errors import SpecError
from core.estimate import DirichletTransitions, NormalRewards, fit, sample_mdps
from core.solvers import solve

S, A, GAMMA = 3, 2, 0.9
TRANSITIONS = DirichletTransitions(1.0)
REWARDS = NormalRewards(1.0, 0.0, 10.0)
_T = TypeVar("_T")


@pytest.fixture(scope="module")
def counts() -> TransitionCounts:
    # 150 transitions per pair of a random MDP (the set-up of bench/calibration.py): enough
    # data for the normal reading of σQ.
    rng = np.random.default_rng(1)
    p_true = rng.dirichlet(np.full(S, 0.7), size=S * A)
    r_true = rng.normal(size=(S * A, S))
    rows = np.repeat(np.arange(S * A), 150)
    nxt = (rng.random(rows.size)[:, None] > np.cumsum(p_true[rows], axis=1)).sum(axis=1)
    return TransitionCounts.from_transitions(
        rows // A,
        rows % A,
        nxt,
        r_true[rows, nxt] + rng.normal(size=rows.size),
        np.zeros(rows.size, dtype=bool),
        n_states=S,
        n_actions=A,
    )


def _value_iteration(p: np.ndarray, r: np.ndarray, pi: np.ndarray) -> np.ndarray:
    """Q^π of one dense MDP by plain iteration of the Bellman operator (independent of solve)."""
    q = np.zeros(S * A)
    for _ in range(2000):
        v = (q.reshape(S, A) * pi).sum(axis=1)
        q = (p * r).sum(axis=1) + GAMMA * p[:, :S] @ v
    return q


def test_exact_evaluation_equals_value_iteration(counts: TransitionCounts) -> None:
    p, r = sample_mdps(counts, TRANSITIONS, REWARDS, np.random.default_rng(3), 4)
    pi = np.random.default_rng(4).dirichlet(np.ones(A), size=S)
    q = exact_q(p, r, pi, GAMMA)
    for d in range(4):
        np.testing.assert_allclose(q[d], _value_iteration(p[d], r[d], pi), rtol=1e-10)


@pytest.mark.parametrize("xi", [0.5, 1.0, 2.0])
def test_full_matrix_coverage_is_nominal(counts: TransitionCounts, xi: float) -> None:
    estimate = fit(counts, TRANSITIONS, REWARDS)
    result = solve(estimate, xi=xi, gamma=GAMMA, method="full")
    (cov,) = posterior_coverage(counts, TRANSITIONS, REWARDS, [result], samples=2000, chunk=300)
    assert cov.checks == 2000 * S * A
    assert cov.nominal == pytest.approx(0.5 * math.erfc(-xi / math.sqrt(2.0)))
    # Binomial s.e. of 12,000 checks is ≤ 0.005; the normal reading itself is approximate.
    assert abs(cov.rate - cov.nominal) < 0.03


def _threads(
    fn: Callable[..., _T],
    items: Sequence[float],
    shared: Mapping[str, Any],
    done: Callable[[int, _T], None],
    wait: Callable[[], None],
) -> list[_T]:
    """A sweep map that runs the chunks on threads, finishing them in reverse order."""
    with ThreadPoolExecutor(2) as pool:
        futures = [pool.submit(fn, x, **shared) for x in items]
        for i in reversed(range(len(items))):
            done(i, futures[i].result())
        return [f.result() for f in futures]


def test_chunks_give_the_same_counts_wherever_they_run(counts: TransitionCounts) -> None:
    estimate = fit(counts, TRANSITIONS, REWARDS)
    solves = [solve(estimate, xi=x, gamma=GAMMA, method="diagonal") for x in (0.0, 1.0)]
    here = posterior_coverage(counts, TRANSITIONS, REWARDS, solves, samples=250, chunk=40)
    seen: list[float] = []
    there = posterior_coverage(
        counts,
        TRANSITIONS,
        REWARDS,
        solves,
        samples=250,
        chunk=40,
        sweep=_threads,
        progress=seen.append,
    )
    assert here == there
    assert [c.xi for c in here] == [0.0, 1.0]
    # 7 chunks (6 of 40, one of 10), reported as each ends; the last report is all of them.
    assert len(seen) == 7
    assert seen[-1] == 1.0
    # Another seed draws other MDPs.
    other = posterior_coverage(counts, TRANSITIONS, REWARDS, solves, samples=250, chunk=40, seed=9)
    assert [c.covered for c in other] != [c.covered for c in here]


def test_bad_requests_are_refused(counts: TransitionCounts) -> None:
    estimate = fit(counts, TRANSITIONS, REWARDS)
    result = solve(estimate, xi=1.0, gamma=GAMMA, method="diagonal")
    with pytest.raises(SpecError, match="at least 1"):
        posterior_coverage(counts, TRANSITIONS, REWARDS, [result], samples=0)
    other = solve(estimate, xi=1.0, gamma=0.5, method="diagonal")
    with pytest.raises(SpecError, match="one γ"):
        posterior_coverage(counts, TRANSITIONS, REWARDS, [result, other], samples=10)
