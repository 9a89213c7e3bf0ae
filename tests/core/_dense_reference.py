"""An independent dense reference of the estimators, straight from the paper's eqs. 20–24.

Plain Python loops over the raw transitions (not over the sparse counts), dense numpy arrays
of shape (S*A, S+1), and the decisions of ``core/estimate/`` restated from the brief:

- support K: the S cells, plus the terminal state S only if some transition terminated;
- Dirichlet: α_k = α·[k ∈ K] + n_k, p = α_k / Σα_k, cov_scale = 1/(Σα_k + 1) (eqs. 21–22);
- frequentist: p = n_k / N, cov_scale = 1/(N − 1) for N ≥ 2 (eq. 23);
- a pair with no usable posterior (α = 0 and N = 0, or frequentist with N < 2) stays in its
  own cell with probability 1, cov_scale 0, at the background reward and variance;
- rewards per (s, a, s'), with the background (unobserved) reward of each model.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence

import numpy as np

from core import Estimate
from core.estimate import (
    DirichletTransitions,
    FrequentistTransitions,
    MeanRewards,
    NormalGammaRewards,
    NormalRewards,
)

Transition = tuple[int, int, int, float, bool]  # (s, a, s', r, terminated)


def _reward_tables(
    groups: dict[tuple[int, int], list[float]],
    all_rewards: list[float],
    rewards: MeanRewards | NormalRewards | NormalGammaRewards,
) -> tuple[dict[tuple[int, int], tuple[float, float]], float, float]:
    """(mean, variance of the mean) per observed group, and the background (mean, var)."""
    everything = np.array(all_rewards)
    eb_mean = float(np.mean(everything))
    eb_var = float(np.var(everything, ddof=1)) if everything.size >= 2 else 0.0
    big = [np.array(x) for x in groups.values() if len(x) >= 2]
    if big:
        pooled = sum(float(np.sum((x - x.mean()) ** 2)) for x in big) / sum(x.size - 1 for x in big)
    else:
        pooled = eb_var

    def sample_mean(x: np.ndarray) -> tuple[float, float]:
        if x.size >= 2:
            return float(x.mean()), float(np.var(x)) / (x.size - 1)  # eq. 24, ML variance
        return float(x.mean()), pooled

    table: dict[tuple[int, int], tuple[float, float]] = {}
    for key, values in groups.items():
        x = np.array(values)
        n = x.size
        if isinstance(rewards, MeanRewards):
            table[key] = sample_mean(x)
        elif isinstance(rewards, NormalRewards):
            precision = 1 / rewards.prior_sd**2 + n / rewards.noise_sd**2
            mean = (rewards.prior_mean / rewards.prior_sd**2 + x.sum() / rewards.noise_sd**2) / (
                precision
            )
            table[key] = (float(mean), 1 / precision)
        else:
            kappa = rewards.kappa0 + n
            mu = (rewards.kappa0 * rewards.mu0 + n * x.mean()) / kappa
            alpha = rewards.alpha0 + n / 2
            beta = (
                rewards.beta0
                + 0.5 * float(np.sum((x - x.mean()) ** 2))
                + rewards.kappa0 * n * (x.mean() - rewards.mu0) ** 2 / (2 * kappa)
            )
            if alpha > 1:
                table[key] = (float(mu), beta / ((alpha - 1) * kappa))
            else:
                table[key] = (float(mu), sample_mean(x)[1])
    if isinstance(rewards, NormalRewards):
        background = (rewards.prior_mean, rewards.prior_sd**2)
    elif isinstance(rewards, NormalGammaRewards) and rewards.alpha0 > 1 and rewards.kappa0 > 0:
        background = (rewards.mu0, rewards.beta0 / ((rewards.alpha0 - 1) * rewards.kappa0))
    else:
        background = (eb_mean, eb_var)
    return table, background[0], background[1]


def dense_reference(
    transitions: Sequence[Transition],
    n_states: int,
    n_actions: int,
    model: DirichletTransitions | FrequentistTransitions,
    rewards: MeanRewards | NormalRewards | NormalGammaRewards,
) -> Estimate:
    """The estimate of ``fit`` computed densely, as ``Estimate.from_dense`` of dense arrays."""
    S, A = n_states, n_actions
    groups: dict[tuple[int, int], list[float]] = defaultdict(list)
    for s, a, s_next, reward, terminated in transitions:
        groups[(s * A + a, S if terminated else s_next)].append(reward)
    has_terminal = any(t[4] for t in transitions)
    support = [k for k in range(S + 1) if k < S or has_terminal]
    table, bg_mean, bg_var = _reward_tables(groups, [t[3] for t in transitions], rewards)

    p = np.zeros((S * A, S + 1))
    r = np.full((S * A, S + 1), bg_mean)
    var = np.full((S * A, S + 1), bg_var)
    cov = np.zeros(S * A)
    visits = np.zeros(S * A)
    supported = np.zeros(S * A, dtype=bool)
    for row in range(S * A):
        n = np.zeros(S + 1)
        for k in range(S + 1):
            n[k] = len(groups.get((row, k), []))
            if (row, k) in table:
                r[row, k], var[row, k] = table[(row, k)]
        total = n.sum()
        visits[row] = total
        if isinstance(model, DirichletTransitions):
            supported[row] = total >= 1
            if total >= 1 or model.alpha > 0:
                alpha_post = n.copy()
                for k in support:
                    alpha_post[k] += model.alpha
                p[row] = alpha_post / alpha_post.sum()
                cov[row] = 1 / (alpha_post.sum() + 1)
                continue
        else:
            supported[row] = total >= 2
            if total >= 2:
                p[row] = n / total
                cov[row] = 1 / (total - 1)
                continue
        own_cell = row // A
        p[row, own_cell] = 1.0
        r[row, own_cell], var[row, own_cell] = bg_mean, bg_var
    return Estimate.from_dense(
        p, r, var, cov, n_actions=A, visits=visits, supported=supported, description="reference"
    )
