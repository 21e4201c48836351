"""travel cost keys: room for a leg by the way into its room (``chained:A<W``)

A learned cost's place names its kind, its room and the room the robot came in from;
with room names of up to 32 characters that is up to 73 characters.

Revision ID: 0008
Revises: 0005
Create Date: 2026-12-15 15:00:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op


revision: str = "0008"
down_revision: str | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("travel_costs") as batch:
        batch.alter_column(
            "origin", existing_type=sa.String(length=32), type_=sa.String(length=80)
        )


def downgrade() -> None:
    # Keys longer than the old width cannot be kept in it: they are learned again.
    op.execute("DELETE FROM travel_costs WHERE length(origin) > 32")
    with op.batch_alter_table("travel_costs") as batch:
        batch.alter_column(
            "origin", existing_type=sa.String(length=80), type_=sa.String(length=32)
        )
