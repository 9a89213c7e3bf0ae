"""Cost of the checks of core.validation on a plant-size continuing log.

A 12³ = 1728-cell grid × 3 actions (the size of issue 11's cost target) and one logged
trajectory of 10⁴ steps: action ``a`` pushes dimension ``a`` up w.p. 0.6, else a random
dimension moves by ±1; the reward is ``−Σ_i |x_i − 6| / 12 + N(0, 0.5²)``; the operators act
ε-greedily (ε = 0.3) around "push the dimension farthest from the centre". Estimator:
Dirichlet α = 1 (the default; every row sparse plus rank one), α = 0.01 or α = 0, and normal rewards
(σ₀ = 0.5, prior N(0, 1)).

Printed for γ = 0.95 (segment horizon H = 90) and γ = 0.99 (H = 459): wall and CPU seconds of
the finite-horizon prediction with σ of the behaviour policy over all segments, of the ΔV
contrast of a DUIPI ξ = 1 policy against it, of the held-out :func:`validate` (model check,
off-policy horizon, DR and PDWIS with 2000 bootstrap resamples), and the baseline: one
full-matrix :func:`evaluate` of the behaviour policy on the same model. Also the outcomes
(z of the model check, status), for orientation only (the model is the log's own fit).

Run from the repository root::

    .venv/bin/python bench/validation.py [--steps 10000]
    .venv/bin/python bench/validation.py --large 1000000   # 10⁵ cells × 5 actions

``--large N`` instead times the prediction with σ of the uniform policy from 1000 random
starts over H steps on ``_plant.py``'s 10⁵-cell grid (N scattered transitions, Dirichlet
α = 1/S, sample-mean rewards), against the DUIPI (diagonal) evaluation of the same policy,
the only σ that exists at that size.
"""

from __future__ import annotations

import argparse
import sys
from functools import partial
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from bench._common import peak_rss_mib, print_environment, timed2
from bench._plant import PlantGrid
from core import DirichletTransitions, MeanRewards, NormalRewards, evaluate, fit, solve
from core.improvement import Batch, empirical_behaviour
from core.validation import default_horizon, holdout, predict, segment, validate

SIDE, DIMS = 12, 3


def log(steps: int, rng: np.random.Generator) -> Batch:
    """One logged trajectory (dynamics and operators in the module docstring)."""
    shape = (SIDE,) * DIMS
    coords = rng.integers(0, SIDE, DIMS)
    state, action, nxt = (np.empty(steps, dtype=np.int64) for _ in range(3))
    for t in range(steps):  # a trajectory: each step starts where the last one ended
        state[t] = np.ravel_multi_index(tuple(coords), shape)
        far = int(np.argmax(np.abs(coords - SIDE / 2)))
        a = int(rng.integers(DIMS)) if rng.random() < 0.3 else far
        action[t] = a
        direction = -1 if coords[a] >= SIDE / 2 else 1
        dim, step = (
            (a, direction) if rng.random() < 0.6 else (rng.integers(DIMS), rng.choice([-1, 1]))
        )
        coords[dim] = np.clip(coords[dim] + step, 0, SIDE - 1)
        nxt[t] = np.ravel_multi_index(tuple(coords), shape)
    centre = np.array(np.unravel_index(nxt, shape)).T
    reward = -np.abs(centre - SIDE / 2).sum(axis=1) / SIDE + 0.5 * rng.normal(size=steps)
    return Batch.from_arrays(state, action, reward, nxt, n_states=SIDE**DIMS, n_actions=DIMS)


def _row(cells: list[object]) -> None:
    print("| " + " | ".join(str(c) for c in cells) + " |")


