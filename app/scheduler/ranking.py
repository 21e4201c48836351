"""The open queue ranked at one instant: Eq (3)-(4) over every open task.

Pure: the entries, ``now`` and the robot rooms are arguments.
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass
from datetime import datetime

import numpy as np

from app.core.config import PlannerSettings
from app.scheduler.model import Delivery, QueueEntry
from app.scheduler.priority import (
    ComponentArrays,
    DispatchClass,
    IntArray,
    PriorityComponents,
    PriorityWeights,
    QueueArrays,
    dispatch_order_arrays,
    priority_arrays,
)


def weights_from(settings: PlannerSettings) -> PriorityWeights:
    """The Eq (3)-(4) weights of the configured planner."""
    return PriorityWeights(
        alpha=settings.alpha,
        beta=settings.beta,
        lam=settings.lam,
        critical_bonus=settings.critical_bonus,
        minor_penalty=settings.minor_penalty,
    )


def entry_of(d: Delivery) -> QueueEntry:
    """The ordering fields of a delivery."""
    return QueueEntry(
        id=d.id,
        user_id=d.user_id,
        command=d.command,
        from_room=d.from_room,
        to_room=d.to_room,
        deadline=d.deadline,
        status=d.status,
        feedback=d.feedback,
        hold_until=d.hold_until,
        robot_id=d.robot_id,
        lease_expires_at=d.lease_expires_at,
        checkpoint=d.checkpoint,
        late=d.late,
        eta_delivered_at=d.eta_delivered_at,
    )


def _rank(
    entries: list[QueueEntry],
    now: datetime,
    robot_rooms: Collection[str],
    weights: PriorityWeights,
) -> tuple[ComponentArrays, IntArray]:
    """Eq (3)-(4) for ``entries`` and their indices in dispatch order."""
    arrays = QueueArrays.from_entries(entries)
    comps = priority_arrays(arrays, now, robot_rooms, weights)
    return comps, dispatch_order_arrays(arrays, comps)


@dataclass(frozen=True, slots=True)
class Ranking:
    """The open queue ordered at one instant, for one set of robot rooms."""

    entries: list[QueueEntry]
    order: list[int]
    """Indices into ``entries`` in dispatch order."""
    components: list[PriorityComponents]
    classes: list[DispatchClass]

    @staticmethod
    def compute(
        entries: list[QueueEntry],
        now: datetime,
        robot_rooms: Collection[str],
        weights: PriorityWeights,
    ) -> Ranking:
        """Rank ``entries`` (all open tasks) with the vectorised Eq (3)-(4)."""
        comps, order = _rank(entries, now, robot_rooms, weights)
        return Ranking(
            entries=entries,
            order=[int(i) for i in order],
            components=[comps.at(i) for i in range(len(entries))],
            classes=[DispatchClass(int(c)) for c in comps.dispatch_class],
        )

    @staticmethod
    def positions_of(
        entries: list[QueueEntry],
        wanted: Collection[int],
        now: datetime,
        robot_rooms: Collection[str],
        weights: PriorityWeights,
    ) -> dict[int, tuple[int, PriorityComponents, DispatchClass]]:
        """``compute(...).positions()`` restricted to the ids in ``wanted``.

        The whole queue is ranked (vectorised); only the wanted tasks are turned into
        values, so answering a batch of submissions costs little per open task.
        """
        comps, order = _rank(entries, now, robot_rooms, weights)
        position = np.empty(len(entries), dtype=np.int64)
        position[order] = np.arange(1, len(entries) + 1)
        return {
            e.id: (int(position[i]), comps.at(i), DispatchClass(int(comps.dispatch_class[i])))
            for i, e in enumerate(entries)
            if e.id in wanted
        }

    def positions(self) -> dict[int, tuple[int, PriorityComponents, DispatchClass]]:
        """Delivery id → (1-based position, components, class)."""
        return {
            self.entries[i].id: (pos, self.components[i], self.classes[i])
            for pos, i in enumerate(self.order, start=1)
        }

    def ready(self) -> list[int]:
        """Ids of the claimable tasks, best first."""
        return [self.entries[i].id for i in self.order if self.classes[i] is DispatchClass.READY]


__all__ = ["Ranking", "entry_of", "weights_from"]
