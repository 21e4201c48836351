"""Sign in (OAuth2 password flow), sign out, and who am I."""

from __future__ import annotations

import math
from typing import Annotated

from fastapi import APIRouter, Depends, HTTPException, Request, Response, status
from fastapi.security import OAuth2PasswordRequestForm

from app.accounts.passwords import HashingBusy
from app.accounts.ratelimit import Refusal
from app.accounts.service import AccountError, WrongPassword, name_key
from app.api.deps import ContainerDep, CurrentUser, TokenDep
from app.api.errors import problem, responses
from app.api.routes.users import user_public
from app.api.schemas import PasswordChange, TokenPublic, UserPublic

router = APIRouter(prefix="/api", tags=["auth"])


def client_address(request: Request) -> str:
    """The client's address: the peer, or what a trusted proxy forwarded (the server
    takes ``X-Forwarded-For`` only from ``ERRAND_FORWARDED_ALLOW_IPS``)."""
    return request.client.host if request.client is not None else "unknown"


def _too_many(wait_s: float, message: str) -> HTTPException:
    seconds = max(1, math.ceil(wait_s))
    exc = problem(
        status.HTTP_429_TOO_MANY_REQUESTS,
        message.format(seconds=seconds),
        loc=("body", "username"),
        type_="rate_limited",
    )
    exc.headers = {"Retry-After": str(seconds)}
    return exc


@router.post(
    "/auth/token", response_model=TokenPublic, responses=responses(400, 401, 413, 422, 429)
)
async def sign_in(
    request: Request,
    response: Response,
    container: ContainerDep,
    form: Annotated[OAuth2PasswordRequestForm, Depends()],
) -> TokenPublic:
    """Exchange a user name and password for a bearer token.

    Throttled (docs/SECURITY.md): a bounded number of sign-ins in progress, overall and
    per client address, and growing delays after failures per (name, address) and per
    address; a refused attempt gets 429 with ``Retry-After``.  The name matches without
    regard to case.
    """
    response.headers["Cache-Control"] = "no-store"
    name = form.username[:64]
    now = container.clock.now().timestamp()
    attempt = container.sign_in_throttle.begin(name_key(name), client_address(request), now)
    if isinstance(attempt, Refusal):
        if attempt.reason == "busy":
            raise _too_many(
                attempt.retry_after_s, "too many sign-ins at once; retry in {seconds} s"
            )
        raise _too_many(
            attempt.retry_after_s,
            "too many failed sign-ins for this name from this address; retry in {seconds} s",
        )
    outcome = "failed"  # also if the request is cancelled mid-check
    try:
        user = await container.accounts.authenticate(name, form.password)
        outcome = "ok" if user is not None else "failed"
    except HashingBusy:
        outcome = "not_checked"
        raise _too_many(1.0, "too many sign-ins at once; retry in {seconds} s") from None
    finally:
        attempt.finish(outcome)
    if user is None:
        exc = problem(
            status.HTTP_401_UNAUTHORIZED,
            "wrong user name or password",
            loc=("body", "password"),
            type_="unauthorized",
        )
        exc.headers = {"WWW-Authenticate": "Bearer"}
        raise exc
    issued = await container.accounts.issue_token(user)
    return TokenPublic(access_token=issued.token, expires_at=issued.expires_at)


@router.post(
    "/auth/logout", status_code=status.HTTP_204_NO_CONTENT, responses=responses(400, 401, 413)
)
async def sign_out(user: CurrentUser, container: ContainerDep, token: TokenDep) -> Response:
    """Revoke the token this request was made with."""
    assert token is not None  # CurrentUser guarantees a live token
    await container.accounts.revoke_token(token)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.get("/me", response_model=UserPublic, responses=responses(401))
async def me(user: CurrentUser) -> UserPublic:
    """The signed-in user."""
    return user_public(user)


@router.put(
    "/me/password",
    status_code=status.HTTP_204_NO_CONTENT,
    responses=responses(400, 401, 413, 422, 429),
)
async def change_password(
    request: Request,
    body: PasswordChange,
    user: CurrentUser,
    container: ContainerDep,
    token: TokenDep,
) -> Response:
    """Change one's own password, giving the current one.

    The new one follows the rules of a new account's; every other session of the
    account is signed out (this one stays).  A wrong current password is 422 on
    ``current`` (not 401: the session itself is fine), counted like a failed sign-in
    of the account from this address (the same throttle).
    """
    now = container.clock.now().timestamp()
    attempt = container.sign_in_throttle.begin(
        name_key(user.username), client_address(request), now
    )
    if isinstance(attempt, Refusal):
        raise _too_many(
            attempt.retry_after_s,
            "too many wrong passwords from this address; retry in {seconds} s",
        )
    outcome = "not_checked"
    try:
        await container.accounts.change_password(user, body.current, body.new, keep_token=token)
        outcome = "ok"
    except HashingBusy:
        raise _too_many(1.0, "too many password checks at once; retry in {seconds} s") from None
    except WrongPassword as exc:
        outcome = "failed"
        raise problem(422, exc.message, loc=("body", exc.field), type_="value_error") from exc
    except AccountError as exc:
        outcome = "ok"  # the current password was right
        raise problem(422, exc.message, loc=("body", exc.field), type_="value_error") from exc
    finally:
        attempt.finish(outcome)
    return Response(status_code=status.HTTP_204_NO_CONTENT)
