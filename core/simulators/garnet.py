"""Garnet random MDPs as in Soft-SPIBB (Nadjahi, Laroche & Tachet des Combes, ECML 2019, §4).

The construction, read from the authors' public reference code (not copied):

1. For every pair ``(s, a)``, ``n_successors`` distinct successors drawn uniformly, with
   probabilities the gaps between sorted uniform draws on [0, 1].
2. The goal: among the states ``1 .. S−1``, the one whose optimal value from state 0 (reward
   1 on reaching it, terminal) is smallest while still above ``γ^50`` — the hardest goal
   reachable within a trajectory's 50 steps.
3. The baseline: ``softmax(τ·Q*)`` with τ lowered from ``2·10⁶`` by factors of 0.9 until its
   value falls to ``(1 + ratio)/2`` of the way from the uniform policy's to π*'s; then, at
   random states, the probability of the optimal action is multiplied by 0.9 (and the row
   renormalised) until the value falls to ``ratio`` of the way.
4. The "easter egg": a second terminal state, drawn uniformly among the states other than 0
   and the goal, also paying 1. The baseline was built without it, so it does not know it.

Start state 0; γ = 0.95; episodes of at most 50 steps.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from core.simulators._episodic import EpisodicTabularSimulator
from core.simulators.exact import exact_value, optimal_policy

__all__ = ["Garnet"]

_HORIZON = 50
_FIRST_TAU = 2e6
_REDUCTION = 0.9


def _random_transitions(
    rng: np.random.Generator, n_states: int, n_actions: int, n_successors: int
) -> NDArray[np.float64]:
    p = np.zeros((n_actions, n_states, n_states))
    for s in range(n_states):
        for a in range(n_actions):
            cuts = np.sort(rng.uniform(0.0, 1.0, n_successors - 1))
            probs = np.diff(np.concatenate(([0.0], cuts, [1.0])))
            p[a, s, rng.choice(n_states, n_successors, replace=False)] = probs
    return p


def _goal_model(
    p: NDArray[np.float64], goals: list[int]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], list[int]]:
    r = np.zeros_like(p)
    r[:, :, goals] = 1.0
    start = np.zeros(p.shape[1])
    start[0] = 1.0
    return p, r, start, goals


class Garnet(EpisodicTabularSimulator):
    """A random Garnet MDP with its baseline (:attr:`behaviour`); see the module docstring.

    Args:
        rng: The source of randomness (the MDP, the baseline's perturbation, the egg).
        ratio: Where the baseline's value lies between the uniform policy's (0) and π*'s (1),
            in ``(0, 1)``; the literature uses 0.1 … 0.9.
        n_states: Number of states S (50).
        n_actions: Number of actions A (4).
        n_successors: Successors per pair (4).
        easter_egg: Whether to add the second terminal state.
        gamma: Discount factor (0.95).
    """

    def __init__(
        self,
        rng: np.random.Generator,
        *,
        ratio: float = 0.5,
        n_states: int = 50,
        n_actions: int = 4,
        n_successors: int = 4,
        easter_egg: bool = True,
        gamma: float = 0.95,
    ) -> None:
        if not 0.0 < ratio < 1.0:
            msg = f"ratio must lie in (0, 1), got {ratio!r}"
            raise ValueError(msg)
        if not 2 <= n_successors <= n_states:
            msg = f"n_successors must lie in [2, {n_states}], got {n_successors!r}"
            raise ValueError(msg)
        self._gamma = gamma
        p = _random_transitions(rng, n_states, n_actions, n_successors)
        goal, q_star = self._hardest_goal(p)
        plain = EpisodicTabularSimulator(*_goal_model(p, [goal]))
        self.behaviour = self._baseline(plain, q_star, ratio, rng)
        goals = [goal]
        if easter_egg:
            others = [s for s in range(n_states) if s not in (0, goal)]
            goals.append(int(rng.choice(others)))
        super().__init__(*_goal_model(p, goals))
        self.goal = goal

    @property
    def gamma(self) -> float:
        """The discount factor."""
        return self._gamma

    def _hardest_goal(self, p: NDArray[np.float64]) -> tuple[int, NDArray[np.float64]]:
        best, best_value, best_q = -1, np.inf, np.zeros(0)
        for goal in range(1, p.shape[1]):
            sim = EpisodicTabularSimulator(*_goal_model(p, [goal]))
            pi, q = optimal_policy(sim, self._gamma)
            value = exact_value(sim, pi, self._gamma)[1]
            if self._gamma**_HORIZON < value < best_value:
                best, best_value, best_q = goal, value, q
        if best < 0:
            msg = "no goal state is reachable within 50 steps in this Garnet; draw another"
            raise ValueError(msg)
        return best, best_q

    def _baseline(
        self,
        sim: EpisodicTabularSimulator,
        q_star: NDArray[np.float64],
        ratio: float,
        rng: np.random.Generator,
    ) -> NDArray[np.float64]:
        g = self._gamma
        v_star = float(q_star[0].max())
        v_rand = exact_value(sim, np.full(q_star.shape, 1.0 / q_star.shape[1]), g)[1]
        soft_target = v_rand + 0.5 * (1.0 + ratio) * (v_star - v_rand)
        target = v_rand + ratio * (v_star - v_rand)
        tau = _FIRST_TAU
        while True:
            tau *= _REDUCTION
            z = np.exp(tau * (q_star - q_star.max(axis=1, keepdims=True)))
            pi = z / z.sum(axis=1, keepdims=True)
            if exact_value(sim, pi, g)[1] <= soft_target:
                break
        best = q_star.argmax(axis=1)
        while exact_value(sim, pi, g)[1] > target:
            s = int(rng.integers(pi.shape[0]))
            pi[s, best[s]] *= _REDUCTION
            pi[s] /= pi[s].sum()
        out: NDArray[np.float64] = pi
        return out
