import re
import tracemalloc
from collections.abc import Callable, Sequence

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from core import Estimate, EstimationError, SparseRankOne, TransitionCounts
from core.estimate import (
    DirichletTransitions,
    FrequentistTransitions,
    MeanRewards,
    NormalGammaRewards,
    NormalRewards,
    fit,
)
from tests.core._dense_reference import Transition, dense_reference

TOL = 1e-12


def _counts(transitions: Sequence[Transition], n_states: int, n_actions: int) -> TransitionCounts:
    s, a, ns, r, term = (list(col) for col in zip(*transitions, strict=True))
    return TransitionCounts.from_transitions(
        s, a, ns, r, term, n_states=n_states, n_actions=n_actions
    )


# S = 4, A = 2. Pairs with N = 0, N = 1 (also onto their own cell), N = 2 with a constant
# reward group, groups of n = 1, 2, 3, and (in the terminal variant) terminal transitions.
_RICH = [
    (0, 0, 1, 1.0, False),
    (0, 0, 1, 2.0, False),
    (0, 0, 1, 0.5, False),
    (0, 0, 2, 3.0, False),
    (0, 0, 3, -1.0, True),
    (0, 1, 0, 0.7, False),
    (1, 0, 1, 1.0, False),
    (1, 0, 1, 1.0, False),
    (1, 0, 3, 0.2, False),
    (1, 0, 3, 0.4, False),
    (2, 0, 2, 5.0, False),
    (2, 1, 0, 0.1, False),
    (2, 1, 1, -0.3, False),
    (2, 1, 1, 0.8, False),
    (2, 1, 2, 1.5, False),
    (2, 1, 3, 2.5, False),
    (3, 1, 0, 2.0, True),
    (3, 1, 0, 3.0, True),
]
DATASETS = {
    "rich, with terminal transitions": (_RICH, 4, 2),
    "rich, never terminating": ([(s, a, ns, r, False) for s, a, ns, r, _ in _RICH], 4, 2),
    "only groups of one transition": (
        [(0, 0, 1, 1.0, False), (0, 1, 2, -2.0, True), (2, 1, 0, 4.0, False)],
        3,
        2,
    ),
    "a single transition": ([(1, 0, 0, 2.5, False)], 2, 1),
}
TRANSITION_MODELS = [
    DirichletTransitions(0.0),
    DirichletTransitions(0.3),
    DirichletTransitions(1.0),
    FrequentistTransitions(),
]
REWARD_MODELS = [
    MeanRewards(),
    NormalRewards(noise_sd=0.8, prior_mean=0.3, prior_sd=2.0),
    NormalGammaRewards(),
    NormalGammaRewards(mu0=0.5, kappa0=2.0, alpha0=3.0, beta0=1.5),
    NormalGammaRewards(mu0=1.0, kappa0=1.0, alpha0=0.5, beta0=1.0),
]


def _operators(est: Estimate) -> dict[str, SparseRankOne]:
    return {"P": est.P, "PR": est.PR, "P2": est.P2, "P2R": est.P2R}


def _reductions(est: Estimate) -> dict[str, np.ndarray]:
    return {
        "r_mean": est.r_mean,
        "r2_mean": est.r2_mean,
        "p2r2": est.p2r2,
        "p2_var_r": est.p2_var_r,
        "cov_scale": est.cov_scale,
        "visits": est.visits,
    }


def _assert_matches_reference(est: Estimate, ref: Estimate) -> None:
    assert (est.n_states, est.n_actions) == (ref.n_states, ref.n_actions)
    for name, op in _operators(est).items():
        np.testing.assert_allclose(
            op.toarray(), _operators(ref)[name].toarray(), rtol=TOL, atol=TOL, err_msg=name
        )
    for name, values in _reductions(est).items():
        np.testing.assert_allclose(values, _reductions(ref)[name], rtol=TOL, atol=TOL, err_msg=name)
    np.testing.assert_array_equal(est.supported, ref.supported)


def _assert_invariants(est: Estimate) -> None:
    for name, op in _operators(est).items():
        for part in (op.sparse.data, op.row_weight, op.col_support):
            assert np.all(np.isfinite(part)), name
        # The solvers rely on a canonical layout (sorted, no repeated column in a row).
        assert op.sparse.has_canonical_format, name
    for name, values in _reductions(est).items():
        assert np.all(np.isfinite(values)), name
    p = est.P.toarray()
    assert p.min() >= -TOL
    np.testing.assert_allclose(p.sum(axis=1), 1.0, rtol=0, atol=TOL)
    assert np.all(est.cov_scale >= 0)
    assert np.all(est.p2_var_r >= 0)


