"""The app's OpenAPI document as text: :func:`generate` (``sigmaq openapi`` writes it)."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

from service.main import create_app
from service.settings import Settings

__all__ = ["generate"]


def generate() -> str:
    """The OpenAPI JSON of the app: sorted keys, indent 2, trailing newline.

    The document does not depend on the configuration; a throw-away data directory keeps
    generating it from touching a real one.
    """
    with tempfile.TemporaryDirectory(prefix="sigmaq-openapi-") as tmp:
        settings = Settings(data_dir=Path(tmp), host="127.0.0.1", executor="thread", workers=1)
        app = create_app(settings)
        document = app.openapi()
        app.state.executor.shutdown()
        app.state.inline_parser.shutdown()
    return json.dumps(document, sort_keys=True, indent=2, ensure_ascii=False) + "\n"
