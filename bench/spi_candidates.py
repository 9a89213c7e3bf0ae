"""Where SigmaQ's improvement loses value: each candidate's claim against its true ΔV.

For the first ``--logs`` Wet Chicken data sets of ``--size`` steps (the seeds of
``bench/spi.py``, π_b given), prints every candidate of ``core.improvement``'s family with its
model gain, the corrections subtracted from it (unseen-successor allowance, bootstrap optimism),
σ, the bound at ξ_K, and its true ΔV by exact evaluation with the operators acting in deferred
cells; then the chosen policy's true ΔV against the best candidate's. It tells apart a family
that lacks a good policy from a selection that cannot see it.

Run from the repository root::

    .venv/bin/python bench/spi_candidates.py --size 1000 --logs 6 [--xi 1]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from bench._common import print_environment
from bench._scored import scored_improvements, true_gains
from core.simulators import WetChicken, exact_value, sample_batch, wet_chicken_behaviour

GAMMA = 0.95


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--size", type=int, default=1000)
    parser.add_argument("--logs", type=int, default=6)
    parser.add_argument("--xi", type=float, default=1.0)
    args = parser.parse_args()
    print_environment("SigmaQ's candidates on Wet Chicken: claims against true ΔV")
    sim, pi_b = WetChicken(), wet_chicken_behaviour(0.1)
    v_b = exact_value(sim, pi_b, GAMMA)[1]
    chosen_all, best_all = [], []
    for index in range(args.logs):
        rng = np.random.default_rng(np.random.SeedSequence([0, args.size, index]))
        batch = sample_batch(sim, pi_b, steps=args.size, rng=rng)
        (answer,) = scored_improvements(batch, gamma=GAMMA, xis=[args.xi], behaviour=pi_b)
        result, xi_k = answer.result, answer.xi_corrected
        chosen = exact_value(sim, result.to_improvement().acting(pi_b), GAMMA)[1] - v_b
        print(f"\nlog {index}: ξ_K {xi_k:.2f}, verdict {result.verdict}")
        print("family             N∧  model gain  allowance  optimism  sigma   bound   true ΔV")
        truths = true_gains(answer, sim, pi_b, GAMMA)
        for c, truth in zip(result.candidates, truths, strict=True):
            gain = c.expected + c.allowance + c.optimism
            print(
                f"{c.family:<18} {c.threshold:3d} {gain:11.2f} {c.allowance:10.2f} "
                f"{c.optimism:9.2f} {c.sigma:6.2f} {c.guaranteed:7.2f} {truth:9.2f}"
            )
        chosen_all.append(chosen)
        best_all.append(max(truths, default=0.0))
        print(f"chosen ΔV {chosen:.2f}, best candidate's ΔV {best_all[-1]:.2f}")
    print(
        f"\nmean over {args.logs} logs: chosen ΔV {np.mean(chosen_all):.2f}, best candidate's "
        f"{np.mean(best_all):.2f} (V^πb = {v_b:.2f})"
    )


if __name__ == "__main__":
    main()
