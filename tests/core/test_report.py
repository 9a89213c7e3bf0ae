import csv
import io
import json
import math
import re

import numpy as np
import pandas as pd
import pydantic
import pytest

from core.errors import SpecError
from core.pipeline import fit_model, solve_model
from core.report import CurvePoint, Report, finite, policy_table
from core.spec import parse_spec

SPEC = {
    "log": {"format": "csv", "state": ["x", "y"], "action": "u", "reward": "r",
            "action_labels": ["close", "open"]},
    "grid": {"dims": [{"name": "y", "kind": "discrete"},
                      {"name": "x", "kind": "edges", "edges": [0, 1, 2]}]},
    "solve": {"xi": [1.0, 0.0], "gamma": 0.9},
}  # fmt: skip


def _report() -> Report:
    rng = np.random.default_rng(0)
    n = 400
    x = rng.uniform(0, 2, n)
    y = rng.integers(0, 2, n).astype(float)
    u = rng.integers(0, 2, n).astype(float)
    nx = np.clip(x + np.where(u == 1, 0.5, -0.5) + rng.normal(0, 0.1, n), 0, 2)
    frame = pd.DataFrame(
        {
            "episode": np.arange(n) // 20,
            "step": np.arange(n) % 20,
            "time": np.nan,
            "s.x": x,
            "s.y": y,
            "action": u,
            "reward": nx,
            "ns.x": nx,
            "ns.y": y,
            "terminated": False,
            "truncated": False,
        }
    )
    spec = parse_spec(SPEC)
    model = fit_model(lambda: iter([frame]), spec.log, spec.grid, spec.estimator)
    return solve_model(model, spec.solve)


@pytest.fixture(scope="module")
def report() -> Report:
    return _report()


def test_report_json_round_trips_through_its_own_schema(report: Report) -> None:
    text = report.model_dump_json()
    back = Report.model_validate_json(text)
    assert back.model_dump() == report.model_dump()
    schema = Report.model_json_schema()
    assert {"CellPolicy", "Solution", "Summary", "ModelCheckInfo"} <= set(schema["$defs"])
    assert json.loads(text)["spec"]["solve"]["evaluation"] == "auto"  # defaults resolved
    # The OpenAPI document (serialization schema) still describes the spec in full.
    served = Report.model_json_schema(mode="serialization")
    assert served["properties"]["spec"]["$ref"] == "#/$defs/PipelineSpec"


def test_report_layout_follows_the_grid_spec_order_and_action_labels(report: Report) -> None:
    assert [d.name for d in report.dims] == ["y", "x"]
    assert report.dims[0].values == [0.0, 1.0]
    assert report.dims[0].edges is None
    assert report.dims[1].edges == [0.0, 1.0, 2.0]
    assert [(a.index, a.value, a.label) for a in report.actions] == [
        (0, 0.0, "close"),
        (1, 1.0, "open"),
    ]
    cell = report.solution(1.0).cells[3]
    assert cell.index == [1, 1]
    assert cell.bounds == [(1.0, 1.0), (1.0, 2.0)]
    assert cell.visits == sum(cell.action_visits)
    for c in report.solution(1.0).cells:
        assert c.q_u == pytest.approx([q - s for q, s in zip(c.q, c.sigma_q, strict=True)])
        assert sum(c.probs) == pytest.approx(1.0)


def test_policy_table_has_one_row_per_xi_and_cell_with_the_report_values(report: Report) -> None:
    rows = list(csv.DictReader(io.StringIO(policy_table(report))))
    assert len(rows) == 2 * 4
    assert list(rows[0]) == [
        "xi", "cell", "y.index", "y.low", "y.high", "x.index", "x.low", "x.high", "visits",
        "deferred", "p[close]", "p[open]", "q_u[close]", "q_u[open]", "action", "action_value",
        "action_q_u",
    ]  # fmt: skip
    for row in rows:
        sol = report.solution(float(row["xi"]))
        cell = sol.cells[int(row["cell"])]
        assert [float(row["p[close]"]), float(row["p[open]"])] == cell.probs
        assert [float(row["q_u[close]"]), float(row["q_u[open]"])] == cell.q_u
        assert row["action"] == str(cell.action)
        assert row["deferred"] == str(int(cell.deferred))
        assert row["action_value"] == ["close", "open"][cell.action]
        assert (int(row["x.index"]), float(row["x.low"])) == (cell.index[1], cell.bounds[1][0])


def test_a_report_refuses_non_finite_numbers() -> None:
    with pytest.raises(pydantic.ValidationError, match="finite number"):
        CurvePoint(xi=1.0, confidence=0.8, guaranteed=math.nan, expected=1.0, sigma=0.0)


@pytest.mark.parametrize(
    ("value", "expected"), [(1.5, 1.5), (math.nan, None), (-math.inf, None), (None, None)]
)
def test_finite_maps_undefined_figures_to_null(value: float | None, expected: float | None) -> None:
    assert finite(value) == expected


def test_asking_for_a_missing_xi_names_the_ones_there(report: Report) -> None:
    msg = "the report has no solution for ξ = 2.0; it has [1.0, 0.0]"
    with pytest.raises(SpecError, match=f"^{re.escape(msg)}$"):
        report.solution(2.0)
