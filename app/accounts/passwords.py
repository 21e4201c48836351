"""Password checks off the event loop, a bounded number at a time; the password rules.

argon2id is deliberately slow (tens of milliseconds of CPU and 64 MiB each).  Run on the
event loop, a burst of sign-ins stalls every other request; run without a bound, it
stalls the machine.  :class:`PasswordHasher` runs each hash in a worker thread
(argon2-cffi releases the GIL while it works) with at most ``concurrency`` at once; a
sign-in that cannot get a slot within ``wait_s`` is refused with :class:`HashingBusy`
rather than queued without end.
"""

from __future__ import annotations

import asyncio
import threading
import unicodedata

from zxcvbn import zxcvbn

from app.core.security import hash_password, verify_password

MIN_PASSWORD_LENGTH = 10
MIN_STRENGTH = 2
"""zxcvbn's score (0-4) a password must reach: 2 is "somewhat guessable", at least 10^6
guesses, which the sign-in throttle makes slow to try online; 0-1 are common passwords,
keyboard walks, repeats and names with digits."""
_STRENGTH_CHECKED_CHARS = 72  # zxcvbn refuses longer input; a longer password is long enough
_zxcvbn_lock = threading.Lock()  # zxcvbn keeps the user inputs in a module global


class HashingBusy(Exception):
    """No password-check slot came free in time; the caller should answer 429."""


class PasswordHasher:
    """argon2id hashing and verification in worker threads, ``concurrency`` at a time."""

    def __init__(self, concurrency: int = 2, wait_s: float = 2.0) -> None:
        self._slots = asyncio.Semaphore(concurrency)
        self._wait_s = wait_s

    async def verify(self, password_hash: str | None, password: str) -> bool:
        """:func:`app.core.security.verify_password` in a thread; :class:`HashingBusy`
        when no slot is free within ``wait_s`` seconds."""
        try:
            await asyncio.wait_for(self._slots.acquire(), self._wait_s)
        except TimeoutError:
            raise HashingBusy from None
        try:
            return await asyncio.to_thread(verify_password, password_hash, password)
        finally:
            self._slots.release()

    async def hash(self, password: str) -> str:
        """A new argon2id hash, in a thread (waits for a slot as long as it takes)."""
        async with self._slots:
            return await asyncio.to_thread(hash_password, password)


def password_problem(password: str, username: str) -> str | None:
    """Why ``password`` is not acceptable for ``username``, or None when it is.

    Rules: at least :data:`MIN_PASSWORD_LENGTH` characters, not all blank, and a
    zxcvbn score of at least :data:`MIN_STRENGTH` with the user name (and the
    service's name) counted as known words, which refuses common passwords
    (``password123``), keyboard walks, repeats and the user name itself.
    """
    if len(password) < MIN_PASSWORD_LENGTH:
        return f"at least {MIN_PASSWORD_LENGTH} characters"
    if not password.strip():
        return "must not be only spaces"
    if any(unicodedata.category(c) == "Cc" for c in password):
        return "must not contain control characters"
    with _zxcvbn_lock:
        result = zxcvbn(password[:_STRENGTH_CHECKED_CHARS], user_inputs=[username, "errand"])
    if int(result["score"]) < MIN_STRENGTH:
        hint = result.get("feedback", {}).get("warning") or "it is too easy to guess"
        return f"too easy to guess ({hint.rstrip('.')}); use a longer, less common password"
    return None
