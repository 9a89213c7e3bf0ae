"""The paper's Table 1 data set (section 8.1, eqs. 32–34) as counts and a fitted estimate."""

from __future__ import annotations

import numpy as np

from core.counts import TransitionCounts
from core.estimate import DirichletTransitions, Estimate, NormalRewards, fit

GAMMA = 0.975  # pinned by the ξ = 0 row (docs/decisions.md#d13)

# ξ: (π(1,1), π(1,2), π(2,1), π(2,2), percentile performance), OCR damage repaired as in
# docs/decisions.md#d13 (the row printed "71" is ξ = −1; π(1,1) restored in rows −1 and −3).
TABLE_1 = {
    4.0: (0.57, 0.43, 0.52, 0.48, -0.663),
    3.0: (0.58, 0.42, 0.55, 0.45, -0.409),
    2.0: (0.59, 0.41, 0.60, 0.40, -0.161),
    1.0: (0.61, 0.39, 0.78, 0.22, 0.106),
    2.0 / 3.0: (0.67, 0.33, 1.0, 0.0, 0.202),
    0.0: (1.0, 0.0, 1.0, 0.0, 0.421),
    -2.0 / 3.0: (1.0, 0.0, 1.0, 0.0, 0.651),
    -1.0: (1.0, 0.0, 1.0, 0.0, 0.762),
    -2.0: (1.0, 0.0, 1.0, 0.0, 1.103),
    -3.0: (0.0, 1.0, 1.0, 0.0, 1.429),
    -4.0: (0.0, 1.0, 1.0, 0.0, 1.778),
}


def table1_counts() -> TransitionCounts:
    """The ten transitions (s_t, a_t, r_t, s_{t+1}), states and actions 0-based."""
    states = [0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1]
    actions = [0, 0, 1, 1, 0, 0, 0, 1, 1, 1]
    rewards = [1.35, 1, 1, 1, 1, 1, 0, 0, 1, -1]
    return TransitionCounts.from_transitions(
        states[:-1], actions, states[1:], rewards, [False] * 10, n_states=2, n_actions=2
    )


def table1_estimate() -> Estimate:
    """Beta(1, 1) transitions; rewards per (s, a, s') normal, σ₀ = 1, prior N(0, 1)."""
    return fit(table1_counts(), DirichletTransitions(1.0), NormalRewards(1.0, 0.0, 1.0))


def table1_dense() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The same posterior as dense ``(p, r, var_r, cov_scale)`` for the literal Algorithm 1.

    Normal reward posterior with σ₀ = 1 and prior N(0, 1): mean Σr / (n + 1), variance
    1 / (n + 1) per (s, a, s'); the terminal column has no mass.
    """
    counts = table1_counts()
    n = np.zeros((4, 3))
    total = np.zeros((4, 3))
    n[counts.rows(), counts.indices] = counts.count
    total[counts.rows(), counts.indices] = counts.reward_sum
    alpha = np.array([1.0, 1.0, 0.0])
    p = (n + alpha) / (n + alpha).sum(axis=1, keepdims=True)
    r = total / (n + 1.0)
    var_r = np.where(alpha > 0, 1.0 / (n + 1.0), 0.0)
    cov_scale = 1.0 / ((n + alpha).sum(axis=1) + 1.0)
    return p, r, var_r, cov_scale
