"""Bring a database to the newest schema with Alembic, at start-up, from code (no alembic.ini).

* An empty database gets every revision, in one transaction.
* A database made before Alembic (SigmaQ's schema version 1: a ``schema_version`` table and no
  ``alembic_version``) is stamped with revision ``0001``, which created exactly that schema,
  and then upgraded in place.
* A database of a newer SigmaQ (a schema version above :data:`SCHEMA_VERSION`) is refused
  before anything is changed.

The whole upgrade is one transaction that also serialises concurrent start-ups: SQLite's
``BEGIN IMMEDIATE`` takes the write lock, and on PostgreSQL (whose DDL is transactional) a
transaction-scoped advisory lock keeps two nodes starting at once from both migrating.
"""

from __future__ import annotations

from pathlib import Path

from alembic import command
from alembic.config import Config
from sqlalchemy import Connection, Engine, inspect, select, text

from service.store.engine import is_sqlite
from service.store.schema import SCHEMA_VERSION, schema_version

__all__ = ["SchemaMismatch", "current_version", "upgrade"]

_SCRIPTS = Path(__file__).with_name("migrations")
# Any fixed 64-bit number, the same in every node: the advisory lock's name.
_PG_LOCK_KEY = 0x5167_6D61_5100_0001


class SchemaMismatch(RuntimeError):
    """The database's schema version is not one this SigmaQ can use."""


def _config(conn: Connection) -> Config:
    config = Config()
    config.set_main_option("script_location", str(_SCRIPTS))
    config.attributes["connection"] = conn
    return config


def current_version(conn: Connection) -> int | None:
    """The version recorded in ``schema_version`` (None if the table or its row is missing)."""
    if not inspect(conn).has_table("schema_version"):
        return None
    value = conn.execute(select(schema_version.c.version)).scalar()
    return None if value is None else int(value)


def upgrade(engine: Engine, name: str) -> None:
    """Create or upgrade the schema of ``engine``'s database to :data:`SCHEMA_VERSION`.

    Args:
        engine: The store's engine.
        name: How messages name the database (its path, or its URL without password).

    Raises:
        SchemaMismatch: The database was written by a newer SigmaQ, or its recorded version
            does not match what the migrations left.
    """
    with engine.begin() as conn:
        if is_sqlite(engine.url):
            conn.exec_driver_sql("BEGIN IMMEDIATE")
        else:
            conn.execute(text("SELECT pg_advisory_xact_lock(:key)"), {"key": _PG_LOCK_KEY})
        found = current_version(conn)
        if found is not None and found > SCHEMA_VERSION:
            raise SchemaMismatch(_mismatch(name, found))
        config = _config(conn)
        if found is not None and not inspect(conn).has_table("alembic_version"):
            command.stamp(config, "0001")
        command.upgrade(config, "head")
        after = current_version(conn)
        if after != SCHEMA_VERSION:
            raise SchemaMismatch(_mismatch(name, after))


def _mismatch(name: str, found: int | None) -> str:
    return f"database {name!r} has schema version {found}, this SigmaQ expects {SCHEMA_VERSION}"
