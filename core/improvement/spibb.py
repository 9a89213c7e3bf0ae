"""Basic RL, RaMDP and the SPIBB methods: reference safe-policy-improvement baselines.

All run policy iteration on the maximum-likelihood model (:mod:`core.improvement._ml`),
starting from the behaviour policy, and differ in the improvement step:

* **basic RL**: greedy.
* **RaMDP** (Petrik, Ghavamzadeh & Chow 2016, "Safe policy improvement by minimizing robust
  baseline regret"; as in the SPIBB code): greedy on the reward ``r̂ − κ/√n``. An unvisited
  pair gets the penalty of ``n = 10⁻⁵`` visits, as in the reference code (κ/√0 would be
  infinite and make the linear solves meaningless).
* **Π_b-SPIBB** (Laroche, Trichelair & Tachet des Combes, ICML 2019, Alg. 1): in each state,
  the bootstrapped actions ``B(s) = {a : n(s, a) < N∧}`` keep their behaviour probability;
  the rest of the mass goes to the best non-bootstrapped action; a state with no
  non-bootstrapped action keeps π_b.
* **Π≤b-SPIBB** (same paper, Alg. 2; "Lower-SPIBB" in Scholl et al. 2022): a bootstrapped
  action may get at most its behaviour probability. Walking the actions by decreasing ``Q``,
  bootstrapped ones keep π_b's mass until the first non-bootstrapped action, which takes all
  that remains; bootstrapped actions below it are dropped.

``N∧`` follows the paper: bootstrapped iff ``n < N∧``, so ``N∧ = 0`` is basic RL. The
authors' code bootstraps ``n ≤ N∧``: its ``N∧ = 7`` is the paper's (and our) ``N∧ = 8``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from core.improvement._batch import Batch, Improvement
from core.improvement._ml import fit_reference, policy_iteration

__all__ = [
    "basic_rl",
    "greedy_step",
    "pi_b_spibb",
    "pi_b_spibb_step",
    "pi_leq_b_spibb",
    "pi_leq_b_spibb_step",
    "ramdp",
]

# The reference code's pseudo-count for unvisited pairs in RaMDP's penalty.
_RAMDP_UNVISITED = 1e-5


def greedy_step(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """The greedy policy of ``q`` (shape ``(S, A)``), first maximiser on ties."""
    out: NDArray[np.float64] = np.eye(q.shape[1])[np.argmax(q, axis=1)]
    return out


def pi_b_spibb_step(
    q: NDArray[np.float64], pi_b: NDArray[np.float64], bootstrapped: NDArray[np.bool_]
) -> NDArray[np.float64]:
    """Π_b-SPIBB's greedy projection; all arrays of shape ``(S, A)``."""
    pi = np.where(bootstrapped, pi_b, 0.0)
    free = ~bootstrapped
    has_free: NDArray[np.bool_] = np.asarray(free.any(axis=1))
    best = np.argmax(np.where(free, q, -np.inf), axis=1)
    rows = np.flatnonzero(has_free)
    pi[rows, best[rows]] += 1.0 - pi[rows].sum(axis=1)
    out: NDArray[np.float64] = np.where(has_free[:, None], pi, pi_b)
    return out


def pi_leq_b_spibb_step(
    q: NDArray[np.float64], pi_b: NDArray[np.float64], bootstrapped: NDArray[np.bool_]
) -> NDArray[np.float64]:
    """Π≤b-SPIBB's greedy projection; all arrays of shape ``(S, A)``."""
    n_s, n_a = q.shape
    order = np.argsort(-q, axis=1, kind="stable")
    rows = np.arange(n_s)[:, None]
    boot_sorted = bootstrapped[rows, order]
    # The first non-bootstrapped action in Q order takes the rest (the last action if none).
    first_free = np.where(boot_sorted.all(axis=1), n_a - 1, np.argmax(~boot_sorted, axis=1))
    position = np.arange(n_a)[None, :]
    kept = np.where(position < first_free[:, None], pi_b[rows, order], 0.0)
    kept[np.arange(n_s), first_free] = 1.0 - kept.sum(axis=1)
    pi = np.empty_like(kept)
    pi[rows, order] = kept
    return pi


def basic_rl(
    batch: Batch, *, gamma: float, behaviour: NDArray[np.float64] | None = None, **_: Any
) -> Improvement:
    """The greedy optimal policy of the maximum-likelihood model (no safety)."""
    model, pi_b = fit_reference(batch, behaviour)
    return Improvement(policy_iteration(model, gamma, pi_b, lambda q, _pi: greedy_step(q)))


def ramdp(
    batch: Batch,
    *,
    gamma: float,
    behaviour: NDArray[np.float64] | None = None,
    kappa: float = 0.1,
    **_: Any,
) -> Improvement:
    """RaMDP: the greedy optimal policy of the model with reward ``r̂ − κ/√n``.

    Args:
        batch: The log.
        gamma: Discount factor.
        behaviour: π_b, shape ``(S, A)`` (only the start of policy iteration here).
        kappa: Penalty scale κ ≥ 0, in reward units (Scholl et al. use 0.1 on Wet Chicken).
    """
    if kappa < 0:
        msg = f"kappa must be non-negative, got {kappa!r}"
        raise ValueError(msg)
    model, pi_b = fit_reference(batch, behaviour)
    reward = model.r - kappa / np.sqrt(np.maximum(model.n, _RAMDP_UNVISITED))
    policy = policy_iteration(model, gamma, pi_b, lambda q, _pi: greedy_step(q), reward=reward)
    return Improvement(policy)


def _spibb(
    batch: Batch,
    gamma: float,
    behaviour: NDArray[np.float64] | None,
    n_wedge: float,
    step: Callable[
        [NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]], NDArray[np.float64]
    ],
) -> Improvement:
    """Policy iteration with a SPIBB improvement ``step(q, π_b, bootstrapped)``."""
    if n_wedge < 0:
        msg = f"n_wedge must be non-negative, got {n_wedge!r}"
        raise ValueError(msg)
    model, pi_b = fit_reference(batch, behaviour)
    boot: NDArray[np.bool_] = model.counts_table() < n_wedge
    return Improvement(policy_iteration(model, gamma, pi_b, lambda q, _pi: step(q, pi_b, boot)))


def pi_b_spibb(
    batch: Batch,
    *,
    gamma: float,
    behaviour: NDArray[np.float64] | None = None,
    n_wedge: float = 20,
    **_: Any,
) -> Improvement:
    """Π_b-SPIBB: pairs seen fewer than ``n_wedge`` times keep the behaviour's probability."""
    return _spibb(batch, gamma, behaviour, n_wedge, pi_b_spibb_step)


def pi_leq_b_spibb(
    batch: Batch,
    *,
    gamma: float,
    behaviour: NDArray[np.float64] | None = None,
    n_wedge: float = 20,
    **_: Any,
) -> Improvement:
    """Π≤b-SPIBB: pairs seen fewer than ``n_wedge`` times get at most the behaviour's mass."""
    return _spibb(batch, gamma, behaviour, n_wedge, pi_leq_b_spibb_step)
