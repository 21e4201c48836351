"""Domain errors of the queue service.

Every error names what was wrong (``field`` when one input is to blame) and why, in
words a user can act on.  The API maps them to HTTP statuses: :class:`NotFound` → 404
(also for another member's delivery, so existence is not revealed),
:class:`ValidationFailed` → 422, :class:`InvalidTransition` and :class:`ReportMismatch`
→ 409, :class:`PermissionDenied` → 403, :class:`QueueFull` → 503,
:class:`QuotaExceeded` → 429, and
:class:`LeaseLost` is for robot workers (stop the module, call ``claim`` again).
:class:`BrokenInvariant` is not one of them: it is a bug, not a request to refuse.

A service method that raises has written nothing: each call is one transaction.
"""

from __future__ import annotations


class DomainError(Exception):
    """Base class: ``message`` for people, ``field`` for the input at fault (or None)."""

    code = "domain_error"

    def __init__(self, message: str, *, field: str | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.field = field

    def __str__(self) -> str:
        return f"{self.field}: {self.message}" if self.field else self.message


class NotFound(DomainError):
    """No such delivery, or it belongs to another member (who may not learn it exists)."""

    code = "not_found"


class ValidationFailed(DomainError):
    """An input is malformed or out of range (``field`` says which, the message why)."""

    code = "invalid"


class InvalidTransition(DomainError):
    """The request is well-formed but the task's state forbids it (e.g. it is finished)."""

    code = "conflict"


class PermissionDenied(DomainError):
    """The actor's role does not allow this (e.g. a member editing the library)."""

    code = "forbidden"


class QueueFull(DomainError):
    """``max_queue`` open tasks already; try again when some are finished."""

    code = "queue_full"


class QuotaExceeded(DomainError):
    """The member already has ``max_open_per_user`` open deliveries (operators are exempt)."""

    code = "quota_exceeded"


class LeaseLost(DomainError):
    """A robot's claim is no longer valid: expired, superseded (stale token) or finished.

    ``reason`` is one of ``"expired"``, ``"stale"``, ``"not_held"``, ``"finished"``,
    ``"suspended"``.  The worker must stop the module it runs and ask ``claim`` again.
    """

    code = "lease_lost"

    def __init__(self, message: str, *, reason: str) -> None:
        super().__init__(message)
        self.reason = reason


class BrokenInvariant(Exception):
    """A state the queue's rules exclude was reached (a task at a module without a plan,
    a held task without its robot): a bug, never the caller's input.

    Not a :class:`DomainError`: nothing the caller can correct.  The API answers 500 and
    logs it; the robot worker stops on it rather than wait it out as a database outage.
    Raised where ``assert`` would be, so that ``python -O`` keeps the check.
    """


class ReportMismatch(DomainError):
    """A check event names a module that is not the one the task is at (a duplicate report)."""

    code = "report_mismatch"
