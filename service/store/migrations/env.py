"""Alembic's environment: run the revisions on the connection the caller passed in.

Only :func:`service.store.migrate.upgrade` runs migrations (no ``alembic.ini``): it opens the
transaction, takes the lock that keeps two nodes from migrating at once, and hands the
connection over in ``config.attributes["connection"]``.
"""

from __future__ import annotations

from alembic import context

connection = context.config.attributes["connection"]
context.configure(connection=connection, target_metadata=None)
# The caller's transaction is already open, so this joins it instead of committing early.
with context.begin_transaction():
    context.run_migrations()
