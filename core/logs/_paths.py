"""Field paths into decoded messages: ``"pose.position[2]"``, ``"values[0]"``, ``"run_id"``.

A path is a field name followed by any number of ``.name`` and ``[index]`` steps. Decoded JSON
messages are dicts and lists; protobuf and ROS 2 messages are objects with attributes and
sequences. :func:`compile_path` turns a path into a getter for one of the two kinds.
"""

from __future__ import annotations

import operator
import re
from collections.abc import Callable
from typing import Any

from core.errors import SpecError

__all__ = ["compile_path", "describe_failure", "field_names", "parse_path"]

Step = str | int
_TOKEN = re.compile(r"\.?([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]")


def parse_path(path: str) -> list[Step]:
    """Split a field path into names (``str``) and indices (``int``).

    Raises:
        SpecError: The path does not have the form ``name(.name|[index])*``.
    """
    steps: list[Step] = []
    pos = 0
    while pos < len(path):
        match = _TOKEN.match(path, pos)
        if match is None or (pos == 0 and match.group(0).startswith(".")):
            msg = (
                f"field path {path!r} is not valid at character {pos + 1}: expected "
                "name(.name|[index])*, e.g. 'pose.position[2]'"
            )
            raise SpecError(msg, path=path)
        name, index = match.groups()
        if name is not None and pos > 0 and not match.group(0).startswith("."):
            msg = f"field path {path!r} needs a '.' before {name!r}"
            raise SpecError(msg, path=path)
        steps.append(name if name is not None else int(index))
        pos = match.end()
    if not steps or not isinstance(steps[0], str):
        msg = f"field path {path!r} must start with a field name"
        raise SpecError(msg, path=path)
    return steps


def compile_path(path: str, *, mapping: bool) -> Callable[[Any], Any]:
    """A fast getter for ``path`` on dict-like (``mapping=True``) or attribute-style messages."""
    steps = parse_path(path)
    getters: list[Callable[[Any], Any]] = []
    names: list[str] = []
    for step in steps:
        if isinstance(step, str) and not mapping:
            names.append(step)
            continue
        if names:
            getters.append(operator.attrgetter(".".join(names)))
            names = []
        getters.append(operator.itemgetter(step))
    if names:
        getters.append(operator.attrgetter(".".join(names)))
    if len(getters) == 1:
        return getters[0]

    def get(message: Any) -> Any:
        for getter in getters:
            message = getter(message)
        return message

    return get


def field_names(value: Any) -> list[str]:
    """The field names of a decoded (sub)message, for error messages."""
    if isinstance(value, dict):
        return [str(k) for k in value]
    descriptor = getattr(value, "DESCRIPTOR", None)
    if descriptor is not None and hasattr(descriptor, "fields"):
        return [f.name for f in descriptor.fields]
    slots = getattr(type(value), "__slots__", None)
    if slots:
        return list(slots)
    return []


def describe_failure(message: Any, path: str) -> str:
    """Say where ``path`` fails on ``message``: which step, and what is there instead."""
    value = message
    done = ""
    for step in parse_path(path):
        if isinstance(step, int):
            if isinstance(value, dict | str | bytes) or not hasattr(value, "__len__"):
                return f"{done or 'the message'} is not a sequence, cannot take [{step}]"
            length = len(value)
            if not 0 <= step < length:
                return f"index [{step}] of {done} is out of range (length {length})"
            value = value[step]
            done += f"[{step}]"
            continue
        names = field_names(value)
        present = step in value if isinstance(value, dict) else hasattr(value, step)
        if not present:
            where = f"in {done}" if done else "in the message"
            return f"no field {step!r} {where}; fields present: {names!r}"
        value = value[step] if isinstance(value, dict) else getattr(value, step)
        done += f".{step}" if done else step
    return f"the value at {path!r} cannot be read"
