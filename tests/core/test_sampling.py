import re

import numpy as np
import pytest

from core import Estimate, EstimationError, TransitionCounts
from core.estimate import (
    DirichletTransitions,
    FrequentistTransitions,
    MeanRewards,
    NormalGammaRewards,
    NormalRewards,
    fit,
    sample_mdps,
    sampling,
)

N_SAMPLES = 20_000
Z = 5.0  # Monte Carlo tolerance in standard errors (several hundred checks per run)


def _counts(*, terminal: bool = True) -> TransitionCounts:
    # S = 3, A = 2; successor 3 is the terminal state (cell 0 in the never-ending variant).
    # Row 3 = (1, a1) and row 5 = (2, a1) are unvisited; the groups have n = 1 .. 6 so every
    # reward rule (and the Student-t) is used.
    rows = {0: [0] * 6 + [1] * 3 + [3], 1: [2, 2, 0], 2: [1] * 5 + [3] * 2, 4: [2]}
    s, a, ns, term = [], [], [], []
    for row, successors in rows.items():
        for k in successors:
            s.append(row // 2)
            a.append(row % 2)
            ns.append(0 if k == 3 else k)
            term.append(k == 3 and terminal)
    rewards = np.random.default_rng(3).normal(1.0, 0.7, len(s))
    return TransitionCounts.from_transitions(s, a, ns, rewards, term, n_states=3, n_actions=2)


def _robust_se_of_variance(x: np.ndarray) -> np.ndarray:
    """Standard error of the sample variance along axis 0, from the fourth central moment."""
    d = x - x.mean(axis=0)
    m2, m4 = (d**2).mean(axis=0), (d**4).mean(axis=0)
    return np.asarray(np.sqrt(np.maximum(m4 - m2**2, 0.0) / x.shape[0]))


def _check_moments(p: np.ndarray, r: np.ndarray, est: Estimate) -> None:
    p_fit = est.P.toarray()
    # Means of P, entry by entry, within Z standard errors of a Monte Carlo mean.
    se_p = p.std(axis=0) / np.sqrt(p.shape[0])
    assert np.all(np.abs(p.mean(axis=0) - p_fit) <= Z * se_p + 1e-12)
    # Var(Σ p_k x_k) against cov_scale·(Σ p x² − (Σ p x)²), for a fixed vector x.
    x = np.array([1.0, -2.0, 0.5, 3.0])
    px = p @ x
    expected = est.cov_scale * (p_fit @ x**2 - (p_fit @ x) ** 2)
    assert np.all(np.abs(px.var(axis=0) - expected) <= Z * _robust_se_of_variance(px) + 1e-12)
    # Means of R where P > 0, against R = PR / P of the fit.
    observed = p_fit > 0
    r_fit = est.PR.toarray()[observed] / p_fit[observed]
    se_r = r.std(axis=0)[observed] / np.sqrt(r.shape[0])
    assert np.all(np.abs(r.mean(axis=0)[observed] - r_fit) <= Z * se_r + 1e-12)
    # Var(Σ p̄_k R_k) for the fitted p̄ is Σ p̄² σR² = p2_var_r (rewards independent).
    pr = np.einsum("nrk,rk->nr", r, p_fit)
    assert np.all(np.abs(pr.var(axis=0) - est.p2_var_r) <= Z * _robust_se_of_variance(pr) + 1e-12)


@pytest.mark.parametrize(
    "rewards",
    [
        NormalRewards(0.7, prior_mean=0.5, prior_sd=1.5),
        MeanRewards(),
        NormalGammaRewards(mu0=1.0, kappa0=1.0, alpha0=3.0, beta0=2.0),
        NormalGammaRewards(),
    ],
    ids=repr,
)
@pytest.mark.parametrize("alpha", [0.0, 0.5])
@pytest.mark.parametrize("terminal", [True, False], ids=["terminating", "never-ending"])
def test_posterior_samples_have_the_means_and_variances_that_fit_reports(
    terminal: bool, alpha: float, rewards: MeanRewards | NormalRewards | NormalGammaRewards
) -> None:
    counts = _counts(terminal=terminal)
    assert counts.has_terminal == terminal
    transitions = DirichletTransitions(alpha)
    p, r = sample_mdps(counts, transitions, rewards, np.random.default_rng(11), N_SAMPLES)
    assert p.shape == r.shape == (N_SAMPLES, 6, 4)
    np.testing.assert_allclose(p.sum(axis=2), 1.0, rtol=0, atol=1e-12)
    assert p.min() >= 0
    assert np.all(np.isfinite(r))
    _check_moments(p, r, fit(counts, transitions, rewards))


@pytest.mark.parametrize("alpha", [0.0, 0.5])
def test_sampling_in_blocks_of_rows_keeps_every_row_in_its_place(
    alpha: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Ten blocks of 20 rows, one sample per block: rows and entries must line up across
    # blocks. The rewards differ by entry, so a shifted entry would show in the means.
    monkeypatch.setattr(sampling, "_BLOCK_ELEMENTS", 101 * 20)
    rng = np.random.default_rng(4)
    n, size = 300, 200
    counts = TransitionCounts.from_transitions(
        rng.integers(0, 100, n),
        rng.integers(0, 2, n),
        rng.integers(0, 100, n),
        rng.normal(np.arange(n) % 7, 0.1),
        rng.random(n) < 0.05,
        n_states=100,
        n_actions=2,
    )
    rewards = NormalRewards(0.1, prior_mean=-5.0, prior_sd=1.0)
    est = fit(counts, DirichletTransitions(alpha), rewards)
    p, r = sample_mdps(counts, DirichletTransitions(alpha), rewards, rng, size)
    np.testing.assert_allclose(p.sum(axis=2), 1.0, rtol=0, atol=1e-12)
    p_fit = est.P.toarray()
    rows, cols = counts.rows(), counts.indices
    p_obs, p_fit_obs = p[:, rows, cols], p_fit[rows, cols]
    se_p = np.sqrt(est.cov_scale[rows] * p_fit_obs * (1 - p_fit_obs) / size)
    assert np.all(np.abs(p_obs.mean(axis=0) - p_fit_obs) <= Z * se_p + 1e-12)
    r_obs = r[:, rows, cols]
    r_fit = est.PR.toarray()[rows, cols] / p_fit_obs
    assert np.all(np.abs(r_obs.mean(axis=0) - r_fit) <= Z * r_obs.std(axis=0) / np.sqrt(size))
    loops = np.flatnonzero(counts.pair_counts() == 0) if alpha == 0 else np.zeros(0, int)
    assert alpha > 0 or loops.size > 0
    np.testing.assert_array_equal(p[:, loops, loops // 2], 1.0)


def test_unvisited_pairs_without_prior_are_sampled_as_certain_self_loops() -> None:
    p, r = sample_mdps(
        _counts(),
        DirichletTransitions(0.0),
        NormalRewards(1.0, 2.0, 0.5),
        np.random.default_rng(0),
        4000,
    )
    np.testing.assert_array_equal(p[:, 3], np.tile([0.0, 1.0, 0.0, 0.0], (4000, 1)))
    np.testing.assert_array_equal(p[:, 5], np.tile([0.0, 0.0, 1.0, 0.0], (4000, 1)))
    # Their reward is the prior N(2, 0.5²).
    assert abs(r[:, 3, 1].mean() - 2.0) < 5 * 0.5 / np.sqrt(4000)
    assert abs(r[:, 3, 1].std() - 0.5) < 0.05


def test_unvisited_pairs_with_a_prior_are_sampled_from_the_uniform_dirichlet() -> None:
    p, _ = sample_mdps(
        _counts(), DirichletTransitions(1.0), MeanRewards(), np.random.default_rng(1), N_SAMPLES
    )
    # Dir(1, 1, 1, 1) over the three cells and the terminal state: mean 1/4, var 3/80.
    se = np.sqrt(3 / 80 / N_SAMPLES)
    assert np.all(np.abs(p[:, 3].mean(axis=0) - 0.25) < Z * se)
    assert np.all(np.abs(p[:, 3].var(axis=0) - 3 / 80) < 0.004)


def test_tiny_concentrations_never_give_an_empty_row() -> None:
    p, _ = sample_mdps(
        _counts(), DirichletTransitions(1e-4), MeanRewards(), np.random.default_rng(2), 5000
    )
    np.testing.assert_allclose(p.sum(axis=2), 1.0, rtol=0, atol=1e-12)
    # Nearly all prior mass of an unvisited row sits on one successor per draw.
    assert np.mean(p[:, 3].max(axis=1) > 0.99) > 0.99


def test_samples_are_reproducible_from_the_generator_seed() -> None:
    args = (_counts(), DirichletTransitions(0.5), NormalGammaRewards(1.0, 1.0, 3.0, 2.0))
    first = sample_mdps(*args, np.random.default_rng(5), 10)
    second = sample_mdps(*args, np.random.default_rng(5), 10)
    np.testing.assert_array_equal(first[0], second[0])
    np.testing.assert_array_equal(first[1], second[1])
    third = sample_mdps(*args, np.random.default_rng(6), 10)
    assert not np.array_equal(first[0], third[0])


def test_sampling_refuses_frequentist_transitions() -> None:
    message = (
        "frequentist transitions have no posterior to sample from; use DirichletTransitions "
        "(alpha=0 gives the posterior whose mean is the frequentist estimate)"
    )
    with pytest.raises(EstimationError, match=f"^{re.escape(message)}$"):
        sample_mdps(_counts(), FrequentistTransitions(), MeanRewards(), np.random.default_rng(), 1)


def test_sampling_refuses_a_size_below_one() -> None:
    with pytest.raises(ValueError, match=f"^{re.escape('size must be at least 1, got 0')}$"):
        sample_mdps(_counts(), DirichletTransitions(), MeanRewards(), np.random.default_rng(), 0)


def test_sampling_refuses_outputs_beyond_fifty_million_elements() -> None:
    counts = TransitionCounts.from_transitions(
        [0], [0], [1], [1.0], [False], n_states=1000, n_actions=10
    )
    message = (
        "sample_mdps is for small MDPs: size*S*A*(S+1) = 5*10000*1001 = 50050000 elements "
        "exceeds the limit of 50000000"
    )
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        sample_mdps(counts, DirichletTransitions(), MeanRewards(), np.random.default_rng(), 5)


def test_sampling_refuses_empty_counts() -> None:
    message = "the log holds no transition to estimate from (every row was dropped or empty)"
    with pytest.raises(EstimationError, match=f"^{re.escape(message)}$"):
        sample_mdps(
            TransitionCounts.empty(2, 2),
            DirichletTransitions(),
            MeanRewards(),
            np.random.default_rng(),
            1,
        )


def test_sampling_refuses_models_that_are_not_estimator_choices() -> None:
    message = "rewards must be MeanRewards, NormalRewards or NormalGammaRewards, got 'normal'"
    with pytest.raises(TypeError, match=f"^{re.escape(message)}$"):
        sample_mdps(
            _counts(),
            DirichletTransitions(),
            "normal",  # type: ignore[arg-type]
            np.random.default_rng(),
            1,
        )
