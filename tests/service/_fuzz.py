"""Run schemathesis over the app's own OpenAPI document, in-process (ASGI, no network).

Shared by the bounded test (tests/service/test_fuzz_api.py) and the long run
(bench/fuzz_api.py). Schemathesis's engine runs all its phases over every operation: the
documented examples, coverage (boundary and just-outside values of every constraint), fuzzing
with schema-valid (positive) and schema-breaking (negative) data, and the stateful phase
(sequences that follow the responses' links). The checks are: no 5xx, documented status codes
and content types, and response bodies that match their documented schemas.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import schemathesis
from schemathesis.engine import events, from_schema
from schemathesis.generation.modes import GenerationMode

from service.main import create_app
from tests.service.conftest import make_settings

CHECKS = [
    "not_a_server_error",
    "status_code_conformance",
    "content_type_conformance",
    "response_schema_conformance",
]


@dataclass
class FuzzResult:
    """What a run sent and found.

    Attributes:
        requests: Requests sent.
        statuses: Responses by status code.
        phases: Requests by schemathesis phase.
        failures: One line per failed check (operation, phase, check and its message).
        errors: Errors of the engine itself (a schema it cannot use, a crash).
    """

    requests: int = 0
    statuses: dict[int, int] = field(default_factory=dict)
    phases: dict[str, int] = field(default_factory=dict)
    failures: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)


def fuzz_app(data_dir: Path, *, max_examples: int, api_key: str = "") -> FuzzResult:
    """Fuzz a fresh app on ``data_dir`` (with ``api_key`` as its only key, if given)."""
    app = create_app(make_settings(data_dir, api_keys=api_key))
    headers = {"X-API-Key": api_key} if api_key else {}
    try:
        schema = schemathesis.openapi.from_asgi("/openapi.json", app, headers=headers)
        schema.config.update(headers=headers)
        schema.config.generation.update(
            modes=[GenerationMode.POSITIVE, GenerationMode.NEGATIVE], max_examples=max_examples
        )
        schema.config.checks.update(included_check_names=CHECKS)
        result = FuzzResult()
        for event in from_schema(schema).execute():
            if isinstance(event, events.ScenarioFinished):
                _record(event, result)
            elif isinstance(event, events.FatalError | events.NonFatalError):
                result.errors.append(repr(event))
        return result
    finally:
        app.state.executor.shutdown()


def _record(event: events.ScenarioFinished, out: FuzzResult) -> None:
    recorder = event.recorder
    out.requests += len(recorder.interactions)
    phase = str(event.phase.value)
    out.phases[phase] = out.phases.get(phase, 0) + len(recorder.interactions)
    for interaction in recorder.interactions.values():
        if interaction.response is not None:
            code = interaction.response.status_code
            out.statuses[code] = out.statuses.get(code, 0) + 1
    for checks in recorder.checks.values():
        for check in checks:
            if check.failure_info is not None:
                message = " / ".join(str(check.failure_info.failure).split("\n")[:3])
                out.failures.append(f"{event.label} [{phase}] {check.name}: {message}")
