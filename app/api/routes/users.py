"""Accounts, managed by operators."""

from __future__ import annotations

from fastapi import APIRouter, status

from app.accounts.service import AccountError, User, UsernameTaken
from app.api.deps import ContainerDep, OperatorUser
from app.api.errors import problem, responses
from app.api.schemas import UserCreate, UserPublic, UsersPublic

router = APIRouter(prefix="/api/users", tags=["users"])


def user_public(user: User) -> UserPublic:
    return UserPublic(
        id=user.id,
        username=user.username,
        role=user.role,
        home_room=user.home_room,
        created_at=user.created_at,
    )


@router.post(
    "",
    response_model=UserPublic,
    status_code=status.HTTP_201_CREATED,
    responses=responses(400, 401, 403, 409, 413, 422),
)
async def create_user(
    body: UserCreate, operator: OperatorUser, container: ContainerDep
) -> UserPublic:
    """Create a member or an operator (operators only)."""
    if body.home_room is not None and body.home_room not in container.room_names:
        raise problem(
            422,
            f"unknown room {body.home_room!r}; valid rooms: {', '.join(container.room_names)}",
            loc=("body", "home_room"),
            type_="value_error",
        )
    try:
        user = await container.accounts.create_user(
            body.username, body.password, body.role, body.home_room
        )
    except UsernameTaken as exc:
        raise problem(status.HTTP_409_CONFLICT, exc.message, loc=("body", "username")) from exc
    except AccountError as exc:
        raise problem(422, exc.message, loc=("body", exc.field), type_="value_error") from exc
    return user_public(user)


@router.get("", response_model=UsersPublic, responses=responses(401, 403))
async def list_users(operator: OperatorUser, container: ContainerDep) -> UsersPublic:
    """Every account (operators only)."""
    users = await container.accounts.list_users()
    return UsersPublic(data=[user_public(u) for u in users], count=len(users))
