"""One logging set-up for every entry point."""

from __future__ import annotations

import logging


def configure_logging(level: str = "INFO") -> None:
    """Plain, one-line-per-record logs on stderr."""
    logging.basicConfig(
        level=level.upper(),
        format="%(asctime)s %(levelname)-7s %(name)s: %(message)s",
    )
