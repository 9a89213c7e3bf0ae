"""A small known MDP, simulated independently of core (plain numpy, vectorised over episodes)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from core import Estimate
from core.improvement import Batch
from core.validation import Segments


@dataclass(frozen=True)
class ToyMDP:
    """Dense P (S*A, S+1) (last column terminal) and deterministic mean rewards R (same shape)."""

    p: NDArray[np.float64]
    r: NDArray[np.float64]
    n_actions: int

    @property
    def n_states(self) -> int:
        return self.p.shape[1] - 1

    def estimate(self) -> Estimate:
        """The exact model (no uncertainty)."""
        zeros = np.zeros_like(self.p)
        return Estimate.from_dense(
            self.p, self.r, zeros, np.zeros(self.p.shape[0]), n_actions=self.n_actions
        )

    def shifted(self, c: float, k: float, gamma: float) -> ToyMDP:
        """Rewards ``k·(r + c)``, a terminating step ``k·(r + c/(1 − γ))``."""
        extra = np.zeros_like(self.r)
        extra[:, -1] = c * gamma / (1.0 - gamma)
        return ToyMDP(self.p, k * (self.r + c + extra), self.n_actions)

    def truncated_values(self, pi: NDArray, gamma: float, h: int) -> NDArray[np.float64]:
        """V_h by plain dynamic programming over dense arrays, shape (S,)."""
        s, a = self.n_states, self.n_actions
        v = np.zeros(s + 1)
        for _ in range(h):
            q = (self.p * (self.r + gamma * v[None, :])).sum(axis=1).reshape(s, a)
            v = np.append((pi * q).sum(axis=1), 0.0)
        return v[:s]


def random_mdp(
    rng: np.random.Generator, n_states: int, n_actions: int, *, terminal: float = 0.05
) -> ToyMDP:
    """Random transitions (a few successors per pair, some termination) and rewards."""
    rows = n_states * n_actions
    p = np.zeros((rows, n_states + 1))
    for row in range(rows):
        succ = rng.choice(n_states, size=3, replace=False)
        p[row, succ] = rng.dirichlet(np.ones(3))
    p[:, :-1] *= 1.0 - terminal
    p[:, -1] = terminal
    r = rng.normal(size=p.shape)
    return ToyMDP(p, r, n_actions)


def simulate(
    mdp: ToyMDP,
    pi: NDArray[np.float64],
    starts: NDArray[np.int64],
    length: int,
    rng: np.random.Generator,
    *,
    noise: float = 0.0,
) -> Batch:
    """Episodes from ``starts`` for at most ``length`` steps (fewer when they terminate)."""
    n, s_count, a_count = starts.size, mdp.n_states, mdp.n_actions
    cum_pi = np.cumsum(pi, axis=1)
    cum_p = np.cumsum(mdp.p, axis=1)
    state = starts.copy()
    alive = np.ones(n, dtype=bool)
    cols: dict[str, list[NDArray]] = {k: [] for k in ["s", "a", "r", "n", "t", "e", "step"]}
    for t in range(length):
        idx = np.flatnonzero(alive)
        if idx.size == 0:
            break
        s = state[idx]
        a = np.minimum((rng.random(idx.size)[:, None] > cum_pi[s]).sum(axis=1), a_count - 1)
        row = s * a_count + a
        nxt = np.minimum((rng.random(idx.size)[:, None] > cum_p[row]).sum(axis=1), s_count)
        term = nxt == s_count
        rew = mdp.r[row, nxt] + noise * rng.normal(size=idx.size)
        for key, val in zip(
            ["s", "a", "r", "n", "t", "e", "step"],
            (s, a, rew, np.where(term, 0, nxt), term, idx, np.full(idx.size, t)),
            strict=True,
        ):
            cols[key].append(val)
        state[idx] = np.where(term, 0, nxt)
        alive[idx[term]] = False
    e = np.concatenate(cols["e"])
    order = np.lexsort((np.concatenate(cols["step"]), e))  # by episode, then step

    def col(key: str) -> NDArray:
        return np.concatenate(cols[key])[order]

    return Batch.from_arrays(
        col("s"),
        col("a"),
        col("r"),
        col("n"),
        col("t"),
        e[order],
        n_states=s_count,
        n_actions=a_count,
    )


def random_policy(rng: np.random.Generator, n_states: int, n_actions: int) -> NDArray[np.float64]:
    return rng.dirichlet(np.ones(n_actions), size=n_states)


def chunks(units: Segments, per_set: int):
    """Consecutive data sets of ``per_set`` units each, as Segments."""
    for first in range(0, units.n_units - per_set + 1, per_set):
        last = first + per_set
        lo, hi = units.indptr[first], units.indptr[last]
        yield Segments(
            units.n_states,
            units.n_actions,
            units.state[lo:hi],
            units.action[lo:hi],
            units.reward[lo:hi],
            units.indptr[first : last + 1] - lo,
            units.terminated[first:last],
            units.horizon[first:last],
        )
