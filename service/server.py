"""Run the service with uvicorn: :func:`serve` (what ``sigmaq serve`` calls)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import uvicorn

from service.dirlock import hold_data_dir
from service.ports import check_port_free
from service.settings import Settings

__all__ = ["serve"]


def serve(
    *, host: str | None = None, port: int | None = None, data_dir: Path | None = None
) -> None:
    """Serve the API until interrupted.

    Arguments that are given override the ``SIGMAQ_*`` environment variables; the rest come
    from :class:`~service.settings.Settings`.

    Raises:
        pydantic.ValidationError: The configuration is invalid, for example binding to a
            non-loopback address without API keys, or an unwritable data directory.
        service.dirlock.DataDirInUse: Another server holds the data directory.
        service.ports.PortInUse: The port is in use (nothing but the lock file is written).
    """
    overrides: dict[str, Any] = {
        key: value
        for key, value in (("host", host), ("port", port), ("data_dir", data_dir))
        if value is not None
    }
    settings = Settings(**overrides)
    # Before create_app: its restart recovery must never run beside a live server.
    with hold_data_dir(settings.data_dir):
        check_port_free(settings.host, settings.port)
        # Imported only now: the app pulls in the whole web stack and the numerics (seconds of
        # imports), and a bad configuration, a locked data directory or a busy port should not
        # wait for them.
        from service.main import create_app

        app = create_app(settings)
        uvicorn.run(
            app,
            host=settings.host,
            port=settings.port,
            log_level="info",
            access_log=settings.access_log,
        )
