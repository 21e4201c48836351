"""The open queue ranked at one instant: Eq (3)-(4) over every open task.

Pure: the entries, ``now`` and the robot rooms are arguments.  The ranking is computed
with the vectorised Eq (3)-(4) (``priority_arrays``) and kept as columns; a task's
position and components become Python values only when asked for, so a decision over
10,000 open tasks that reads a dozen of them costs little more than the columns.
"""

from __future__ import annotations

from collections.abc import Collection, Iterator, Mapping
from dataclasses import fields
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

Placed = tuple[int, PriorityComponents, DispatchClass]
"""A task's 1-based position in dispatch order, its components and its class."""

_QUEUE_FIELDS = tuple(f.name for f in fields(QueueEntry))
_WEIGHT_FIELDS = tuple(f.name for f in fields(PriorityWeights))


def weights_from(settings: PlannerSettings) -> PriorityWeights:
    """The Eq (3)-(4) weights of the configured planner (same-named settings)."""
    return PriorityWeights(**{name: getattr(settings, name) for name in _WEIGHT_FIELDS})


def entry_of(d: Delivery) -> QueueEntry:
    """The ordering fields of a delivery (a :class:`QueueEntry` holds nothing else)."""
    return QueueEntry(**{name: getattr(d, name) for name in _QUEUE_FIELDS})


class Positions(Mapping[int, Placed]):
    """Delivery id → :data:`Placed`, each value built when it is read.

    The open entries come in id order from both repositories: then an id is found by
    bisection over the id column; otherwise through an index built on first use.
    """

    __slots__ = ("_classes", "_components", "_ids", "_index", "_position", "_sorted")

    def __init__(self, ids: IntArray, order: IntArray, components: ComponentArrays) -> None:
        self._ids = ids
        self._sorted = bool(np.all(ids[1:] > ids[:-1]))
        self._index: dict[int, int] | None = None
        self._position = np.empty(len(ids), dtype=np.int64)
        self._position[order] = np.arange(1, len(ids) + 1)
        self._components = components
        self._classes = components.dispatch_class

    def _find(self, delivery_id: object) -> int | None:
        if not isinstance(delivery_id, int):
            return None
        if self._sorted:
            i = int(np.searchsorted(self._ids, delivery_id))
            return i if i < len(self._ids) and self._ids[i] == delivery_id else None
        if self._index is None:
            self._index = dict(zip(self._ids.tolist(), range(len(self._ids)), strict=True))
        return self._index.get(delivery_id)

    def __getitem__(self, delivery_id: int) -> Placed:
        i = self._find(delivery_id)
        if i is None:
            raise KeyError(delivery_id)
        return (
            int(self._position[i]),
            self._components.at(i),
            DispatchClass(int(self._classes[i])),
        )

    def __contains__(self, delivery_id: object) -> bool:
        return self._find(delivery_id) is not None

    def __iter__(self) -> Iterator[int]:
        return iter(self._ids.tolist())

    def __len__(self) -> int:
        return len(self._ids)


class Ranking:
    """The open queue ordered at one instant, for one set of robot rooms."""

    __slots__ = ("_components", "_order", "_order_list", "_positions", "arrays", "entries")

    def __init__(self, entries: list[QueueEntry], arrays: QueueArrays, comps: ComponentArrays):
        self.entries = entries
        self.arrays = arrays
        self._components = comps
        self._order = dispatch_order_arrays(arrays, comps)
        self._order_list: list[int] | None = None
        self._positions: Positions | None = None

    @staticmethod
    def compute(
        entries: list[QueueEntry],
        now: datetime,
        robot_rooms: Collection[str],
        weights: PriorityWeights,
    ) -> Ranking:
        """Rank ``entries`` (all open tasks) with the vectorised Eq (3)-(4)."""
        arrays = QueueArrays.from_entries(entries)
        return Ranking(entries, arrays, priority_arrays(arrays, now, robot_rooms, weights))

    @staticmethod
    def positions_of(
        entries: list[QueueEntry],
        wanted: Collection[int],
        now: datetime,
        robot_rooms: Collection[str],
        weights: PriorityWeights,
    ) -> dict[int, Placed]:
        """``compute(...).positions()`` restricted to the ids in ``wanted``."""
        positions = Ranking.compute(entries, now, robot_rooms, weights).positions()
        return {i: positions[i] for i in wanted if i in positions}

    @property
    def order(self) -> list[int]:
        """Indices into ``entries`` in dispatch order."""
        if self._order_list is None:
            self._order_list = self._order.tolist()
        return self._order_list

    def component(self, index: int) -> PriorityComponents:
        """The components of ``entries[index]``."""
        return self._components.at(index)

    def dispatch_class(self, index: int) -> DispatchClass:
        """The dispatch class of ``entries[index]``."""
        return DispatchClass(int(self._components.dispatch_class[index]))

    def positions(self) -> Positions:
        """Delivery id → (1-based position, components, class)."""
        if self._positions is None:
            self._positions = Positions(self.arrays.ids, self._order, self._components)
        return self._positions

    def ready(self) -> list[int]:
        """Ids of the claimable tasks, best first."""
        ready = self._components.dispatch_class[self._order] == DispatchClass.READY
        return self.arrays.ids[self._order[ready]].tolist()  # type: ignore[no-any-return]


__all__ = ["Placed", "Positions", "Ranking", "entry_of", "weights_from"]
