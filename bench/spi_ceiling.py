"""What SigmaQ's improvement bound can certify on Wet Chicken, and what the data allow at all.

Three tables over the first ``--logs`` data sets of ``bench/spi.py``'s seeds (π_b given):

1. **Calibration per candidate.** For every member of ``core.improvement``'s family, over the
   logs: mean claim E[ΔV] (after the allowance and the bootstrap optimism), mean true ΔV
   (exact evaluation, operators acting in deferred cells), the claim's mean error, mean σ,
   and the standardised error ``z = (E[ΔV] − ΔV)/σ`` (mean, sd, P(z > 2)). A calibrated
   member has z-mean ≈ 0 and z-sd ≈ 1; z-mean ≪ 0 is a member the corrections overcharge,
   z-mean > 0 one whose claim is optimistic. If the members that could raise the mean are
   calibrated, their σ is their real error and no honest bound can be tighter.
2. **Ceiling of the data.** The best deterministic policy of the TRUE MDP that uses only
   pairs the log tried at least k times (value iteration on the true model restricted to
   those pairs): an upper bound for any method that acts only on pairs with k visits.
3. **Choice.** Per ξ, the mean true value of the deployed policy beside two oracles that
   know the true MDP: the truly best candidate among those with a positive corrected bound
   (what a perfect choice rule could deploy with the same guarantees), and the truly best
   candidate of the family (the family's ceiling, guarantee or not).

Run from the repository root::

    .venv/bin/python bench/spi_ceiling.py --size 1000 --logs 200
"""

from __future__ import annotations

import argparse
import sys
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
from numpy.typing import NDArray

from bench._common import print_environment
from bench._scored import scored_improvements, true_gains
from core.simulators import WetChicken, exact_value, sample_batch, wet_chicken_behaviour

GAMMA = 0.95
XIS = (1.0, 2.0)
_SUPPORTS = (1, 2, 5, 10, 20)
_SIM, _PI_B = WetChicken(), wet_chicken_behaviour(0.1)
_V_B = exact_value(_SIM, _PI_B, GAMMA)[1]


def _member(c: Any) -> tuple[str, float]:
    return c.family, float(c.threshold if c.epsilon is None else c.epsilon)


def _one_log(size: int, index: int) -> tuple[list[Any], list[float], list[list[float]]]:
    """Per candidate ``(member, E[ΔV], σ, true ΔV)``; the ceiling per support; per ξ the true
    ΔV of (deployed, best guaranteed candidate, best candidate), each 0 for today's operation.
    """
    rng = np.random.default_rng(np.random.SeedSequence([0, size, index]))
    batch = sample_batch(_SIM, _PI_B, steps=size, rng=rng)
    answers = scored_improvements(batch, gamma=GAMMA, xis=list(XIS), behaviour=_PI_B)
    truths = true_gains(answers[0], _SIM, _PI_B, GAMMA)
    rows = [
        (_member(c), c.expected, c.sigma, truth)
        for (c, *_), truth in zip(answers[0].candidates, truths, strict=True)
    ]
    choices = []
    for answer in answers:
        deployed = exact_value(_SIM, answer.result.to_improvement().acting(_PI_B), GAMMA)[1]
        guaranteed = [
            truth
            for c, truth in zip(answer.result.candidates, truths, strict=True)
            if c.guaranteed > 0
        ]
        choices.append([deployed - _V_B, max(guaranteed, default=0.0), max(truths, default=0.0)])
    visits = batch.action_counts()
    return rows, [_restricted_optimum(visits >= k) for k in _SUPPORTS], choices


def _restricted_optimum(allowed: NDArray[np.bool_]) -> float:
    """True value of the best deterministic policy using only ``allowed`` pairs (S, A).

    A cell with no allowed pair keeps the operators' distribution there.
    """
    p = _SIM.transition_matrix()  # (A, S, S)
    r = (p * _SIM.reward_matrix()).sum(axis=-1)  # (A, S)
    v = np.zeros(p.shape[1])
    free = allowed.any(axis=1)
    for _ in range(2000):
        q = r + GAMMA * p @ v
        v_b = (_PI_B.T * q).sum(axis=0)
        v = np.where(free, np.where(allowed.T, q, -np.inf).max(axis=0), v_b)
    policy = np.array(_PI_B)
    best = np.where(allowed.T, q, -np.inf).argmax(axis=0)
    policy[free] = np.eye(p.shape[0])[best[free]]
    return float(exact_value(_SIM, policy, GAMMA)[1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--size", type=int, default=1000)
    parser.add_argument("--logs", type=int, default=200)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    print_environment("What SigmaQ's bound can certify on Wet Chicken, and the data's ceiling")
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        logs = list(pool.map(_one_log, [args.size] * args.logs, range(args.logs)))
    by_member: dict[tuple[str, float], list[tuple[float, float, float]]] = defaultdict(list)
    for rows, _, _ in logs:
        for member, expected, sigma, truth in rows:
            by_member[member].append((expected, sigma, truth))
    print(f"\n### Calibration per candidate, L = {args.size}, {args.logs} logs, π_b given\n")
    print("| candidate | runs | E[ΔV] | true ΔV | error | σ | z mean | z sd | P(z > 2) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for member in sorted(by_member):
        a = np.array(by_member[member])
        z = (a[:, 0] - a[:, 2]) / np.maximum(a[:, 1], 1e-12)
        print(
            f"| {member[0]} {member[1]:g} | {len(a)} | "
            f"{a[:, 0].mean():.2f} | {a[:, 2].mean():.2f} | "
            f"{(a[:, 0] - a[:, 2]).mean():+.2f} | {a[:, 1].mean():.2f} | {z.mean():+.2f} | "
            f"{z.std():.2f} | {(z > 2).mean():.3f} |"
        )
    ceilings = np.array([c for _, c, _ in logs])
    print(f"\n### Ceiling: best true policy on pairs tried ≥ k times (V^πb = {_V_B:.2f})\n")
    print("| k | mean | worst |")
    print("|---|---|---|")
    for k, column in zip(_SUPPORTS, ceilings.T, strict=True):
        print(f"| {k} | {column.mean():.2f} | {column.min():.2f} |")
    choices = np.array([c for _, _, c in logs]) + _V_B  # (logs, ξ, 3)
    print("\n### Choice: mean true value of the deployed policy and of two oracles\n")
    print("| ξ | deployed | best guaranteed candidate | best candidate |")
    print("|---|---|---|---|")
    for xi, block in zip(XIS, choices.transpose(1, 0, 2), strict=True):
        print(f"| {xi:g} | " + " | ".join(f"{m:.2f}" for m in block.mean(axis=0)) + " |")


if __name__ == "__main__":
    main()
