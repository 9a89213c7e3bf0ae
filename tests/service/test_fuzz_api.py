"""Schemathesis against the app's own OpenAPI document, bounded for the suite (issue 12).

All operations, positive and negative data, with and without API keys: no 5xx, only documented
status codes and content types, response bodies that match their schemas. ``bench/fuzz_api.py``
is the long run of the same thing.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.service._fuzz import fuzz_app

MAX_EXAMPLES = 6


@pytest.mark.parametrize("api_key", ["", "fuzz-key"], ids=["no keys", "keys"])
def test_no_operation_answers_5xx_or_off_its_document(tmp_path: Path, api_key: str) -> None:
    result = fuzz_app(tmp_path, max_examples=MAX_EXAMPLES, api_key=api_key)
    assert result.failures == []
    # It did fuzz: every operation, both modes, and not only refusals.
    assert result.requests >= 20 * 2 * 5
    assert any(200 <= status < 300 for status in result.statuses)
