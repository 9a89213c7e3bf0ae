"""Small random MDPs with known truth for the improvement tests: exact values and logs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from core.improvement import Batch


@dataclass(frozen=True)
class TrueMdp:
    """A dense MDP: ``p`` (S*A, S+1) with the terminal last, mean rewards ``r`` (S*A, S+1)."""

    p: NDArray[np.float64]
    r: NDArray[np.float64]
    noise: float
    behaviour: NDArray[np.float64]
    start: NDArray[np.float64]
    gamma: float

    @property
    def n_states(self) -> int:
        return self.p.shape[1] - 1

    @property
    def n_actions(self) -> int:
        return self.p.shape[0] // self.n_states

    def value(self, policy: NDArray[np.float64]) -> float:
        """Exact ``d0ᵀ V^π`` by a dense linear solve (independent of the package's solvers)."""
        s = self.n_states
        pi = policy.ravel()
        rows = np.repeat(np.arange(s), self.n_actions)
        p_pi = np.zeros((s, s))
        np.add.at(p_pi, rows, pi[:, None] * self.p[:, :s])
        r_pi = np.bincount(rows, weights=pi * (self.p * self.r).sum(axis=1), minlength=s)
        v = np.linalg.solve(np.eye(s) - self.gamma * p_pi, r_pi)
        return float(self.start @ v)

    def sample(self, rng: np.random.Generator, n_episodes: int, horizon: int) -> Batch:
        """Episodes from d0 under the behaviour policy (truncated after ``horizon`` steps)."""
        s_, a_, r_, n_, t_, e_ = [], [], [], [], [], []
        cum_p = np.cumsum(self.p, axis=1)
        cum_b = np.cumsum(self.behaviour, axis=1)
        s_all = self.n_states
        for ep in range(n_episodes):
            state = int(rng.choice(s_all, p=self.start))
            for _ in range(horizon):
                action = int(min(np.searchsorted(cum_b[state], rng.random()), self.n_actions - 1))
                row = state * self.n_actions + action
                nxt = int(min(np.searchsorted(cum_p[row], rng.random()), s_all))
                reward = self.r[row, nxt] + self.noise * rng.normal()
                done = nxt == s_all
                s_.append(state)
                a_.append(action)
                r_.append(reward)
                n_.append(0 if done else nxt)
                t_.append(done)
                e_.append(ep)
                if done:
                    break
                state = nxt
        return Batch.from_arrays(s_, a_, r_, n_, t_, e_, n_states=s_all, n_actions=self.n_actions)


def random_mdp(
    rng: np.random.Generator,
    n_states: int = 6,
    n_actions: int = 3,
    *,
    successors: int = 3,
    terminal: float = 0.05,
    noise: float = 0.1,
    gamma: float = 0.9,
    epsilon: float = 0.3,
) -> TrueMdp:
    """A random MDP with ``successors`` successors per pair, termination probability
    ``terminal`` and an ε-soft behaviour around a random deterministic policy."""
    s, a = n_states, n_actions
    p = np.zeros((s * a, s + 1))
    for row in range(s * a):
        cols = rng.choice(s, size=successors, replace=False)
        p[row, cols] = rng.dirichlet(np.ones(successors)) * (1.0 - terminal)
    p[:, s] = terminal
    r = rng.normal(size=(s * a, s + 1))
    greedy = rng.integers(0, a, size=s)
    behaviour = np.full((s, a), epsilon / a)
    behaviour[np.arange(s), greedy] += 1.0 - epsilon
    start = np.zeros(s)
    start[0] = 1.0
    return TrueMdp(p, r, noise, behaviour, start, gamma)
