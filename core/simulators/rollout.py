"""Data sets for the benchmarks: logs of a policy on a simulator, as a :class:`Batch`.

Sampling reads the simulator's exact model (``P``, expected ``R``) and draws with inverse
cumulative distributions, all episodes of a data set in lock-step, so that the 10 000
trajectories of the largest gridworld data set take milliseconds, not seconds. Rewards are
the expected ``R[a, s, s']``: every benchmark here has deterministic rewards.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from core.improvement import Batch
from core.simulators._episodic import EpisodicTabularSimulator
from core.simulators._protocol import Simulator

__all__ = ["sample_batch"]


def _cdf(p: NDArray[np.float64]) -> NDArray[np.float64]:
    """Cumulative sums, exactly 1 from the last positive entry on (no zero-mass outcome)."""
    cdf = np.cumsum(p, axis=-1)
    n = p.shape[-1]
    last = n - 1 - np.argmax(p[..., ::-1] > 0, axis=-1)
    cdf[np.arange(n) >= last[..., None]] = 1.0
    return cdf


def _draw(cdf_rows: NDArray[np.float64], u: NDArray[np.float64]) -> NDArray[np.int64]:
    """One outcome per row of ``cdf_rows`` (shape ``(n, k)``) for uniforms ``u`` (``(n,)``)."""
    out: NDArray[np.int64] = (cdf_rows <= u[:, None]).sum(axis=1).astype(np.int64)
    return out


def sample_batch(
    sim: Simulator,
    policy: NDArray[np.float64],
    *,
    rng: np.random.Generator,
    steps: int | None = None,
    episodes: int | None = None,
    max_episode_steps: int = 50,
) -> Batch:
    """Log ``policy`` on ``sim``: one continuing trajectory, or independent episodes.

    Args:
        sim: The simulator; transitions into its terminal states (if episodic) end an episode.
        policy: ``π(a|s)``, shape ``(S, A)``.
        rng: The source of randomness.
        steps: One trajectory of this many transitions from a start state (Wet Chicken). On
            an episodic simulator a terminated episode restarts as a new episode.
        episodes: This many episodes from start states, each ending at a terminal state or
            after ``max_episode_steps`` transitions (truncated, not terminated).
        max_episode_steps: Truncation length of an episode (the SPIBB code uses 50).

    Returns:
        The transitions in log order, episodes contiguous.
    """
    if (steps is None) == (episodes is None):
        msg = f"give exactly one of steps and episodes, got steps={steps!r}, episodes={episodes!r}"
        raise ValueError(msg)
    pi = np.asarray(policy, dtype=np.float64)
    if pi.shape != (sim.n_states, sim.n_actions):
        msg = f"policy must have shape {(sim.n_states, sim.n_actions)!r}, got {pi.shape!r}"
        raise ValueError(msg)
    p = sim.transition_matrix()
    rewards = sim.reward_matrix()
    terminal = (
        sim.terminal_states
        if isinstance(sim, EpisodicTabularSimulator)
        else np.zeros(sim.n_states, dtype=bool)
    )
    pi_cdf, p_cdf, start_cdf = _cdf(pi), _cdf(p), _cdf(sim.start_distribution())
    if steps is not None:
        return _continuing(sim, pi_cdf, p_cdf, start_cdf, rewards, terminal, int(steps), rng)
    assert episodes is not None
    return _episodes(
        sim, pi_cdf, p_cdf, start_cdf, rewards, terminal, int(episodes), max_episode_steps, rng
    )


def _continuing(
    sim: Simulator,
    pi_cdf: NDArray[np.float64],
    p_cdf: NDArray[np.float64],
    start_cdf: NDArray[np.float64],
    rewards: NDArray[np.float64],
    terminal: NDArray[np.bool_],
    steps: int,
    rng: np.random.Generator,
) -> Batch:
    u = rng.random((steps, 2))
    state = np.empty(steps, dtype=np.int64)
    action = np.empty(steps, dtype=np.int64)
    nxt = np.empty(steps, dtype=np.int64)
    episode = np.empty(steps, dtype=np.int64)
    s = int(np.searchsorted(start_cdf, rng.random(), side="right"))
    ep = 0
    for t in range(steps):
        a = int(np.searchsorted(pi_cdf[s], u[t, 0], side="right"))
        n = int(np.searchsorted(p_cdf[a, s], u[t, 1], side="right"))
        state[t], action[t], nxt[t], episode[t] = s, a, n, ep
        s = n
        if terminal[n]:
            s = int(np.searchsorted(start_cdf, rng.random(), side="right"))
            ep += 1
    return _batch(sim, rewards, terminal, state, action, nxt, episode)


def _episodes(
    sim: Simulator,
    pi_cdf: NDArray[np.float64],
    p_cdf: NDArray[np.float64],
    start_cdf: NDArray[np.float64],
    rewards: NDArray[np.float64],
    terminal: NDArray[np.bool_],
    episodes: int,
    max_steps: int,
    rng: np.random.Generator,
) -> Batch:
    s = _draw(np.broadcast_to(start_cdf, (episodes, start_cdf.size)), rng.random(episodes))
    alive = np.arange(episodes)
    columns: list[tuple[NDArray[np.int64], ...]] = []
    for _ in range(max_steps):
        if alive.size == 0:
            break
        a = _draw(pi_cdf[s], rng.random(alive.size))
        n = _draw(p_cdf[a, s], rng.random(alive.size))
        columns.append((alive, s, a, n))
        keep = ~terminal[n]
        alive, s = alive[keep], n[keep]
    ep, state, action, nxt = (np.concatenate(c) for c in zip(*columns, strict=True))
    order = np.argsort(ep, kind="stable")  # steps were appended in time order
    ep, state, action, nxt = ep[order], state[order], action[order], nxt[order]
    return _batch(sim, rewards, terminal, state, action, nxt, ep)


def _batch(
    sim: Simulator,
    rewards: NDArray[np.float64],
    terminal: NDArray[np.bool_],
    state: NDArray[np.int64],
    action: NDArray[np.int64],
    nxt: NDArray[np.int64],
    episode: NDArray[np.int64],
) -> Batch:
    """The sampled steps as a batch, with the expected reward of each transition."""
    return Batch.from_arrays(
        state,
        action,
        rewards[action, state, nxt],
        nxt,
        terminal[nxt],
        episode,
        n_states=sim.n_states,
        n_actions=sim.n_actions,
    )
