"""Schema version 2: a job's stage, and the lease of the node that runs it.

``owner_node`` is the API node that accepted the job and runs it, ``heartbeat_at`` when that
node last renewed the lease, ``lease_expires_at`` when it runs out (docs/decisions.md,
"Leases"). All nullable, so that jobs of version 1 keep their rows as they were.
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    """Add the stage and lease columns, index jobs by owner and by status, record version 2."""
    for name in ("stage", "owner_node", "heartbeat_at", "lease_expires_at"):
        op.add_column("jobs", sa.Column(name, sa.Text))
    op.create_index("jobs_owner", "jobs", ["owner_node", "status"])
    op.create_index("jobs_status", "jobs", ["status", "created_at"])
    op.execute("UPDATE schema_version SET version = 2")
