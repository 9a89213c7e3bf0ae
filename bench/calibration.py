"""Calibration of the guarantee: how often does Q − ξσQ bound the true Q^π of the posterior?

On a small random MDP with plenty of data (3 states × 2 actions, 150 transitions per pair,
Dirichlet α = 1, normal rewards with σ₀ = 1 and prior N(0, 10²), γ = 0.9), solve for the
stochastic certain-optimal policy at each ξ, draw MDPs from the posterior
(:func:`core.estimate.sample_mdps`), evaluate the returned policy exactly in each (dense
linear solve), and print the fraction of (sample, state, action) whose true Q^π is at least
the solver's Q − ξσQ, beside the nominal Φ(ξ). Full-matrix UP is the one expected to match;
DUIPI's σQ drops the correlations between pairs (docs/decisions.md#d9). The same setup is asserted,
with tolerances, in ``tests/core/solvers/test_calibration.py``.

Run from the repository root::

    .venv/bin/python bench/calibration.py [--samples 4000] [--seed 1]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from bench._common import print_environment
from core.calibration import exact_q
from core.counts import TransitionCounts
from core.estimate import DirichletTransitions, NormalRewards, fit, sample_mdps
from core.solvers import solve

S, A, GAMMA, PER_PAIR = 3, 2, 0.9, 150
TRANSITIONS = DirichletTransitions(1.0)
REWARDS = NormalRewards(1.0, 0.0, 10.0)


def _counts(rng: np.random.Generator) -> TransitionCounts:
    p_true = rng.dirichlet(np.full(S, 0.7), size=S * A)
    r_true = rng.normal(size=(S * A, S))
    rows = np.repeat(np.arange(S * A), PER_PAIR)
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--samples", type=int, default=4000)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    print_environment("calibration of Q − ξσQ against posterior samples")
    counts = _counts(np.random.default_rng(args.seed))
    estimate = fit(counts, TRANSITIONS, REWARDS)
    p, r = sample_mdps(
        counts, TRANSITIONS, REWARDS, np.random.default_rng(args.seed + 1), args.samples
    )
    print(f"{'ξ':>5} {'Φ(ξ)':>7} {'full':>7} {'DUIPI':>7}")
    for xi in (0.5, 1.0, 2.0):
        nominal = 0.5 * math.erfc(-xi / math.sqrt(2.0))
        rates = []
        for method in ("full", "diagonal"):
            result = solve(estimate, xi=xi, gamma=GAMMA, method=method)
            rates.append(float((exact_q(p, r, result.policy, GAMMA) >= result.q_u.ravel()).mean()))
        print(f"{xi:5.1f} {nominal:7.3f} {rates[0]:7.3f} {rates[1]:7.3f}")


if __name__ == "__main__":
    main()
