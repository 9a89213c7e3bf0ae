"""Posterior-sampling calibration of ``Q − ξσQ``: how often the sampled truth lies above it.

The paper's guarantee is Bayesian: under the posterior the estimator summarises, the true
``Q^π(s, a)`` of the returned policy is at least ``Q − ξσQ`` with probability about Φ(ξ) (the
normal reading). :func:`posterior_coverage` measures that rate for one log by Monte Carlo: it
draws whole MDPs from the posterior (:func:`core.estimate.sample_mdps`), evaluates each ξ's
policy exactly in every draw (a dense linear solve) and counts the (draw, state, action) checks
whose true Q is at least the bound. Full-matrix UP is the method expected to match Φ(ξ);
DUIPI's σQ drops the correlations between pairs.

The draws are split into chunks, each its own task with its own child of one
:class:`numpy.random.SeedSequence`, so a :class:`~core.sweep.SweepMap` (a Dask cluster, from
``sigmaq calibrate --scheduler``) runs them anywhere, in any order, with the counts of a local
run. The result depends on ``seed``, ``samples`` and ``chunk``, never on where chunks ran.
Dense draws bound the grid: ``S·A·(S+1)`` elements per draw must fit
:data:`~core.estimate.sampling.MAX_SAMPLE_ELEMENTS` (about 3,500 cells with 4 actions).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from core.counts import TransitionCounts
from core.errors import SpecError
from core.estimate import sample_mdps
from core.estimate.rewards import RewardModel
from core.estimate.sampling import MAX_SAMPLE_ELEMENTS
from core.estimate.transitions import TransitionModel
from core.solvers import SolveResult
from core.sweep import SweepMap, run_here

__all__ = ["DEFAULT_CHUNK", "Coverage", "coverage_chunk", "exact_q", "posterior_coverage"]

DEFAULT_CHUNK = 64
"""Most posterior draws per task (fewer where the grid makes a draw large)."""


@dataclass(frozen=True)
class Coverage:
    """How often the sampled truth lay at or above one ξ's ``Q − ξσQ``.

    Attributes:
        xi: The ξ of the solve.
        method: The solve's method (``"full"``, ``"diagonal"``, ``"diagonal-qm"``).
        nominal: ``Φ(ξ)``.
        covered: Checks (draw, state, action) with true ``Q^π ≥ Q − ξσQ``.
        checks: All checks: draws × S × A.
    """

    xi: float
    method: str
    nominal: float
    covered: int
    checks: int

    @property
    def rate(self) -> float:
        """``covered / checks``."""
        return self.covered / self.checks


def exact_q(
    p: NDArray[np.float64], r: NDArray[np.float64], policy: NDArray[np.float64], gamma: float
) -> NDArray[np.float64]:
    """Exact ``Q^π`` of every draw, shape ``(draws, S*A)``; column S of P is the terminal."""
    n_states, n_actions = policy.shape
    r_mean = (p * r).sum(axis=-1)  # (draws, S*A)
    p_cells = p[:, :, :n_states].reshape(p.shape[0], n_states, n_actions, n_states)
    p_pi = np.einsum("sa,dsat->dst", policy, p_cells)
    r_pi = (r_mean.reshape(-1, n_states, n_actions) * policy).sum(axis=-1)
    v = np.linalg.solve(np.eye(n_states)[None] - gamma * p_pi, r_pi[..., None])[..., 0]
    return np.asarray(r_mean + gamma * np.einsum("dpt,dt->dp", p[:, :, :n_states], v))


def coverage_chunk(
    index: float,
    *,
    counts: TransitionCounts,
    transitions: TransitionModel,
    rewards: RewardModel,
    policies: NDArray[np.float64],
    bounds: NDArray[np.float64],
    gamma: float,
    seeds: Sequence[np.random.SeedSequence],
    sizes: Sequence[int],
) -> NDArray[np.int64]:
    """One chunk of draws: per solve, the checks whose true Q is at least the bound.

    Args:
        index: The chunk's number (a float where a sweep map passes one).
        counts: The log's counts.
        transitions: The posterior's transition model.
        rewards: The posterior's reward model.
        policies: Shape ``(K, S, A)``; the K solves' policies.
        bounds: Shape ``(K, S, A)``; their ``Q − ξσQ``.
        gamma: Discount in (0, 1).
        seeds: One seed sequence per chunk.
        sizes: Draws per chunk.

    Returns:
        Shape ``(K,)``; covered checks per solve.
    """
    k = int(index)
    p, r = sample_mdps(counts, transitions, rewards, np.random.default_rng(seeds[k]), sizes[k])
    return np.array(
        [
            int((exact_q(p, r, pi, gamma) >= bound.ravel()).sum())
            for pi, bound in zip(policies, bounds, strict=True)
        ],
        dtype=np.int64,
    )


def posterior_coverage(
    counts: TransitionCounts,
    transitions: TransitionModel,
    rewards: RewardModel,
    solves: Sequence[SolveResult],
    *,
    samples: int,
    seed: int = 0,
    chunk: int = DEFAULT_CHUNK,
    sweep: SweepMap | None = None,
    progress: Callable[[float], None] | None = None,
) -> list[Coverage]:
    """The posterior coverage of each solve's ``Q − ξσQ`` from ``samples`` draws.

    Args:
        counts: The log's counts (what the solves' estimate was fitted from).
        transitions: The estimator's transition model (a Dirichlet posterior).
        rewards: The estimator's reward model.
        solves: The solves to check (one per ξ), all on the same S × A grid.
        samples: Number of posterior draws, ≥ 1.
        seed: Seed of the draws.
        chunk: Most draws per task, ≥ 1.
        sweep: Runs the chunks (:mod:`core.sweep`); None runs them here, in order.
        progress: Told the fraction of draws done as each chunk ends.

    Returns:
        One :class:`Coverage` per solve, in order.

    Raises:
        SpecError: Too few samples, a bad chunk size, or a grid too large for dense draws.
        EstimationError: Frequentist transitions (no posterior to draw from).
    """
    if samples < 1 or chunk < 1:
        msg = f"samples and chunk must be at least 1, got samples={samples!r}, chunk={chunk!r}"
        raise SpecError(msg)
    per_draw = counts.n_pairs * (counts.n_states + 1)
    if per_draw > MAX_SAMPLE_ELEMENTS:
        msg = (
            f"posterior sampling draws dense MDPs: {counts.n_states} cells × "
            f"{counts.n_actions} actions is {per_draw} elements per draw, more than "
            f"{MAX_SAMPLE_ELEMENTS}; calibrate on a coarser grid"
        )
        raise SpecError(msg)
    if len({s.gamma for s in solves}) > 1:
        msg = "the solves to calibrate must share one γ"
        raise SpecError(msg)
    size = min(chunk, MAX_SAMPLE_ELEMENTS // per_draw)
    sizes = [size] * (samples // size) + ([samples % size] if samples % size else [])
    seeds = np.random.SeedSequence(seed).spawn(len(sizes))
    shared: dict[str, object] = {
        "counts": counts,
        "transitions": transitions,
        "rewards": rewards,
        "policies": np.stack([s.policy for s in solves]),
        "bounds": np.stack([s.q_u for s in solves]),
        "gamma": solves[0].gamma,
        "seeds": seeds,
        "sizes": sizes,
    }
    finished = [0]

    def done(i: int, _: NDArray[np.int64]) -> None:
        finished[0] += sizes[i]
        if progress is not None:
            progress(finished[0] / samples)

    run = run_here if sweep is None else sweep
    parts = run(coverage_chunk, list(range(len(sizes))), shared, done, lambda: None)
    covered = np.sum(parts, axis=0)
    checks = samples * counts.n_pairs
    return [
        Coverage(
            s.xi,
            s.method,
            0.5 * math.erfc(-s.xi / math.sqrt(2.0)),
            int(c),
            checks,
        )
        for s, c in zip(solves, covered, strict=True)
    ]
