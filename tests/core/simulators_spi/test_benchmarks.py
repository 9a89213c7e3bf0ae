"""The safe-policy-improvement benchmarks against their published definitions and values."""

import numpy as np
import pytest
from scipy import stats

from core.simulators import (
    Garnet,
    SpibbGridworld,
    WetChicken,
    exact_value,
    optimal_policy,
    sample_batch,
    spibb_gridworld_behaviour,
    wet_chicken_behaviour,
)

ALPHA = 1e-4


def _value_iteration(p, r, gamma, terminal=None, sweeps=3000):
    """Plain value iteration, independent of exact.py: (A, S, S) arrays, terminal value 0."""
    expected = np.einsum("ast,ast->as", p, r)
    v = np.zeros(p.shape[1])
    for _ in range(sweeps):
        v = (expected + gamma * p @ v).max(axis=0)
        if terminal is not None:
            v[terminal] = 0.0
    return v


def _policy_value_iteration(p, r, pi, gamma, terminal=None, sweeps=3000):
    expected = np.einsum("ast,ast->as", p, r)
    v = np.zeros(p.shape[1])
    for _ in range(sweeps):
        v = np.einsum("sa,as->s", pi, expected + gamma * p @ v)
        if terminal is not None:
            v[terminal] = 0.0
    return v


# --- Wet Chicken -------------------------------------------------------------------------


def test_wet_chicken_rows_are_distributions():
    p = WetChicken().transition_matrix()
    assert p.shape == (5, 25, 25)
    np.testing.assert_allclose(p.sum(axis=-1), 1.0, atol=1e-14)
    assert p.min() >= 0.0


def test_wet_chicken_published_values():
    sim = WetChicken()
    p, r = sim.transition_matrix(), sim.reward_matrix()
    behaviour = _policy_value_iteration(p, r, wet_chicken_behaviour(0.1), 0.95)[0]
    uniform = _policy_value_iteration(p, r, np.full((25, 5), 0.2), 0.95)[0]
    optimal = _value_iteration(p, r, 0.95)[0]
    assert round(behaviour, 2) == 29.75
    assert round(optimal, 2) == 43.08
    assert round(uniform, 2) == 20.66
    # exact.py agrees with the independent iteration
    assert exact_value(sim, wet_chicken_behaviour(), 0.95)[1] == pytest.approx(behaviour, abs=1e-9)
    pi_star, _ = optimal_policy(sim, 0.95)
    assert exact_value(sim, pi_star, 0.95)[1] == pytest.approx(optimal, abs=1e-9)


def _continuous_step(x, y, action, rng, n):
    """Monte-Carlo draws of the continuous Wet Chicken dynamics from the definition."""
    dx, dy = [(0, 0), (-1, 0), (-2, 0), (0, -1), (0, 1)][action]
    v = 3.0 * y / 5.0
    t = 3.5 - v
    xh = np.rint(x + dx + v + rng.uniform(-1.0, 1.0, n) * t).astype(int)
    yh = min(max(y + dy, 0), 4)
    out = np.where(xh >= 5, 0, 5 * np.maximum(xh, 0) + yh)
    return out


@pytest.mark.parametrize(
    ("x", "y", "action"), [(0, 0, 0), (2, 2, 1), (4, 4, 2), (3, 1, 4), (1, 4, 3)]
)
def test_wet_chicken_rows_match_continuous_dynamics(x, y, action):
    p = WetChicken().transition_matrix()[action, 5 * x + y]
    n = 40_000
    draws = _continuous_step(x, y, action, np.random.default_rng(7), n)
    observed = np.bincount(draws, minlength=25)
    support = p > 0
    assert observed[~support].sum() == 0
    _, pvalue = stats.chisquare(observed[support], n * p[support])
    assert pvalue > ALPHA


def test_wet_chicken_behaviour_is_the_heuristic_mixed_with_uniform():
    pi = wet_chicken_behaviour(0.1)
    np.testing.assert_allclose(pi.sum(axis=1), 1.0)
    assert pi[5 * 4 + 0, 2] == pytest.approx(0.92)  # x > 2: max
    assert pi[5 * 0 + 1, 4] == pytest.approx(0.92)  # y < 2: right
    assert pi[5 * 1 + 3, 3] == pytest.approx(0.92)  # y > 2: left
    assert pi[5 * 1 + 2, 1] == pytest.approx(0.92)  # (1, 2): neutral
    assert pi[5 * 0 + 2, 0] == pytest.approx(0.92)  # (0, 2): drift
    with pytest.raises(ValueError, match="epsilon"):
        wet_chicken_behaviour(1.5)


# --- SPIBB gridworld ---------------------------------------------------------------------


