import json
import re
from typing import Any

import pytest
import yaml
from pydantic import BaseModel

from core import estimate, spec
from core.errors import SpecError
from core.spec import LogSpec, PipelineSpec, load_spec, parse_spec

BOILER = """
{"log": {"format": "csv", "layout": "timeseries",
  "state": ["drum_pressure", "drum_level", "steam_flow", "feedwater_temp"],
  "action": "valve_step", "reward": "reward", "episode": "run_id", "time": "timestamp",
  "terminated": "terminated", "truncated": "truncated"},
 "grid": {"dims": [
  {"name": "drum_pressure", "kind": "uniform", "bins": 6, "low": 80.0, "high": 140.0},
  {"name": "drum_level", "kind": "quantile", "bins": 6},
  {"name": "steam_flow", "kind": "edges", "edges": [0, 20, 40, 60, 80, 100]},
  {"name": "feedwater_temp", "kind": "uniform", "bins": 6}]},
 "estimator": {"transitions": {"kind": "dirichlet", "alpha": 1.0}, "rewards": {"kind": "mean"}},
 "solve": {"xi": 1.0, "gamma": 0.99, "method": "full", "policy": "stochastic"}}
"""

TWO_STATE = """
{"log": {"format": "csv", "layout": "transitions", "state": ["s"], "next_state": ["s_next"],
  "action": "a", "reward": "r"},
 "grid": {"dims": [{"name": "s", "kind": "discrete"}]},
 "estimator": {"transitions": {"kind": "dirichlet", "alpha": 1.0},
  "rewards": {"kind": "normal", "noise_sd": 1.0, "prior_mean": 0.0, "prior_sd": 1.0}},
 "solve": {"xi": 1.0, "gamma": 0.975, "method": "full", "policy": "stochastic"}}
"""


def boiler() -> dict[str, Any]:
    return json.loads(BOILER)


def test_the_boiler_spec_from_the_issue_loads_as_written(tmp_path):
    path = tmp_path / "boiler.json"
    path.write_text(BOILER)
    loaded = load_spec(path)
    assert loaded.log.layout == "timeseries"
    assert loaded.log.episode == "run_id"
    assert [d.kind for d in loaded.grid.dims] == ["uniform", "quantile", "edges", "uniform"]
    assert loaded.grid.dims[2].edges == [0.0, 20.0, 40.0, 60.0, 80.0, 100.0]
    assert loaded.grid.dims[3].low is None
    assert loaded.solve.xis == [1.0]
    assert loaded.solve.tolerance == 1e-8
    assert loaded.solve.start.kind == "episodes"


def test_the_two_state_spec_from_the_issue_loads_as_written(tmp_path):
    path = tmp_path / "two_state.json"
    path.write_text(TWO_STATE)
    loaded = load_spec(path)
    assert loaded.log.next_state == ["s_next"]
    assert loaded.grid.dims[0].kind == "discrete"
    assert loaded.estimator.rewards.kind == "normal"
    assert loaded.solve.gamma == 0.975


def test_yaml_and_json_give_the_same_spec(tmp_path):
    (tmp_path / "a.json").write_text(BOILER)
    (tmp_path / "a.yaml").write_text(yaml.safe_dump(boiler()))
    assert load_spec(tmp_path / "a.yaml") == load_spec(tmp_path / "a.json")


def test_estimator_specs_map_to_the_core_dataclasses():
    transitions, rewards = parse_spec(json.loads(TWO_STATE)).estimator.to_core()
    assert transitions == estimate.DirichletTransitions(alpha=1.0)
    assert rewards == estimate.NormalRewards(noise_sd=1.0, prior_mean=0.0, prior_sd=1.0)
    data = boiler()
    data["estimator"] = {
        "transitions": {"kind": "frequentist"},
        "rewards": {"kind": "normal-gamma", "mu0": 1.0, "kappa0": 2.0, "alpha0": 3.0},
    }
    transitions, rewards = parse_spec(data).estimator.to_core()
    assert transitions == estimate.FrequentistTransitions()
    assert rewards == estimate.NormalGammaRewards(mu0=1.0, kappa0=2.0, alpha0=3.0, beta0=0.0)
    data["estimator"] = {"rewards": {"kind": "mean"}}
    transitions, rewards = parse_spec(data).estimator.to_core()
    assert transitions == estimate.DirichletTransitions(alpha=1.0)
    assert rewards == estimate.MeanRewards()


