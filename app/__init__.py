"""Errand: an office delivery service driven by a simulated robot."""

from __future__ import annotations

__version__ = "0.1.0"
