"""Are the pipeline's verdicts right? Deploy precision and bound coverage on a known chain.

The chain of ``tests/core/test_improvement_pipeline.py``: states 0..5, action 1 moves right
w.p. 0.8, action 0 w.p. 0.3 (else stay); each step costs 1, reaching 5 pays 10 and
terminates; γ = 0.9; the operators take action 1 w.p. 0.3; episodes start in 0 and are
truncated at 30 steps. For each of ``--runs`` seeded logs of E episodes the whole pipeline
runs with the default solve (objective "improvement", SigmaQ's method, 1-in-5 hold-out,
validation) at ξ = 1 and 2. The recommended policy is evaluated exactly on the true chain,
with deferred cells run by the true operators (the deferral semantics). Printed per (E, ξ):
verdict counts, deploys that truly improve, runs whose true ΔV fell below the reported
guarantee (nominal at most 1 − Φ(ξ′) ≤ 1 − Φ(ξ)), and the held-out statuses of deploys.

Run from the repository root::

    .venv/bin/python bench/pipeline_verdicts.py [--runs 50] [--episodes 5 20]
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
import pandas as pd

from bench._common import print_environment
from core.pipeline import fit_model, solve_model
from core.spec import PipelineSpec

GAMMA, N, P_OPERATORS = 0.9, 6, 0.3
UP = (0.3, 0.8)


def _log(seed: int, episodes: int) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = []
    for e in range(episodes):
        x = 0
        for t in range(30):
            a = int(rng.random() < P_OPERATORS)
            nx = min(x + 1, N - 1) if rng.random() < UP[a] else x
            done = nx == N - 1
            r = -1.0 + (10.0 if done else 0.0) + rng.normal(0.0, 0.1)
            rows.append((e, t, float(x), float(a), r, float(nx), done, t == 29 and not done))
            x = nx
            if done:
                break
    ep, st, s, a, r, ns, term, trunc = map(np.array, zip(*rows, strict=True))
    return pd.DataFrame(
        {
            "episode": ep.astype(np.int64), "step": st.astype(np.int64),
            "time": np.nan, "s.x": s, "action": a, "reward": r, "ns.x": ns,
            "terminated": term.astype(bool), "truncated": trunc.astype(bool),
        }
    )  # fmt: skip


def _true_value(policy: np.ndarray) -> float:
    """Exact V^π(0) on the chain (the goal terminates: value 0 after it)."""
    p = np.zeros((N, 2, N))
    r = np.full((N, 2), -1.0)
    for x in range(N - 1):
        for a, up in enumerate(UP):
            p[x, a, x] = 1 - up
            if x + 1 < N - 1:
                p[x, a, x + 1] = up
            else:
                r[x, a] += 10.0 * up
    p_pi = np.einsum("sa,sak->sk", policy, p)
    v = np.linalg.solve(np.eye(N) - GAMMA * p_pi, (policy * r).sum(axis=1))
    return float(v[0])


def main() -> None:
    """Run the logs and print the table (module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=50)
    parser.add_argument("--episodes", type=int, nargs="+", default=[5, 20])
    args = parser.parse_args()
    print_environment("bench/pipeline_verdicts.py")
    spec = PipelineSpec.model_validate(
        {
            "log": {"format": "csv", "state": ["x"], "action": "a", "reward": "r"},
            "grid": {"dims": [{"name": "x", "kind": "discrete", "values": list(range(N))}]},
            "solve": {"xi": [1.0, 2.0], "gamma": GAMMA},
        }
    )
    operators = np.tile([1 - P_OPERATORS, P_OPERATORS], (N, 1))
    v_b = _true_value(operators)
    print(f"# true V(operators) = {v_b:.4f}; {args.runs} logs per size")
    head = "| episodes | ξ | verdicts | deploys truly better | true ΔV < guaranteed | held-out |"
    print(head)
    print("|---|---|---|---|---|---|")
    for episodes in args.episodes:
        stats: dict[float, dict[str, Counter[str]]] = {}
        for seed in range(args.runs):
            frame = _log(seed, episodes)
            model = fit_model(lambda f=frame: iter([f]), spec.log, spec.grid, spec.estimator)
            report = solve_model(model, spec.solve)
            for sol in report.solutions:
                imp = sol.improvement
                acting = np.array([c.probs for c in sol.cells])
                deferred = np.array([c.deferred for c in sol.cells])
                acting[deferred] = operators[deferred]  # the operators act there
                delta = _true_value(acting) - v_b
                st = stats.setdefault(sol.xi, {"verdict": Counter(), "x": Counter()})
                st["verdict"][imp.verdict] += 1
                st["x"]["below"] += delta < imp.guaranteed - 1e-12
                if imp.verdict == "deploy":
                    st["x"]["deploy_better"] += delta > 0
                    st["x"]["status " + imp.validated] += 1
        for xi, st in stats.items():
            v, x = st["verdict"], st["x"]
            deploys = v["deploy"]
            statuses = ", ".join(
                f"{k[7:]} {n}" for k, n in sorted(x.items()) if k.startswith("status")
            )
            print(
                f"| {episodes} | {xi:g} | {dict(v)} | {x['deploy_better']} of {deploys} | "
                f"{x['below']} of {args.runs} | {statuses or '–'} |"
            )


if __name__ == "__main__":
    main()
