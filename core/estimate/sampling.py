"""Dense samples of whole MDPs from the posterior that :func:`core.estimate.fit` summarises.

For small MDPs only (tests, calibration studies of the propagated σQ): the output is dense,
``size`` samples of P and of the mean rewards R, each of shape ``(S*A, S+1)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from core.counts import TransitionCounts
from core.errors import EstimationError
from core.estimate.fit import check_models, successor_support
from core.estimate.rewards import RewardModel, RewardPosterior
from core.estimate.transitions import DirichletTransitions, TransitionModel

__all__ = ["MAX_SAMPLE_ELEMENTS", "sample_mdps"]

MAX_SAMPLE_ELEMENTS = 50_000_000
"""Largest ``size * S*A * (S+1)`` that :func:`sample_mdps` accepts (400 MB per array)."""

# Rows and samples are drawn in blocks of about this many elements so that the temporaries
# stay small next to the two output arrays.
_BLOCK_ELEMENTS = 1 << 20


def sample_mdps(
    counts: TransitionCounts,
    transitions: TransitionModel,
    rewards: RewardModel,
    rng: np.random.Generator,
    size: int,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Draw MDPs (P and mean rewards R) from the posterior given the counts.

    Transitions: per row, the Dirichlet posterior ``Dir(α + n_k)`` over the successor support
    (:func:`~core.estimate.successor_support`); an unsupported pair with α > 0 draws from the
    prior ``Dir(α, …, α)``, and with α = 0 it is the certain self-loop that ``fit`` uses.
    Rewards: every (s, a, s') independently from the posterior of its mean reward
    (:meth:`~core.estimate.RewardModel.posterior`): normal for ``NormalRewards`` and
    ``MeanRewards`` (with the variance of the mean), the marginal Student-t of the mean for
    ``NormalGammaRewards``. Where ``fit`` falls back to another variance (the Student-t having
    none), the draw is normal with that variance, so that the samples' first two moments are
    always the ones ``fit`` reports. Unobserved triples (also those with P = 0) and self-loops
    draw from the background distribution.

    Args:
        counts: Transition counts with at least one transition.
        transitions: A :class:`~core.estimate.DirichletTransitions` model.
        rewards: The reward model.
        rng: Source of randomness.
        size: Number of MDPs to draw, ≥ 1.

    Returns:
        ``(P, R)``, both of shape ``(size, S*A, S+1)``; every row of every P sums to 1.

    Raises:
        EstimationError: Frequentist transitions (no posterior), or empty counts.
        ValueError: ``size`` < 1, or the output would exceed :data:`MAX_SAMPLE_ELEMENTS`.
        TypeError: A model is not one of the estimator dataclasses.
    """
    check_models(transitions, rewards)
    if not isinstance(transitions, DirichletTransitions):
        msg = (
            "frequentist transitions have no posterior to sample from; use "
            "DirichletTransitions (alpha=0 gives the posterior whose mean is the frequentist "
            "estimate)"
        )
        raise EstimationError(msg)
    if size < 1:
        msg = f"size must be at least 1, got {size!r}"
        raise ValueError(msg)
    counts.require_data()
    n_pairs, n_cols = counts.n_pairs, counts.n_states + 1
    elements = size * n_pairs * n_cols
    if elements > MAX_SAMPLE_ELEMENTS:
        msg = (
            f"sample_mdps is for small MDPs: size*S*A*(S+1) = {size}*{n_pairs}*{n_cols} = "
            f"{elements} elements exceeds the limit of {MAX_SAMPLE_ELEMENTS}"
        )
        raise ValueError(msg)

    support = transitions.alpha * successor_support(counts)
    loop = transitions.self_loops(counts)
    posterior = rewards.posterior(counts)
    entry_rows = counts.rows()
    p_out = np.empty((size, n_pairs, n_cols))
    r_out = np.empty((size, n_pairs, n_cols))
    # Blocking over rows too keeps the temporaries small even for one sample of a large MDP.
    row_block = max(1, _BLOCK_ELEMENTS // n_cols)
    for r0 in range(0, n_pairs, row_block):
        r1 = min(n_pairs, r0 + row_block)
        e0, e1 = int(counts.indptr[r0]), int(counts.indptr[r1])
        local_rows, cols = entry_rows[e0:e1] - r0, counts.indices[e0:e1]
        concentration = np.tile(support, (r1 - r0, 1))
        concentration[local_rows, cols] += counts.count[e0:e1]
        loop_rows = np.flatnonzero(loop[r0:r1])
        loop_cols = (loop_rows + r0) // counts.n_actions
        entries = RewardPosterior(
            posterior.mean[e0:e1],
            posterior.var[e0:e1],
            posterior.dof[e0:e1],
            posterior.background_mean,
            posterior.background_var,
            posterior.background_dof,
        )
        sample_block = max(1, _BLOCK_ELEMENTS // ((r1 - r0) * n_cols))
        for s0 in range(0, size, sample_block):
            s1 = min(size, s0 + sample_block)
            p = _dirichlet_rows(rng, concentration, s1 - s0)
            p[:, loop_rows, :] = 0.0
            p[:, loop_rows, loop_cols] = 1.0
            p_out[s0:s1, r0:r1] = p
            r_out[s0:s1, r0:r1] = _rewards(rng, entries, local_rows, cols, p.shape)
    return p_out, r_out


def _dirichlet_rows(
    rng: np.random.Generator, concentration: NDArray[np.float64], size: int
) -> NDArray[np.float64]:
    """Rows drawn from ``Dir(concentration[r])``, shape ``(size, n_rows, n_cols)``.

    Zero concentration means zero probability; an all-zero row comes back all zero (the
    caller overwrites those self-loop rows). The draws are normalised Gamma variates taken in
    log space, ``log G = log G' + log(U)/c`` with ``G' ~ Gamma(c + 1)`` and ``U`` uniform
    (Marsaglia & Tsang's boost for c < 1, exact for every c > 0), so that small
    concentrations (α = 0.01, say) never underflow to an all-zero row.
    """
    positive = concentration > 0
    c = concentration[positive]
    log_g = np.full((size, *concentration.shape), -np.inf)
    u = 1.0 - rng.random((size, c.size))  # in (0, 1]: log(u) is finite
    log_g[:, positive] = np.log(rng.gamma(c + 1.0, size=(size, c.size))) + np.log(u) / c
    row_max = log_g.max(axis=2, keepdims=True)
    row_max[~np.isfinite(row_max)] = 0.0
    g = np.exp(log_g - row_max)
    total = g.sum(axis=2, keepdims=True)
    p: NDArray[np.float64] = np.zeros_like(g)
    np.divide(g, total, out=p, where=total > 0)
    return p


def _rewards(
    rng: np.random.Generator,
    posterior: RewardPosterior,
    rows: NDArray[np.int64],
    cols: NDArray[np.int64],
    shape: tuple[int, ...],
) -> NDArray[np.float64]:
    """Mean rewards of a block, shape ``(size, n_rows, n_cols)``; observed at (rows, cols)."""
    size, n_rows, n_cols = shape
    out = _draw(
        rng,
        np.array([posterior.background_mean]),
        np.array([posterior.background_var]),
        np.array([posterior.background_dof]),
        (size, n_rows * n_cols),
    ).reshape(shape)
    out[:, rows, cols] = _draw(rng, posterior.mean, posterior.var, posterior.dof, (size, rows.size))
    return out


def _draw(
    rng: np.random.Generator,
    mean: NDArray[np.float64],
    var: NDArray[np.float64],
    dof: NDArray[np.float64],
    shape: tuple[int, int],
) -> NDArray[np.float64]:
    """Normal (``dof`` inf) or Student-t draws with the given means and variances."""
    z = rng.standard_normal(shape)
    dof = np.broadcast_to(dof, shape[1:])
    student = np.isfinite(dof)
    if np.any(student):
        nu = dof[student]
        t = rng.standard_t(nu, size=(shape[0], nu.size))
        # A Student-t with ν > 2 has variance ν/(ν − 2); rescale it to unit variance.
        z[:, student] = t * np.sqrt((nu - 2.0) / nu)
    return mean + np.sqrt(var) * z
