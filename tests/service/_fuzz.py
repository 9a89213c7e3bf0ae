"""Run schemathesis over every operation of the app's own OpenAPI document, in-process.

Shared by the bounded test (tests/service/test_fuzz_api.py) and the long run
(bench/fuzz_api.py). Each operation is fuzzed with schema-valid (positive) and schema-breaking
(negative) data through the ASGI app (no network); the checks are no 5xx, documented status
codes and content types, and response bodies that match their documented schemas.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis import checks
from schemathesis.generation.modes import GenerationMode

from service.main import create_app
from tests.service.conftest import make_settings

CHECKS = [
    checks.not_a_server_error,
    checks.status_code_conformance,
    checks.content_type_conformance,
    checks.response_schema_conformance,
]


@dataclass
class FuzzResult:
    """What a run sent and found.

    Attributes:
        requests: Requests sent.
        statuses: Responses by status code.
        failures: One line per failing case (operation, mode and the check's message).
    """

    requests: int = 0
    statuses: dict[int, int] = field(default_factory=dict)
    failures: list[str] = field(default_factory=list)


def fuzz_app(
    data_dir: Path,
    *,
    max_examples: int,
    api_key: str = "",
    progress: Callable[[str, FuzzResult], None] | None = None,
) -> FuzzResult:
    """Fuzz a fresh app on ``data_dir`` (with ``api_key`` as its only key, if given)."""
    app = create_app(make_settings(data_dir, api_keys=api_key))
    headers = {"X-API-Key": api_key} if api_key else {}
    try:
        schema = schemathesis.openapi.from_asgi("/openapi.json", app, headers=headers)
        result = FuzzResult()
        for operation in schema.get_all_operations():
            op = operation.ok()
            for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE):
                _fuzz_operation(op, mode, headers, max_examples, result)
            if progress is not None:
                progress(op.label, result)
        return result
    finally:
        app.state.executor.shutdown()


def _fuzz_operation(
    op: Any, mode: GenerationMode, headers: dict[str, str], max_examples: int, out: FuzzResult
) -> None:
    @settings(
        max_examples=max_examples,
        deadline=None,
        suppress_health_check=list(HealthCheck),
        database=None,
        derandomize=True,
    )
    @given(op.as_strategy(generation_mode=mode))
    def run(case: schemathesis.Case) -> None:
        out.requests += 1
        try:
            response = case.call_and_validate(checks=CHECKS, headers=headers)
        except AssertionError as err:  # schemathesis's failures are AssertionError subclasses
            first = str(err).strip().splitlines()[:3]
            out.failures.append(f"{op.label} [{mode.value}]: {' / '.join(first)}")
            return
        out.statuses[response.status_code] = out.statuses.get(response.status_code, 0) + 1

    try:
        run()
    except Unsatisfiable:
        # Negative data for an operation without parameters or body (GET /healthz): there is
        # nothing in the request to break.
        if mode is GenerationMode.POSITIVE:
            raise
