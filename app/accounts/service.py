"""Accounts: create users, sign in, resolve and revoke bearer tokens.

Every method is one transaction on the write session.  Tokens are random; only
their SHA-256 is stored, so a leaked database does not leak live tokens.

A token that resolved is remembered for ``TOKEN_CACHE_S`` seconds, so that a burst of
requests with the same token asks the database once.  Signing out in this process
forgets the token at once; a change made elsewhere (another API process signing the
token out, an account deactivated, deleted or given another role in the database)
takes effect within ``TOKEN_CACHE_S``.
"""

from __future__ import annotations

import asyncio
import re
from dataclasses import dataclass
from datetime import datetime, timedelta

from sqlalchemy import delete, func, select, update
from sqlalchemy.exc import IntegrityError

from app.accounts.passwords import PasswordHasher, password_problem
from app.core.clock import Clock
from app.core.roles import Role
from app.core.security import new_password, new_token, token_digest
from app.db.engine import Database
from app.db.tables import StreamTicketRow, TokenRow, UserRow

USERNAME_PATTERN = re.compile(r"^[A-Za-z0-9_.-]{2,64}$")
TICKET_TTL_S = 30.0
"""How long a live-feed ticket may wait to be used (seconds); it works once."""
TOKEN_CACHE_S = 2.0
"""How long a resolved token is trusted without asking the database again (seconds)."""
MAX_REMEMBERED_TOKENS = 10_000
"""Beyond this many remembered tokens, the stale ones are dropped (bounds the memory)."""


class AccountError(Exception):
    """A request about accounts that cannot be carried out; ``field`` names the culprit."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


class UsernameTaken(AccountError):
    """The user name is already in use."""


class UnknownUser(AccountError):
    """No account has this name."""


class LastOperator(AccountError):
    """The change would leave no active operator (nobody could manage accounts)."""


class WrongPassword(AccountError):
    """The current password given to change it is not the account's."""


@dataclass(frozen=True, slots=True)
class User:
    """An account as the rest of the service sees it (never the password hash)."""

    id: int
    username: str
    role: Role
    home_room: str | None
    created_at: datetime
    active: bool = True
    """False once disabled: the account cannot sign in and its tokens are refused."""

    @property
    def is_operator(self) -> bool:
        return self.role is Role.OPERATOR


@dataclass(frozen=True, slots=True)
class IssuedToken:
    """A bearer token just issued; the plain token is only ever seen here."""

    token: str
    expires_at: datetime


@dataclass(frozen=True, slots=True)
class _Resolved:
    """A token's user as the database reported it at ``checked_at``."""

    user: User
    checked_at: datetime
    trusted_until: datetime
    """``checked_at`` plus the cache time, or the token's expiry if that is sooner."""


def _user(row: UserRow) -> User:
    return User(row.id, row.username, row.role, row.home_room, row.created_at, row.is_active)


def validate_new_user(username: str, password: str) -> None:
    """Raise :class:`AccountError` when the name or password is unacceptable.

    The one place the rules live: the API and the ``errand users`` command both call it
    (through :meth:`AccountService.create_user`).
    """
    if not USERNAME_PATTERN.fullmatch(username):
        raise AccountError("username", "2-64 characters: letters, digits, '_', '.', '-'")
    problem = password_problem(password, username)
    if problem is not None:
        raise AccountError("password", problem)


def name_key(username: str) -> str:
    """The form a user name is compared in: names are unique without regard to case."""
    return username.lower()


