"""Dependencies of the routes, as ``Annotated`` aliases."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request, status
from fastapi.security import OAuth2PasswordBearer

from app.accounts.service import User
from app.api.errors import problem
from app.api.queue_cache import QueueCache
from app.container import Container

oauth2_scheme = OAuth2PasswordBearer(tokenUrl="/api/auth/token", auto_error=False)


async def get_container(request: Request) -> Container:
    # async: FastAPI runs a plain ``def`` dependency in a worker thread
    container: Container = request.app.state.container
    return container


ContainerDep = Annotated[Container, Depends(get_container)]


async def get_queue_cache(request: Request) -> QueueCache:
    cache: QueueCache = request.app.state.queue_cache
    return cache


QueueCacheDep = Annotated[QueueCache, Depends(get_queue_cache)]
TokenDep = Annotated[str | None, Depends(oauth2_scheme)]


async def get_current_user(container: ContainerDep, token: TokenDep) -> User:
    """The signed-in user; 401 without a live token."""
    user = await container.accounts.resolve_token(token) if token else None
    if user is None:
        exc = problem(
            status.HTTP_401_UNAUTHORIZED,
            "not signed in, or the token expired or was revoked",
            loc=("header", "Authorization"),
            type_="unauthorized",
        )
        exc.headers = {"WWW-Authenticate": "Bearer"}
        raise exc
    return user


CurrentUser = Annotated[User, Depends(get_current_user)]


async def get_operator(user: CurrentUser) -> User:
    """The signed-in user when an operator; 403 otherwise."""
    if not user.is_operator:
        raise problem(status.HTTP_403_FORBIDDEN, "operators only", type_="forbidden")
    return user


OperatorUser = Annotated[User, Depends(get_operator)]
