"""The solve options a plant without an opinion can leave out: ξ (a sweep) and γ."""

import json
from pathlib import Path

from core.spec import DEFAULT_GAMMA, DEFAULT_XI, parse_spec

ROOT = Path(__file__).resolve().parents[2]

LOG = {"format": "csv", "layout": "transitions", "state": ["s"], "next_state": ["s_next"]}
LOG |= {"action": "a", "reward": "r"}


def test_a_spec_without_a_solve_sweeps_xi_0_1_2_at_gamma_0_99():
    spec = parse_spec({"log": LOG, "grid": {"dims": [{"name": "s", "kind": "discrete"}]}})
    assert spec.solve.xis == [0.0, 1.0, 2.0]
    assert spec.solve.gamma == 0.99
    assert spec.solve.objective == "improvement"


def test_a_given_xi_or_gamma_replaces_only_its_own_default():
    grid = {"dims": [{"name": "s", "kind": "discrete"}]}
    spec = parse_spec({"log": LOG, "grid": grid, "solve": {"gamma": 0.9}})
    assert (spec.solve.xis, spec.solve.gamma) == ([0.0, 1.0, 2.0], 0.9)
    spec = parse_spec({"log": LOG, "grid": grid, "solve": {"xi": 1.5}})
    assert (spec.solve.xis, spec.solve.gamma) == ([1.5], 0.99)


def test_the_default_sweep_is_not_shared_between_specs():
    grid = {"dims": [{"name": "s", "kind": "discrete"}]}
    first = parse_spec({"log": LOG, "grid": grid})
    assert isinstance(first.solve.xi, list)
    first.solve.xi.append(7.0)
    assert parse_spec({"log": LOG, "grid": grid}).solve.xis == [0.0, 1.0, 2.0]


def test_the_openapi_document_shows_both_defaults():
    doc = json.loads((ROOT / "openapi" / "openapi.json").read_text(encoding="utf-8"))
    solve = doc["components"]["schemas"]["SolveSpec"]["properties"]
    assert solve["xi"]["default"] == list(DEFAULT_XI)
    assert solve["gamma"]["default"] == DEFAULT_GAMMA


def test_the_readme_spec_reference_states_both_defaults():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    xi_row = next(line for line in readme.splitlines() if line.startswith("| `solve` | `xi` |"))
    gamma_row = next(line for line in readme.splitlines() if line.startswith("| | `gamma` |"))
    assert "`[0, 1, 2]`" in xi_row
    assert "`0.99`" in gamma_row
