"""The improvement objective through the pipeline: invariance, verdict rules, deferral."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from core.improvement_stage import Choice, Outcome
from core.pipeline import fit_model, solve_model
from core.report import Report
from core.report.verdict import verdict
from core.spec import PipelineSpec
from core.validation import Validation

GAMMA = 0.9
N_STATES = 6


def _chain_log(seed: int, *, episodes: int = 300, shift: float = 0.0, scale: float = 1.0):
    """A chain 0..5: action 1 moves right w.p. 0.8, action 0 w.p. 0.3, else stay; each step
    costs 1, reaching 5 pays 10 and terminates. The operators take action 1 w.p. 0.3.
    Episodes are truncated at 30 steps.

    ``shift``/``scale``: rewards r → k(r + c), with c/(1−γ) in all on the terminating step,
    which leaves the decision problem unchanged (every value moves to k(V + c/(1−γ))).
    """
    rng = np.random.default_rng(seed)
    rows = []
    for e in range(episodes):
        x = 0
        for t in range(30):
            a = int(rng.random() < 0.3)
            nx = min(x + 1, N_STATES - 1) if rng.random() < (0.8 if a else 0.3) else x
            done = nx == N_STATES - 1
            r = -1.0 + (10.0 if done else 0.0) + rng.normal(0.0, 0.1)
            r = scale * (r + (shift / (1 - GAMMA) if done else shift))
            rows.append((e, t, float(x), float(a), r, float(nx), done, t == 29 and not done))
            x = nx
            if done:
                break
    ep, st, s, a, r, ns, term, trunc = map(np.array, zip(*rows, strict=True))
    return pd.DataFrame(
        {
            "episode": ep.astype(np.int64),
            "step": st.astype(np.int64),
            "time": np.full(ep.size, np.nan),
            "s.x": s,
            "action": a,
            "reward": r,
            "ns.x": ns,
            "terminated": term.astype(bool),
            "truncated": trunc.astype(bool),
        }
    )


def _spec(**solve: object) -> PipelineSpec:
    return PipelineSpec.model_validate(
        {
            "log": {"format": "csv", "state": ["x"], "action": "a", "reward": "r"},
            "grid": {"dims": [{"name": "x", "kind": "discrete"}]},
            "solve": {"xi": [0.0, 1.0, 2.0], "gamma": GAMMA, **solve},
        }
    )


def _report(frame: pd.DataFrame, spec: PipelineSpec) -> Report:
    model = fit_model(lambda: iter([frame]), spec.log, spec.grid, spec.estimator)
    return solve_model(model, spec.solve)


def _chain_values(policy: np.ndarray) -> float:
    """The exact start value of ``policy`` (rows per state) on the true chain, unshifted."""
    p = np.zeros((N_STATES, 2, N_STATES))
    r = np.full((N_STATES, 2), -1.0)
    for x in range(N_STATES - 1):
        for a, up in ((0, 0.3), (1, 0.8)):
            p[x, a, x + 1], p[x, a, x] = up, 1 - up
            r[x, a] += 10.0 * up if x + 1 == N_STATES - 1 else 0.0
    p[:, :, N_STATES - 1] = 0.0  # reaching the goal terminates: value 0 after it
    p_pi = np.einsum("sa,sak->sk", policy, p)
    v = np.linalg.solve(np.eye(N_STATES) - GAMMA * p_pi, (policy * r).sum(axis=1))
    return float(v[0])


def test_sigmaq_deploys_a_truly_better_policy_and_defers_where_there_is_no_data() -> None:
    report = _report(_chain_log(1), _spec())
    behaviour = np.tile([0.7, 0.3], (N_STATES, 1))
    for sol in report.solutions:
        imp = sol.improvement
        assert imp.method == "sigmaq"
        assert imp.corrected
        assert imp.guaranteed <= imp.expected
        policy = np.array([c.probs for c in sol.cells])
        if imp.verdict == "deploy":
            assert imp.guaranteed > 0
            assert imp.validated != "contradicted"
            # Independent: exact evaluation on the true chain.
            assert _chain_values(policy) > _chain_values(behaviour)
        goal = sol.cells[N_STATES - 1]
        assert goal.visits == 0  # the goal terminates: no transition leaves it
        assert goal.deferred
    assert report.solution(1.0).improvement.verdict == "deploy"


def test_reward_shift_and_scale_change_neither_policy_nor_verdict() -> None:
    c, k = 10.0, 3.0
    base = _report(_chain_log(2), _spec())
    moved = _report(_chain_log(2, shift=c, scale=k), _spec())
    for a, b in zip(base.solutions, moved.solutions, strict=True):
        ia, ib = a.improvement, b.improvement
        assert ia.verdict == ib.verdict
        assert ia.validated == ib.validated
        np.testing.assert_allclose(
            [x.probs for x in b.cells], [x.probs for x in a.cells], atol=1e-8
        )
        assert [x.deferred for x in a.cells] == [x.deferred for x in b.cells]
        for name in ("expected", "sigma", "guaranteed"):
            assert getattr(ib, name) == pytest.approx(k * getattr(ia, name), rel=1e-6, abs=1e-9)
        assert ib.probability == pytest.approx(ia.probability, abs=1e-9)
        # Values move to k(V + c/(1−γ)); the episodes start in cell 0.
        va, vb = a.summary.behaviour.expected, b.summary.behaviour.expected
        assert vb == pytest.approx(k * (va + c / (1 - GAMMA)), rel=1e-6)
    ca, cb = base.model_check, moved.model_check
    assert (ca.passed, ca.episodes) == (cb.passed, cb.episodes)
    assert cb.z == pytest.approx(ca.z, rel=1e-4)  # iterative finite-horizon solves


def test_a_reference_method_is_picked_by_name_and_claims_uncorrected() -> None:
    report = _report(_chain_log(3), _spec(improvement={"method": "pi-b-spibb", "n_wedge": 5}))
    for sol in report.solutions:
        imp = sol.improvement
        assert imp.method == "pi-b-spibb"
        assert not imp.corrected
        assert imp.xi_corrected == imp.xi
        assert imp.guaranteed == pytest.approx(imp.expected - imp.xi * imp.sigma)
        assert "not corrected" in imp.verdict_reason or imp.verdict != "deploy"


def _choice(**kw: object) -> Choice:
    base: dict[str, object] = {
        "xi": 1.0,
        "policy": np.eye(2),
        "deferred": np.zeros(2, dtype=bool),
        "expected": 1.0,
        "sigma": 0.4,
        "guaranteed": 0.6,
        "probability": 0.99,
        "corrected": True,
        "xi_corrected": 1.0,
    }
    return Choice(**{**base, **kw})  # type: ignore[arg-type]


def _validated(status: str) -> Validation:
    return Validation(status, f"{status} sentence", None, 5, None, None, None)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("guaranteed", "status", "word", "phrase"),
    [
        (0.6, "validated", "deploy", "held-out data confirm it"),
        (0.6, "not-validated", "deploy", "not validated"),
        (0.6, "contradicted", "not-better", "contradict"),
        (-0.2, "validated", "collect-more-data", "Not guaranteed better"),
    ],
)
def test_the_verdict_rules(guaranteed: float, status: str, word: str, phrase: str) -> None:
    outcome = Outcome(_choice(guaranteed=guaranteed), _validated(status))
    got, reason, validated, text = verdict(outcome)
    assert (got, validated, text) == (word, status, f"{status} sentence")
    assert phrase in reason


def test_the_verdict_never_deploys_an_optimistic_xi_or_a_kept_operation() -> None:
    assert verdict(Outcome(_choice(xi=-1.0, xi_corrected=-1.0), _validated("validated")))[0] != (
        "deploy"
    )
    kept = _choice(keeps_today=True, method_verdict="not-better", expected=0.0, guaranteed=0.0)
    got, reason, validated, _ = verdict(Outcome(kept, None))
    assert (got, validated) == ("not-better", "not-validated")
    assert "Keep today's operation" in reason


def test_a_contradicted_claim_hands_every_cell_back_to_the_operators(monkeypatch) -> None:
    import core.improvement_stage as stage

    monkeypatch.setattr(stage, "validate", lambda *a, **k: _validated("contradicted"))
    report = _report(_chain_log(1), _spec(xi=1.0))
    sol = report.solution(1.0)
    assert sol.improvement.verdict == "not-better"
    assert sol.improvement.validated == "contradicted"
    assert all(c.deferred for c in sol.cells)
    assert sol.improvement.deferred_cells == N_STATES
    # The block states what is served (ΔV = 0), not the rejected claim, whose figures the
    # reason names as rejected.
    info = sol.improvement
    assert (info.expected, info.sigma, info.probability, info.guaranteed) == (0.0, 0.0, 0.0, 0.0)
    assert "claimed a gain (E[ΔV] = +" in info.verdict_reason
    assert "the claim is rejected" in info.verdict_reason
    # What is served is the operators' distribution of the log (0.7 / 0.3 in visited cells).
    visited = [c for c in sol.cells if c.visits > 0]
    assert visited
    for c in visited:
        assert c.probs == pytest.approx([0.7, 0.3], abs=0.1)