@pytest.mark.parametrize("rewards", REWARD_MODELS, ids=repr)
@pytest.mark.parametrize("transitions", TRANSITION_MODELS, ids=repr)
@pytest.mark.parametrize("dataset", list(DATASETS))
def test_fit_agrees_field_by_field_with_the_dense_reference(
    dataset: str,
    transitions: DirichletTransitions | FrequentistTransitions,
    rewards: MeanRewards | NormalRewards | NormalGammaRewards,
) -> None:
    data, n_states, n_actions = DATASETS[dataset]
    est = fit(_counts(data, n_states, n_actions), transitions, rewards)
    _assert_matches_reference(est, dense_reference(data, n_states, n_actions, transitions, rewards))
    _assert_invariants(est)


@st.composite
def _random_logs(draw: st.DrawFn) -> tuple[list[Transition], int, int]:
    n_states = draw(st.integers(1, 4))
    n_actions = draw(st.integers(1, 3))
    transition = st.tuples(
        st.integers(0, n_states - 1),
        st.integers(0, n_actions - 1),
        st.integers(0, n_states - 1),
        st.sampled_from([-2.0, -0.5, 0.0, 0.25, 1.0, 3.0]),
        st.booleans() if draw(st.booleans()) else st.just(False),
    )
    return draw(st.lists(transition, min_size=1, max_size=25)), n_states, n_actions


@settings(max_examples=80, deadline=None)
@given(
    log=_random_logs(),
    transitions=st.sampled_from([*TRANSITION_MODELS, DirichletTransitions(2.5)]),
    rewards=st.sampled_from(REWARD_MODELS),
)
def test_fit_on_random_counts_is_finite_normalised_and_matches_the_reference(
    log: tuple[list[Transition], int, int],
    transitions: DirichletTransitions | FrequentistTransitions,
    rewards: MeanRewards | NormalRewards | NormalGammaRewards,
) -> None:
    data, n_states, n_actions = log
    est = fit(_counts(data, n_states, n_actions), transitions, rewards)
    _assert_invariants(est)
    _assert_matches_reference(est, dense_reference(data, n_states, n_actions, transitions, rewards))


def _table1_counts() -> TransitionCounts:
    # docs/decisions.md#d13: the ten transitions (s_t, a_t, r_t, s_t+1) of eqs. 32–34;
    # state 1 → 0, a1 → 0.
    s = [0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1]
    a = [0, 0, 1, 1, 0, 0, 0, 1, 1, 1]
    r = [1.35, 1, 1, 1, 1, 1, 0, 0, 1, -1]
    return TransitionCounts.from_transitions(
        s[:-1], a, s[1:], r, [False] * 10, n_states=2, n_actions=2
    )


def test_table1_posterior_matches_hand_computed_numbers() -> None:
    est = fit(_table1_counts(), DirichletTransitions(1.0), NormalRewards(1.0, 0.0, 1.0))
    p = est.P.toarray()
    # Rows (1,a1), (1,a2), (2,a1), (2,a2); the terminal column gets nothing (no episode ends).
    np.testing.assert_allclose(
        p, [[3 / 5, 2 / 5, 0], [3 / 4, 1 / 4, 0], [1 / 4, 3 / 4, 0], [1 / 5, 4 / 5, 0]]
    )
    np.testing.assert_allclose(est.cov_scale, [1 / 6, 1 / 5, 1 / 5, 1 / 6])
    r = est.PR.toarray()[:, :2] / p[:, :2]
    # Posterior mean of R with σ₀ = 1 and prior N(0, 1): Σr / (n + 1); unobserved: 0.
    np.testing.assert_allclose(
        r, [[(1.35 + 1) / 3, 1 / 2], [2 / 3, 0], [0, (1 + 0) / 3], [0, (0 + 1 - 1) / 4]]
    )
    np.testing.assert_allclose(est.r_mean[0], 3 / 5 * 2.35 / 3 + 2 / 5 * 1 / 2)
    # Σ p² σR², with σR² = 1/(n + 1) for observed successors and 1 (the prior) otherwise.
    np.testing.assert_allclose(
        est.p2_var_r,
        [
            (3 / 5) ** 2 / 3 + (2 / 5) ** 2 / 2,
            (3 / 4) ** 2 / 3 + (1 / 4) ** 2 * 1,
            (1 / 4) ** 2 * 1 + (3 / 4) ** 2 / 3,
            (1 / 5) ** 2 * 1 + (4 / 5) ** 2 / 4,
        ],
    )
    np.testing.assert_array_equal(est.visits, [3, 2, 2, 3])
    assert est.supported.all()


