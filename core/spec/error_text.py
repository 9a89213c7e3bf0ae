"""Pydantic validation errors as one line per problem: ``location: expected, got found``.

Generic over any pydantic model: the spec loaders use it, and so does the service for request
bodies.
"""

from __future__ import annotations

import types
import typing
from typing import Annotated, Any

from pydantic import (
    BaseModel,
    ValidationError,
)

__all__ = ["format_validation_error", "shorten"]


def format_validation_error(err: ValidationError, model: type[BaseModel]) -> list[str]:
    """Flatten a pydantic error into lines ``location: what was expected, got what was found``.

    Args:
        err: The error from validating ``model``.
        model: The model that was validated; its fields are walked to drop the discriminator
            tags that pydantic puts into error locations and to list the allowed keys when an
            unknown key is found.

    Returns:
        One line per problem, in pydantic's order, e.g. ``grid.dims[1].bins: must be ≥ 1, got 0``.
    """
    lines = []
    for e in err.errors(include_url=False):
        location, parent, node = _walk(model, e["loc"])
        lines.append(f"{location or '(top level)'}: {_describe(e, parent, node)}")
    return lines


def _walk(model: type[BaseModel], loc: tuple[int | str, ...]) -> tuple[str, Any, Any]:
    """Render ``loc`` as ``a.b[1].c`` and return the types of its parent and of itself.

    Discriminated-union members appear in pydantic locations as their tag (``dims.1.uniform``);
    they are skipped here because the user never wrote them.
    """
    text = ""
    node: Any = model
    parent: Any = model
    for part in loc:
        node = _unwrap(node)
        members = _union_members(node)
        if members is not None and isinstance(part, str):
            tagged = [m for m in members if _tag_of(m) == part]
            if tagged:
                node = tagged[0]
                continue
        parent = node
        if isinstance(part, int):
            text += f"[{part}]"
            args = typing.get_args(node)
            node = args[0] if args else Any
        else:
            text += f".{part}" if text else part
            fields = getattr(node, "model_fields", {})
            node = fields[part].annotation if part in fields else Any
    return text, _unwrap(parent), _unwrap(node)


def _unwrap(tp: Any) -> Any:
    """Strip ``Annotated`` and ``| None`` from a type."""
    while typing.get_origin(tp) is Annotated:
        tp = typing.get_args(tp)[0]
    if isinstance(tp, types.UnionType) or typing.get_origin(tp) is typing.Union:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1:
            return _unwrap(args[0])
    return tp


def _union_members(tp: Any) -> tuple[Any, ...] | None:
    if isinstance(tp, types.UnionType) or typing.get_origin(tp) is typing.Union:
        return typing.get_args(tp)
    return None


def _tag_of(tp: Any) -> str | None:
    fields = getattr(tp, "model_fields", {})
    kind = fields.get("kind")
    if kind is None:
        return None
    args = typing.get_args(kind.annotation)
    return str(args[0]) if args else None


_SIMPLE = {
    "missing": "is required",
    "float_type": "must be a number",
    "float_parsing": "must be a number",
    "int_type": "must be an integer",
    "int_parsing": "must be an integer",
    "int_from_float": "must be an integer",
    "string_type": "must be a string",
    "bool_type": "must be true or false",
    "bool_parsing": "must be true or false",
    "list_type": "must be a list",
    "model_type": "must be a mapping",
    "model_attributes_type": "must be a mapping",
    "dict_type": "must be a mapping",
    "finite_number": "must be a finite number",
}


def _describe(e: Any, parent: Any, node: Any) -> str:
    kind = e["type"]
    ctx = e.get("ctx", {})
    got = f", got {shorten(e.get('input'))}"
    if kind == "missing":
        return "is required"
    if kind == "extra_forbidden":
        allowed = sorted(getattr(parent, "model_fields", {}))
        return f"unknown key; allowed keys: {', '.join(allowed)}" if allowed else "unknown key"
    if kind in _SIMPLE:
        return _SIMPLE[kind] + got
    bounds = {"greater_than_equal": "≥", "greater_than": ">", "less_than": "<"}
    bounds["less_than_equal"] = "≤"
    if kind in bounds:
        limit = next(iter(ctx.values()))
        return f"must be {bounds[kind]} {limit}{got}"
    if kind == "too_short":
        n = ctx["min_length"]
        return f"must have at least {n} item{'s' if n != 1 else ''}{got}"
    if kind == "string_too_short":
        return f"must have at least {ctx['min_length']} character(s){got}"
    if kind == "string_too_long":
        return f"must have at most {ctx['max_length']} character(s){got}"
    if kind == "literal_error":
        return f"must be {ctx['expected']}{got}"
    if kind in ("union_tag_invalid", "union_tag_not_found"):
        tags = ", ".join(repr(_tag_of(m)) for m in _union_members(node) or ())
        found = f"got {ctx['tag']!r}" if kind == "union_tag_invalid" else "got none"
        return f"kind must be one of {tags}, {found}"
    if kind == "value_error":
        return str(ctx.get("error", e["msg"]))
    message = str(e["msg"])
    return message[:1].lower() + message[1:] + got


def shorten(value: Any, limit: int = 80) -> str:
    """``repr`` of a found value, cut to ``limit`` characters so messages stay readable."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."
