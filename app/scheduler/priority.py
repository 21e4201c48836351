"""Eq (3)-(4): task priorities from deadline, submission order, robot location, feedback.

Eq (3)  ``P_i  = α·(1 − t_i/T_max) + β·(1 − O_i/O_max)``
Eq (4)  ``P'_i = P_i + λ·[robot location = From(i)] + f(feedback_i)``

* ``t_i``: seconds to the deadline, 0 once overdue; ``T_max`` the largest ``t`` among the
  open tasks.  When every task is overdue (``T_max = 0``) the deadline term is α for all.
* ``O_i``: the task's rank in submission order among the open tasks, 0 for the oldest;
  ``O_max`` the largest rank.  A lone task (``O_max = 0``) gets the full β.
* ``f``: Critical → ``critical_bonus`` (above any normal P', which is at most α+β+λ),
  Minor → ``minor_penalty``, none → 0.  Wait gives 0 but *holds* the task: it is not
  dispatched until Critical, Minor or ``hold_until`` passes.
* The location term is per robot: ``robot_rooms`` is the set of rooms a robot is in
  (one room when ordering for one robot's claim).

Dispatch order sorts by class (in progress, ready, held, needs input), then P' (higher
first), then submission order.  Two implementations give identical results: a plain
per-task loop (the reference) and a vectorised numpy one (for 10,000-task queues).
Pure: ``now`` is an argument.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from enum import IntEnum
from operator import attrgetter

import numpy as np
import numpy.typing as npt

from app.scheduler.model import DeliveryStatus, FeedbackKind, QueueEntry

EPOCH = datetime(1970, 1, 1, tzinfo=UTC)


class DispatchClass(IntEnum):
    """How the queue groups open tasks before ordering them by priority."""

    IN_PROGRESS = 0
    """Held by a robot with a live lease."""
    READY = 1
    """May be claimed now (queued, hold timed out, or its robot's lease expired)."""
    HELD = 2
    """Wait feedback holds it until Critical, Minor or the hold timeout."""
    NEEDS_INPUT = 3
    """Waiting for its user to supply a module sequence."""


@dataclass(frozen=True, slots=True)
class PriorityWeights:
    """α, β, λ and f of Eq (3)-(4) (``PlannerSettings`` holds the configured values)."""

    alpha: float = 1.0
    beta: float = 0.5
    lam: float = 0.3
    critical_bonus: float = 10.0
    minor_penalty: float = -2.0


@dataclass(frozen=True, slots=True)
class PriorityComponents:
    """One task's priority, term by term, so a user can see why it is where it is.

    ``deadline`` and ``order`` are the two terms of Eq (3), ``location`` and
    ``feedback`` the two added by Eq (4); ``total`` is P'.  ``remaining_s`` is t_i and
    ``order_rank`` is O_i.
    """

    deadline: float
    order: float
    location: float
    feedback: float
    total: float
    remaining_s: float
    order_rank: int

    @property
    def base(self) -> float:
        """P_i of Eq (3): the deadline and order terms."""
        return self.deadline + self.order

    def to_json(self) -> dict[str, float | int]:
        """For events and API responses (rounded to 6 decimals)."""
        return {
            "deadline": round(self.deadline, 6),
            "order": round(self.order, 6),
            "location": round(self.location, 6),
            "feedback": round(self.feedback, 6),
            "total": round(self.total, 6),
            "remaining_s": round(self.remaining_s, 3),
            "order_rank": self.order_rank,
        }


def seconds(when: datetime) -> float:
    """Seconds since the Unix epoch (for arithmetic on aware datetimes)."""
    return (when - EPOCH).total_seconds()


def is_held(entry: QueueEntry, now: datetime) -> bool:
    """True while Wait holds the task (its hold has not timed out)."""
    return (
        entry.feedback is FeedbackKind.WAIT
        and entry.hold_until is not None
        and now < entry.hold_until
    )


def dispatch_class(entry: QueueEntry, now: datetime) -> DispatchClass:
    """The group a task is ordered in (see :class:`DispatchClass`)."""
    if entry.status is DeliveryStatus.NEEDS_INPUT:
        return DispatchClass.NEEDS_INPUT
    if is_held(entry, now):
        return DispatchClass.HELD
    if entry.robot_id is not None and entry.status in (
        DeliveryStatus.ACTIVE,
        DeliveryStatus.WAITING,
    ):
        live = entry.lease_expires_at is not None and now < entry.lease_expires_at
        return DispatchClass.IN_PROGRESS if live else DispatchClass.READY
    return DispatchClass.READY


def feedback_term(entry: QueueEntry, weights: PriorityWeights) -> float:
    """f(feedback) of Eq (4); Wait contributes 0 (it holds instead)."""
    if entry.feedback is FeedbackKind.CRITICAL:
        return weights.critical_bonus
    if entry.feedback is FeedbackKind.MINOR:
        return weights.minor_penalty
    return 0.0


# ---------------------------------------------------------------------------------------
# The reference: one task at a time


def priority_components(
    entries: Sequence[QueueEntry],
    now: datetime,
    robot_rooms: Collection[str],
    weights: PriorityWeights,
) -> list[PriorityComponents]:
    """Eq (3)-(4) for every entry, in the same order as ``entries`` (plain loop).

    ``entries`` are all the open tasks (the Max terms are taken over them).
    """
    remaining = [max(0.0, (e.order.deadline - now).total_seconds()) for e in entries]
    t_max = max(remaining, default=0.0)
    ranks = {task_id: rank for rank, task_id in enumerate(sorted(e.id for e in entries))}
    o_max = max(len(entries) - 1, 0)
    rooms = set(robot_rooms)
    result: list[PriorityComponents] = []
    for entry, t in zip(entries, remaining, strict=True):
        rank = ranks[entry.id]
        deadline = weights.alpha * (1.0 - t / t_max) if t_max > 0 else weights.alpha
        order = weights.beta * (1.0 - rank / o_max) if o_max > 0 else weights.beta
        location = (
            weights.lam
            if entry.order.from_room is not None and entry.order.from_room in rooms
            else 0.0
        )
        feedback = feedback_term(entry, weights)
        result.append(
            PriorityComponents(
                deadline=deadline,
                order=order,
                location=location,
                feedback=feedback,
                total=deadline + order + location + feedback,
                remaining_s=t,
                order_rank=rank,
            )
        )
    return result


def dispatch_order(
    entries: Sequence[QueueEntry], components: Sequence[PriorityComponents], now: datetime
) -> list[int]:
    """Indices into ``entries`` in dispatch order (plain loop)."""
    return sorted(
        range(len(entries)),
        key=lambda i: (dispatch_class(entries[i], now), -components[i].total, entries[i].id),
    )


# ---------------------------------------------------------------------------------------
# Vectorised: the same numbers for whole queues at once

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

_FEEDBACK_CODE = {None: 0, FeedbackKind.WAIT: 1, FeedbackKind.CRITICAL: 2, FeedbackKind.MINOR: 3}
_STATUS_CODE = {
    DeliveryStatus.QUEUED: 0,
    DeliveryStatus.WAITING: 1,
    DeliveryStatus.NEEDS_INPUT: 2,
    DeliveryStatus.ACTIVE: 3,
}
_NEVER = np.inf
_DEADLINE = attrgetter("order.deadline")


@dataclass(frozen=True, slots=True)
class QueueArrays:
    """The open tasks as columns (build once, recompute for any ``now`` and robot room).

    Times are seconds since the epoch (no hold: ``-inf``, already over; no lease:
    ``inf``, which only matters with a robot); rooms are small integer codes
    (``room_codes``; -1 for no departure room).
    """

    ids: IntArray
    deadline_s: FloatArray
    from_code: IntArray
    feedback: IntArray
    hold_until_s: FloatArray
    status: IntArray
    has_robot: BoolArray
    lease_until_s: FloatArray
    room_codes: dict[str, int]

    @staticmethod
    def from_entries(entries: Sequence[QueueEntry]) -> QueueArrays:
        """Columns of ``entries`` (which must all be open)."""
        codes: dict[str, int] = {}
        from_code = np.fromiter(
            (
                -1 if e.order.from_room is None else codes.setdefault(e.order.from_room, len(codes))
                for e in entries
            ),
            dtype=np.int64,
            count=len(entries),
        )
        return QueueArrays(
            ids=np.fromiter((e.id for e in entries), dtype=np.int64, count=len(entries)),
            # datetime.timestamp of an aware datetime is seconds() exactly, at a third
            # of the cost (the deadlines are the one column every task fills).
            deadline_s=np.fromiter(
                map(datetime.timestamp, map(_DEADLINE, entries)),
                dtype=np.float64,
                count=len(entries),
            ),
            from_code=from_code,
            feedback=np.fromiter(
                (_FEEDBACK_CODE[e.feedback] for e in entries), dtype=np.int64, count=len(entries)
            ),
            hold_until_s=np.fromiter(
                (-_NEVER if e.hold_until is None else seconds(e.hold_until) for e in entries),
                dtype=np.float64,
                count=len(entries),
            ),
            status=np.fromiter(
                (_STATUS_CODE[e.status] for e in entries), dtype=np.int64, count=len(entries)
            ),
            has_robot=np.fromiter(
                (e.robot_id is not None for e in entries), dtype=np.bool_, count=len(entries)
            ),
            lease_until_s=np.fromiter(
                (
                    _NEVER if e.lease_expires_at is None else seconds(e.lease_expires_at)
                    for e in entries
                ),
                dtype=np.float64,
                count=len(entries),
            ),
            room_codes=codes,
        )


@dataclass(frozen=True, slots=True)
class ComponentArrays:
    """Eq (3)-(4) term by term for every task (index-aligned with :class:`QueueArrays`)."""

    deadline: FloatArray
    order: FloatArray
    location: FloatArray
    feedback: FloatArray
    total: FloatArray
    remaining_s: FloatArray
    order_rank: IntArray
    dispatch_class: IntArray

    def at(self, index: int) -> PriorityComponents:
        """The components of task ``index`` as a value."""
        return PriorityComponents(
            deadline=float(self.deadline[index]),
            order=float(self.order[index]),
            location=float(self.location[index]),
            feedback=float(self.feedback[index]),
            total=float(self.total[index]),
            remaining_s=float(self.remaining_s[index]),
            order_rank=int(self.order_rank[index]),
        )


def priority_arrays(
    arrays: QueueArrays,
    now: datetime,
    robot_rooms: Collection[str],
    weights: PriorityWeights,
) -> ComponentArrays:
    """Eq (3)-(4) and the dispatch class for all tasks at once (numpy)."""
    n = arrays.ids.shape[0]
    now_s = seconds(now)
    remaining = np.maximum(arrays.deadline_s - now_s, 0.0)
    t_max = float(remaining.max()) if n else 0.0
    deadline = weights.alpha * (1.0 - remaining / t_max) if t_max > 0 else np.full(n, weights.alpha)
    rank = np.empty(n, dtype=np.int64)
    rank[np.argsort(arrays.ids, kind="stable")] = np.arange(n, dtype=np.int64)
    o_max = max(n - 1, 0)
    order = weights.beta * (1.0 - rank / o_max) if o_max > 0 else np.full(n, weights.beta)
    codes = [arrays.room_codes[r] for r in robot_rooms if r in arrays.room_codes]
    at_from = np.isin(arrays.from_code, np.asarray(codes, dtype=np.int64))
    location = np.where(at_from, weights.lam, 0.0)
    feedback = np.select(
        [arrays.feedback == 2, arrays.feedback == 3],
        [weights.critical_bonus, weights.minor_penalty],
        0.0,
    )
    total = deadline + order + location + feedback
    held = (arrays.feedback == 1) & (now_s < arrays.hold_until_s)
    in_hands = arrays.has_robot & ((arrays.status == 3) | (arrays.status == 1))
    live = now_s < arrays.lease_until_s
    cls = np.select(
        [arrays.status == 2, held, in_hands & live],
        [DispatchClass.NEEDS_INPUT, DispatchClass.HELD, DispatchClass.IN_PROGRESS],
        DispatchClass.READY,
    ).astype(np.int64)
    return ComponentArrays(
        deadline=np.asarray(deadline, dtype=np.float64),
        order=np.asarray(order, dtype=np.float64),
        location=location,
        feedback=np.asarray(feedback, dtype=np.float64),
        total=total,
        remaining_s=remaining,
        order_rank=rank,
        dispatch_class=cls,
    )


def dispatch_order_arrays(arrays: QueueArrays, components: ComponentArrays) -> IntArray:
    """Indices in dispatch order: class, then P' descending, then submission order."""
    return np.lexsort((arrays.ids, -components.total, components.dispatch_class)).astype(np.int64)
