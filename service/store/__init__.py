"""Metadata persistence over SQLAlchemy Core: SQLite by default, PostgreSQL for several nodes.

Modules: :mod:`~service.store.rows` (the rows as dataclasses, ids, timestamps),
:mod:`~service.store.schema` (the tables), :mod:`~service.store.engine` (one engine per
database and process), :mod:`~service.store.migrate` (Alembic at start-up),
:mod:`~service.store.leases` (which node runs a job), :mod:`~service.store.parts` (the parts
appended to datasets) and :mod:`~service.store.store` (the
:class:`Store` the service uses).
"""

from service.resources import JobKind, JobStatus, Kind, ResourceStatus
from service.store.parts import PartRow
from service.store.rows import TERMINAL, JobRow, ResourceRow, new_id, utc_now
from service.store.schema import SCHEMA_VERSION
from service.store.store import Store

__all__ = [
    "SCHEMA_VERSION",
    "TERMINAL",
    "JobKind",
    "JobRow",
    "JobStatus",
    "Kind",
    "PartRow",
    "ResourceRow",
    "ResourceStatus",
    "Store",
    "new_id",
    "utc_now",
]