def run(batch: Batch, gamma: float, alpha: float) -> None:
    """The rows of one discount and prior (see the module docstring)."""
    h = default_horizon(gamma)
    units = segment(batch, h)
    transitions, rewards = DirichletTransitions(alpha), NormalRewards(0.5, 0.0, 1.0)
    est = fit(batch.counts(), transitions, rewards)
    pi_b = empirical_behaviour(batch)
    policy = solve(est, xi=1.0, gamma=gamma, method="diagonal").policy
    head = [gamma, h, alpha, units.n_units]
    start, horizon = units.start, units.horizon
    pred, wall, cpu = timed2(partial(predict, est, [pi_b], gamma, start, horizon))
    _row(
        [
            *head,
            "predict π_b, σ",
            f"{wall:.2f}",
            f"{cpu:.2f}",
            f"{pred.mean:.4g} ± {pred.sigma:.3g}",
        ]
    )
    contrast, wall, cpu = timed2(
        partial(predict, est, [policy, pi_b], gamma, start, horizon, coefficients=[1, -1])
    )
    text = f"{contrast.mean:.4g} ± {contrast.sigma:.3g}"
    _row([*head, "predict ΔV, σ", f"{wall:.2f}", f"{cpu:.2f}", text])
    d0 = np.bincount(start, minlength=batch.n_states) / units.n_units
    ev, wall, cpu = timed2(partial(evaluate, est, pi_b, gamma=gamma, method="full", start=d0))
    text = f"{ev.start_expected:.4g} ± {ev.start_sigma:.3g} (infinite horizon)"
    _row([*head, "baseline: full evaluate π_b", f"{wall:.2f}", f"{cpu:.2f}", text])
    split = holdout(batch, h, np.random.default_rng(1))
    train_est = fit(split.train.counts(), transitions, rewards)
    train_policy = solve(train_est, xi=1.0, gamma=gamma, method="diagonal").policy
    result, wall, cpu = timed2(
        partial(
            validate,
            train_est,
            train_policy,
            split,
            gamma=gamma,
            xi=1.0,
            rng=np.random.default_rng(2),
        )
    )
    check = result.model_check
    text = (
        f"check z = {check.z:.2f} on {check.units} held-out segments "
        f"({'pass' if check.passed else 'FAIL'}); {result.status}, OPE horizon {result.horizon}"
    )
    _row([*head, "validate (held-out)", f"{wall:.2f}", f"{cpu:.2f}", text])


def large(transitions: int) -> None:
    """Cost at 10⁵ cells × 5 actions (``_plant.py``'s scattered log, α = 1/S)."""
    plant = PlantGrid(10, 5, 5)
    rng = np.random.default_rng(0)
    counts = plant.counts(transitions, rng)
    est = fit(counts, DirichletTransitions(1.0 / plant.n_states), MeanRewards())
    uniform = np.full((plant.n_states, plant.n_actions), 1.0 / plant.n_actions)
    starts = rng.integers(0, plant.n_states, 1000)
    for gamma in (0.95, 0.99):
        h = default_horizon(gamma)
        horizon = np.full(starts.size, h)
        pred, wall, cpu = timed2(partial(predict, est, [uniform], gamma, starts, horizon))
        head = [gamma, h, "1/S", f"{starts.size} starts"]
        text = f"{pred.mean:.4g} ± {pred.sigma:.3g}"
        _row([*head, "predict uniform π, σ", f"{wall:.2f}", f"{cpu:.2f}", text])
        d0 = np.bincount(starts, minlength=plant.n_states) / starts.size
        ev, wall, cpu = timed2(
            partial(evaluate, est, uniform, gamma=gamma, method="diagonal", start=d0)
        )
        text = f"{ev.start_expected:.4g} ± {ev.start_sigma:.3g} (infinite horizon, diagonal σ)"
        _row([*head, "baseline: DUIPI evaluate", f"{wall:.2f}", f"{cpu:.2f}", text])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument(
        "--large",
        type=int,
        default=0,
        metavar="N",
        help="instead: cost of the prediction at 10⁵ cells × 5 actions from N transitions",
    )
    args = parser.parse_args()
    if args.large:
        print_environment("core.validation.predict at 10⁵ cells × 5 actions")
        _row(["γ", "H", "α", "starts", "step", "wall s", "CPU s", "result"])
        _row(["---"] * 8)
        large(args.large)
        print(f"# peak RSS {peak_rss_mib():.0f} MiB")
        return
    print_environment("core.validation on a 1728-cell × 3-action continuing log")
    batch = log(args.steps, np.random.default_rng(0))
    _row(["γ", "H", "α", "segments", "step", "wall s", "CPU s", "result"])
    _row(["---"] * 8)
    for gamma in (0.95, 0.99):
        for alpha in (1.0, 0.01, 0.0):
            run(batch, gamma, alpha)
    print(f"# peak RSS {peak_rss_mib():.0f} MiB")


if __name__ == "__main__":
    main()
