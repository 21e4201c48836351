"""Accounts: create users, sign in, resolve and revoke bearer tokens.

Every method is one transaction on the write session.  Tokens are random; only
their SHA-256 is stored, so a leaked database does not leak live tokens.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from datetime import datetime, timedelta

from sqlalchemy import func, select, update
from sqlalchemy.exc import IntegrityError

from app.core.clock import Clock
from app.core.roles import Role
from app.core.security import hash_password, new_password, new_token, token_digest, verify_password
from app.db.engine import Database
from app.db.tables import TokenRow, UserRow

USERNAME_PATTERN = re.compile(r"^[A-Za-z0-9_.-]{2,64}$")
MIN_PASSWORD_LENGTH = 8


class AccountError(Exception):
    """A request about accounts that cannot be carried out; ``field`` names the culprit."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


class UsernameTaken(AccountError):
    """The user name is already in use."""


@dataclass(frozen=True, slots=True)
class User:
    """An account as the rest of the service sees it (never the password hash)."""

    id: int
    username: str
    role: Role
    home_room: str | None
    created_at: datetime

    @property
    def is_operator(self) -> bool:
        return self.role is Role.OPERATOR


@dataclass(frozen=True, slots=True)
class IssuedToken:
    """A bearer token just issued; the plain token is only ever seen here."""

    token: str
    expires_at: datetime


def _user(row: UserRow) -> User:
    return User(row.id, row.username, row.role, row.home_room, row.created_at)


def validate_new_user(username: str, password: str) -> None:
    """Raise :class:`AccountError` when the name or password is unacceptable."""
    if not USERNAME_PATTERN.match(username):
        raise AccountError("username", "2-64 characters: letters, digits, '_', '.', '-'")
    if len(password) < MIN_PASSWORD_LENGTH:
        raise AccountError("password", f"at least {MIN_PASSWORD_LENGTH} characters")


class AccountService:
    """Users and tokens in the database."""

    def __init__(self, db: Database, clock: Clock, token_ttl_s: int = 12 * 3600) -> None:
        self._db = db
        self._clock = clock
        self._ttl = timedelta(seconds=token_ttl_s)

    async def create_user(
        self, username: str, password: str, role: Role, home_room: str | None = None
    ) -> User:
        """Create an account; :class:`UsernameTaken` when the name exists."""
        validate_new_user(username, password)
        row = UserRow(
            username=username,
            password_hash=hash_password(password),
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

    async def get_user(self, user_id: int) -> User | None:
        async with self._db.read_session() as session:
            row = await session.get(UserRow, user_id)
            return None if row is None else _user(row)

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
        """The user when the password matches, else ``None`` (constant-time either way)."""
        async with self._db.read_session() as session:
            row = await session.scalar(select(UserRow).where(UserRow.username == username))
        ok = verify_password(row.password_hash if row else None, password)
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
        """The user a live (unexpired, unrevoked) token belongs to, else ``None``."""
        now = self._clock.now()
        async with self._db.read_session() as session:
            row = await session.scalar(
                select(UserRow)
                .join(TokenRow, TokenRow.user_id == UserRow.id)
                .where(
                    TokenRow.token_hash == token_digest(token),
                    TokenRow.revoked_at.is_(None),
                    TokenRow.expires_at > now,
                    UserRow.is_active.is_(True),
                )
            )
            return None if row is None else _user(row)

    async def revoke_token(self, token: str) -> bool:
        """Revoke a token (sign out); True when a live token was revoked."""
        async with self._db.session.begin() as session:
            result = await session.execute(
                update(TokenRow)
                .where(TokenRow.token_hash == token_digest(token), TokenRow.revoked_at.is_(None))
                .values(revoked_at=self._clock.now())
            )
            return bool(getattr(result, "rowcount", 0))
