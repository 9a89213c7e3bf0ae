"""Field presence in protobuf messages: an unset optional field is missing, not its default.

Reading a protobuf attribute gives the type's default (0, 0.0, "") whether or not the field
was set, so a final observation written without action and reward would become a transition
with reward 0 (issue 12, item 8). Fields that track presence (proto3 ``optional``, every
proto2 optional field, singular message fields) are therefore read through ``HasField``: unset
is ``None``, which the conversion step treats like an empty CSV cell or a JSON ``null``. The
well-known wrapper types (``google.protobuf.DoubleValue`` and the others) are unwrapped to
their ``value``, and are missing when unset.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from core.logs._paths import parse_path

__all__ = ["protobuf_getter"]

_WRAPPERS = frozenset(
    f"google.protobuf.{name}Value"
    for name in ("Double", "Float", "Int64", "UInt64", "Int32", "UInt32", "Bool", "String", "Bytes")
)

# One step of a getter: (attribute name or index, whether to check presence first, unwrap).
_Step = tuple[str | int, bool, bool]


def protobuf_getter(path: str, sample: Any) -> Callable[[Any], Any] | None:
    """A presence-aware getter for ``path`` on protobuf messages like ``sample``.

    Returns:
        The getter (``None`` where a field on the path is unset), or ``None`` when ``sample``
        is not a protobuf message, no field on the path tracks presence, or the path does not
        match the message type (the plain getter then reports the missing field).
    """
    descriptor = getattr(sample, "DESCRIPTOR", None)
    if descriptor is None or not hasattr(descriptor, "fields_by_name"):
        return None
    steps: list[_Step] = []
    for step in parse_path(path):
        if isinstance(step, int):
            steps.append((step, False, False))
            continue
        if descriptor is None:
            return None
        field = descriptor.fields_by_name.get(step)
        if field is None:
            return None
        message_type = field.message_type
        # Repeated fields have no presence; a singular wrapper field always has.
        present = bool(field.has_presence)
        wrapper = present and message_type is not None and message_type.full_name in _WRAPPERS
        steps.append((step, present, wrapper))
        descriptor = None if wrapper else message_type
    if not any(present or unwrap for _, present, unwrap in steps):
        return None
    return _getter(steps)


def _getter(steps: list[_Step]) -> Callable[[Any], Any]:
    def get(message: Any) -> Any:
        for step, present, unwrap in steps:
            if isinstance(step, int):
                message = message[step]
                continue
            if present and not message.HasField(step):
                return None
            message = getattr(message, step)
            if unwrap:
                message = message.value
        return message

    return get