def test_table1_expectation_optimal_value_is_the_papers_0_421_at_gamma_0_975() -> None:
    # Plain value iteration on the fitted means (docs/decisions.md#d13: the ξ = 0 row pins
    # γ ≈ 0.975 and the performance column is (1 − γ)·V(state 1)); the paper prints 0.421 with
    # π = a1, a1.
    est = fit(_table1_counts(), DirichletTransitions(1.0), NormalRewards(1.0, 0.0, 1.0))
    gamma = 0.975
    p = est.P.toarray()[:, :2]
    q = np.zeros(4)
    for _ in range(5000):
        q = est.r_mean + gamma * p @ q.reshape(2, 2).max(axis=1)
    np.testing.assert_array_equal(q.reshape(2, 2).argmax(axis=1), [0, 0])
    assert abs((1 - gamma) * q.reshape(2, 2).max(axis=1)[0] - 0.421) < 5e-4


def test_a_log_that_never_terminates_gives_the_terminal_state_no_prior_mass() -> None:
    data = [(0, 0, 1, 1.0, False)]
    est = fit(_counts(data, 2, 1), DirichletTransitions(1.0), MeanRewards())
    np.testing.assert_allclose(est.P.toarray(), [[1 / 3, 2 / 3, 0], [1 / 2, 1 / 2, 0]])
    terminating = fit(
        _counts([*data, (1, 0, 0, 0.0, True)], 2, 1), DirichletTransitions(1.0), MeanRewards()
    )
    np.testing.assert_allclose(
        terminating.P.toarray(), [[1 / 4, 2 / 4, 1 / 4], [1 / 4, 1 / 4, 2 / 4]]
    )


def test_an_unvisited_pair_takes_the_uniform_prior_when_alpha_is_positive() -> None:
    data = [(0, 0, 1, 2.0, False), (0, 0, 1, 4.0, False)]
    est = fit(_counts(data, 3, 2), DirichletTransitions(0.5), MeanRewards())
    # Row (2, a1) is unvisited: uniform over the three cells, at the mean of all rewards (3)
    # with the sample variance of all rewards (2) per successor.
    np.testing.assert_allclose(est.P.toarray()[5], [1 / 3, 1 / 3, 1 / 3, 0])
    np.testing.assert_allclose(est.r_mean[5], 3.0)
    np.testing.assert_allclose(est.p2_var_r[5], 3 * (1 / 3) ** 2 * 2.0)
    np.testing.assert_allclose(est.cov_scale[5], 1 / (1.5 + 1))
    assert not est.supported[5]
    assert est.supported[0]


@pytest.mark.parametrize("transitions", [DirichletTransitions(0.0), FrequentistTransitions()])
def test_a_pair_without_posterior_is_a_certain_self_loop_at_the_fallback_reward(
    transitions: DirichletTransitions | FrequentistTransitions,
) -> None:
    # Pair (1, a0) is unvisited; with α = 0 or frequentist it stays in cell 1 for ever.
    data = [(0, 0, 1, 2.0, False), (0, 0, 1, 4.0, False), (0, 0, 0, 6.0, False)]
    est = fit(_counts(data, 2, 1), transitions, NormalRewards(1.0, prior_mean=-1, prior_sd=3))
    np.testing.assert_array_equal(est.P.toarray()[1], [0, 1, 0])
    assert est.cov_scale[1] == 0
    assert est.r_mean[1] == -1
    assert est.r2_mean[1] == 1
    assert est.p2_var_r[1] == 9
    assert not est.supported[1]


