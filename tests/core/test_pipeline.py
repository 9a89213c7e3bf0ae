import re
from collections.abc import Callable, Iterator

import numpy as np
import pandas as pd
import pytest

from core.errors import SpecError
from core.estimate import DirichletTransitions, MeanRewards, fit
from core.pipeline import FittedModel, act, fit_model, solve_model
from core.spec import EstimatorSpec, GridSpec, LogSpec, PipelineSpec, SolveSpec, parse_spec
from tests.core._stored import stored_parts

TABLE1 = {
    "log": {
        "format": "csv",
        "layout": "transitions",
        "state": ["s"],
        "next_state": ["s_next"],
        "action": "a",
        "reward": "r",
    },
    "grid": {"dims": [{"name": "s", "kind": "discrete"}]},
    "estimator": {
        "transitions": {"kind": "dirichlet", "alpha": 1.0},
        "rewards": {"kind": "normal", "noise_sd": 1.0, "prior_mean": 0.0, "prior_sd": 1.0},
    },
    "solve": {
        "xi": 1.0,
        "gamma": 0.975,
        "objective": "certain-optimal",
        "method": "full",
        "policy": "stochastic",
    },
}


def _table1_frame() -> pd.DataFrame:
    """The paper's Table 1 data (docs/decisions.md#d13) as canonical transitions, one per row."""
    s = [1, 1, 1, 1, 1, 2, 2, 2, 2, 2, 2]
    a = [1, 1, 2, 2, 1, 1, 1, 2, 2, 2]
    r = [1.35, 1, 1, 1, 1, 1, 0, 0, 1, -1]
    n = 10
    return pd.DataFrame(
        {
            "episode": np.arange(n),
            "step": np.zeros(n, dtype=np.int64),
            "time": np.full(n, np.nan),
            "s.s": np.array(s[:-1], dtype=float),
            "action": np.array(a, dtype=float),
            "reward": np.array(r, dtype=float),
            "ns.s": np.array(s[1:], dtype=float),
            "terminated": np.zeros(n, dtype=bool),
            "truncated": np.zeros(n, dtype=bool),
        }
    )


def _walk_log(
    step: Callable[[np.random.Generator, int, int], tuple[int, int]],
    *,
    episodes: int,
    length: int,
    seed: int,
) -> pd.DataFrame:
    """Episodes on x ∈ {0..9} from x = 0 with a hidden variable h (+1 at the start) that
    ``step(rng, x, h) -> (x', h')`` may use; reward 1 on arriving at x = 9. Canonical, time
    series with explicit successors; the last step of each episode is truncated."""
    rng = np.random.default_rng(seed)
    rows = []
    for e in range(episodes):
        x, h = 0, 1
        for t in range(length):
            nx, nh = step(rng, x, h)
            rows.append((e, t, float(x), 0.0, float(nx == 9), float(nx), t == length - 1))
            x, h = nx, nh
    ep, st, s, a, r, ns, trunc = map(np.array, zip(*rows, strict=True))
    return pd.DataFrame(
        {
            "episode": ep.astype(np.int64),
            "step": st.astype(np.int64),
            "time": np.full(ep.size, np.nan),
            "s.x": s,
            "action": a,
            "reward": r,
            "ns.x": ns,
            "terminated": np.zeros(ep.size, dtype=bool),
            "truncated": trunc.astype(bool),
        }
    )


def _markov_step(rng: np.random.Generator, x: int, h: int) -> tuple[int, int]:
    """A reflecting random walk: the grid's x is the whole state."""
    if x == 0:
        return 1, h
    if x == 9:
        return 8, h
    return x + (1 if rng.random() < 0.5 else -1), h


def _hidden_step(rng: np.random.Generator, x: int, h: int) -> tuple[int, int]:
    """Mostly ballistic: a hidden direction h carries the walk, flipping with probability 0.05
    and at the walls. On x alone the visits look like a random walk, but they are not one."""
    if rng.random() < 0.05:
        h = -h
    if x == 0:
        h = 1
    if x == 9:
        h = -1
    return x + h, h


