"""The history as CSV: the columns a spreadsheet needs, safe to open in one."""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from datetime import datetime

from app.api.schemas import DeliveryPublic

MAX_EXPORT_ROWS = 10_000
"""Most rows one export holds (narrow the filter for more)."""

COLUMNS = (
    "id",
    "owner",
    "command",
    "from_room",
    "to_room",
    "status",
    "created_at",
    "deadline",
    "picked_up_at",
    "delivered_at",
    "lateness_s",
    "late",
    "failure_reason",
    "note",
)

# A cell starting with one of these is a formula to a spreadsheet: quote it as text.
_FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


def _cell(value: object) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, datetime):
        return value.isoformat()
    text = str(value)
    if isinstance(value, str) and text.startswith(_FORMULA_START):
        return "'" + text
    return text


def deliveries_csv(rows: Sequence[DeliveryPublic]) -> str:
    """A header line and one line per delivery, in the given order (RFC 4180 quoting)."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\r\n")
    writer.writerow(COLUMNS)
    for row in rows:
        writer.writerow([_cell(getattr(row, name)) for name in COLUMNS])
    return out.getvalue()