def test_a_frequentist_pair_seen_once_ignores_its_single_observation() -> None:
    data = [(0, 0, 1, 10.0, False), (1, 0, 0, 2.0, False), (1, 0, 0, 4.0, False)]
    est = fit(_counts(data, 2, 1), FrequentistTransitions(), MeanRewards())
    # Row 0 (one transition 0 → 1 at reward 10) becomes a self-loop in cell 0 at the mean of
    # all rewards, 16/3, with their sample variance.
    np.testing.assert_array_equal(est.P.toarray()[0], [1, 0, 0])
    np.testing.assert_allclose(est.r_mean[0], 16 / 3)
    np.testing.assert_allclose(est.p2_var_r[0], np.var([10.0, 2.0, 4.0], ddof=1))
    assert not est.supported[0]
    assert est.visits[0] == 1
    np.testing.assert_allclose(est.cov_scale, [0, 1])


def test_mean_rewards_give_a_single_reward_the_pooled_within_group_variance() -> None:
    # Groups: (0→0) n = 3 rewards 1, 2, 3 (ss = 2); (0→1) n = 2 rewards 0, 4 (ss = 8);
    # (0→2) n = 1. Pooled within-group variance (2 + 8) / (2 + 1).
    data = [(0, 0, 0, x, False) for x in (1.0, 2.0, 3.0)]
    data += [(0, 0, 1, 0.0, False), (0, 0, 1, 4.0, False), (0, 0, 2, 9.0, False)]
    est = fit(_counts(data, 3, 1), DirichletTransitions(0.0), MeanRewards())
    p = np.array([3, 2, 1]) / 6
    var_of_mean = np.array([(2 / 3) / 2, 4 / 1, 10 / 3])  # Var_ML/(n − 1), Var_ML/(n − 1), σ²_w
    np.testing.assert_allclose(est.p2_var_r[0], np.sum(p**2 * var_of_mean))
    np.testing.assert_allclose(est.r_mean[0], np.sum(p * [2, 2, 9]))


def test_normal_gamma_with_the_uninformed_prior_uses_the_student_t_variance_from_three() -> None:
    # n = 3 rewards 1, 2, 6: αn = 3/2, κn = 3, βn = ss/2 = 7, var = βn/((αn − 1) κn) = 14/3.
    data = [(0, 0, 0, x, False) for x in (1.0, 2.0, 6.0)]
    est = fit(_counts(data, 1, 1), DirichletTransitions(0.0), NormalGammaRewards())
    np.testing.assert_allclose(est.r_mean, [3.0])
    np.testing.assert_allclose(est.p2_var_r, [14 / 3])
    # n = 2 rewards 1, 3: αn = 1, no finite variance; the sample-mean variance ss/n/(n − 1) = 1.
    pair = [(0, 0, 0, 1.0, False), (0, 0, 0, 3.0, False)]
    est2 = fit(_counts(pair, 1, 1), DirichletTransitions(0.0), NormalGammaRewards())
    np.testing.assert_allclose(est2.p2_var_r, [1.0])


def test_fit_keeps_the_sparse_parts_at_the_size_of_the_counts_for_a_large_grid() -> None:
    n_states, n_actions, n = 100_000, 5, 1_000_000
    rng = np.random.default_rng(7)
    counts = TransitionCounts.from_transitions(
        rng.integers(0, n_states, n),
        rng.integers(0, n_actions, n),
        rng.integers(0, n_states, n),
        rng.normal(size=n),
        rng.random(n) < 0.01,
        n_states=n_states,
        n_actions=n_actions,
    )
    unvisited = int(np.sum(counts.pair_counts() == 0))
    cases: list[
        tuple[DirichletTransitions | FrequentistTransitions, MeanRewards | NormalRewards, int]
    ] = [
        (DirichletTransitions(1.0), NormalRewards(1.0), 0),
        (FrequentistTransitions(), MeanRewards(), int(np.sum(counts.pair_counts() < 2))),
    ]
    for transitions, rewards, n_loops in cases:
        tracemalloc.start()
        est = fit(counts, transitions, rewards)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        # A dense (S·A, S+1) array would be 400 GB; the fit must stay near the counts' size
        # (10⁶ entries, 5·10⁵ rows): at most 40 floats per entry and row, the result included.
        assert peak < 40 * (counts.nnz + counts.n_pairs) * 8
        for op in _operators(est).values():
            assert op.sparse.nnz <= counts.nnz + n_loops
            assert op.shape == (n_states * n_actions, n_states + 1)
        np.testing.assert_allclose(est.P.matvec(np.ones(n_states + 1)), 1.0, atol=TOL)
        assert np.all(np.isfinite(est.p2_var_r))
    assert unvisited > 0  # the grid is large enough to leave pairs unvisited


