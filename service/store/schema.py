"""The tables at the newest schema version, as SQLAlchemy Core objects the queries are built on.

The database itself is created and upgraded by the Alembic revisions in
``service/store/migrations/versions`` (never from these objects), so this module only has to
describe what the newest revision leaves: ``SCHEMA_VERSION`` and the tables must move together
with a new revision.

Timestamps are ISO 8601 UTC text of one width (:func:`service.store.rows.utc_now`), so they
sort and compare as text on both backends; JSON columns are text, as the API shows them.
"""

from __future__ import annotations

from sqlalchemy import (
    BigInteger,
    Column,
    Double,
    ForeignKey,
    Integer,
    MetaData,
    PrimaryKeyConstraint,
    Table,
    Text,
)

__all__ = ["SCHEMA_VERSION", "dataset_parts", "jobs", "metadata", "resources", "schema_version"]

SCHEMA_VERSION = 3
"""1: resources and jobs; 2: a job's ``stage`` and its lease (owner node, heartbeat, expiry);
3: the parts appended to datasets."""

metadata = MetaData()

schema_version = Table("schema_version", metadata, Column("version", Integer, nullable=False))

resources = Table(
    "resources",
    metadata,
    Column("id", Text, primary_key=True),
    Column("kind", Text, nullable=False),
    Column("created_at", Text, nullable=False),
    Column("status", Text, nullable=False),
    Column("parent_id", Text, ForeignKey("resources.id")),
    Column("job_id", Text),
    Column("request", Text, nullable=False),
    Column("summary", Text),
    Column("error", Text),
)

jobs = Table(
    "jobs",
    metadata,
    Column("id", Text, primary_key=True),
    Column("kind", Text, nullable=False),
    Column("target_id", Text, nullable=False),
    Column("created_at", Text, nullable=False),
    Column("status", Text, nullable=False),
    Column("progress", Double, nullable=False, default=0.0),
    Column("iteration", Integer),
    Column("residual", Double),
    Column("error", Text),
    Column("cancel_requested", Integer, nullable=False, default=0),
    Column("started_at", Text),
    Column("finished_at", Text),
    Column("stage", Text),
    Column("owner_node", Text),
    Column("heartbeat_at", Text),
    Column("lease_expires_at", Text),
)

dataset_parts = Table(
    "dataset_parts",
    metadata,
    Column("dataset_id", Text, ForeignKey("resources.id"), nullable=False),
    Column("number", Integer, nullable=False),
    Column("job_id", Text, nullable=False, unique=True),
    Column("created_at", Text, nullable=False),
    Column("status", Text, nullable=False),
    Column("size_bytes", BigInteger, nullable=False),
    Column("summary", Text),
    Column("error", Text),
    PrimaryKeyConstraint("dataset_id", "number"),
)
