"""The sign-in throttle: bounded work in flight, and growing delays after failures.

Policy (docs/SECURITY.md states it for users):

- **In flight.** At most ``max_pending`` sign-ins are in progress at once, and at most
  ``max_pending_per_address`` from one client address; one more is refused at once with
  a one-second ``Retry-After``.  This bounds the password-hashing work a flood can queue.
- **Counted before the check.** An attempt is recorded as a failure the moment it is let
  through, before the password is checked, and taken back only if the password was
  right.  So concurrent guesses cannot all slip past the limit while the first ones are
  still being checked.
- **Growing delays, per (name, address) and per address.** The first
  ``free_failures`` failures of a name from one address cost nothing; after that each
  further attempt for that name from that address must wait 1 s, 2 s, 4 s … after the
  previous failure (at most ``max_delay_s``).  The same rule counts failures from one
  address over all names (``free_failures_per_address``), against password spraying.
  Failures are forgotten ``forget_after_s`` after the last one.
- **No lockout of the real user.** Nothing is counted per name alone: failures from one
  address never delay the right password from another address, so nobody can keep an
  account locked by guessing at it.  A success clears its (name, address) count.

Per process and in memory (time is a float of seconds passed in by the caller); with
several API processes each keeps its own counts.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field
from typing import TypeVar

from app.core.config import SignInSettings

K = TypeVar("K", str, tuple[str, str])

MAX_TRACKED = 100_000
"""Counters kept at most; beyond, the least recently failed are forgotten first."""


@dataclass(slots=True)
class _Failures:
    count: int = 0
    last: float = 0.0


@dataclass(frozen=True, slots=True)
class Refusal:
    """A sign-in that may not be tried now: wait ``retry_after_s`` seconds."""

    retry_after_s: float
    reason: str
    """``busy`` (too much in flight) or ``failures`` (a delay after failed attempts)."""


def _delay(count: int, free: int, cap: float) -> float:
    """Seconds to wait after the last of ``count`` failures (0 while within ``free``)."""
    if count < free:
        return 0.0
    return float(min(cap, 2.0 ** min(count - free, 30)))


@dataclass
class SignInThrottle:
    """Counts sign-ins in flight and failed attempts; see the module docstring."""

    settings: SignInSettings = field(default_factory=SignInSettings)
    pending: int = 0
    _pending_by_address: dict[str, int] = field(default_factory=dict)
    _by_pair: OrderedDict[tuple[str, str], _Failures] = field(default_factory=OrderedDict)
    _by_address: OrderedDict[str, _Failures] = field(default_factory=OrderedDict)

    def begin(self, name: str, address: str, now: float) -> Attempt | Refusal:
        """Let one attempt for ``name`` from ``address`` through, or say how long to wait.

        ``name`` should be case-folded by the caller (names are unique without regard to
        case, so ``Alice`` and ``alice`` are one account and one count).  An attempt let
        through is counted as a failure at once and holds a slot until
        :meth:`Attempt.finish`.
        """
        s = self.settings
        if (
            self.pending >= s.max_pending
            or self._pending_by_address.get(address, 0) >= s.max_pending_per_address
        ):
            return Refusal(1.0, "busy")
        wait = max(
            self._wait(self._by_pair, (name, address), s.free_failures, now),
            self._wait(self._by_address, address, s.free_failures_per_address, now),
        )
        if wait > 0:
            return Refusal(wait, "failures")
        self.pending += 1
        self._pending_by_address[address] = self._pending_by_address.get(address, 0) + 1
        self._count(self._by_pair, (name, address), now)
        self._count(self._by_address, address, now)
        return Attempt(self, name, address)

    def failures(self, name: str, address: str, now: float) -> tuple[int, int]:
        """The live failure counts of ``(name, address)`` and of ``address`` (for tests)."""
        pair = self._live(self._by_pair, (name, address), now)
        addr = self._live(self._by_address, address, now)
        return (pair.count if pair else 0, addr.count if addr else 0)

    # -- internals -----------------------------------------------------------------------

    def _live(self, table: OrderedDict[K, _Failures], key: K, now: float) -> _Failures | None:
        entry = table.get(key)
        if entry is not None and now - entry.last > self.settings.forget_after_s:
            del table[key]
            return None
        return entry

    def _wait(self, table: OrderedDict[K, _Failures], key: K, free: int, now: float) -> float:
        entry = self._live(table, key, now)
        if entry is None:
            return 0.0
        delay = _delay(entry.count, free, self.settings.max_delay_s)
        return max(0.0, entry.last + delay - now)

    def _count(self, table: OrderedDict[K, _Failures], key: K, now: float) -> None:
        entry = self._live(table, key, now) or _Failures()
        entry.count += 1
        entry.last = now
        table[key] = entry
        table.move_to_end(key)
        while len(table) > MAX_TRACKED:
            table.popitem(last=False)

    def _uncount(self, table: OrderedDict[K, _Failures], key: K, *, clear: bool) -> None:
        entry = table.get(key)
        if entry is None:
            return
        entry.count = 0 if clear else max(0, entry.count - 1)
        if entry.count == 0:
            del table[key]

    def _release(self, attempt: Attempt) -> None:
        self.pending = max(0, self.pending - 1)
        left = self._pending_by_address.get(attempt.address, 0) - 1
        if left > 0:
            self._pending_by_address[attempt.address] = left
        else:
            self._pending_by_address.pop(attempt.address, None)


@dataclass
class Attempt:
    """One sign-in let through by :meth:`SignInThrottle.begin`; finish it exactly once."""

    throttle: SignInThrottle
    name: str
    address: str
    _finished: bool = False

    def finish(self, outcome: str) -> None:
        """``ok`` (right password: clears the pair's count and takes this attempt back
        from the address's), ``failed`` (the failure stays counted) or ``not_checked``
        (the password was never checked, e.g. no hashing slot: takes the attempt back).
        """
        if self._finished:
            return
        self._finished = True
        t = self.throttle
        if outcome in ("ok", "not_checked"):
            t._uncount(t._by_pair, (self.name, self.address), clear=outcome == "ok")
            t._uncount(t._by_address, self.address, clear=False)
        t._release(self)