def test_description_names_both_models() -> None:
    counts = _table1_counts()
    assert (
        fit(counts, DirichletTransitions(1.0), NormalRewards(1.0, 0.0, 1.0)).description
        == "Dirichlet(α=1) transitions, normal rewards (σ₀=1, prior N(0, 1²))"
    )
    assert (
        fit(counts, FrequentistTransitions(), MeanRewards()).description
        == "frequentist transitions, sample-mean rewards"
    )
    assert (
        fit(counts, DirichletTransitions(0.25), NormalGammaRewards()).description
        == "Dirichlet(α=0.25) transitions, normal-gamma rewards (μ₀=0, κ₀=0, α₀=0, β₀=0)"
    )


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: DirichletTransitions(-0.5), "alpha must be a finite number ≥ 0, got -0.5"),
        (lambda: DirichletTransitions(float("inf")), "alpha must be a finite number ≥ 0, got inf"),
        (lambda: NormalRewards(0.0), "noise_sd must be a finite number > 0, got 0.0"),
        (
            lambda: NormalRewards(1.0, prior_mean=float("nan")),
            "prior_mean must be a finite number, got nan",
        ),
        (
            lambda: NormalRewards(1.0, prior_sd=-1.0),
            "prior_sd must be a finite number > 0, got -1.0",
        ),
        (lambda: NormalGammaRewards(mu0=float("-inf")), "mu0 must be a finite number, got -inf"),
        (lambda: NormalGammaRewards(kappa0=-1.0), "kappa0 must be a finite number ≥ 0, got -1.0"),
        (lambda: NormalGammaRewards(alpha0=-2.0), "alpha0 must be a finite number ≥ 0, got -2.0"),
        (
            lambda: NormalGammaRewards(beta0=float("nan")),
            "beta0 must be a finite number ≥ 0, got nan",
        ),
    ],
)
def test_estimator_choices_reject_invalid_arguments_with_the_value(
    build: Callable[[], object], message: str
) -> None:
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        build()


def test_fit_refuses_empty_counts() -> None:
    message = "the log holds no transition to estimate from (every row was dropped or empty)"
    with pytest.raises(EstimationError, match=f"^{re.escape(message)}$"):
        fit(TransitionCounts.empty(3, 2), DirichletTransitions(), MeanRewards())


def test_fit_refuses_models_that_are_not_estimator_choices() -> None:
    counts = _table1_counts()
    message = "transitions must be DirichletTransitions or FrequentistTransitions, got 'dirichlet'"
    with pytest.raises(TypeError, match=f"^{re.escape(message)}$"):
        fit(counts, "dirichlet", MeanRewards())  # type: ignore[arg-type]
    message = (
        "rewards must be MeanRewards, NormalRewards or NormalGammaRewards, got "
        "DirichletTransitions(alpha=1.0)"
    )
    with pytest.raises(TypeError, match=f"^{re.escape(message)}$"):
        fit(counts, DirichletTransitions(), DirichletTransitions())  # type: ignore[arg-type]


def test_an_operator_from_any_csr_array_is_canonical_and_keeps_its_matrix() -> None:
    # Unsorted columns and a repeated entry (row 0, column 2 twice).
    sparse = sp.csr_array(
        (np.array([0.5, 0.25, 0.25, 1.0]), np.array([2, 0, 2, 1]), np.array([0, 3, 4])),
        shape=(2, 3),
    )
    weight, support = np.array([0.1, 0.0]), np.array([1.0, 1.0, 0.0])
    op = SparseRankOne.from_sparse(sparse, weight, support)
    assert op.sparse.has_canonical_format
    np.testing.assert_array_equal(op.indices, [0, 2, 1])
    dense = np.array([[0.25, 0.0, 0.75], [0.0, 1.0, 0.0]]) + np.outer(weight, support)
    np.testing.assert_array_equal(op.toarray(), dense)
    x = np.array([1.0, 2.0, 3.0])
    np.testing.assert_allclose(op.matvec(x), dense @ x, rtol=1e-15)
    assert sparse.indices.tolist() == [2, 0, 2, 1]  # the argument is left as it was
