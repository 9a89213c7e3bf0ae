"""Schemathesis against the app's own OpenAPI document, bounded for the suite (issue 12).

All operations and all of schemathesis's phases (examples, coverage, positive and negative
fuzzing, stateful), with and without API keys: no 5xx, only documented status codes and
content types, response bodies that match their schemas. ``bench/fuzz_api.py`` is the long
run of the same thing.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.service._fuzz import fuzz_app

MAX_EXAMPLES = 5


@pytest.mark.parametrize("api_key", ["", "fuzz-key"], ids=["no keys", "keys"])
def test_no_operation_answers_5xx_or_off_its_document(tmp_path: Path, api_key: str) -> None:
    result = fuzz_app(tmp_path, max_examples=MAX_EXAMPLES, api_key=api_key)
    assert result.errors == []
    assert result.failures == []
    # It did fuzz: every phase ran, and not every answer was a refusal.
    assert set(result.phases) >= {"coverage", "fuzzing", "stateful"}
    assert result.requests >= 500
    assert any(200 <= status < 300 for status in result.statuses)
