"""Candidates greedy on the pessimistic model that SigmaQ's allowance charges.

The allowance (:mod:`~core.improvement._allowance`) charges a pair seen N times an unseen
successor mass ``m(s, a)`` landing at the worst continuing value ``w``. A Π≤b-SPIBB
candidate built on the plain model ignores that charge and often loses most of its gain to
it (on Wet Chicken at L = 1,000 the allowance of the N∧ ≤ 5 candidates is as large as their
model gain). These candidates maximise the charged value instead, by policy iteration on the
model whose backup is ``(1 − m)·(r + γ P V) + m·w``: they take a thin pair only where its
gain survives the charge.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from core import Estimate
from core.improvement._candidates import constrained_iteration
from core.improvement._linear import PolicySystem, model_direct, policy_matrix

__all__ = ["pessimistic_q", "pessimistic_spibb_policy"]


def pessimistic_q(
    estimate: Estimate,
    policy: NDArray[np.float64],
    mass: NDArray[np.float64],
    worst: float,
    *,
    gamma: float,
) -> NDArray[np.float64]:
    """``Q^π`` of shape ``(S, A)`` when each pair's mass ``m`` lands at the value ``worst``.

    Args:
        estimate: An observed-successor model (:func:`~core.improvement._model.fit_observed`:
            sparse, no rank-one part).
        policy: Shape ``(S, A)``; rows summing to 1.
        mass: Shape ``(S*A,)``; the unseen mass per pair, in [0, 1].
        worst: The value the unseen mass is worth (reward units).
        gamma: Discount in (0, 1).
    """
    s = estimate.n_states
    keep = 1.0 - np.asarray(mass, dtype=np.float64)
    p = sp.csr_array(sp.diags_array(keep) @ sp.csr_array(estimate.P.sparse)[:, :s])
    r = keep * estimate.r_mean + (1.0 - keep) * worst
    pi_mat = policy_matrix(policy)
    no_rank_one = np.zeros(s)
    system = PolicySystem(
        sp.csr_array(pi_mat @ p),
        no_rank_one,
        no_rank_one,
        gamma,
        direct=model_direct(estimate, gamma),
    )
    v = system.solve(pi_mat @ r, transpose=False)
    q: NDArray[np.float64] = (r + gamma * (p @ v)).reshape(s, -1)
    return q


def pessimistic_spibb_policy(
    estimate: Estimate,
    behaviour: NDArray[np.float64],
    bootstrapped: NDArray[np.bool_],
    mass: NDArray[np.float64],
    worst: float,
    *,
    gamma: float,
) -> NDArray[np.float64]:
    """Π≤b-SPIBB by policy iteration on the pessimistic model (:func:`pessimistic_q`).

    Args:
        estimate: The fitted model.
        behaviour: Shape ``(S, A)``; π_b.
        bootstrapped: Shape ``(S, A)``; pairs whose probability may not exceed π_b's.
        mass: Shape ``(S*A,)``; the unseen mass per pair.
        worst: Where it lands (reward units).
        gamma: Discount in (0, 1).

    Returns:
        Shape ``(S, A)``; the constrained fixed point (or the last iterate).
    """
    return constrained_iteration(
        lambda policy: pessimistic_q(estimate, policy, mass, worst, gamma=gamma),
        behaviour,
        bootstrapped,
    )