class AccountService:
    """Users and tokens in the database.

    ``token_cache_s`` is how long :meth:`resolve_token` trusts an answer it got from
    the database (0 asks every time); see the module docstring.
    """

    def __init__(
        self,
        db: Database,
        clock: Clock,
        token_ttl_s: int = 12 * 3600,
        token_cache_s: float = TOKEN_CACHE_S,
        hasher: PasswordHasher | None = None,
    ) -> None:
        self._db = db
        self._hasher = hasher or PasswordHasher()
        self._clock = clock
        self._ttl = timedelta(seconds=token_ttl_s)
        self._cache_for = timedelta(seconds=token_cache_s)
        self._resolved: dict[str, _Resolved] = {}
        # One database lookup per token at a time; the others wait for its answer.
        self._lookups: dict[str, asyncio.Task[tuple[User, datetime] | None]] = {}
        # Bumped by every sign-out: a lookup that overlapped one is answered, not kept.
        self._revocations = 0

    async def create_user(
        self, username: str, password: str, role: Role, home_room: str | None = None
    ) -> User:
        """Create an account; :class:`UsernameTaken` when the name exists in any case."""
        validate_new_user(username, password)
        async with self._db.read_session() as session:
            if await session.scalar(
                select(UserRow.id).where(func.lower(UserRow.username) == name_key(username))
            ):
                raise UsernameTaken("username", f"{username!r} is already taken")
        row = UserRow(
            username=username,
            password_hash=await self._hasher.hash(password),
            role=role,
            home_room=home_room,
            is_active=True,
            created_at=self._clock.now(),
        )
        try:
            async with self._db.session.begin() as session:
                session.add(row)
                await session.flush()
                return _user(row)
        except IntegrityError as exc:
            raise UsernameTaken("username", f"{username!r} is already taken") from exc

    async def usernames(self, user_ids: set[int]) -> dict[int, str]:
        """The user name of each id (ids that do not exist are left out)."""
        if not user_ids:
            return {}
        async with self._db.read_session() as session:
            rows = await session.execute(
                select(UserRow.id, UserRow.username).where(UserRow.id.in_(user_ids))
            )
            return {int(r[0]): str(r[1]) for r in rows}

    async def list_users(self) -> list[User]:
        async with self._db.read_session() as session:
            rows = (await session.scalars(select(UserRow).order_by(UserRow.id))).all()
            return [_user(r) for r in rows]

    async def change_password(
        self, user: User, current: str, new: str, *, keep_token: str | None = None
    ) -> int:
        """Set ``user``'s password to ``new`` after checking ``current``.

        The password rules are those of a new account.  Every other token of the user
        is revoked (a stolen session ends with the change); the one in use stays.
        ``keep_token`` is the token in use (it stays).  Returns how many tokens were
        revoked.  :class:`WrongPassword` (field
        ``current``) or :class:`AccountError` (field ``new``) when refused.
        """
        async with self._db.read_session() as session:
            row = await session.get(UserRow, user.id)
        if row is None or not row.is_active:
            raise UnknownUser("current", "this account no longer exists or is disabled")
        if not await self._hasher.verify(row.password_hash, current):
            raise WrongPassword("current", "this is not your current password")
        problem = password_problem(new, user.username)
        if problem is not None:
            raise AccountError("new", problem)
        if new == current:
            raise AccountError("new", "must differ from the current password")
        keep = None if keep_token is None else token_digest(keep_token)
        return await self._store_password(user.id, new, keep=keep)

    async def update_user(
        self,
        username: str,
        *,
        active: bool | None = None,
        role: Role | None = None,
        password: str | None = None,
    ) -> tuple[User, int]:
        """An operator's change to an account: enable or disable it, change its role,
        or reset its password.  Returns the account and how many tokens were revoked.

        Disabling or resetting the password revokes every token of the account at once
        (a disabled user's open pages and live feeds end); a role change takes effect at
        the next request.  :class:`UnknownUser`, :class:`LastOperator` (no active
        operator would be left) or :class:`AccountError` (field ``password``).
        """
        if password is not None:
            problem = password_problem(password, username)
            if problem is not None:
                raise AccountError("password", problem)
        async with self._db.session.begin() as session:
            row = await session.scalar(
                select(UserRow).where(func.lower(UserRow.username) == name_key(username))
            )
            if row is None:
                raise UnknownUser("username", f"no user {username!r}")
            stays_operator = (role or row.role) is Role.OPERATOR and (
                row.is_active if active is None else active
            )
            if row.role is Role.OPERATOR and row.is_active and not stays_operator:
                others = await session.scalar(
                    select(func.count())
                    .select_from(UserRow)
                    .where(
                        UserRow.role == Role.OPERATOR,
                        UserRow.is_active.is_(True),
                        UserRow.id != row.id,
                    )
                )
                if not others:
                    field = "active" if active is False else "role"
                    raise LastOperator(field, "the last active operator must stay one")
            if active is not None:
                row.is_active = active
            if role is not None:
                row.role = role
            user_id = row.id
        revoked = 0
        if password is not None:
            revoked = await self._store_password(user_id, password, keep=None)
        elif active is False:
            revoked = await self._revoke_all(user_id, keep=None)
        self._forget_user(user_id)
        async with self._db.read_session() as session:
            fresh = await session.get(UserRow, user_id)
            assert fresh is not None
            return _user(fresh), revoked

    async def _store_password(self, user_id: int, password: str, *, keep: str | None) -> int:
        password_hash = await self._hasher.hash(password)
        async with self._db.session.begin() as session:
            await session.execute(
                update(UserRow).where(UserRow.id == user_id).values(password_hash=password_hash)
            )
        return await self._revoke_all(user_id, keep=keep)

    async def _revoke_all(self, user_id: int, *, keep: str | None) -> int:
        """Revoke every live token of the user but ``keep`` (a digest); how many."""
        async with self._db.session.begin() as session:
            statement = (
                update(TokenRow)
                .where(TokenRow.user_id == user_id, TokenRow.revoked_at.is_(None))
                .values(revoked_at=self._clock.now())
            )
            if keep is not None:
                statement = statement.where(TokenRow.token_hash != keep)
            result = await session.execute(statement)
        self._forget_user(user_id)
        return int(getattr(result, "rowcount", 0) or 0)

    def _forget_user(self, user_id: int) -> None:
        """Drop every remembered token of the user: the next request asks the database."""
        self._revocations += 1
        for digest in [d for d, r in self._resolved.items() if r.user.id == user_id]:
            del self._resolved[digest]
        self._lookups.clear()

    async def ensure_operator(
        self, username: str = "admin", password: str | None = None
    ) -> tuple[User, str] | None:
        """Create an operator with a random password when there is none.

        Returns the new user and its password (to show once), or ``None`` when an
        operator already exists.
        """
        async with self._db.read_session() as session:
            count = await session.scalar(
                select(func.count()).select_from(UserRow).where(UserRow.role == Role.OPERATOR)
            )
        if count:
            return None
        password = password or new_password()
        try:
            user = await self.create_user(username, password, Role.OPERATOR)
        except UsernameTaken:
            return None  # another process created it first
        return user, password

    async def authenticate(self, username: str, password: str) -> User | None:
        """The user when the password matches, else ``None`` (the same work either way).

        The name matches without regard to case.  The password is checked in a worker
        thread, a bounded number at a time; :class:`~app.accounts.passwords.HashingBusy`
        when no slot comes free soon enough.
        """
        row = None
        if USERNAME_PATTERN.fullmatch(username):  # no other name exists (nor fits PostgreSQL)
            async with self._db.read_session() as session:
                row = await session.scalar(
                    select(UserRow).where(func.lower(UserRow.username) == name_key(username))
                )
        ok = await self._hasher.verify(row.password_hash if row else None, password)
        if row is None or not ok or not row.is_active:
            return None
        return _user(row)

    async def issue_token(self, user: User) -> IssuedToken:
        """A new bearer token for ``user``, valid for the configured lifetime."""
        token = new_token()
        now = self._clock.now()
        expires = now + self._ttl
        async with self._db.session.begin() as session:
            session.add(
                TokenRow(
                    user_id=user.id,
                    token_hash=token_digest(token),
                    created_at=now,
                    expires_at=expires,
                )
            )
        return IssuedToken(token, expires)

    async def resolve_token(self, token: str) -> User | None:
        """The user a live (unexpired, unrevoked) token belongs to, else ``None``.

        Answers from memory for up to ``token_cache_s`` after the database last
        confirmed the token (never past the token's expiry).
        """
        return await self.resolve_digest(token_digest(token))

    async def resolve_digest(self, digest: str) -> User | None:
        """:meth:`resolve_token` for a token known by its digest (the live feed's)."""
        now = self._clock.now()
        cached = self._resolved.get(digest)
        if cached is not None:
            if cached.checked_at <= now < cached.trusted_until:
                return cached.user
            del self._resolved[digest]
        lookup = self._lookups.get(digest)
        if lookup is None:
            lookup = asyncio.create_task(self._lookup(digest, now))
            self._lookups[digest] = lookup
        # shield: a caller that goes away does not cancel the others' answer
        found = await asyncio.shield(lookup)
        return None if found is None else found[0]

    async def _lookup(self, digest: str, now: datetime) -> tuple[User, datetime] | None:
        revocations = self._revocations
        try:
            async with self._db.read_session() as session:
                row = (
                    await session.execute(
                        select(UserRow, TokenRow.expires_at)
                        .join(TokenRow, TokenRow.user_id == UserRow.id)
                        .where(
                            TokenRow.token_hash == digest,
                            TokenRow.revoked_at.is_(None),
                            TokenRow.expires_at > now,
                            UserRow.is_active.is_(True),
                        )
                    )
                ).first()
        finally:
            if self._lookups.get(digest) is asyncio.current_task():
                del self._lookups[digest]
        if row is None:
            return None
        user, expires_at = _user(row[0]), row[1]
        if self._cache_for > timedelta(0) and revocations == self._revocations:
            if len(self._resolved) >= MAX_REMEMBERED_TOKENS:
                self._resolved = {
                    d: r for d, r in self._resolved.items() if r.checked_at <= now < r.trusted_until
                }
            until = min(now + self._cache_for, expires_at)
            self._resolved[digest] = _Resolved(user, now, until)
        return user, expires_at

    async def revoke_token(self, token: str) -> bool:
        """Revoke a token (sign out); True when a live token was revoked.

        From the moment this returns, :meth:`resolve_token` in this process answers
        ``None`` for the token.
        """
        digest = token_digest(token)
        self._forget(digest)
        try:
            async with self._db.session.begin() as session:
                result = await session.execute(
                    update(TokenRow)
                    .where(TokenRow.token_hash == digest, TokenRow.revoked_at.is_(None))
                    .values(revoked_at=self._clock.now())
                )
                return bool(getattr(result, "rowcount", 0))
        finally:
            # again: a lookup may have read the token while the update was under way
            self._forget(digest)

    async def issue_ticket(self, token: str) -> IssuedToken:
        """A single-use ticket that opens the live feed as ``token``'s user.

        Browsers' EventSource cannot send an ``Authorization`` header, and a bearer token
        in a URL ends up in logs and histories; a ticket may be seen there, because it
        works once, within :data:`TICKET_TTL_S` seconds, and only while its token lives.
        Only its SHA-256 is stored.
        """
        ticket = new_token()
        now = self._clock.now()
        expires = now + timedelta(seconds=TICKET_TTL_S)
        async with self._db.session.begin() as session:
            # tickets are short-lived: the expired ones go as new ones come
            await session.execute(delete(StreamTicketRow).where(StreamTicketRow.expires_at <= now))
            session.add(
                StreamTicketRow(
                    ticket_hash=token_digest(ticket),
                    token_hash=token_digest(token),
                    expires_at=expires,
                )
            )
        return IssuedToken(ticket, expires)

    async def redeem_ticket(self, ticket: str) -> str | None:
        """Use a ticket up: the digest of the token it stands for, or None when it is
        unknown, used or expired.  Works once, across processes (one conditional delete).
        """
        now = self._clock.now()
        async with self._db.session.begin() as session:
            row = (
                await session.execute(
                    delete(StreamTicketRow)
                    .where(
                        StreamTicketRow.ticket_hash == token_digest(ticket),
                        StreamTicketRow.expires_at > now,
                    )
                    .returning(StreamTicketRow.token_hash)
                )
            ).first()
        return None if row is None else str(row[0])

    def _forget(self, digest: str) -> None:
        self._revocations += 1
        self._resolved.pop(digest, None)
        self._lookups.pop(digest, None)
