"""Schema version 3: the parts appended to a dataset (``POST /v1/datasets/{id}/parts``).

One row per appended part: its dataset, its number (1, 2, … in the order they were accepted;
the dataset's first upload is part 0 and has no row), the job that parses it, and its outcome.
Numbers are unique per dataset, which is what serialises two appends racing for the same
number (docs/decisions.md, "Appended parts").
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None


def upgrade() -> None:
    """Create ``dataset_parts`` and record version 3."""
    op.create_table(
        "dataset_parts",
        sa.Column("dataset_id", sa.Text, sa.ForeignKey("resources.id"), nullable=False),
        sa.Column("number", sa.Integer, nullable=False),
        sa.Column("job_id", sa.Text, nullable=False, unique=True),
        sa.Column("created_at", sa.Text, nullable=False),
        sa.Column("status", sa.Text, nullable=False),
        sa.Column("size_bytes", sa.BigInteger, nullable=False),
        sa.Column("summary", sa.Text),
        sa.Column("error", sa.Text),
        sa.PrimaryKeyConstraint("dataset_id", "number"),
    )
    op.execute("UPDATE schema_version SET version = 3")
