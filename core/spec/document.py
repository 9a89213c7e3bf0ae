"""Parse a specification's text (JSON or YAML) with bounds on its size and nesting depth.

Every spec text a user sends goes through :func:`parse_document`: the CLI's spec file and the
HTTP upload's ``spec`` part. A document nested thousands of levels deep would otherwise end in
a :class:`RecursionError` somewhere in the JSON or YAML parser (or later, in validation or in
an error message that shows the value); here it is a :class:`~core.errors.SpecError` that says
what is wrong. A real specification is fewer than ten levels deep.
"""

from __future__ import annotations

import json
from typing import Any, Literal

import yaml

from core.errors import SpecError

__all__ = ["MAX_DEPTH", "MAX_DOCUMENT_CHARS", "nesting_depth", "parse_document"]

MAX_DEPTH = 64
"""Deepest nesting of lists and mappings accepted in a specification document."""

MAX_DOCUMENT_CHARS = 16 * 1024 * 1024
"""Longest specification text accepted, in characters (explicit grid edges fit many times)."""


def nesting_depth(value: Any, *, stop: int = MAX_DEPTH + 1) -> int:
    """How deeply lists and mappings nest in ``value`` (a scalar is 0, ``[]`` is 1).

    Iterative, so that it cannot itself overflow the stack; it stops counting at ``stop``.
    """
    deepest = 0
    pending: list[tuple[Any, int]] = [(value, 0)]
    while pending:
        item, depth = pending.pop()
        if isinstance(item, dict):
            children: Any = item.values()
        elif isinstance(item, list):
            children = item
        else:
            continue
        deepest = max(deepest, depth + 1)
        if deepest >= stop:
            return deepest
        pending.extend((child, depth + 1) for child in children)
    return deepest


def _too_deep(source: str) -> SpecError:
    msg = (
        f"Cannot parse {source}: it is nested more than {MAX_DEPTH} levels deep "
        "(a specification needs fewer than 10)"
    )
    return SpecError(msg, source=source, max_depth=MAX_DEPTH)


def parse_document(text: str, *, syntax: Literal["json", "yaml"], source: str) -> Any:
    """The parsed document of a specification's text.

    Args:
        text: The document.
        syntax: ``json`` or ``yaml`` (YAML is a superset of JSON).
        source: What to call the document in messages (a quoted file name, "the spec part").

    Returns:
        The parsed value (any JSON type; the caller validates it), at most :data:`MAX_DEPTH`
        levels deep.

    Raises:
        SpecError: The text is longer than :data:`MAX_DOCUMENT_CHARS`, is not valid JSON or
            YAML, or nests deeper than :data:`MAX_DEPTH`.
    """
    if len(text) > MAX_DOCUMENT_CHARS:
        msg = (
            f"Cannot parse {source}: it is {len(text)} characters long, more than the limit "
            f"of {MAX_DOCUMENT_CHARS}"
        )
        raise SpecError(msg, source=source, limit=MAX_DOCUMENT_CHARS)
    try:
        data = json.loads(text) if syntax == "json" else yaml.safe_load(text)
    except json.JSONDecodeError as err:
        msg = f"Cannot parse {source} as JSON: {err.msg} at line {err.lineno}, column {err.colno}"
        raise SpecError(msg, source=source) from None
    except yaml.YAMLError as err:
        msg = f"Cannot parse {source} as YAML: {err}"
        raise SpecError(msg, source=source) from None
    except RecursionError:
        # The parsers recurse once per nesting level; the stack ran out long before MAX_DEPTH
        # would have been reached by any real spec.
        raise _too_deep(source) from None
    if nesting_depth(data) > MAX_DEPTH:
        raise _too_deep(source)
    return data