def test_gridworld_walls_and_noise():
    p = SpibbGridworld().transition_matrix()
    np.testing.assert_allclose(p.sum(axis=-1), 1.0)
    east, west, north = 1, 3, 0
    # (2, 0) east into the wall at x = 2.5 and the southern border: 0.75 + 0.10 stay
    assert p[east, 2, 2] == pytest.approx(0.85)
    # (2, 3): the wall at 2.5 ends at y = 3, east moves on
    assert p[east, 17, 18] == pytest.approx(0.75)
    # (3, 2): walls on both sides; west stays w.p. 0.75 + 0.05
    assert p[west, 13, 13] == pytest.approx(0.80)
    # (0, 0) north: 0.75 up, 0.10 east, the rest (west 0.10, south 0.05) bumps
    assert p[north, 0, 5] == pytest.approx(0.75)
    assert p[north, 0, 1] == pytest.approx(0.10)
    assert p[north, 0, 0] == pytest.approx(0.15)


def test_gridworld_published_values():
    sim = SpibbGridworld()
    p, r = sim.transition_matrix(), sim.reward_matrix()
    optimal = _value_iteration(p, r, 0.95, terminal=24)[0]
    assert round(optimal, 4) == 0.5977
    pi_b = spibb_gridworld_behaviour()
    np.testing.assert_allclose(pi_b.sum(axis=1), 1.0)
    assert _policy_value_iteration(p, r, pi_b, 0.95, terminal=24)[0] == pytest.approx(
        0.4023, abs=1e-6
    )


def test_gridworld_episodes_terminate_at_the_goal_and_match_the_exact_value():
    sim = SpibbGridworld()
    pi_b = spibb_gridworld_behaviour()
    batch = sample_batch(
        sim, pi_b, episodes=20_000, rng=np.random.default_rng(1), max_episode_steps=400
    )
    assert np.all(batch.next_state[batch.terminated] == 24)
    assert not np.any(batch.state == 24)
    ends = np.r_[batch.episode[1:] != batch.episode[:-1], True]
    assert np.all(batch.terminated <= ends)  # terminated only on an episode's last step
    # discounted Monte-Carlo returns against the exact value (γ^400 is negligible)
    step = np.concatenate([np.arange(c) for c in np.bincount(batch.episode)])
    returns = np.bincount(batch.episode, weights=batch.reward * 0.95**step)
    se = returns.std() / np.sqrt(returns.size)
    assert abs(returns.mean() - exact_value(sim, pi_b, 0.95)[1]) < 4 * se


def test_truncated_episodes_are_not_terminated():
    batch = sample_batch(
        SpibbGridworld(), np.full((25, 4), 0.25), episodes=200, rng=np.random.default_rng(2)
    )
    lengths = np.bincount(batch.episode)
    assert lengths.max() <= 50
    last = np.cumsum(lengths) - 1
    assert np.all(batch.terminated[last] | (lengths == 50))


# --- Garnet ------------------------------------------------------------------------------


def test_garnet_structure_and_baseline():
    sim = Garnet(np.random.default_rng(5), ratio=0.3)
    p = sim.transition_matrix()
    live = ~sim.terminal_states
    assert np.all((p[:, live] > 0).sum(axis=-1) == 4)
    terminal = np.flatnonzero(sim.terminal_states)
    assert terminal.size == 2
    assert sim.goal in terminal
    assert 0 not in terminal
    # the baseline lies at the ratio's place between uniform and optimal without the egg
    plain = Garnet(np.random.default_rng(5), ratio=0.3, easter_egg=False)
    v_b = exact_value(plain, plain.behaviour, 0.95)[1]
    pi_star, _ = optimal_policy(plain, 0.95)
    v_star = exact_value(plain, pi_star, 0.95)[1]
    v_rand = exact_value(plain, np.full((50, 4), 0.25), 0.95)[1]
    assert v_b <= v_rand + 0.3 * (v_star - v_rand)
    assert v_b > v_rand + 0.25 * (v_star - v_rand)
    np.testing.assert_allclose(plain.behaviour, sim.behaviour)  # same draws up to the egg


def test_garnet_is_reproducible_and_seed_dependent():
    a = Garnet(np.random.default_rng(11)).transition_matrix()
    b = Garnet(np.random.default_rng(11)).transition_matrix()
    c = Garnet(np.random.default_rng(12)).transition_matrix()
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


# --- sampling ----------------------------------------------------------------------------


def test_continuing_batch_follows_the_model():
    sim = WetChicken()
    batch = sample_batch(sim, wet_chicken_behaviour(), steps=20_000, rng=np.random.default_rng(3))
    assert batch.n_transitions == 20_000
    assert not batch.terminated.any()
    assert np.all(batch.episode == 0)
    assert batch.state[0] == 0
    np.testing.assert_array_equal(batch.state[1:], batch.next_state[:-1])
    # successors of the most visited pair against P
    pairs = batch.state * 5 + batch.action
    top = np.bincount(pairs).argmax()
    s, a = divmod(int(top), 5)
    observed = np.bincount(batch.next_state[pairs == top], minlength=25)
    expected = sim.transition_matrix()[a, s] * observed.sum()
    support = expected > 0
    assert observed[~support].sum() == 0
    assert stats.chisquare(observed[support], expected[support])[1] > ALPHA
    np.testing.assert_allclose(batch.reward, batch.next_state // 5)


def test_sample_batch_needs_one_size():
    with pytest.raises(ValueError, match="exactly one"):
        sample_batch(WetChicken(), wet_chicken_behaviour(), rng=np.random.default_rng(0))
