import re
from collections import Counter

import numpy as np
import pytest
from scipy import stats

from core.simulators import Bandit, RiverSwim, Simulator, Trap, TwoStateMDP, table1_transitions
from core.simulators._tabular import TabularSimulator
from core.simulators.riverswim import LEFT, RIGHT
from core.simulators.trap import DOWN, UP
from core.simulators.trap import LEFT as T_LEFT
from core.simulators.trap import RIGHT as T_RIGHT

GAMMA = 0.95
# Chi-square tests use a 1e-4 upper quantile: with a fixed seed they are deterministic, and a
# wrong probability of 0.01 or more over 20 000 draws lands far beyond it.
ALPHA = 1e-4


def _simulators() -> list[Simulator]:
    rng = np.random.default_rng(3)
    return [
        RiverSwim(),
        Trap(),
        Bandit([0.2, 0.7], rewards="bernoulli"),
        Bandit.sample_prior(rng),
        TwoStateMDP.sample_prior(rng),
    ]


SIMULATORS = _simulators()
IDS = ["riverswim", "trap", "bernoulli-bandit", "normal-bandit", "two-state"]


def _value_iteration(sim: Simulator, gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """Plain value iteration on the exact model: returns (Q of shape (A, S), V)."""
    p, r = sim.transition_matrix(), sim.reward_matrix()
    expected_r = np.einsum("ast,ast->as", p, r)
    v = np.zeros(sim.n_states)
    for _ in range(10_000):
        q = expected_r + gamma * p @ v
        v_new = q.max(axis=0)
        if np.max(np.abs(v_new - v)) < 1e-10:
            break
        v = v_new
    return q, v_new


def _chi2_pvalue(observed: np.ndarray, probs: np.ndarray) -> float:
    support = probs > 0
    expected = probs[support] * observed.sum()
    stat = float(((observed[support] - expected) ** 2 / expected).sum())
    return float(stats.chi2.sf(stat, df=max(int(support.sum()) - 1, 1)))


@pytest.mark.parametrize("sim", SIMULATORS, ids=IDS)
def test_every_simulator_satisfies_the_protocol_with_consistent_shapes(sim: Simulator) -> None:
    assert isinstance(sim, Simulator)
    shape = (sim.n_actions, sim.n_states, sim.n_states)
    assert sim.transition_matrix().shape == shape
    assert sim.reward_matrix().shape == shape
    assert sim.start_distribution().shape == (sim.n_states,)


@pytest.mark.parametrize("sim", SIMULATORS, ids=IDS)
def test_rows_of_every_transition_matrix_are_distributions(sim: Simulator) -> None:
    p = sim.transition_matrix()
    assert np.all(p >= 0)
    np.testing.assert_allclose(p.sum(axis=-1), 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sim.start_distribution().sum(), 1.0, rtol=0, atol=1e-12)


@pytest.mark.parametrize("sim", SIMULATORS[:2], ids=IDS[:2])
def test_sampled_successor_frequencies_match_the_transition_matrix(sim: Simulator) -> None:
    rng = np.random.default_rng(12345)
    p = sim.transition_matrix()
    pairs = [(s, a) for s in range(sim.n_states) for a in range(sim.n_actions)]
    picked = [pairs[i] for i in rng.choice(len(pairs), size=min(len(pairs), 8), replace=False)]
    for s, a in picked:
        counts = np.zeros(sim.n_states)
        for _ in range(4000):
            nxt, _, terminated = sim.step(s, a, rng)
            assert not terminated
            counts[nxt] += 1
        assert np.all(counts[p[a, s] == 0] == 0), (s, a)
        assert _chi2_pvalue(counts, p[a, s]) > ALPHA, (s, a, counts)


@pytest.mark.parametrize("sim", SIMULATORS[:2], ids=IDS[:2])
def test_sampled_rewards_are_the_reward_matrix_entries(sim: Simulator) -> None:
    rng = np.random.default_rng(7)
    r = sim.reward_matrix()
    for s in range(sim.n_states):
        for a in range(sim.n_actions):
            nxt, reward, _ = sim.step(s, a, rng)
            assert reward == r[a, s, nxt]


@pytest.mark.parametrize("sim", SIMULATORS, ids=IDS)
def test_reset_draws_start_states_with_the_start_distribution(sim: Simulator) -> None:
    rng = np.random.default_rng(99)
    tally = Counter(sim.reset(rng) for _ in range(4000))
    counts = np.array([tally.get(s, 0) for s in range(sim.n_states)], dtype=float)
    mu = sim.start_distribution()
    assert np.all(counts[mu == 0] == 0)
    assert _chi2_pvalue(counts, mu) > ALPHA


def test_riverswim_dynamics_are_the_ones_notes_md_states() -> None:
    sim = RiverSwim()
    p, r = sim.transition_matrix(), sim.reward_matrix()
    np.testing.assert_array_equal(p[LEFT, 3], [0, 0, 1, 0, 0, 0])
    np.testing.assert_array_equal(p[LEFT, 0], [1, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(p[RIGHT, 0], [0.7, 0.3, 0, 0, 0, 0])
    np.testing.assert_allclose(p[RIGHT, 2], [0, 0.1, 0.6, 0.3, 0, 0])
    np.testing.assert_allclose(p[RIGHT, 5], [0, 0, 0, 0, 0.7, 0.3])
    expected_r = np.zeros_like(r)
    expected_r[LEFT, 0, 0] = 5
    expected_r[RIGHT, 5, 5] = 10_000
    np.testing.assert_array_equal(r, expected_r)
    np.testing.assert_array_equal(sim.start_distribution(), [0.5, 0.5, 0, 0, 0, 0])


def test_riverswim_optimal_policy_at_gamma_095_is_always_right() -> None:
    q, _ = _value_iteration(RiverSwim(), GAMMA)
    np.testing.assert_array_equal(q.argmax(axis=0), [RIGHT] * 6)
    # The trap of the domain: at a short horizon, left in state 0 would win.
    q_short, _ = _value_iteration(RiverSwim(), 0.5)
    assert q_short[LEFT, 0] > q_short[RIGHT, 0]


def test_trap_moves_succeed_with_090_and_slip_perpendicular_with_005_each() -> None:
    sim = Trap()
    p, r = sim.transition_matrix(), sim.reward_matrix()
    s = 7  # cell (1, 1), no flag
    expected = np.zeros(36)
    expected[8], expected[1], expected[13] = 0.9, 0.05, 0.05
    np.testing.assert_allclose(p[T_RIGHT, s], expected)
    # Up from the top-left corner: blocked upwards; slips left (blocked) or right.
    expected = np.zeros(36)
    expected[0], expected[1] = 0.95, 0.05
    np.testing.assert_allclose(p[UP, 0], expected)
    assert np.all(r[:, s] == 0)


def test_trap_picks_up_the_flag_delivers_it_at_the_goal_and_returns_to_start() -> None:
    sim = Trap()
    p, r = sim.transition_matrix(), sim.reward_matrix()
    # Right from cell 8 (next to F = cell 9): arrives at F and now carries the flag.
    assert p[T_RIGHT, 8, 9 + 18] == pytest.approx(0.9)
    assert p[T_RIGHT, 8, 9] == 0
    # Down from S = cell 6 carrying the flag: arrives at G = cell 12, delivery, back at S.
    assert p[DOWN, 6 + 18, 6] == pytest.approx(0.9)
    assert r[DOWN, 6 + 18, 6] == 1
    # Without the flag G is an ordinary cell.
    assert p[DOWN, 6, 12] == pytest.approx(0.9)
    assert r[DOWN, 6, 12] == 0
    # Arrivals at T = cell 10 pay -10, with or without the flag, and keep the flag.
    assert p[T_LEFT, 11 + 18, 10 + 18] == pytest.approx(0.9)
    assert r[T_LEFT, 11 + 18, 10 + 18] == -10
    assert r[UP, 4, 10] == 0  # not an arrival at T: cell 4 is not next to it
    assert r[DOWN, 4, 10] == -10
    assert Trap.cell_of(28) == 10
    assert Trap.has_flag(28)
    assert not Trap.has_flag(10)


def test_trap_optimal_agent_earns_about_612_in_5000_steps() -> None:
    sim = Trap()
    q, _ = _value_iteration(sim, GAMMA)
    pi = q.argmax(axis=0)
    states = np.arange(sim.n_states)
    p_pi = sim.transition_matrix()[pi, states]
    r_pi = np.einsum("st,st->s", p_pi, sim.reward_matrix()[pi, states])
    dist, total = sim.start_distribution(), 0.0
    for _ in range(5000):
        total += dist @ r_pi
        dist = dist @ p_pi
    assert 600 < total < 625
    # A Monte Carlo run of that policy agrees with the exact figure.
    rng = np.random.default_rng(5)
    runs = []
    for _ in range(4):
        s, acc = sim.reset(rng), 0.0
        for _ in range(5000):
            s, reward, _ = sim.step(s, int(pi[s]), rng)
            acc += reward
        runs.append(acc)
    assert abs(np.mean(runs) - total) < 40


def test_bandit_rewards_have_the_stated_means_and_spread() -> None:
    rng = np.random.default_rng(11)
    normal = Bandit([0.5, -1.0], noise_sd=2.0)
    draws = np.array([normal.step(0, 1, rng)[1] for _ in range(8000)])
    assert abs(draws.mean() + 1.0) < 4 * 2.0 / np.sqrt(8000)
    assert abs(draws.std() - 2.0) < 0.1
    bern = Bandit([0.2, 0.7], rewards="bernoulli")
    draws = np.array([bern.step(0, 1, rng)[1] for _ in range(8000)])
    assert set(np.unique(draws)) == {0.0, 1.0}
    assert abs(draws.mean() - 0.7) < 4 * np.sqrt(0.21 / 8000)
    np.testing.assert_array_equal(bern.reward_matrix().ravel(), [0.2, 0.7])
    assert bern.step(0, 0, rng)[0] == 0


def test_bandit_prior_draws_are_reproducible_from_the_seed() -> None:
    a = Bandit.sample_prior(np.random.default_rng(1))
    b = Bandit.sample_prior(np.random.default_rng(1))
    np.testing.assert_array_equal(a.reward_matrix(), b.reward_matrix())
    assert a.n_actions == 2
    assert a.reward_family == "normal"


def test_two_state_rewards_are_normal_around_the_per_successor_means() -> None:
    p = np.array([[[0.5, 0.5], [0.0, 1.0]], [[1.0, 0.0], [0.2, 0.8]]])
    r = np.array([[[1.0, -2.0], [0.0, 3.0]], [[0.5, 0.0], [0.0, -1.0]]])
    sim = TwoStateMDP(p, r, noise_sd=0.5)
    rng = np.random.default_rng(2)
    by_successor: dict[int, list[float]] = {0: [], 1: []}
    for _ in range(6000):
        nxt, reward, _ = sim.step(0, 0, rng)
        by_successor[nxt].append(reward)
    for nxt, mean in ((0, 1.0), (1, -2.0)):
        values = np.array(by_successor[nxt])
        assert abs(values.mean() - mean) < 4 * 0.5 / np.sqrt(values.size)
        assert abs(values.std() - 0.5) < 0.05
    assert sim.reset(rng) == 0


def test_two_state_prior_draws_uniform_transition_probabilities() -> None:
    rng = np.random.default_rng(8)
    stay = np.array(
        [TwoStateMDP.sample_prior(rng).transition_matrix()[1, 0, 0] for _ in range(2000)]
    )
    assert stats.kstest(stay, "uniform").pvalue > ALPHA


def test_table1_data_have_the_counts_notes_md_lists() -> None:
    s, a, r, ns = table1_transitions()
    assert s.shape == a.shape == r.shape == ns.shape == (10,)
    tally: dict[tuple[int, int, int], list[float]] = {}
    for key, reward in zip(zip(s.tolist(), a.tolist(), ns.tolist(), strict=True), r, strict=True):
        tally.setdefault(key, []).append(float(reward))
    assert tally == {
        (0, 0, 0): [1.35, 1.0],
        (0, 0, 1): [1.0],
        (0, 1, 0): [1.0, 1.0],
        (1, 0, 1): [1.0, 0.0],
        (1, 1, 1): [0.0, 1.0, -1.0],
    }


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (
            lambda: TabularSimulator(np.ones((2, 3, 2)), np.zeros((2, 3, 2)), np.ones(3) / 3),
            "transitions and rewards must share a shape (A, S, S), got (2, 3, 2) and (2, 3, 2)",
        ),
        (
            lambda: TabularSimulator(np.full((1, 2, 2), 0.5), np.zeros((1, 2, 2)), np.ones(3)),
            "start must have shape (2,), got (3,)",
        ),
        (
            lambda: TabularSimulator(np.full((1, 2, 2), 0.4), np.zeros((1, 2, 2)), np.ones(2) / 2),
            "transitions must sum to 1 over the last axis, found a deviation of 0.2",
        ),
        (
            lambda: TabularSimulator(
                np.array([[[1.5, -0.5], [0.5, 0.5]]]), np.zeros((1, 2, 2)), np.ones(2) / 2
            ),
            "transitions must hold finite non-negative probabilities, found minimum -0.5",
        ),
        (
            lambda: TabularSimulator(
                np.full((1, 2, 2), 0.5), np.full((1, 2, 2), np.inf), np.ones(2) / 2
            ),
            "rewards must be finite",
        ),
        (lambda: Bandit([]), "means must be a non-empty 1-d sequence, got shape (0,)"),
        (
            lambda: Bandit([0.5, 1.5], rewards="bernoulli"),
            "Bernoulli means must lie in [0, 1], got [0.5, 1.5]",
        ),
        (
            lambda: Bandit([0.5], rewards="poisson"),  # type: ignore[arg-type]
            "rewards must be 'normal' or 'bernoulli', got 'poisson'",
        ),
        (lambda: Bandit([0.5], noise_sd=0.0), "noise_sd must be positive, got 0.0"),
        (
            lambda: TwoStateMDP(np.ones((2, 2)), np.zeros((2, 2, 2))),
            "transitions and reward_means must have shape (2, 2, 2), got (2, 2), (2, 2, 2)",
        ),
        (
            lambda: TwoStateMDP(np.full((2, 2, 2), 0.5), np.zeros((2, 2, 2)), noise_sd=-1.0),
            "noise_sd must be positive, got -1.0",
        ),
    ],
)
def test_bad_simulator_arguments_raise_with_what_was_expected_and_found(build, message) -> None:
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        build()


def test_stepping_outside_the_state_or_action_range_raises() -> None:
    msg = "state must lie in [0, 6) and action in [0, 2), got state=6, action=0"
    with pytest.raises(ValueError, match=f"^{re.escape(msg)}$"):
        RiverSwim().step(6, 0, np.random.default_rng(0))
    msg = "state must lie in [0, 6) and action in [0, 2), got state=0, action=-1"
    with pytest.raises(ValueError, match=f"^{re.escape(msg)}$"):
        RiverSwim().step(0, -1, np.random.default_rng(0))


def test_sampling_never_draws_a_successor_of_probability_zero_at_the_end_of_a_row() -> None:
    # 0.7 + 0.2 + 0.1 sums to 1 - 2**-53 in floating point; a trailing zero must never be drawn.
    p = np.array([[[0.7, 0.2, 0.1, 0.0], [0, 0, 0, 1.0], [0, 0, 0, 1.0], [0, 0, 0, 1.0]]])
    sim = TabularSimulator(p, np.zeros_like(p), np.array([1.0, 0, 0, 0]))

    class _Top:
        def random(self) -> float:
            return float(np.nextafter(1.0, 0.0))

    assert sim.step(0, 0, _Top())[0] == 2  # type: ignore[arg-type]
