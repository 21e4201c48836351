"""Who may do what."""

from __future__ import annotations

from enum import StrEnum


class Role(StrEnum):
    """A user's role."""

    MEMBER = "member"
    """Submits deliveries and acts only on their own."""
    OPERATOR = "operator"
    """Manages users, the library and the world; may act on any delivery."""
