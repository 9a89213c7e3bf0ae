"""Spec text with hostile nesting or size is a SpecError naming the problem (issue 12, item 2)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from core.errors import SpecError
from core.spec import MAX_DEPTH, load_spec, parse_document
from core.spec.document import MAX_DOCUMENT_CHARS, nesting_depth

DEEP = 200_000


@pytest.mark.parametrize("syntax", ["json", "yaml"])
@pytest.mark.parametrize("brackets", ["[]", "{}"])
def test_200000_nested_brackets_are_a_spec_error(syntax: str, brackets: str) -> None:
    opening, closing = brackets
    text = opening * DEEP + closing * DEEP if opening == "[" else '{"a":' * DEEP + "1" + "}" * DEEP
    with pytest.raises(SpecError, match=f"nested more than {MAX_DEPTH} levels deep"):
        parse_document(text, syntax=syntax, source="the doc")  # type: ignore[arg-type]


@pytest.mark.parametrize("syntax", ["json", "yaml"])
def test_nesting_just_past_the_bound_is_refused_and_at_it_accepted(syntax: str) -> None:
    at = "[" * MAX_DEPTH + "]" * MAX_DEPTH
    past = "[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1)
    parsed = parse_document(at, syntax=syntax, source="x")  # type: ignore[arg-type]
    assert nesting_depth(parsed) == MAX_DEPTH
    with pytest.raises(SpecError, match="nested more than"):
        parse_document(past, syntax=syntax, source="x")  # type: ignore[arg-type]


def test_yaml_block_nesting_counts_like_brackets() -> None:
    text = "".join(f"{'  ' * i}k:\n" for i in range(MAX_DEPTH + 1)) + "  " * (MAX_DEPTH + 1) + "1\n"
    with pytest.raises(SpecError, match="nested more than"):
        parse_document(text, syntax="yaml", source="x")


def test_nesting_depth_counts_by_hand() -> None:
    assert nesting_depth(3) == 0
    assert nesting_depth([]) == 1
    assert nesting_depth({"a": [1, {"b": []}], "c": 2}) == 4


def test_an_overlong_document_is_refused_before_parsing() -> None:
    with pytest.raises(SpecError, match=f"more than the limit of {MAX_DOCUMENT_CHARS}"):
        parse_document(" " * (MAX_DOCUMENT_CHARS + 1), syntax="json", source="x")


@pytest.mark.parametrize("suffix", [".json", ".yaml"])
def test_load_spec_names_the_file_of_a_deep_document(tmp_path: Path, suffix: str) -> None:
    path = tmp_path / f"deep{suffix}"
    path.write_text("[" * DEEP + "]" * DEEP)
    with pytest.raises(SpecError, match=f"^Cannot parse {str(path)!r}: it is nested more"):
        load_spec(path)


def test_a_real_spec_is_far_from_the_bound() -> None:
    example = Path(__file__).resolve().parents[2] / "examples" / "table1.json"
    assert nesting_depth(json.loads(example.read_text())) < 10
