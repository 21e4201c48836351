"""deliveries: when the current Wait hold began; the planner's expected pick-up and delivery

``hold_started_at`` caps repeated Wait (a hold never lasts past ``ERRAND_PLANNER_WAIT_MAX_S``
after the first Wait of it); ``eta_pickup_at`` and ``eta_delivered_at`` are the optimiser's
estimates, stored with the queue so every API process answers the same.

Revision ID: 0003
Revises: 0004
Create Date: 2026-12-15 04:00:00
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0003"
down_revision: str | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

COLUMNS = ("hold_started_at", "eta_pickup_at", "eta_delivered_at")


def upgrade() -> None:
    with op.batch_alter_table("deliveries", schema=None) as batch_op:
        for name in COLUMNS:
            batch_op.add_column(sa.Column(name, sa.DateTime(timezone=True), nullable=True))


def downgrade() -> None:
    # SQLite rebuilds the table, reflecting it and the users table it refers to, whose
    # lower(username) index (0004) SQLAlchemy cannot reflect and need not: it stays.
    with warnings.catch_warnings():
        warnings.filterwarnings(
            "ignore", "Skipped unsupported reflection of expression-based index", sa.exc.SAWarning
        )
        with op.batch_alter_table("deliveries", schema=None) as batch_op:
            for name in reversed(COLUMNS):
                batch_op.drop_column(name)
