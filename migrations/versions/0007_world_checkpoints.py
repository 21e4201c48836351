"""world checkpoints: the office of an `errand world` process, to resume after a restart

Revision ID: 0007
Revises: 0003
Create Date: 2026-12-15 04:00:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op


revision: str = "0007"
down_revision: str | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "world_checkpoints",
        sa.Column("world", sa.String(length=64), nullable=False),
        sa.Column("step", sa.BigInteger(), nullable=False),
        sa.Column("state", sa.JSON(), nullable=False),
        sa.Column("updated_at", sa.DateTime(timezone=True), nullable=False),
        sa.PrimaryKeyConstraint("world", name=op.f("pk_world_checkpoints")),
    )


def downgrade() -> None:
    op.drop_table("world_checkpoints")
