"""The client that uploaded a robot, for the robot quota.

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-17
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0006"
down_revision = "0005"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("robots") as batch:
        batch.add_column(sa.Column("client", sa.String(64), nullable=True))
        batch.create_index("ix_robots_client", ["client"])


def downgrade() -> None:
    with op.batch_alter_table("robots") as batch:
        batch.drop_index("ix_robots_client")
        batch.drop_column("client")
