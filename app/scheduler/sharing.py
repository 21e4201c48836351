"""Several robots, one queue: which ready tasks a robot leaves to a robot nearer them.

Each robot claims for itself (a claim is one robot's decision in one unit of work), so
"the cheapest robot gets the task" is decided by the claiming robot declining: it leaves
a ready task to another robot that is *idle* (parked or starting, holding nothing, its
state fresh) and clearly cheaper for it — whose travel to the task's pick-up room is
estimated at least ``margin`` steps shorter than the claimer's.  Each idle robot is
counted for one task only (the first one, in dispatch order, it is clearly cheaper for),
so two tasks from one room are not both left to the one robot there.

Bounded, so nothing starves: only an idle robot with a fresh state counts (it asks for
work at its next poll and takes what it was left, since nobody is clearly cheaper than
it); a robot that went away stops counting once its state is older than the freshness
limit; a task without a pick-up room, or robots whose room is unknown, are never
compared.  Alone (no other robot), a robot declines nothing.

Chaining, as one robot chains (the location term of Eq 4): a robot's work ends in the
room its current task is delivered to, and a task that starts there is the one it can
do without an empty leg.  So a claiming robot also leaves to every *busy* robot one
ready task from the room that robot's current task ends in (the first in dispatch order
not left already), unless the claimer is in that room itself, or leaving them would
leave it nothing at all (:func:`left_for_chains`).  And a robot that is in a room with
ready tasks takes one of those first (the dispatch keeps them alone in its plan); the
plan's later tasks are not its own anyway, other robots take them meanwhile.

Pure: the costs come in as a function (the planner's travel estimates), no I/O, no clock.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime, timedelta

IDLE_STATUSES = frozenset({"parked", "starting"})
"""Robot statuses (``RobotStatus`` values) of a robot that is about to ask for work."""

CLEARLY_CHEAPER_STEPS = 100.0
"""How many estimated steps nearer another idle robot must be for a task to be left to it
(about half of a go-to-room's prior, 180 steps: a room apart, not a few robot lengths)."""

IDLE_FRESH_S = 10.0
"""Seconds (the planner's clock) a robot's state counts as fresh: a parked worker writes
its state at least once a second (``WorkerConfig.state_every_s``)."""


@dataclass(frozen=True, slots=True)
class RobotSeen:
    """A robot as the database last saw it (its worker's last write)."""

    robot_id: str
    status: str
    room: str | None
    updated_at: datetime | None


def idle_rooms(
    robots: Sequence[RobotSeen],
    me: str,
    busy: Sequence[str],
    now: datetime,
    fresh_s: float = IDLE_FRESH_S,
) -> dict[str, str]:
    """The other robots that will ask for work soon, by id → believed room.

    Idle: parked or starting, holding no open task (``busy``: the robots that do), a known
    room, and a state written at most ``fresh_s`` ago.
    """
    limit = now - timedelta(seconds=fresh_s)
    held = set(busy)
    return {
        r.robot_id: r.room
        for r in robots
        if r.robot_id != me
        and r.robot_id not in held
        and r.status in IDLE_STATUSES
        and r.room is not None
        and r.updated_at is not None
        and r.updated_at >= limit
    }


def left_to_others(
    tasks: Sequence[tuple[int, str | None]],
    my_room: str | None,
    idle: Mapping[str, str],
    cost: Callable[[str, str], float],
    margin: float = CLEARLY_CHEAPER_STEPS,
) -> dict[int, str]:
    """Of the ready ``tasks`` (id, pick-up room; in dispatch order), those the claiming
    robot in ``my_room`` leaves to an idle robot, id → that robot.

    ``cost(room, pickup)`` is the estimated steps from ``room`` to the pick-up (0 for
    the same room).  A task goes to the cheapest idle robot not yet counted for an
    earlier task, when that one's cost plus ``margin`` is below the claimer's; ties go
    to the robot first in ``idle``'s order.
    """
    if my_room is None or not idle:
        return {}
    free = dict(idle)
    left: dict[int, str] = {}
    for task_id, pickup in tasks:
        if not free:
            break
        if pickup is None:
            continue
        mine = cost(my_room, pickup)
        robot, theirs = min(
            ((r, cost(room, pickup)) for r, room in free.items()), key=lambda rc: rc[1]
        )
        if theirs + margin < mine:
            left[task_id] = robot
            del free[robot]
    return left


def left_for_chains(
    tasks: Sequence[tuple[int, str | None]],
    my_room: str | None,
    ends: Mapping[str, str],
) -> dict[int, str]:
    """Of the ready ``tasks`` (id, pick-up room; in dispatch order), those the claiming
    robot in ``my_room`` leaves to a busy robot whose current work ends in the task's
    pick-up room, id → that robot; ``ends``: robot id → the room its current task is
    delivered to (in a stable order).

    Each busy robot is counted for one task only; a task from ``my_room`` is never left
    (the claimer is there now); and when every task would be left, none is (the claimer
    does not stand idle while work waits for robots still on their way).
    """
    taken: set[str] = set()
    left: dict[int, str] = {}
    for task_id, pickup in tasks:
        if pickup is None or pickup == my_room:
            continue
        robot = next((r for r, room in ends.items() if room == pickup and r not in taken), None)
        if robot is not None:
            left[task_id] = robot
            taken.add(robot)
    if len(left) == len(tasks):
        return {}
    return left


__all__ = [
    "CLEARLY_CHEAPER_STEPS",
    "IDLE_FRESH_S",
    "IDLE_STATUSES",
    "RobotSeen",
    "idle_rooms",
    "left_for_chains",
    "left_to_others",
]
