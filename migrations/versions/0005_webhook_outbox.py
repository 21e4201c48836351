"""webhook outbox (notices waiting to be POSTed, retried with backoff); robot status log

Revision ID: 0005
Revises: 0007
Create Date: 2026-12-15 04:20:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0005"
down_revision: str | None = "0007"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "webhook_outbox",
        sa.Column("id", sa.BigInteger().with_variant(sa.Integer(), "sqlite"), nullable=False),
        sa.Column("event_id", sa.BigInteger(), nullable=False),
        sa.Column("kind", sa.String(length=32), nullable=False),
        sa.Column("payload", sa.JSON(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("next_attempt_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("attempts", sa.Integer(), nullable=False),
        sa.Column("delivered_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("last_error", sa.String(length=200), nullable=True),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_webhook_outbox")),
        sa.UniqueConstraint("event_id", name=op.f("uq_webhook_outbox_event_id")),
    )
    op.create_index(
        op.f("ix_webhook_outbox_next_attempt_at"),
        "webhook_outbox",
        ["next_attempt_at"],
        unique=False,
    )


    op.create_table(
        "robot_status_log",
        sa.Column("id", sa.BigInteger().with_variant(sa.Integer(), "sqlite"), nullable=False),
        sa.Column("robot_id", sa.String(length=32), nullable=False),
        sa.Column("status", sa.String(length=32), nullable=False),
        sa.Column("at", sa.DateTime(timezone=True), nullable=False),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_robot_status_log")),
    )
    op.create_index(
        op.f("ix_robot_status_log_robot_id"), "robot_status_log", ["robot_id"], unique=False
    )
    op.create_index(op.f("ix_robot_status_log_at"), "robot_status_log", ["at"], unique=False)


def downgrade() -> None:
    op.drop_index(op.f("ix_robot_status_log_at"), table_name="robot_status_log")
    op.drop_index(op.f("ix_robot_status_log_robot_id"), table_name="robot_status_log")
    op.drop_table("robot_status_log")
    op.drop_index(op.f("ix_webhook_outbox_next_attempt_at"), table_name="webhook_outbox")
    op.drop_table("webhook_outbox")
