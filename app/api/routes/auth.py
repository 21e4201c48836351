"""Sign in (OAuth2 password flow), sign out, and who am I."""

from __future__ import annotations

import math
import time
from typing import Annotated

from fastapi import APIRouter, Depends, Response, status
from fastapi.security import OAuth2PasswordRequestForm

from app.api.deps import ContainerDep, CurrentUser, TokenDep
from app.api.errors import problem, responses
from app.api.routes.users import user_public
from app.api.schemas import TokenPublic, UserPublic

router = APIRouter(prefix="/api", tags=["auth"])


@router.post(
    "/auth/token", response_model=TokenPublic, responses=responses(400, 401, 413, 422, 429)
)
async def sign_in(
    container: ContainerDep, form: Annotated[OAuth2PasswordRequestForm, Depends()]
) -> TokenPublic:
    """Exchange a user name and password for a bearer token."""
    limiter = container.sign_in_limiter
    name = form.username[:64]
    wait = limiter.retry_after(name, time.monotonic())
    if wait > 0:
        exc = problem(
            status.HTTP_429_TOO_MANY_REQUESTS,
            f"too many failed sign-ins for {name!r}; try again in {math.ceil(wait)} s",
            loc=("body", "username"),
            type_="rate_limited",
        )
        exc.headers = {"Retry-After": str(math.ceil(wait))}
        raise exc
    user = await container.accounts.authenticate(name, form.password)
    if user is None:
        limiter.failed(name, time.monotonic())
        exc = problem(
            status.HTTP_401_UNAUTHORIZED,
            "wrong user name or password",
            loc=("body", "password"),
            type_="unauthorized",
        )
        exc.headers = {"WWW-Authenticate": "Bearer"}
        raise exc
    limiter.succeeded(name)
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
