"""One logging set-up for every entry point, with secrets taken out of every line.

:class:`RedactingFilter` sits on every handler (the service's, and uvicorn's access and
error logs), so no line carries a credential, whoever wrote it: the value of any query
parameter whose name says credential (``access_token``, ``token``, ``ticket``,
``password``, ``secret``, ``key`` …), a bearer token, the password in a URL
(``postgresql://user:password@host``).
"""

from __future__ import annotations

import copy
import logging
import re
from typing import Any

FORMAT = "%(asctime)s %(levelname)-7s %(name)s: %(message)s"

_QUERY_SECRET = re.compile(
    r"(?i)([?&;](?:access_token|refresh_token|id_token|token|ticket|password|passwd|pwd"
    r"|secret|client_secret|api_key|apikey|key|auth|authorization|code)=)[^&;\s\"']*"
)
_BEARER = re.compile(r"(?i)(bearer\s+)[A-Za-z0-9._~+/=-]+")
_URL_PASSWORD = re.compile(r"(?i)([a-z][a-z0-9+.-]*://[^:/@\s]+:)[^@\s]+@")
REDACTED = "[redacted]"


def redact(text: str) -> str:
    """``text`` with credential values replaced by ``[redacted]``."""
    text = _QUERY_SECRET.sub(rf"\g<1>{REDACTED}", text)
    text = _BEARER.sub(rf"\g<1>{REDACTED}", text)
    return _URL_PASSWORD.sub(rf"\g<1>{REDACTED}@", text)


class RedactingFilter(logging.Filter):
    """Passes each record's message and string arguments through :func:`redact`.

    Arguments are cleaned one by one, so formatters that read them (uvicorn's access
    log unpacks them) still find them where they expect.
    """

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.msg, str):
            record.msg = redact(record.msg)
        if isinstance(record.args, tuple):
            record.args = tuple(_clean(a) for a in record.args)
        elif isinstance(record.args, dict):
            record.args = {k: _clean(v) for k, v in record.args.items()}
        if record.exc_text:
            record.exc_text = redact(record.exc_text)
        return True


def _clean(value: object) -> object:
    if isinstance(value, str):
        # an argument is data (a path, a name): its line breaks must not forge log lines
        return redact(value).replace("\r", "\\r").replace("\n", "\\n")
    if isinstance(value, int | float) or value is None:
        return value  # kept as they are for %d and %f
    text = str(value)
    cleaned = redact(text)
    return cleaned if cleaned != text else value


def configure_logging(level: str = "INFO") -> None:
    """Plain, one-line-per-record logs on stderr, redacted."""
    logging.basicConfig(level=level.upper(), format=FORMAT)
    for handler in logging.getLogger().handlers:
        if not any(isinstance(f, RedactingFilter) for f in handler.filters):
            handler.addFilter(RedactingFilter())


def uvicorn_log_config(base: dict[str, Any]) -> dict[str, Any]:
    """uvicorn's logging configuration (``base``) with :class:`RedactingFilter` on every
    handler: its access log prints request paths with their query strings."""
    config = copy.deepcopy(base)
    config.setdefault("filters", {})["redact"] = {"()": f"{__name__}.RedactingFilter"}
    for handler in config.get("handlers", {}).values():
        handler["filters"] = [*handler.get("filters", []), "redact"]
    return config
