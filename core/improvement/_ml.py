"""The maximum-likelihood model of a batch and policy iteration on it, for the reference methods.

Basic RL and the SPIBB family (Laroche, Trichelair & Tachet des Combes 2019; Nadjahi, Laroche
& Tachet des Combes 2019) all run policy iteration on the maximum-likelihood MDP
``P̂(s'|s,a) = n(s,a,s')/n(s,a)``, ``r̂(s,a)`` = the mean observed reward, and differ only in
the policy-improvement step (a projection of the greedy step). Here that loop is written once,
sparse throughout: ``P̂`` is a CSR matrix with one row per pair, so a log of thousands of
cells costs one sparse LU per iteration.

Unvisited pairs: as in the authors' code (``zero_unseen``), a pair without data has no
successor and reward 0, i.e. it ends the episode with nothing — its ``Q`` is 0. Transitions to
the terminal state (``terminated``) have no successor either: the terminal value is 0.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from core.counts import TransitionCounts
from core.errors import SolverError
from core.improvement._batch import Batch, empirical_behaviour

__all__ = ["MLModel", "fit_reference", "policy_iteration"]

#: A policy-improvement step: ``(Q (S, A), previous policy (S, A)) → policy (S, A)``.
Improve = Callable[[NDArray[np.float64], NDArray[np.float64]], NDArray[np.float64]]

_MAX_ITERATIONS = 1000
_Q_TOL = 1e-9


@dataclass(frozen=True, eq=False)
class MLModel:
    """The maximum-likelihood MDP of a batch.

    Attributes:
        n_states: Number of cells S.
        n_actions: Number of actions A.
        p: Sparse ``P̂``, shape ``(S*A, S)``, row ``s*A + a``; rows of unvisited pairs and the
            mass of terminating transitions are zero.
        r: ``r̂``, shape ``(S*A,)``; 0 for unvisited pairs.
        n: Visits per pair, shape ``(S*A,)``.
    """

    n_states: int
    n_actions: int
    p: sp.csr_matrix
    r: NDArray[np.float64]
    n: NDArray[np.float64]

    @classmethod
    def from_counts(cls, counts: TransitionCounts) -> MLModel:
        """The model of the counts ``n(s, a, s')`` and their reward sums."""
        n_s, n_a = counts.n_states, counts.n_actions
        n = np.asarray(counts.pair_counts(), dtype=np.float64)
        rows = counts.rows()
        safe = np.maximum(n, 1.0)
        keep = counts.indices < n_s  # the terminal column S carries value 0
        p = sp.csr_matrix(
            (counts.count[keep] / safe[rows[keep]], (rows[keep], counts.indices[keep])),
            shape=(n_s * n_a, n_s),
        )
        reward_sum = np.bincount(rows, weights=counts.reward_sum, minlength=n_s * n_a)
        return cls(n_s, n_a, p, reward_sum / safe, n)

    def counts_table(self) -> NDArray[np.float64]:
        """Visits per pair, shape ``(S, A)``."""
        out: NDArray[np.float64] = self.n.reshape(self.n_states, self.n_actions)
        return out

    def evaluate(
        self, policy: NDArray[np.float64], gamma: float, reward: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        """``Q^π`` on the model, shape ``(S, A)``, by one sparse solve for ``V^π``.

        Args:
            policy: ``π(a|s)``, shape ``(S, A)``.
            gamma: Discount factor in ``[0, 1)``.
            reward: Reward per pair, shape ``(S*A,)``; default ``r̂`` (RaMDP passes a penalised one).
        """
        r = self.r if reward is None else reward
        n_s, n_a = self.n_states, self.n_actions
        weights = sp.csr_matrix(
            (policy.ravel(), (np.repeat(np.arange(n_s), n_a), np.arange(n_s * n_a))),
            shape=(n_s, n_s * n_a),
        )
        p_pi = (weights @ self.p).tocsc()
        v = np.asarray(
            spla.spsolve(sp.identity(n_s, format="csc") - gamma * p_pi, weights @ r), dtype=float
        ).reshape(n_s)
        q: NDArray[np.float64] = (r + gamma * (self.p @ v)).reshape(n_s, n_a)
        return q


def policy_iteration(
    model: MLModel,
    gamma: float,
    start: NDArray[np.float64],
    improve: Improve,
    *,
    reward: NDArray[np.float64] | None = None,
    max_iterations: int = _MAX_ITERATIONS,
) -> NDArray[np.float64]:
    """Alternate exact evaluation on the model and ``improve`` until ``Q`` settles.

    Args:
        model: The maximum-likelihood MDP.
        gamma: Discount factor in ``[0, 1)``.
        start: The first policy (the behaviour policy, as in the SPIBB code), shape ``(S, A)``.
        improve: The projected policy-improvement step.
        reward: Optional reward per pair replacing ``r̂`` (shape ``(S*A,)``).
        max_iterations: Bound on the iterations; a projection that cycles is an error.

    Returns:
        The final policy, shape ``(S, A)``.
    """
    if not 0.0 <= gamma < 1.0:
        msg = f"gamma must lie in [0, 1), got {gamma!r}"
        raise ValueError(msg)
    pi = np.array(start, dtype=np.float64)
    q_old = np.full(pi.shape, np.inf)
    for _ in range(max_iterations):
        q = model.evaluate(pi, gamma, reward)
        if np.max(np.abs(q - q_old)) <= _Q_TOL:
            return pi
        pi = improve(q, pi)
        q_old = q
    msg = f"policy iteration did not settle in {max_iterations} iterations"
    raise SolverError(msg)


def fit_reference(
    batch: Batch, behaviour: NDArray[np.float64] | None
) -> tuple[MLModel, NDArray[np.float64]]:
    """The ML model of the batch and π_b (given, or :func:`empirical_behaviour`), checked."""
    model = MLModel.from_counts(batch.counts())
    pi_b = empirical_behaviour(batch) if behaviour is None else np.asarray(behaviour, float)
    if pi_b.shape != (batch.n_states, batch.n_actions):
        msg = f"behaviour must have shape {(batch.n_states, batch.n_actions)!r}, got {pi_b.shape!r}"
        raise ValueError(msg)
    return model, pi_b
