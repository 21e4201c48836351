"""Doorways as shared resources: one robot at a time passes a doorway.

A :class:`DoorReservations` keeps, for every doorway (named by its room), the robot
that holds it and the robots waiting for it, first come first served.  Each tick every
robot's request (:attr:`~app.core.percept.MotorCommand.door_request`, a room or
``None``) goes to :meth:`DoorReservations.update`, which answers for each robot whether
it may pass (:attr:`~app.core.percept.Percept.door_granted`).

* A robot asks for at most one doorway: asking for another one gives up the first
  (its hold or its place in the queue), so no robot ever waits for a doorway while it
  holds one, and there is no cycle of robots waiting for each other: no deadlock.
* A request that goes ``None`` is kept ``release_ticks`` ticks (a helper module may
  drive for a moment without asking), then dropped.
* A hold lasts at most ``lease_ticks``: a robot stuck in a doorway, or one that has
  stopped asking, cannot hold it for ever.  Its request goes to the back of the queue.

Pure bookkeeping: no clock (time is the tick count), no I/O, deterministic (robots that
ask in the same tick queue in the order they are given).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any


@dataclass
class _Door:
    holder: str | None = None
    since: int = 0
    queue: list[str] = field(default_factory=list)


class DoorReservations:
    """Who may pass which doorway (see the module docstring)."""

    def __init__(self, *, lease_ticks: int = 600, release_ticks: int = 15) -> None:
        if lease_ticks < 1 or release_ticks < 0:
            raise ValueError("lease_ticks must be >= 1 and release_ticks >= 0")
        self.lease_ticks = lease_ticks
        self.release_ticks = release_ticks
        self._doors: dict[str, _Door] = {}
        self._wants: dict[str, str] = {}
        """Each robot's current request (the doorway it holds or waits for)."""
        self._silent: dict[str, int] = {}
        """Ticks since each requesting robot last asked."""
        self._tick = 0

    def state(self) -> dict[str, Any]:
        """Everything as a JSON-serialisable dict (see :meth:`load`)."""
        return {
            "tick": self._tick,
            "doors": {
                d: {"holder": e.holder, "since": e.since, "queue": list(e.queue)}
                for d, e in self._doors.items()
            },
            "wants": dict(self._wants),
            "silent": dict(self._silent),
        }

    def load(self, state: Mapping[str, Any]) -> None:
        """Take up a :meth:`state`: the updates that follow are what they would have been."""
        self._tick = int(state["tick"])
        self._doors = {
            str(d): _Door(
                None if e["holder"] is None else str(e["holder"]),
                int(e["since"]),
                [str(r) for r in e["queue"]],
            )
            for d, e in state["doors"].items()
        }
        self._wants = {str(r): str(d) for r, d in state["wants"].items()}
        self._silent = {str(r): int(n) for r, n in state["silent"].items()}

    def holder(self, door: str) -> str | None:
        """The robot that holds ``door`` now, or ``None``."""
        entry = self._doors.get(door)
        return entry.holder if entry else None

    def waiting(self, door: str) -> tuple[str, ...]:
        """The robots waiting for ``door``, first come first."""
        entry = self._doors.get(door)
        return tuple(entry.queue) if entry else ()

    def _drop(self, robot: str) -> None:
        door = self._wants.pop(robot, None)
        self._silent.pop(robot, None)
        if door is None:
            return
        entry = self._doors[door]
        if entry.holder == robot:
            entry.holder = None
        elif robot in entry.queue:
            entry.queue.remove(robot)

    def update(self, requests: Mapping[str, str | None]) -> dict[str, bool]:
        """One tick: every robot's request in, whether each may pass out.

        A robot may pass when it holds the doorway it asked for or asked for none.
        """
        self._tick += 1
        for robot, door in requests.items():
            if door is None:
                if robot in self._wants:
                    self._silent[robot] += 1
                    if self._silent[robot] > self.release_ticks:
                        self._drop(robot)
                continue
            if self._wants.get(robot) != door:
                self._drop(robot)
                self._wants[robot] = door
                self._doors.setdefault(door, _Door()).queue.append(robot)
            self._silent[robot] = 0
        for entry in self._doors.values():
            if entry.holder is not None and self._tick - entry.since >= self.lease_ticks:
                # The lease ran out: the holder queues again behind the others.
                entry.queue.append(entry.holder)
                entry.holder = None
            if entry.holder is None and entry.queue:
                entry.holder = entry.queue.pop(0)
                entry.since = self._tick
        return {robot: self.granted(robot) for robot in requests}

    def granted(self, robot: str) -> bool:
        """Whether ``robot`` may pass now: it holds what it asked for, or asked for nothing."""
        door = self._wants.get(robot)
        return door is None or self._doors[door].holder == robot