def test_a_list_of_xi_is_a_sweep():
    data = boiler()
    data["solve"]["xi"] = [0, 1.5, -2]
    data["solve"]["objective"] = "certain-optimal"
    assert parse_spec(data).solve.xis == [0.0, 1.5, -2.0]


def test_an_improvement_needs_xi_at_least_zero_and_a_registered_method():
    data = boiler()
    data["solve"]["xi"] = [0, -1]
    with pytest.raises(SpecError, match="xi must be ≥ 0 with objective 'improvement'"):
        parse_spec(data)
    data["solve"]["xi"] = 1
    data["solve"]["improvement"] = {"method": "no-such-method"}
    with pytest.raises(SpecError, match=r"solve\.improvement\.method"):
        parse_spec(data)
    data["solve"]["improvement"] = {"method": "pi-b-spibb", "n_wedge": 7}
    solve = parse_spec(data).solve
    assert (solve.objective, solve.improvement.method, solve.improvement.n_wedge) == (
        "improvement",
        "pi-b-spibb",
        7.0,
    )


def _set(path: str, value: Any):
    def apply(data: dict[str, Any]) -> None:
        *parents, last = path.split("/")
        node: Any = data
        for part in parents:
            node = node[int(part)] if part.isdigit() else node[part]
        if value is _DELETE:
            del node[last]
        elif last.isdigit():
            node[int(last)] = value
        else:
            node[last] = value

    return apply


_DELETE = object()

ERRORS = [
    (
        [_set("grid/dims/1/bins", 0)],
        ["grid.dims[1].bins: must be ≥ 1, got 0"],
    ),
    (
        [_set("grid/dims/0/bin", 3), _set("solve/gamma", 1)],
        [
            "grid.dims[0].bin: unknown key; allowed keys: bins, high, kind, low, name",
            "solve.gamma: must be < 1.0, got 1",
        ],
    ),
    (
        [_set("grid/dims/3/kind", "unifrm")],
        [
            "grid.dims[3]: kind must be one of 'uniform', 'quantile', 'edges', 'discrete', "
            "got 'unifrm'"
        ],
    ),
    (
        [_set("estimator/rewards", {})],
        ["estimator.rewards: kind must be one of 'mean', 'normal', 'normal-gamma', got none"],
    ),
    (
        [_set("grid/dims/2/edges", [0, 10, 10])],
        ["grid.dims[2].edges: must be strictly increasing, got edges[1]=10.0 and edges[2]=10.0"],
    ),
    (
        [_set("grid/dims/2/edges", [5])],
        ["grid.dims[2].edges: must have at least 2 items, got [5]"],
    ),
    (
        [_set("grid/dims/0/low", 150.0)],
        ["grid.dims[0]: low must be < high, got low=150.0, high=140.0"],
    ),
    (
        [_set("grid/dims/1/name", "drum_pressure")],
        [
            "grid: dimension names must be unique, got ['drum_pressure'] more than once",
        ],
    ),
    (
        [_set("grid/dims/1/name", "level")],
        [
            "(top level): grid dimensions ['level'] are not state keys of the log "
            "['drum_pressure', 'drum_level', 'steam_flow', 'feedwater_temp']; state keys "
            "['drum_level'] have no grid dimension"
        ],
    ),
    (
        [_set("solve/xi", "high")],
        ["solve.xi: must be a number or a non-empty list of numbers, got 'high'"],
    ),
    ([_set("solve/xi", [])], ["solve.xi: must be a number or a non-empty list of numbers, got []"]),
    (
        [_set("solve/method", "newton")],
        ["solve.method: must be 'full', 'diagonal' or 'diagonal-qm', got 'newton'"],
    ),
    ([_set("solve/tolerance", 0)], ["solve.tolerance: must be > 0.0, got 0"]),
    ([_set("solve/max_iterations", 2.5)], ["solve.max_iterations: must be an integer, got 2.5"]),
    (
        [_set("log/format", "feather")],
        ["log.format: must be 'csv', 'mcap' or 'parquet', got 'feather'"],
    ),
    ([_set("log/state", [])], ["log.state: must have at least 1 item, got []"]),
    ([_set("log/action", _DELETE)], ["log.action: is required"]),
    ([_set("log/episode", 3)], ["log.episode: must be a string, got 3"]),
    ([_set("log/delimiter", ";;")], ["log.delimiter: must have at most 1 character(s), got ';;'"]),
    ([_set("log/header", "sometimes")], ["log.header: must be true or false, got 'sometimes'"]),
    (
        [_set("estimator/transitions/alpha", -1)],
        ["estimator.transitions.alpha: must be ≥ 0.0, got -1"],
    ),
    (
        [_set("estimator/rewards", {"kind": "normal"})],
        ["estimator.rewards.noise_sd: is required"],
    ),
    ([_set("grid", [])], ["grid: must be a mapping, got []"]),
    (
        [_set("solve/start", {"kind": "states", "states": [[1.0, 2.0]]})],
        [
            "(top level): solve.start.states must have 4 values each (one per state key "
            "['drum_pressure', 'drum_level', 'steam_flow', 'feedwater_temp']), got 2",
        ],
    ),
    (
        [_set("solve/start", {"kind": "states", "states": [[1, 2, 3, 4]], "weights": [-1]})],
        ["solve.start: weights must be ≥ 0 with a positive sum, got [-1.0]"],
    ),
    (
        [_set("solve/start", {"kind": "states", "states": [[1, 2, 3, 4]], "weights": [1, 2]})],
        ["solve.start: weights must have one entry per state (1), got 2"],
    ),
    (
        [_set("solve/start", {"kind": "states", "states": [[1, 2, 3, 4], [1]]})],
        ["solve.start: states must all have the same length, got lengths [1, 4]"],
    ),
    (
        [_set("grid/dims/0", {"name": "drum_pressure", "kind": "discrete", "values": [1, 1]})],
        ["grid.dims[0].values: must be distinct, got [1.0, 1.0]"],
    ),
]