def _walk_specs(gamma: float = 0.9) -> tuple[LogSpec, GridSpec, EstimatorSpec, SolveSpec]:
    spec = PipelineSpec.model_validate(
        {
            "log": {"format": "csv", "state": ["x"], "action": "a", "reward": "r"},
            "grid": {"dims": [{"name": "x", "kind": "discrete"}]},
            "estimator": {"transitions": {"kind": "dirichlet", "alpha": 1.0}},
            "solve": {"xi": 1.0, "gamma": gamma, "objective": "certain-optimal"},
        }
    )
    return spec.log, spec.grid, spec.estimator, spec.solve


def _fit(
    frame: pd.DataFrame,
    specs: tuple[LogSpec, GridSpec, EstimatorSpec, SolveSpec],
    *,
    holdout: float = 0.0,
    seed: int = 0,
) -> FittedModel:
    log, grid, estimator, _ = specs
    return fit_model(lambda: iter([frame]), log, grid, estimator, holdout=holdout, seed=seed)


def test_table1_through_the_pipeline_reproduces_the_papers_policy_at_xi_1() -> None:
    spec = parse_spec(TABLE1)
    model = fit_model(lambda: iter([_table1_frame()]), spec.log, spec.grid, spec.estimator)
    report = solve_model(model, spec.solve)
    sol = report.solution()
    # Table 1, row ξ = 1: π(1,1) = 0.61, π(2,1) = 0.78 (states 1, 2 -> cells 0, 1).
    assert sol.cells[0].probs[0] == pytest.approx(0.61, abs=0.03)
    assert sol.cells[1].probs[0] == pytest.approx(0.78, abs=0.03)
    assert sol.convergence.converged
    assert [d.values for d in report.dims] == [[1.0, 2.0]]
    assert [a.value for a in report.actions] == [1.0, 2.0]
    assert [c.action_visits for c in sol.cells] == [[3, 2], [2, 3]]


def test_table1_expectation_optimal_value_matches_value_iteration_on_the_counts() -> None:
    spec = parse_spec({**TABLE1, "solve": {**TABLE1["solve"], "xi": 0.0}})
    model = fit_model(lambda: iter([_table1_frame()]), spec.log, spec.grid, spec.estimator)
    sol = solve_model(model, spec.solve).solution()
    # Independent: plain value iteration on the posterior means written out by hand.
    # P(·|1,a1) = (2+1, 1+1)/5, P(·|1,a2) = (2+1, 0+1)/4,
    # P(·|2,a1) = (0+1, 2+1)/4, P(·|2,a2) = (0+1, 3+1)/5.
    p = np.array([[[0.6, 0.4], [0.75, 0.25]], [[0.25, 0.75], [0.2, 0.8]]])
    # Normal rewards (σ0 = 1, prior N(0, 1)): posterior mean Σr / (n + 1); unseen -> 0.
    r = np.array([[[2.35 / 3, 1 / 2], [2 / 3, 0.0]], [[0.0, 1 / 3], [0.0, 0.0 / 4]]])
    q = np.zeros((2, 2))
    for _ in range(5000):
        v = q.max(axis=1)
        q = (p * (r + 0.975 * v[None, None, :])).sum(axis=2)
    np.testing.assert_allclose([c.q for c in sol.cells], q, rtol=1e-6)
    # The paper's performance column at ξ = 0: (1 − γ) V(1) = 0.421.
    assert (1 - 0.975) * max(sol.cells[0].q) == pytest.approx(0.421, abs=0.005)


