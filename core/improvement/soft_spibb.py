"""Approx-Soft-SPIBB (Nadjahi, Laroche & Tachet des Combes, ECML-PKDD 2019, §3 and Alg. 2).

The policy may move away from the behaviour policy in a state only within an error budget
``ε``: ``Σ_a e(s, a)·|π(a|s) − π_b(a|s)| ≤ ε`` with the error of a pair
``e(s, a) = sqrt(2·log(2·S·A/δ) / n(s, a))`` (infinite when unvisited, so unvisited actions
keep their mass). The approximate projection moves mass greedily: from the worst action
upwards, each action gives mass (at most what the budget allows at its error) to the actions
with the best ratio ``(Q(top) − Q(bot)) / e(top)``, each taking at most what the budget allows
at its own error. A state whose new row does not improve ``π·Q`` over the previous policy
keeps the previous row (the paper's condition for convergence of policy iteration).

The authors' experiment script passes ``2ε`` to the projection; here ``epsilon`` is the
budget of the paper's constraint itself.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from core.improvement._batch import Batch, Improvement
from core.improvement._ml import fit_reference, policy_iteration

__all__ = ["approx_soft_spibb", "approx_soft_spibb_step", "pair_errors"]


def pair_errors(n: NDArray[np.float64], delta: float = 1.0) -> NDArray[np.float64]:
    """``e(s, a) = sqrt(2·log(2·S·A/δ)/n)``, ``inf`` where ``n = 0``; ``n`` of shape ``(S, A)``."""
    if not 0.0 < delta <= 1.0:
        msg = f"delta must lie in (0, 1], got {delta!r}"
        raise ValueError(msg)
    scale = 2.0 * np.log(2.0 * n.size / delta)
    with np.errstate(divide="ignore"):
        out: NDArray[np.float64] = np.where(n > 0, np.sqrt(scale / np.maximum(n, 1e-300)), np.inf)
    return out


def _project_state(
    q: NDArray[np.float64], pi_b: NDArray[np.float64], err: NDArray[np.float64], budget: float
) -> NDArray[np.float64]:
    """The approximate budgeted projection of one state's row (shapes ``(A,)``)."""
    pi = pi_b.copy()
    left = budget
    for bot in np.argsort(q, kind="stable"):
        give = min(pi[bot], left / (2.0 * err[bot]))
        if give <= 0.0:
            continue
        gain = (q - q[bot]) / err  # 0 for unvisited actions: they take no mass
        for top in np.argsort(-gain, kind="stable"):
            if top == bot or gain[top] <= 0.0:
                break
            moved = min(give, left / (2.0 * err[top]))
            if moved <= 0.0:
                continue
            pi[bot] -= moved
            pi[top] += moved
            give -= moved
            left -= moved * (err[bot] + err[top])
            if give <= 0.0:
                break
    return pi


def approx_soft_spibb_step(
    q: NDArray[np.float64],
    previous: NDArray[np.float64],
    pi_b: NDArray[np.float64],
    errors: NDArray[np.float64],
    epsilon: float,
) -> NDArray[np.float64]:
    """Approx-Soft-SPIBB's projection of the greedy step; all arrays of shape ``(S, A)``."""
    pi = previous.copy()
    for s in range(q.shape[0]):
        row = _project_state(q[s], pi_b[s], errors[s], epsilon)
        if row @ q[s] >= previous[s] @ q[s]:
            pi[s] = row
    return pi


def approx_soft_spibb(
    batch: Batch,
    *,
    gamma: float,
    behaviour: NDArray[np.float64] | None = None,
    epsilon: float = 1.0,
    delta: float = 1.0,
    **_: Any,
) -> Improvement:
    """Approx-Soft-SPIBB with error budget ``epsilon`` (ε = 0 returns π_b).

    Args:
        batch: The log.
        gamma: Discount factor.
        behaviour: π_b, shape ``(S, A)``; default the empirical one.
        epsilon: Error budget ε ≥ 0 per state.
        delta: Confidence δ of the pair errors (the authors use 1).
    """
    if epsilon < 0:
        msg = f"epsilon must be non-negative, got {epsilon!r}"
        raise ValueError(msg)
    model, pi_b = fit_reference(batch, behaviour)
    errors = pair_errors(model.counts_table(), delta)
    policy = policy_iteration(
        model, gamma, pi_b, lambda q, prev: approx_soft_spibb_step(q, prev, pi_b, errors, epsilon)
    )
    return Improvement(policy)
