"""The candidate family of SigmaQ's improvement method: every policy the bound scores.

Three ladders, each from the operators' policy π_b (docs/decisions.md, "SigmaQ's guaranteed
improvement"): Π≤b-SPIBB on the model for thresholds N∧
(:func:`~core.improvement._candidates.spibb_policy`), Π≤b-SPIBB on the allowance's
pessimistic model (:mod:`~core.improvement._pessimistic`), and Approx-Soft-SPIBB for error
budgets ε (:func:`~core.improvement._candidates.soft_spibb_policy`). Every member is a
construction from a model alone, so that the optimism bootstrap rebuilds it on redrawn logs.
Every member keeps π_b in the *confounded* cells, where the operators act on what the grid
does not show (:mod:`core.within_cell`): the model of a pair there describes the positions
where the operators chose it, not those a new policy would meet.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import numpy as np
from numpy.typing import NDArray

from core import Estimate
from core.improvement._candidates import soft_spibb_policy, spibb_policy
from core.improvement._pessimistic import pessimistic_spibb_policy
from core.improvement.soft_spibb import pair_errors

__all__ = ["Build", "Pessimism", "candidate_family"]

Build = Callable[[Estimate], NDArray[np.float64]]


@dataclass(frozen=True)
class Pessimism:
    """The allowance's charge as the pessimistic candidates see it (fixed by the log)."""

    mass: NDArray[np.float64]
    worst: float


def candidate_family(
    thresholds: tuple[int, ...],
    epsilons: tuple[float, ...],
    pessimistic_thresholds: tuple[int, ...],
    behaviour: NDArray[np.float64],
    visits: NDArray[np.float64],
    pessimism: Pessimism,
    *,
    gamma: float,
    confounded: NDArray[np.bool_] | None = None,
) -> list[tuple[str, int, float | None, Build]]:
    """``(family, N∧ or 0, ε or None, construction from a model)`` of every candidate.

    The construction is a function of the model only (bootstrapped pairs and pair errors are
    fixed by the log's pair totals, which the optimism bootstrap keeps), so the same one
    builds the candidate and its redrawn copies. ``confounded`` (shape ``(S,)``) marks the
    cells where every candidate keeps π_b (None: none).
    """
    held = np.zeros(visits.shape[0], dtype=bool) if confounded is None else confounded
    out: list[tuple[str, int, float | None, Build]] = [
        (
            "pi-leq-b-spibb",
            t,
            None,
            partial(
                _spibb,
                behaviour=behaviour,
                bootstrapped=(visits < t) | held[:, None],
                gamma=gamma,
            ),
        )
        for t in sorted({int(t) for t in thresholds})
    ]
    out += [
        (
            "pessimistic-spibb",
            t,
            None,
            partial(
                pessimistic_spibb_policy,
                behaviour=behaviour,
                bootstrapped=(visits < t) | held[:, None],
                mass=pessimism.mass,
                worst=pessimism.worst,
                gamma=gamma,
            ),
        )
        for t in sorted({int(t) for t in pessimistic_thresholds})
    ]
    # A held cell's pairs get no error budget, as untried pairs do (infinite error).
    errors = np.where(held[:, None], np.inf, pair_errors(visits))
    out += [
        (
            "approx-soft-spibb",
            0,
            e,
            partial(_soft, behaviour=behaviour, errors=errors, epsilon=e, gamma=gamma),
        )
        for e in sorted({float(e) for e in epsilons})
    ]
    return out


def _spibb(
    model: Estimate,
    *,
    behaviour: NDArray[np.float64],
    bootstrapped: NDArray[np.bool_],
    gamma: float,
) -> NDArray[np.float64]:
    return spibb_policy(model, behaviour, bootstrapped, gamma=gamma)


def _soft(
    model: Estimate,
    *,
    behaviour: NDArray[np.float64],
    errors: NDArray[np.float64],
    epsilon: float,
    gamma: float,
) -> NDArray[np.float64]:
    return soft_spibb_policy(model, behaviour, errors, epsilon, gamma=gamma)
