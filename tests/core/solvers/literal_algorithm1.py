"""A literal implementation of the paper's Algorithm 1 (tests only).

The complete covariance matrix over (Q, P, R) of eqs. 7–10 is propagated as written,
``C ← D C Dᵀ`` with the Jacobian of eq. 9, next to the Bellman iteration. The only departure
from the printed algorithm is its renormalisation line (docs/decisions.md#d1): the other actions are
scaled by ``(1 − π_new(a_max)) / (1 − π_old(a_max))``, which is eq. 18, and a row with
``π_old(a_max) = 1`` keeps its zeros. Ties go to the lowest action index (``np.argmax``).

Vectorisation: Q rows ``i = s*A + a``; P and R entries ``(i, k)`` flattened as
``i*(S+1) + k`` with ``k = S`` the terminal state (value 0). Dense, so tiny MDPs only.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def initial_covariance(
    p: NDArray[np.float64], var_r: NDArray[np.float64], cov_scale: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Eq. 7: zero Q block, block-diagonal Cov(P) = c (diag p − p pᵀ), diagonal Cov(R)."""
    n, m = p.shape
    size = n + 2 * n * m
    c = np.zeros((size, size))
    for i in range(n):
        block = cov_scale[i] * (np.diag(p[i]) - np.outer(p[i], p[i]))
        lo = n + i * m
        c[lo : lo + m, lo : lo + m] = block
    lo = n + n * m
    c[lo:, lo:] = np.diag(var_r.ravel())
    return c


def jacobian(
    p: NDArray[np.float64],
    r: NDArray[np.float64],
    pi: NDArray[np.float64],
    q: NDArray[np.float64],
    gamma: float,
) -> NDArray[np.float64]:
    """Eq. 9 at V(s) = Σ_a π(s, a) Q(s, a)."""
    n, m = p.shape
    s_count = m - 1
    n_actions = n // s_count
    v = np.append((pi * q.reshape(s_count, n_actions)).sum(axis=1), 0.0)
    size = n + 2 * n * m
    d = np.eye(size)
    d[:n, :n] = 0.0
    for i in range(n):
        for k in range(s_count):
            for a in range(n_actions):
                d[i, k * n_actions + a] = gamma * pi[k, a] * p[i, k]
        for k in range(m):
            d[i, n + i * m + k] = r[i, k] + gamma * v[k]
            d[i, n + n * m + i * m + k] = p[i, k]
    return d


def bellman(
    p: NDArray[np.float64],
    r: NDArray[np.float64],
    pi: NDArray[np.float64],
    q: NDArray[np.float64],
    gamma: float,
) -> NDArray[np.float64]:
    """Eq. 6 with the stochastic V(s) = Σ_a π(s, a) Q(s, a)."""
    s_count = p.shape[1] - 1
    v = np.append((pi * q.reshape(s_count, -1)).sum(axis=1), 0.0)
    return np.asarray((p * (r + gamma * v)).sum(axis=1))


def policy_evaluation(
    p: NDArray[np.float64],
    r: NDArray[np.float64],
    var_r: NDArray[np.float64],
    cov_scale: NDArray[np.float64],
    pi: NDArray[np.float64],
    gamma: float,
    sweeps: int,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Iterate (Q, C) ← (TQ, D C Dᵀ) for a fixed π; returns Q and the Q block of C."""
    n = p.shape[0]
    c = initial_covariance(p, var_r, cov_scale)
    q = np.zeros(n)
    for _ in range(sweeps):
        q = bellman(p, r, pi, q, gamma)
        d = jacobian(p, r, pi, q, gamma)
        c = d @ c @ d.T
    return q, c[:n, :n]


def joint_iteration(
    p: NDArray[np.float64],
    r: NDArray[np.float64],
    var_r: NDArray[np.float64],
    cov_scale: NDArray[np.float64],
    xi: float,
    gamma: float,
    sweeps: int,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Algorithm 1 for ``sweeps`` iterations; returns Q, σQ (as propagated) and π."""
    n, m = p.shape
    s_count = m - 1
    n_actions = n // s_count
    c = initial_covariance(p, var_r, cov_scale)
    q = np.zeros(n)
    pi = np.full((s_count, n_actions), 1.0 / n_actions)
    for t in range(1, sweeps + 1):
        sigma = np.sqrt(np.maximum(np.diag(c)[:n], 0.0))
        qu = (q - xi * sigma).reshape(s_count, n_actions)
        for s in range(s_count):
            a_max = int(np.argmax(qu[s]))
            old = pi[s, a_max]
            diff = min(1.0 / t, 1.0 - old)
            pi[s, a_max] = old + diff
            for a in range(n_actions):
                if a != a_max:
                    pi[s, a] = pi[s, a] * (1.0 - pi[s, a_max]) / (1.0 - old) if old < 1.0 else 0.0
        q = bellman(p, r, pi, q, gamma)
        d = jacobian(p, r, pi, q, gamma)
        c = d @ c @ d.T
    sigma = np.sqrt(np.maximum(np.diag(c)[:n], 0.0))
    return q, sigma, pi
