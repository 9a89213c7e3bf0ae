"""Exact evaluation and optimal control of a simulator's true model, by direct linear solves.

Independent of :mod:`core.solvers` on purpose: the benchmarks judge the solvers' policies
with these numbers. The models are small and dense (``S ≤`` a few hundred), so a dense
``solve`` of ``(I − γ P_π) V = r_π`` is exact to rounding. Terminal states of an
:class:`~core.simulators._episodic.EpisodicTabularSimulator` have value 0: their rows are
zeroed before the solve.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from core.errors import SolverError
from core.simulators._episodic import EpisodicTabularSimulator
from core.simulators._protocol import Simulator

__all__ = ["exact_value", "optimal_policy"]

_MAX_POLICY_ITERATIONS = 1000


def _model(sim: Simulator) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``P[a, s, s']`` with terminal rows zeroed and the expected reward ``r[a, s]``."""
    p = sim.transition_matrix()
    r = np.einsum("ast,ast->as", p, sim.reward_matrix())
    if isinstance(sim, EpisodicTabularSimulator):
        p[:, sim.terminal_states, :] = 0.0
        r[:, sim.terminal_states] = 0.0
    return p, r


def _check_policy(sim: Simulator, policy: NDArray[np.float64]) -> NDArray[np.float64]:
    pi = np.asarray(policy, dtype=np.float64)
    if pi.shape != (sim.n_states, sim.n_actions):
        msg = f"policy must have shape {(sim.n_states, sim.n_actions)!r}, got {pi.shape!r}"
        raise ValueError(msg)
    return pi


def exact_value(
    sim: Simulator, policy: NDArray[np.float64], gamma: float
) -> tuple[NDArray[np.float64], float]:
    """The true value of ``policy`` on ``sim``.

    Args:
        sim: The simulator (its exact model is read).
        policy: ``π(a|s)``, shape ``(S, A)``, rows summing to 1.
        gamma: Discount factor in ``[0, 1)``.

    Returns:
        ``(V, v0)``: ``V`` of shape ``(S,)`` and the start-distribution value ``d0 · V``.
    """
    if not 0.0 <= gamma < 1.0:
        msg = f"gamma must lie in [0, 1), got {gamma!r}"
        raise ValueError(msg)
    pi = _check_policy(sim, policy)
    p, r = _model(sim)
    p_pi = np.einsum("sa,ast->st", pi, p)
    r_pi = np.einsum("sa,as->s", pi, r)
    v: NDArray[np.float64] = np.linalg.solve(np.eye(sim.n_states) - gamma * p_pi, r_pi)
    return v, float(sim.start_distribution() @ v)


def optimal_policy(sim: Simulator, gamma: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A deterministic optimal policy and its action values, by exact policy iteration.

    Returns:
        ``(π*, Q*)``: ``π*`` one-hot of shape ``(S, A)``, ``Q*`` of shape ``(S, A)``.
    """
    p, r = _model(sim)
    greedy = np.zeros(sim.n_states, dtype=np.int64)
    for _ in range(_MAX_POLICY_ITERATIONS):
        pi = np.eye(sim.n_actions)[greedy]
        v, _ = exact_value(sim, pi, gamma)
        q = (r + gamma * p @ v).T
        # Keep the current action on ties so that policy iteration stops.
        best = np.where(
            q[np.arange(sim.n_states), greedy] >= q.max(axis=1) - 1e-12, greedy, q.argmax(axis=1)
        )
        if np.array_equal(best, greedy):
            return pi, q
        greedy = best
    msg = f"policy iteration did not converge in {_MAX_POLICY_ITERATIONS} iterations"
    raise SolverError(msg)
