"""A throwaway PostgreSQL server for the tests, from the ``pgserver`` package (pip only).

``pgserver`` ships the PostgreSQL binaries in its wheel. It serves on a Unix socket in its data
directory (no TCP port), and as root it runs the server as an unprivileged user of its own,
since PostgreSQL refuses to run as root: so the directory is made under the system's temp
directory, which that user can reach (pytest's per-user temp tree is private to root).
"""

from __future__ import annotations

import secrets
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager

import pgserver
import psycopg
from sqlalchemy.engine import make_url

__all__ = ["new_database", "throwaway_postgres"]


@contextmanager
def throwaway_postgres() -> Iterator[str]:
    """Start a PostgreSQL server, yield its URL (database ``postgres``), stop and delete it."""
    directory = tempfile.mkdtemp(prefix="sigmaq-pg-")
    server = pgserver.get_server(directory, cleanup_mode="stop")
    # A test server need not survive a power cut; without fsync its databases are made and
    # its shutdown checkpoint written in a fraction of the time.
    with psycopg.connect(server.get_uri(), autocommit=True) as conn:
        conn.execute("ALTER SYSTEM SET fsync = off")
        conn.execute("SELECT pg_reload_conf()")
    try:
        yield server.get_uri()
    finally:
        server.cleanup()
        shutil.rmtree(directory, ignore_errors=True)


def new_database(server_url: str) -> str:
    """Create an empty database on the server and return its URL (one per test)."""
    name = f"t_{secrets.token_hex(6)}"
    with psycopg.connect(server_url, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    return make_url(server_url).set(database=name).render_as_string(hide_password=False)
