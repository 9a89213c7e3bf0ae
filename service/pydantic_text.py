"""A pydantic error's message as a user reads it, without pydantic's own prefixes.

pydantic words a validator's ``ValueError`` as ``"Value error, <message>"`` and a failed
``assert`` as ``"Assertion failed, <message>"``: its label for the exception, not part of what
the validator said. The service's 422 bodies and the CLI's one-line errors show the
validator's own message (``ctx["error"]``) instead.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["error_message"]

_PREFIXED = frozenset({"value_error", "assertion_error"})


def error_message(error: Mapping[str, Any]) -> str:
    """The message of one entry of ``ValidationError.errors()``.

    Args:
        error: One error dict (``type``, ``msg`` and, for validator errors, ``ctx``).

    Returns:
        The validator's own message for ``value_error`` and ``assertion_error``, pydantic's
        ``msg`` otherwise.
    """
    ctx = error.get("ctx") or {}
    if error.get("type") in _PREFIXED and "error" in ctx:
        return str(ctx["error"])
    return str(error["msg"])
