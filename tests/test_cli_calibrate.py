"""``sigmaq calibrate``: the command's wiring of fit, certain-optimal solves and coverage."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from core.calibration import posterior_coverage
from core.pipeline import fit_log
from core.solvers import solve
from core.spec import load_spec
from service.cli import main

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
ARGS = ["calibrate", str(EXAMPLES / "table1.csv"), "--spec", str(EXAMPLES / "table1.json")]


def test_calibrate_prints_the_coverage_of_each_xi(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([*ARGS, "--samples", "300", "--seed", "4", "--xi", "0", "1"]) == 0
    out, err = capsys.readouterr()
    doc = json.loads(out)
    assert (doc["cells"], doc["actions"], doc["samples"], doc["seed"]) == (2, 2, 300, 4)
    # The same figures computed directly from the library's pieces.
    spec = load_spec(EXAMPLES / "table1.json")
    model = fit_log(EXAMPLES / "table1.csv", spec)
    estimate = model.estimate()
    solves = [
        solve(estimate, xi=x, gamma=0.975, method="full", policy="stochastic") for x in (0, 1)
    ]
    transitions, rewards = spec.estimator.to_core()
    direct = posterior_coverage(model.counts, transitions, rewards, solves, samples=300, seed=4)
    assert [(c["xi"], c["covered"], c["checks"]) for c in doc["coverage"]] == [
        (d.xi, d.covered, d.checks) for d in direct
    ]
    assert all(c["checks"] == 300 * 2 * 2 for c in doc["coverage"])
    assert "ξ = 1 (full)" in err
    assert "nominal Φ(ξ) = 0.841" in err
    assert np.isclose(doc["coverage"][1]["nominal"], 0.8413447460685429)


def test_calibrate_refuses_an_estimator_without_a_posterior(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = json.loads((EXAMPLES / "table1.json").read_text())
    spec["estimator"]["transitions"] = {"kind": "frequentist"}
    path = tmp_path / "spec.json"
    path.write_text(json.dumps(spec))
    args = ["calibrate", str(EXAMPLES / "table1.csv"), "--spec", str(path), "--samples", "5"]
    assert main(args) == 2
    assert "no posterior to sample from" in capsys.readouterr().err
