"""Schema version 1: resources and jobs, exactly as SigmaQ created them before Alembic.

A database made before Alembic has these tables and no ``alembic_version``; start-up stamps it
with this revision (:func:`service.store.migrate.upgrade`) instead of running it.
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0001"
down_revision = None
branch_labels = None
depends_on = None


def upgrade() -> None:
    """Create the version-1 tables and record version 1."""
    op.create_table("schema_version", sa.Column("version", sa.Integer, nullable=False))
    op.create_table(
        "resources",
        sa.Column("id", sa.Text, primary_key=True),
        sa.Column("kind", sa.Text, nullable=False),
        sa.Column("created_at", sa.Text, nullable=False),
        sa.Column("status", sa.Text, nullable=False),
        # Deferrable, so that a delete of a resource and its dependents in one transaction
        # may remove them in any order (SQLite defers with a PRAGMA instead).
        sa.Column(
            "parent_id",
            sa.Text,
            sa.ForeignKey("resources.id", deferrable=True, initially="IMMEDIATE"),
        ),
        sa.Column("job_id", sa.Text),
        sa.Column("request", sa.Text, nullable=False),
        sa.Column("summary", sa.Text),
        sa.Column("error", sa.Text),
    )
    op.create_index("resources_kind", "resources", ["kind", "created_at"])
    op.create_index("resources_parent", "resources", ["parent_id"])
    op.create_table(
        "jobs",
        sa.Column("id", sa.Text, primary_key=True),
        sa.Column("kind", sa.Text, nullable=False),
        sa.Column("target_id", sa.Text, nullable=False),
        sa.Column("created_at", sa.Text, nullable=False),
        sa.Column("status", sa.Text, nullable=False),
        # Double, not REAL: PostgreSQL's REAL is 4 bytes and would round a residual.
        sa.Column("progress", sa.Double, nullable=False, server_default="0"),
        sa.Column("iteration", sa.Integer),
        sa.Column("residual", sa.Double),
        sa.Column("error", sa.Text),
        sa.Column("cancel_requested", sa.Integer, nullable=False, server_default="0"),
        sa.Column("started_at", sa.Text),
        sa.Column("finished_at", sa.Text),
    )
    op.create_index("jobs_created", "jobs", ["created_at"])
    op.execute("INSERT INTO schema_version (version) VALUES (1)")
