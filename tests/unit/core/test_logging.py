"""No log line carries a credential, and no argument forges a log line."""

from __future__ import annotations

import logging

import pytest

from app.core.logging import RedactingFilter, redact


@pytest.mark.parametrize(
    ("text", "secret"),
    [
        ("GET /api/events?access_token=abc.DEF-123&after=0", "abc.DEF-123"),
        ("GET /api/events?after=4&ticket=t1ck3t", "t1ck3t"),
        ("/x?Password=hunter2hunter2", "hunter2hunter2"),
        ("Authorization: Bearer s3cr3t-token_value", "s3cr3t-token_value"),
        ("cannot reach postgresql+asyncpg://errand:pa55word@db:5432/errand", "pa55word"),
    ],
)
def test_credentials_are_redacted(text: str, secret: str) -> None:
    cleaned = redact(text)
    assert secret not in cleaned and "[redacted]" in cleaned


def test_other_query_parameters_stay() -> None:
    assert (
        redact("/api/deliveries?status=queued&limit=5") == "/api/deliveries?status=queued&limit=5"
    )


def test_an_access_log_record_keeps_its_shape() -> None:
    # uvicorn's access formatter unpacks exactly these five arguments
    record = logging.LogRecord(
        "uvicorn.access",
        logging.INFO,
        __file__,
        1,
        '%s - "%s %s HTTP/%s" %d',
        ("127.0.0.1:5000", "GET", "/api/events?ticket=abc\nFAKE LINE", "1.1", 200),
        None,
    )
    assert RedactingFilter().filter(record)
    assert isinstance(record.args, tuple) and len(record.args) == 5
    line = record.getMessage()
    assert "abc" not in line and "\n" not in line and line.endswith(" 200")
