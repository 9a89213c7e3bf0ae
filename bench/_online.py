"""The online exploration loop of the paper's §8.2 and the agents it compares.

Every agent re-fits its model and re-solves after **every** observation, as the paper does
(Table 3: "the policy was updated in every time step"), then acts greedily.

Agents:

* :class:`RMax` (Brafman & Tennenholtz 2003, as the paper's §7 states it): a pair seen fewer
  than ``C`` times has ``Q = R_max / (1 − γ)``; the others use the maximum-likelihood model.
* :class:`MBIEEB` (Strehl & Littman 2008): ``Q = R̂ + γ P̂ V + β R_max / √n(s, a)``; unvisited
  pairs get ``R_max / (1 − γ)`` (their optimistic initialisation). Rewards are used as the domains
  give them, and the bonus is ``β R_max / √n``: Strehl & Littman's analysis (and their β)
  assume rewards in [0, 1], so β is read in units of R_max (β = 0.01 is 100 reward units in
  RiverSwim, 0.01 in Trap where R_max = 1). With β in raw reward units, 0.01 is no bonus at
  all next to RiverSwim's 10 000 and the agent settles for the reward of 5.
* :class:`UncertaintyAgent`: :func:`core.estimate.fit` with a Dirichlet prior α and then
  :func:`core.solvers.solve` with ``method`` full / diagonal / diagonal-qm at ξ ≤ 0 and
  ``policy="deterministic"`` (exploration setting). It acts on the action with the largest
  π(a|s) (lowest index on ties); π is deterministic here, so that is the policy's own action.

R-Max and MBIE-EB are solved exactly by policy iteration on their optimistic model (warm
started from the previous policy, so a step usually costs one or two 36 × 36 linear solves);
the unknown pairs' fixed value ``R_max / (1 − γ)`` is a row with reward ``R_max / (1 − γ)``
and no successor. Ties are broken towards the lowest action index (and a policy-iteration step
keeps the current action unless another one is better by more than a relative 1e-12), so that
runs are reproducible.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from core import TransitionCounts
from core.simulators import RiverSwim, Simulator, Trap

# Solver tolerance relative to the value scale R_max / (1 − γ): the solvers' tol is absolute
# (reward units), and RiverSwim's values are ~10⁵ while Trap's are ~10.
RELATIVE_TOL = 1e-6
# Reward model of the uncertainty agents, in units of R_max (see UncertaintyAgent).
_REWARD_NOISE = 1e-5
_REWARD_PRIOR_SD = 1.0

DOMAINS: dict[str, type[RiverSwim] | type[Trap]] = {"riverswim": RiverSwim, "trap": Trap}


class Agent(Protocol):
    def act(self, state: int) -> int: ...

    def observe(self, state: int, action: int, reward: float, next_state: int) -> None: ...


class _DenseCounts:
    """Running counts n(s, a, s'), reward sums and sums of squares as dense arrays."""

    def __init__(self, n_states: int, n_actions: int) -> None:
        self.n_states, self.n_actions = n_states, n_actions
        # Rows s*A + a, columns 0..S (S is the terminal column of TransitionCounts).
        self.n = np.zeros((n_states * n_actions, n_states + 1))
        self.rsum = np.zeros_like(self.n)
        self.rsq = np.zeros_like(self.n)

    def add(self, state: int, action: int, reward: float, next_state: int) -> None:
        row = state * self.n_actions + action
        self.n[row, next_state] += 1
        self.rsum[row, next_state] += reward
        self.rsq[row, next_state] += reward * reward

    def to_counts(self) -> TransitionCounts:
        """The same counts as a :class:`core.TransitionCounts` (built in O(S²A))."""
        rows, cols = np.nonzero(self.n)
        indptr = np.zeros(self.n.shape[0] + 1, dtype=np.int64)
        np.cumsum(np.bincount(rows, minlength=self.n.shape[0]), out=indptr[1:])
        return TransitionCounts(
            self.n_states,
            self.n_actions,
            indptr,
            cols.astype(np.int64),
            self.n[rows, cols],
            self.rsum[rows, cols],
            self.rsq[rows, cols],
        )


def _policy_iteration(
    p: NDArray[np.float64], r: NDArray[np.float64], gamma: float, pi: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Exact optimal policy of ``(p (S, A, S), r (S, A))`` by policy iteration from ``pi``."""
    n_states = p.shape[0]
    idx = np.arange(n_states)
    eye = np.eye(n_states)
    scale = max(float(np.abs(r).max()), 1.0) / (1 - gamma)
    for _ in range(10 * n_states * p.shape[1]):
        v = np.linalg.solve(eye - gamma * p[idx, pi], r[idx, pi])
        q = r + gamma * p @ v
        best = q.argmax(axis=1)
        improve = q[idx, best] > q[idx, pi] + 1e-12 * scale
        if not improve.any():
            return pi, q
        pi = np.where(improve, best, pi)
    msg = "policy iteration did not settle (cycling on ties?)"
    raise RuntimeError(msg)


class _OptimisticAgent(ABC):
    """Shared loop of R-Max and MBIE-EB: build an optimistic model, solve it, act greedily."""

    def __init__(self, n_states: int, n_actions: int, *, r_max: float, gamma: float) -> None:
        self.counts = _DenseCounts(n_states, n_actions)
        self.gamma = gamma
        self.r_max = r_max
        self.q_max = r_max / (1 - gamma)
        self.pi = np.zeros(n_states, dtype=np.int64)

    def act(self, state: int) -> int:
        return int(self.pi[state])

    def observe(self, state: int, action: int, reward: float, next_state: int) -> None:
        self.counts.add(state, action, reward, next_state)
        c = self.counts
        n_sa = c.n.sum(axis=1)
        p_hat = c.n[:, :-1] / np.maximum(n_sa, 1)[:, None]
        r_hat = c.rsum.sum(axis=1) / np.maximum(n_sa, 1)
        known = self._known(n_sa)
        r_opt = np.where(known, r_hat + self._bonus(n_sa), self.q_max)
        p_opt = np.where(known[:, None], p_hat, 0.0)
        shape = (c.n_states, c.n_actions)
        self.pi, _ = _policy_iteration(
            p_opt.reshape(*shape, c.n_states), r_opt.reshape(shape), self.gamma, self.pi
        )

    @abstractmethod
    def _known(self, n_sa: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Pairs whose estimated model is used (the others get ``R_max / (1 − γ)``)."""

    @abstractmethod
    def _bonus(self, n_sa: NDArray[np.float64]) -> NDArray[np.float64]:
        """Exploration bonus added to the reward of known pairs."""


class RMax(_OptimisticAgent):
    def __init__(self, n_states: int, n_actions: int, *, c: int, r_max: float, gamma: float):
        super().__init__(n_states, n_actions, r_max=r_max, gamma=gamma)
        self.c = c

    def _known(self, n_sa: NDArray[np.float64]) -> NDArray[np.bool_]:
        return n_sa >= self.c

    def _bonus(self, n_sa: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.zeros_like(n_sa)


class MBIEEB(_OptimisticAgent):
    def __init__(self, n_states: int, n_actions: int, *, beta: float, r_max: float, gamma: float):
        super().__init__(n_states, n_actions, r_max=r_max, gamma=gamma)
        self.beta = beta

    def _known(self, n_sa: NDArray[np.float64]) -> NDArray[np.bool_]:
        return n_sa > 0

    def _bonus(self, n_sa: NDArray[np.float64]) -> NDArray[np.float64]:
        return self.beta * self.r_max / np.sqrt(np.maximum(n_sa, 1))


class UncertaintyAgent:
    """Full-matrix UP, DUIPI or DUIPI-QM with a Dirichlet prior, re-solved every step.

    Rewards: the paper does not say how §8.2 modelled them. Both domains' rewards are
    deterministic, so an observed (s, a, s') has a known reward: a normal model
    (:class:`core.estimate.NormalRewards`) with a tiny noise, 1e-5 R_max. An unobserved one
    has the prior N(0, R_max²): the same knowledge of the reward scale that R-Max and MBIE-EB
    are given, here as uncertainty rather than as a bonus (it shrinks an observed mean by a
    relative 1e-10). The prior is what makes exploration possible at all: with transition
    uncertainty alone, an untried action can at best promise the values the agent has already
    seen. Two alternatives fail on RiverSwim (measured): a prior of sd 1e-3 R_max (rewards
    0 until observed) leaves σQ too small for any of the three methods to leave state 0, and
    :class:`core.estimate.MeanRewards` gives an unobserved transition the mean of all
    observed rewards (empirical Bayes), so after the first reward of 5 every Q is
    5 / (1 − γ) = 100 with σQ = 0.

    Before the first observation there is nothing to fit and the agent takes
    action 0. Every action is allowed in every state (``allowed``): the solver's default
    allows only the pairs the data supports, which for an explorer would forbid ever trying an
    untried action in a visited state. The evaluation reported with each solve is the
    method's own (full for full-matrix UP, diagonal otherwise), as the agent only acts on π.

    Warm start: DUIPI starts policy iteration from the previous step's policy
    (``initial_policy``), as an online implementation of Algorithm 2 would carry its iterate
    from one step to the next. In the 5000-step RiverSwim loop of bench/table3.py this took
    the evaluations from 6.0 to 2.2 per step, and it moved no mean reward beyond its s.e.
    (measured on trials 0–15 of RiverSwim and 0–11 of Trap, with and without). Full-matrix
    UP does not warm start: there the previous step's policy is often itself a fixed point,
    a poor optimistic one that the warm start keeps, where the two default starts pick the
    one with the larger start value. On Trap, trials 0–23, the mean reward fell from
    412 ± 23 to 212 ± 43 with it.

    ``max_iter`` caps the solver's outer iterations (None: the solver's default). The benches
    cap DUIPI-QM's sweeps: started from Q = σQ = 0 at every step (DUIPI-QM has no warm
    start), it often enters a limit cycle in which the greedy action flips every sweep and
    the sweep residual never falls (seen on RiverSwim from step ~10 on). The solver stops
    cycles of period ≤ 8 as oscillating (with the cycle's best policy); longer or drifting
    ones would run to the solver's default budget (seconds per step), hence the cap. A
    capped or oscillating solve's greedy action is used; such solves count as unconverged.
    """

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        *,
        method: str,
        alpha: float,
        xi: float,
        gamma: float,
        r_max: float,
        tol: float = 1e-6,
        max_iter: int | None = None,
    ) -> None:
        from core.estimate import DirichletTransitions, NormalRewards

        self.counts = _DenseCounts(n_states, n_actions)
        self.method, self.xi, self.gamma, self.tol = method, xi, gamma, tol
        self.max_iter = max_iter
        self.transitions = DirichletTransitions(alpha)
        self.rewards = NormalRewards(
            noise_sd=_REWARD_NOISE * r_max, prior_mean=0.0, prior_sd=_REWARD_PRIOR_SD * r_max
        )
        self.greedy = np.zeros(n_states, dtype=np.int64)
        self.policy: NDArray[np.float64] | None = None
        self.allowed = np.ones((n_states, n_actions), dtype=bool)
        self.report = "full" if method == "full" else "diagonal"
        self.n_not_converged = 0
        self.statuses: Counter[str] = Counter()

    def act(self, state: int) -> int:
        return int(self.greedy[state])

    def observe(self, state: int, action: int, reward: float, next_state: int) -> None:
        from core.estimate import fit
        from core.solvers import solve

        self.counts.add(state, action, reward, next_state)
        estimate = fit(self.counts.to_counts(), self.transitions, self.rewards)
        result = solve(
            estimate,
            xi=self.xi,
            gamma=self.gamma,
            method=self.method,
            policy="deterministic",
            tol=self.tol,
            max_iter=self.max_iter,
            allowed=self.allowed,
            report_evaluation=self.report,
            initial_policy=self.policy if self.method == "diagonal" else None,
        )
        self.policy = result.policy
        self.n_not_converged += not result.converged
        self.statuses[result.message.split(":")[0]] += 1
        self.greedy = np.asarray(result.policy).argmax(axis=1)


@dataclass(frozen=True)
class AgentSpec:
    """A picklable recipe for an agent (so trials can run in worker processes)."""

    label: str
    kind: str  # "rmax" | "mbie-eb" | "full" | "diagonal" | "diagonal-qm"
    params: dict[str, float] = field(default_factory=dict)

    def build(self, sim: Simulator, gamma: float) -> Agent:
        s, a = sim.n_states, sim.n_actions
        r_max = float(sim.reward_matrix().max())
        if self.kind == "rmax":
            return RMax(s, a, c=int(self.params["c"]), r_max=r_max, gamma=gamma)
        if self.kind == "mbie-eb":
            return MBIEEB(s, a, beta=self.params["beta"], r_max=r_max, gamma=gamma)
        return UncertaintyAgent(
            s,
            a,
            method=self.kind,
            alpha=self.params["alpha"],
            xi=self.params["xi"],
            gamma=gamma,
            r_max=r_max,
            tol=RELATIVE_TOL * r_max / (1 - gamma),
            max_iter=int(self.params["max_iter"]) if "max_iter" in self.params else None,
        )


@dataclass(frozen=True)
class TrialResult:
    total_reward: float
    seconds: float  # wall time of the loop
    cpu_seconds: float  # CPU time of this process during the loop
    not_converged: int  # solves that reported converged=False (uncertainty agents only)
    statuses: dict[str, int]  # solver status (first words of its message) -> solves


def run_trial(
    domain: str, spec: AgentSpec, *, steps: int, gamma: float, seed: int, trial: int
) -> TrialResult:
    """One online run of ``steps`` steps; the generator is seeded by ``(seed, trial)``."""
    import time

    rng = np.random.default_rng(np.random.SeedSequence([seed, trial]))
    sim = DOMAINS[domain]()
    agent = spec.build(sim, gamma)
    t0, c0 = time.perf_counter(), time.process_time()
    state, total = sim.reset(rng), 0.0
    for _ in range(steps):
        action = agent.act(state)
        nxt, reward, terminated = sim.step(state, action, rng)
        agent.observe(state, action, reward, nxt)
        total += reward
        state = sim.reset(rng) if terminated else nxt
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    return TrialResult(
        total,
        seconds,
        cpu,
        int(getattr(agent, "n_not_converged", 0)),
        dict(getattr(agent, "statuses", {})),
    )


def run_trials(
    domain: str,
    spec: AgentSpec,
    *,
    trials: int,
    steps: int,
    gamma: float,
    seed: int,
    workers: int,
    budget_s: float = math.inf,
) -> list[TrialResult]:
    """Run up to ``trials`` trials; stop starting new ones once ``budget_s`` is spent."""
    import time

    t0 = time.perf_counter()
    kwargs = {"steps": steps, "gamma": gamma, "seed": seed}
    results: list[TrialResult] = []
    if workers <= 1:
        for i in range(trials):
            results.append(run_trial(domain, spec, trial=i, **kwargs))
            if time.perf_counter() - t0 > budget_s:
                break
        return results
    with ProcessPoolExecutor(workers) as pool:
        i = 0
        while i < trials and time.perf_counter() - t0 <= budget_s:
            batch = range(i, min(i + workers, trials))
            futures = [pool.submit(run_trial, domain, spec, trial=j, **kwargs) for j in batch]
            results.extend(f.result() for f in futures)
            i += len(batch)
    return results
