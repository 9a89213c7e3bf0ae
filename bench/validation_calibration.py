"""Frequentist calibration of the off-policy check of core.validation on random small MDPs.

Per data set: a random MDP (6 cells × 2 actions, 3 successors per pair, no termination,
rewards N(r(s, a, s'), 0.5²)), operators acting with random action frequencies in
[0.25, 0.75], a new policy that puts 0.85 on a random action per cell, one continuing log
of ``--steps`` steps, γ = 0.95 (H = 90). :func:`holdout` keeps every 5th segment; the model
(Dirichlet α = 0, sample-mean rewards) is fitted on the rest; :func:`validate` re-cuts the
held-out segments to its off-policy horizon and estimates ΔV there. The truth is the exact
ΔV over the same units (plain dynamic programming on the true MDP, with the operators'
true policy).

Printed per estimator (DR, PDWIS): how often the true ΔV fell below the interval's lower end
and above its upper end (nominal 5 % each at level 0.9), mean interval width, and the
statuses split by the sign of the true ΔV: a "validated" with true ΔV ≤ 0 is a false
validation (at most ~5 % by construction of the lower bound).

Run from the repository root::

    .venv/bin/python bench/validation_calibration.py [--sets 300] [--steps 5000]
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from bench._common import mean_se, print_environment
from core import DirichletTransitions, Estimate, MeanRewards, fit
from core.improvement import Batch
from core.validation import (
    MIN_EFFECTIVE_UNITS,
    default_horizon,
    holdout,
    predict,
    segment,
    validate,
)

S, A, GAMMA = 6, 2, 0.95


def _mdp(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    p = np.zeros((S * A, S + 1))
    for row in range(S * A):
        p[row, rng.choice(S, 3, replace=False)] = rng.dirichlet(np.ones(3))
    return p, rng.normal(size=p.shape)


def _log(p: np.ndarray, r: np.ndarray, pi_b: np.ndarray, steps: int, rng) -> Batch:
    state, action, nxt = (np.empty(steps, dtype=np.int64) for _ in range(3))
    cur = 0
    for t in range(steps):  # a trajectory: each step starts where the last one ended
        a = int(rng.random() > pi_b[cur, 0])
        row = cur * A + a
        state[t], action[t] = cur, a
        cur = int(rng.choice(S + 1, p=p[row]))
        nxt[t] = cur
    reward = r[state * A + action, nxt] + 0.5 * rng.normal(size=steps)
    return Batch.from_arrays(state, action, reward, nxt, n_states=S, n_actions=A)


def one(
    rng: np.random.Generator, steps: int, min_effective: float
) -> dict[str, tuple[float, float, float, str]]:
    """Per estimator: (true ΔV, lower end, upper end, status)."""
    p, r = _mdp(rng)
    f = 0.25 + 0.5 * rng.random(S)
    pi_b = np.stack([f, 1 - f], axis=1)
    pi = np.full((S, A), 0.15)
    pi[np.arange(S), rng.integers(0, A, S)] = 0.85
    batch = _log(p, r, pi_b, steps, rng)
    split = holdout(batch, default_horizon(GAMMA), rng)
    est = fit(split.train.counts(), DirichletTransitions(0.0), MeanRewards())
    result = validate(est, pi, split, gamma=GAMMA, xi=1.0, rng=rng, min_effective=min_effective)
    if result.doubly_robust is None or result.importance_sampling is None:
        return {}
    units = segment(split.validation, result.horizon)
    true = Estimate.from_dense(p, r, np.zeros_like(p), np.zeros(S * A), n_actions=A)
    delta = predict(true, [pi, pi_b], GAMMA, units.start, units.horizon, coefficients=[1, -1])
    out = {}
    for name, ope in (("DR", result.doubly_robust), ("PDWIS", result.importance_sampling)):
        out[name] = (delta.mean, ope.delta_low, ope.delta_high, result.status)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sets", type=int, default=300)
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--min-effective", type=float, default=MIN_EFFECTIVE_UNITS)
    args = parser.parse_args()
    print_environment("calibration of core.validation's off-policy check")
    rng = np.random.default_rng(0)
    runs = [one(rng, args.steps, args.min_effective) for _ in range(args.sets)]
    print(f"# min_effective = {args.min_effective:g}")
    usable = [x for x in runs if x]
    print(f"# {len(usable)} of {args.sets} data sets had an off-policy horizon ≥ 1")
    print(
        "| estimator | true ΔV < lower end | true ΔV > upper end | mean width "
        "| statuses (true ΔV > 0) | statuses (true ΔV ≤ 0) |"
    )
    print("|---|---|---|---|---|---|")
    for name in ("DR", "PDWIS"):
        rows = np.array([x[name][:3] for x in usable])
        below = (rows[:, 0] < rows[:, 1]).astype(float).tolist()
        above = (rows[:, 0] > rows[:, 2]).astype(float).tolist()
        (b, b_se), (a, a_se) = mean_se(below), mean_se(above)
        width = float(np.mean(rows[:, 2] - rows[:, 1]))
        gain = Counter(x[name][3] for x in usable if x[name][0] > 0)
        loss = Counter(x[name][3] for x in usable if x[name][0] <= 0)
        print(
            f"| {name} | {100 * b:.1f} ± {100 * b_se:.1f} % | {100 * a:.1f} ± {100 * a_se:.1f} % "
            f"| {width:.3g} | {dict(gain)} | {dict(loss)} |"
        )
    print("# statuses come from DR in both rows (validate decides on DR)")


if __name__ == "__main__":
    main()
