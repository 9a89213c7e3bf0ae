"""Keep README.md's prose honest: its settings, API paths and example files exist.

The README's commands and their outputs are run and compared by tests/test_readme_exec.py; the
checks here cover what it does not run (names in the prose, the configuration table, the two
commands of the CI contract) and the client's numbers against the paper.

No network: the client in ``examples/client.py`` is driven through FastAPI's ``TestClient``
(an ``httpx.Client``) on an app with a temp data directory and the thread executor.
"""

from __future__ import annotations

import importlib.util
import io
import json
import re
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from fastapi.testclient import TestClient

from service.main import create_app
from service.settings import Settings

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
OPENAPI_PATHS = set(json.loads((ROOT / "openapi" / "openapi.json").read_text())["paths"])

# The paper's Table 1, row ξ = 1: π(1, a1), π(2, a1). docs/decisions.md#d13: the policy columns are
# reproducible to about 0.02 at γ = 0.975; tests/core/solvers/test_table1.py uses 0.03.
PAPER_PI_A1 = [0.61, 0.78]
PAPER_ATOL = 0.03


def variables(text: str) -> set[str]:
    """The ``SIGMAQ_*`` names a text mentions, as settings field names."""
    return {name.lower() for name in re.findall(r"\bSIGMAQ_([A-Z][A-Z0-9_]*)", text)}


def api_paths(text: str) -> set[str]:
    """The ``/v1/...`` paths a text uses, without query strings or trailing punctuation."""
    found = set()
    for raw in re.findall(r"/v1/[^\s\"'`)\]?]*", text):
        path = raw.rstrip(".,:;…")
        if path:
            found.add(path)
    return found


def _is_parameter(segment: str) -> bool:
    """Whether a README path segment stands for an id: ``$DS``, ``{id}`` or a real id."""
    return (
        segment.startswith(("$", "{"))
        or re.fullmatch(r"(ds|md|po|jb)_[0-9a-f]{16}", segment) is not None
    )


def matches(path: str, template: str) -> bool:
    """Whether a README path fits an OpenAPI path template (ids for ``{...}`` segments)."""
    given, wanted = path.strip("/").split("/"), template.strip("/").split("/")
    if len(given) != len(wanted):
        return False
    return all(
        g == w or (w.startswith("{") and _is_parameter(g))
        for g, w in zip(given, wanted, strict=True)
    )


def unknown_paths(text: str) -> list[str]:
    """The paths of ``text`` that no OpenAPI operation serves."""
    return sorted(p for p in api_paths(text) if not any(matches(p, t) for t in OPENAPI_PATHS))


def example_files(text: str) -> set[str]:
    """The ``examples/...`` file names a text mentions."""
    return {m.rstrip(".,:;") for m in re.findall(r"\bexamples/[\w.-]+(?:/[\w.-]+)*", text)}


def config_defaults(text: str) -> dict[str, str]:
    """The configuration table: field name -> the default column as written."""
    rows = re.findall(r"^\| `SIGMAQ_([A-Z0-9_]+)` \| ([^|]+) \|", text, flags=re.MULTILINE)
    return {name.lower(): default.strip() for name, default in rows}


def rendered_default(name: str) -> str:
    """How the README's table is to show the default of a settings field."""
    field = Settings.model_fields[name]
    value = field.get_default(call_default_factory=True)
    if value == []:
        return "empty"
    if isinstance(value, bool):
        return f"`{str(value).lower()}`"
    return f"`{value}`"


def load_client() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "sigmaq_example_client", ROOT / "examples" / "client.py"
    )
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_variable_the_readme_names_is_a_setting_and_every_setting_is_documented() -> None:
    named = variables(README)
    fields = set(Settings.model_fields)
    assert sorted(named - fields) == []
    assert sorted(fields - named) == []


def test_the_configuration_table_lists_every_setting_with_its_real_default() -> None:
    table = config_defaults(README)
    assert sorted(table) == sorted(Settings.model_fields)
    for name, written in table.items():
        assert written.startswith(rendered_default(name)), name


def test_the_variable_finder_sees_a_name_that_is_not_a_setting() -> None:
    assert variables("set SIGMAQ_NO_SUCH_THING=1 or SIGMAQ_PORT, see SIGMAQ_*") == {
        "no_such_thing",
        "port",
    }


def test_every_api_path_in_the_readme_is_in_the_openapi_document() -> None:
    paths = api_paths(README)
    assert len(paths) >= 10  # the walk-through uses every resource; an empty match is a bug
    assert unknown_paths(README) == []


def test_the_path_check_rejects_paths_the_api_does_not_have() -> None:
    text = "curl $B/v1/policies/$PO/act and /v1/policies/po_0123456789abcdef/acts?x=1 /v1/nope."
    assert unknown_paths(text) == ["/v1/nope", "/v1/policies/po_0123456789abcdef/acts"]


def test_every_example_file_the_readme_names_exists() -> None:
    names = example_files(README)
    assert {"examples/table1.csv", "examples/client.py"} <= names
    assert sorted(n for n in names if not (ROOT / n).is_file()) == []


def test_the_readme_keeps_the_two_commands_of_the_ci_contract() -> None:
    section = README.split("## The two commands", 1)[1].split("\n## ", 1)[0]
    assert "\n    make serve\n" in section
    assert "\n    make test\n" in section


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    settings = Settings(
        data_dir=tmp_path, executor="thread", workers=1, allowed_hosts=["testserver"]
    )
    with TestClient(create_app(settings)) as test_client:
        yield test_client


def test_the_example_client_runs_the_whole_flow_and_cleans_up(client: TestClient) -> None:
    # What the client prints is compared by tests/test_readme_exec.py, which runs it from the
    # README against a real server.
    report = load_client().run(client, io.StringIO())

    (solution,) = report["solutions"]
    assert solution["xi"] == 1.0
    probs = np.array([cell["probs"] for cell in solution["cells"]])
    np.testing.assert_allclose(probs.sum(axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(probs[:, 0], PAPER_PI_A1, atol=PAPER_ATOL)
    for cell in solution["cells"]:
        q, sigma = np.array(cell["q"]), np.array(cell["sigma_q"])
        np.testing.assert_allclose(cell["q_u"], q - sigma, rtol=1e-12, atol=1e-12)
    solved = solution["summary"]["solved"]
    assert solved["guaranteed"] == pytest.approx(solved["expected"] - solved["sigma"], rel=1e-12)

    for resource in ("datasets", "models", "policies"):
        assert client.get(f"/v1/{resource}").json()["count"] == 0, resource
