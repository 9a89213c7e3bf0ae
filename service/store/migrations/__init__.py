"""Alembic revisions of the store's schema (run by :func:`service.store.migrate.upgrade`)."""
