"""Limits shared by the API's validation and the services' own checks (one value each)."""

from __future__ import annotations

MAX_NOTE_LENGTH = 500
"""Longest note (or reason) a user may attach to a delivery, to feedback or to a change."""