def test_behaviour_figures_equal_a_dense_evaluation_of_the_logged_action_frequencies() -> None:
    rng = np.random.default_rng(5)
    n = 3000
    x = rng.integers(0, 4, n).astype(float)
    a = np.where(rng.random(n) < 0.7, x % 2, 1 - x % 2)  # each cell prefers one action
    nx = np.clip(x + np.where(a == 1, 1, -1) * (rng.random(n) < 0.8), 0, 3)
    frame = pd.DataFrame(
        {
            "episode": np.arange(n) // 30,
            "step": np.arange(n) % 30,
            "time": np.nan,
            "s.x": x,
            "action": a,
            "reward": (nx == 3).astype(float),
            "ns.x": nx,
            "terminated": False,
            "truncated": False,
        }
    )
    specs = _walk_specs(gamma=0.8)
    model = _fit(frame, specs)
    report = solve_model(model, specs[3])
    summary = report.solution().summary
    # Independent: frequencies counted here, P and R from the estimator, a dense linear solve.
    est = fit(model.counts, DirichletTransitions(1.0), MeanRewards())
    pi = np.array([[np.mean(a[x == s] == k) for k in (0, 1)] for s in range(4)])
    p = est.P.toarray()[:, :4]
    p_pi = np.einsum("sa,sak->sk", pi, p.reshape(4, 2, 4))
    r_pi = (pi * est.r_mean.reshape(4, 2)).sum(axis=1)
    v = np.linalg.solve(np.eye(4) - 0.8 * p_pi, r_pi)
    d0 = np.bincount(x[frame["step"] == 0].astype(int), minlength=4) / (n // 30)
    assert summary.behaviour.expected == pytest.approx(d0 @ v, rel=1e-9)
    assert summary.behaviour.method == summary.solved.method == "full"
    assert summary.behaviour.sigma > 0
    # Under the model, the ξ = 0 policy is at least as good as any other, behaviour included.
    assert summary.expectation_optimal is not None
    assert summary.expectation_optimal.expected >= summary.behaviour.expected - 1e-9


def _held_out_means(log: pd.DataFrame, gamma: float, every: int = 5) -> list[float]:
    """Mean truncated return of every 5th segment, for each offset the split may draw.

    Segments of H = ⌈log 0.01 / log γ⌉ steps (44 at γ = 0.9), numbered in log order.
    """
    h = int(np.ceil(np.log(0.01) / np.log(gamma) - 1e-12))
    per_episode = int(np.ceil((log["step"].max() + 1) / h))
    unit = log["episode"] * per_episode + log["step"] // h
    g = (log["reward"] * gamma ** (log["step"] % h)).groupby(unit).sum().to_numpy()
    ids = np.arange(g.size)
    return [float(g[(ids + k) % every == 0].mean()) for k in range(every)]


def test_model_check_passes_on_a_markov_log() -> None:
    specs = _walk_specs()
    model = _fit(_walk_log(_markov_step, episodes=200, length=60, seed=1), specs)
    report = solve_model(model, specs[3])
    check = report.model_check
    # core.validation's check, on the improvement stage's held-out units: 1 in 5 of the 400
    # segments (each 60-step episode is cut into 44 + 16 steps at γ = 0.9).
    assert check.sample == "held-out"
    assert check.applicable
    assert check.passed, check.description
    assert check.episodes == 80
    assert check.z is not None
    assert abs(check.z) < 3
    # Independent: the observed mean return of one of the five possible held-out sets.
    log = _walk_log(_markov_step, episodes=200, length=60, seed=1)
    assert check.observed_mean is not None
    assert min(abs(check.observed_mean - m) for m in _held_out_means(log, 0.9)) < 1e-9


def test_model_check_fails_when_the_grid_hides_a_state_variable() -> None:
    specs = _walk_specs()
    model = _fit(_walk_log(_hidden_step, episodes=200, length=60, seed=2), specs)
    report = solve_model(model, specs[3])
    check = report.model_check
    assert check.applicable
    assert check.passed is False
    assert check.z is not None
    assert abs(check.z) > 3
    assert any(w.code == "model-check" for w in report.warnings)
    assert "DISAGREES" in check.description


def test_model_check_holds_out_one_unit_in_validation_every() -> None:
    specs = _walk_specs()
    solve = specs[3].model_copy(
        update={"improvement": specs[3].improvement.model_copy(update={"validation_every": 4})}
    )
    model = _fit(_walk_log(_markov_step, episodes=200, length=60, seed=3), specs)
    report = solve_model(model, solve)
    assert report.model_check.sample == "held-out"
    assert report.model_check.episodes == 400 // 4  # segments, as above
    assert report.model_check.passed


def test_model_check_runs_on_truncated_episodes_however_short() -> None:
    # Changed in issue 11: 0.99^60 = 0.55 made every truncated episode "too short" for the old
    # infinite-horizon check; the finite-horizon check predicts the 60-step return itself.
    specs = _walk_specs(gamma=0.99)
    model = _fit(_walk_log(_markov_step, episodes=20, length=60, seed=4), specs)
    report = solve_model(model, specs[3])
    assert report.model_check.applicable is True
    assert report.model_check.episodes == 4
    assert report.model_check.passed is not None
    assert not any(w.code == "no-model-check" for w in report.warnings)


def test_a_sweep_gives_one_solution_per_xi_and_the_percentile_curve() -> None:
    spec = parse_spec({**TABLE1, "solve": {**TABLE1["solve"], "xi": [2.0, 1.0, 0.0, -1.0]}})
    model = fit_model(lambda: iter([_table1_frame()]), spec.log, spec.grid, spec.estimator)
    report = solve_model(model, spec.solve)
    assert [s.xi for s in report.solutions] == [2.0, 1.0, 0.0, -1.0]
    assert [p.xi for p in report.curve] == [2.0, 1.0, 0.0, -1.0]
    for p, sol in zip(report.curve, report.solutions, strict=True):
        assert p.guaranteed == pytest.approx(p.expected - p.xi * p.sigma)
        assert p.guaranteed == sol.summary.solved.guaranteed
    # Larger ξ maximises a lower percentile: the guaranteed value falls as ξ grows.
    g = [p.guaranteed for p in report.curve]
    assert g == sorted(g)
    assert [round(p.confidence, 4) for p in report.curve] == [0.9772, 0.8413, 0.5, 0.1587]
    msg = "the report holds several ξ [2.0, 1.0, 0.0, -1.0]; choose one"
    with pytest.raises(SpecError, match=f"^{re.escape(msg)}$"):
        report.solution()


def test_a_fitted_model_survives_npz_and_json_without_pickle() -> None:
    specs = _walk_specs()
    model = _fit(_walk_log(_markov_step, episodes=30, length=60, seed=5), specs, holdout=0.2)
    back = FittedModel.from_parts(*stored_parts(model))
    a = solve_model(model, specs[3])
    b = solve_model(back, specs[3])
    assert a.model_dump() == b.model_dump()


def test_a_raising_progress_callback_cancels_fit_and_solve() -> None:
    specs = _walk_specs()
    frame = _walk_log(_markov_step, episodes=10, length=60, seed=6)
    seen: list[tuple[float, int, float]] = []

    def record(fraction: float, iteration: int, residual: float) -> None:
        seen.append((fraction, iteration, residual))

    model = _fit(frame, specs)
    solve_model(model, specs[3], progress=record)
    fractions = [f for f, _, _ in seen]
    assert fractions == sorted(fractions)
    assert fractions[-1] == 1.0

    class Cancelled(Exception):
        pass

    def cancel(*_: object) -> None:
        raise Cancelled

    with pytest.raises(Cancelled):
        solve_model(model, specs[3], progress=cancel)
    log, grid, est, _ = specs
    with pytest.raises(Cancelled):
        fit_model(lambda: iter([frame]), log, grid, est, progress=cancel)


def test_act_looks_states_up_in_the_policy() -> None:
    spec = parse_spec(TABLE1)
    model = fit_model(lambda: iter([_table1_frame()]), spec.log, spec.grid, spec.estimator)
    report = solve_model(model, spec.solve)
    out = act(report, model.grid, [[2.0], [1.0], [2.0]])
    sol = report.solution()
    assert [o.cell for o in out] == [1, 0, 1]
    assert out[0].probs == sol.cells[1].probs
    assert out[1].q_u == sol.cells[0].q_u
    # π(1,·) ≈ (0.61, 0.39): the suggested action is a1, logged as 1.
    assert (out[1].action, out[1].action_value) == (0, 1.0)
    msg = "dimension 's' has the discrete values [1, 2], found 3.0"
    with pytest.raises(SpecError, match=f"^{re.escape(msg)}$"):
        act(report, model.grid, [[3.0]])


def test_start_distribution_can_be_given_as_states() -> None:
    spec = parse_spec(
        {
            **TABLE1,
            "solve": {
                **TABLE1["solve"],
                "start": {"kind": "states", "states": [[1.0]], "weights": [1.0]},
            },
        }
    )
    model = fit_model(lambda: iter([_table1_frame()]), spec.log, spec.grid, spec.estimator)
    sol = solve_model(model, spec.solve).solution()
    expected = sum(p * q for p, q in zip(sol.cells[0].probs, sol.cells[0].q, strict=True))
    assert sol.summary.solved.expected == pytest.approx(expected, rel=1e-9)
    assert sol.summary.start == "1 given state(s)"


def test_policy_using_untried_actions_and_unvisited_cells_are_warned() -> None:
    frame = _table1_frame()
    frame = frame[~((frame["s.s"] == 2.0) & (frame["action"] == 1.0))]  # never a1 in state 2
    spec = parse_spec({**TABLE1, "solve": {**TABLE1["solve"], "xi": -2.0}})
    model = fit_model(lambda: iter([frame]), spec.log, spec.grid, spec.estimator)
    report = solve_model(model, spec.solve)
    codes = {w.code for w in report.warnings}
    assert "unvisited" in codes
    assert report.coverage.pairs_untried == 1
    sol = report.solution()
    uses_untried = sol.cells[1].probs[0] > 1e-9
    assert uses_untried == any(w.code == "untried-actions" for w in sol.warnings)


def _chunks_of(frame: pd.DataFrame, size: int) -> Callable[[], Iterator[pd.DataFrame]]:
    return lambda: (frame.iloc[i : i + size] for i in range(0, len(frame), size))


def test_chunked_fit_equals_whole_fit() -> None:
    specs = _walk_specs()
    frame = _walk_log(_markov_step, episodes=20, length=60, seed=7)
    log, grid, est, solve = specs
    whole = fit_model(_chunks_of(frame, len(frame)), log, grid, est)
    parts = fit_model(_chunks_of(frame, 37), log, grid, est)
    for k, v in whole.to_arrays().items():
        np.testing.assert_array_equal(parts.to_arrays()[k], v, err_msg=k)
    assert solve_model(whole, solve).model_dump() == solve_model(parts, solve).model_dump()


def test_no_gain_is_warned_whenever_the_verdict_is_not_deploy() -> None:
    # Changed in issue 11: the warning follows the verdict on ΔV (its bound at ξ), not
    # "solved.guaranteed − behaviour.expected"; an optimistic ξ < 0 never deploys.
    spec = parse_spec({**TABLE1, "solve": {**TABLE1["solve"], "xi": [1.0, 0.0, -3.0]}})
    model = fit_model(lambda: iter([_table1_frame()]), spec.log, spec.grid, spec.estimator)
    report = solve_model(model, spec.solve)
    flagged = [any(w.code == "no-gain" for w in s.warnings) for s in report.solutions]
    blocks = [s.improvement for s in report.solutions]
    assert flagged == [b.verdict != "deploy" for b in blocks]
    assert blocks[2].verdict != "deploy"
    for b in blocks:
        assert b.guaranteed == pytest.approx(b.expected - b.xi * b.sigma)
        assert b.corrected is False  # certain-optimal: the model's claim, uncorrected
        assert (b.verdict == "deploy") == (b.xi >= 0 and b.guaranteed > 0)