@pytest.mark.parametrize(("changes", "problems"), ERRORS)
def test_invalid_specs_are_reported_with_every_location(changes, problems):
    data = boiler()
    for change in changes:
        change(data)
    msg = "Invalid request body:\n" + "\n".join(f"  {p}" for p in problems)
    with pytest.raises(SpecError, match=f"^{re.escape(msg)}$") as info:
        parse_spec(data, source="request body")
    assert info.value.fields["problems"] == problems


LOG = {"format": "csv", "state": ["s"], "action": "a", "reward": "r"}

LOG_ERRORS = [
    ({"layout": "transitions"}, "next_state is required for the 'transitions' layout"),
    ({"next_state": ["t"]}, "next_state is only allowed with the 'transitions' layout"),
    (
        {"layout": "transitions", "next_state": ["t", "u"]},
        "next_state must have one key per state key (1), got 2",
    ),
    ({"episode_gap": 5.0}, "episode_gap needs a time key"),
    ({"state": ["s", "s"]}, "state keys must be unique, got ['s', 's']"),
    ({"action_labels": ["up", "up"]}, "action_labels must be unique, got ['up', 'up']"),
    ({"header": False}, "columns is required when header is false"),
    ({"columns": ["s", "a", "r"]}, "columns is only allowed when header is false"),
    (
        {"header": False, "columns": ["s", "a"]},
        "keys ['r'] are not in columns ['s', 'a']",
    ),
    ({"delimiter": ","} | {"decimal": ","}, "delimiter and decimal must differ, got ',' for both"),
    ({"topic": "/x"}, "topic is an MCAP option; this log is csv"),
    ({"format": "mcap"}, "topic is required for mcap logs"),
    (
        {"format": "mcap", "topic": "/s", "delimiter": ";"},
        "delimiter is a CSV option; this log is mcap",
    ),
    (
        {"format": "mcap", "topic": "/s", "reward": "/r:value"},
        "topic-qualified keys ['/r:value'] need 'align'",
    ),
    (
        {"format": "mcap", "topic": "/s", "reward": ":value", "align": {"tolerance": 0.1}},
        "key ':value' must be 'path' or 'topic:path'",
    ),
]


