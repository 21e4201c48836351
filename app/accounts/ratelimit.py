"""Sign-in throttling: a sliding window of failed attempts per user name.

Per process and in memory: enough to make guessing a password slow, and it costs no
database write per attempt.  With several API processes each keeps its own window,
so the effective limit is multiplied by the process count (documented in DEPLOY.md).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field


@dataclass
class SignInLimiter:
    """At most ``max_failures`` failed sign-ins per name within ``window_s`` seconds.

    Times are plain seconds (``time.monotonic()`` in the service, anything in tests).
    """

    max_failures: int = 5
    window_s: float = 60.0
    _failures: dict[str, deque[float]] = field(default_factory=dict)

    def retry_after(self, name: str, now: float) -> float:
        """Seconds until ``name`` may try again; 0 when it may try now."""
        window = self._trim(name, now)
        if window is None or len(window) < self.max_failures:
            return 0.0
        return max(0.0, window[0] + self.window_s - now)

    def failed(self, name: str, now: float) -> None:
        """Record a failed attempt for ``name``."""
        self._failures.setdefault(name, deque()).append(now)
        self._trim(name, now)
        if len(self._failures) > 100_000:  # bound memory under a flood of random names
            self._failures.clear()

    def succeeded(self, name: str) -> None:
        """Forget the failures of ``name`` after a successful sign-in."""
        self._failures.pop(name, None)

    def _trim(self, name: str, now: float) -> deque[float] | None:
        window = self._failures.get(name)
        if window is None:
            return None
        while window and window[0] <= now - self.window_s:
            window.popleft()
        if not window:
            del self._failures[name]
            return None
        return window