@pytest.mark.parametrize(("change", "problem"), LOG_ERRORS)
def test_inconsistent_log_options_are_rejected(change, problem):
    data = {
        "log": LOG | change,
        "grid": {"dims": [{"name": "s", "kind": "discrete"}]},
        "solve": {"xi": 0, "gamma": 0.9},
    }
    data["grid"]["dims"][0]["name"] = data["log"]["state"][0]
    msg = f"Invalid specification:\n  log: {problem}"
    with pytest.raises(SpecError, match=f"^{re.escape(msg)}$"):
        parse_spec(data)


def test_an_mcap_log_with_alignment_accepts_topic_qualified_keys():
    log = LogSpec(
        format="mcap",
        topic="/step",
        state=["x", "/imu:angular.z"],
        action="a",
        reward="/reward:value",
        align={"tolerance": 0.05},
    )
    assert spec.split_reference("/imu:angular.z") == ("/imu", "angular.z")
    assert spec.split_reference("pose.position[2]") == (None, "pose.position[2]")
    assert log.source_keys() == ["x", "/imu:angular.z", "a", "/reward:value"]


def test_load_spec_reports_unreadable_and_unparseable_files(tmp_path):
    missing = tmp_path / "nope.json"
    name = repr(str(missing))
    msg = f"Cannot read the specification {name}: [Errno 2] No such file or directory: {name}"
    with pytest.raises(SpecError, match=f"^{re.escape(msg)}$"):
        load_spec(missing)
    bad_json = tmp_path / "bad.json"
    bad_json.write_text('{"log": }')
    msg = f"Cannot parse {str(bad_json)!r} as JSON: Expecting value at line 1, column 9"
    with pytest.raises(SpecError, match=f"^{re.escape(msg)}$"):
        load_spec(bad_json)
    bad_yaml = tmp_path / "bad.yaml"
    bad_yaml.write_text("log: [1, 2\n")
    with pytest.raises(
        SpecError, match=f"^Cannot parse {re.escape(repr(str(bad_yaml)))} as YAML: "
    ):
        load_spec(bad_yaml)
    scalar = tmp_path / "scalar.yaml"
    scalar.write_text("42\n")
    msg = f"Invalid {scalar}: expected a mapping with keys log, grid, estimator, solve, got 42"
    with pytest.raises(SpecError, match=f"^{re.escape(msg)}$"):
        load_spec(scalar)


def test_yaml_infinity_is_not_a_valid_number(tmp_path):
    path = tmp_path / "inf.yaml"
    data = boiler()
    data["grid"]["dims"][0]["high"] = float("inf")
    path.write_text(yaml.safe_dump(data))
    msg = f"Invalid {path}:\n  grid.dims[0].high: must be a finite number, got inf"
    with pytest.raises(SpecError, match=f"^{re.escape(msg)}$"):
        load_spec(path)


def _models() -> list[type[BaseModel]]:
    return [
        v
        for v in vars(spec).values()
        if isinstance(v, type)
        and issubclass(v, BaseModel)
        and v.__module__.startswith(f"{spec.__name__}.")
        and not v.__name__.startswith("_")
    ]


@pytest.mark.parametrize("model", _models(), ids=lambda m: m.__name__)
def test_every_field_has_a_description_and_an_example(model):
    for name, info in model.model_fields.items():
        assert info.description, f"{model.__name__}.{name}"
        assert info.examples, f"{model.__name__}.{name}"


@pytest.mark.parametrize("model", _models(), ids=lambda m: m.__name__)
def test_every_model_forbids_unknown_keys(model):
    assert model.model_config["extra"] == "forbid"


def test_the_pipeline_schema_has_each_model_once():
    schema = PipelineSpec.model_json_schema()
    names = set(schema["$defs"])
    assert {"LogSpec", "GridSpec", "EstimatorSpec", "SolveSpec", "UniformDim", "EdgesBins"} <= names
    assert schema["properties"]["log"]["description"] == "How to read the log."


@pytest.mark.parametrize(
    "log",
    [
        {"format": "csv", "state": ["x"], "action": "u", "reward": "r"},
        {"format": "mcap", "topic": "/plant", "state": ["x"], "action": "u", "reward": "r"},
    ],
)
def test_a_full_dump_of_a_log_spec_validates_again(log: dict[str, object]) -> None:
    spec = LogSpec.model_validate(log)
    assert LogSpec.model_validate(spec.model_dump(mode="json")) == spec
