"""Learned travel costs: how many steps a module takes from a place (a running mean).

A cost is keyed by ``(origin, target)``: the place the robot was in when the module
started, and where the module leads — the room of ``go_to_room``, or the module's name
for modules that stay in a room (``find_object``) or leave it (``navigate``).  Until a
pair has been observed, its estimate is the module's prior; with ``n`` observations the
estimate is ``(w·prior + n·mean) / (w + n)`` (``w`` = :data:`PRIOR_WEIGHT`), so the
planner's estimates improve as the robot works without one odd run dominating them.

Pure: no I/O, no clock.  Steps convert to seconds with the planner's ``step_s``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

from app.core.modules import CORRIDOR as CORRIDOR
from app.core.modules import ModuleName
from app.scheduler.library import skip_count
from app.scheduler.model import ModuleCall, Plan, TravelStat

PRIOR_STEPS: Mapping[str, float] = {
    ModuleName.NAVIGATE: 60.0,
    ModuleName.GO_TO_ROOM: 180.0,
    ModuleName.FIND_OBJECT: 90.0,
    ModuleName.RELEASE_OBJECT: 15.0,
}
"""Priors in steps, sized so one delivery is ~600 steps (the paper: 3956 for seven)."""

DEFAULT_PRIOR_STEPS = 100.0
"""Prior for a module without its own."""

PRIOR_WEIGHT = 1.0
"""How many observations the prior counts as."""

UNKNOWN_PLACE = "unknown"

WAY_IN_WEIGHT = 1.0
"""How many observations the room-only estimate counts as against the mean of the same
leg (or search) after one way into the room (see :meth:`TravelCosts.leg`)."""

LEG_PRIOR_STEPS = PRIOR_STEPS[ModuleName.NAVIGATE] + PRIOR_STEPS[ModuleName.GO_TO_ROOM]
"""A leg (leave a room, go to another) when the map says nothing about it."""


class LegKind(StrEnum):
    """The kinds of travel the optimiser learns apart (docs/PLANNER.md)."""

    EMPTY = "empty"
    """Leave a room and go to another with nothing in the gripper (to a pick-up)."""
    LOADED = "loaded"
    """The same with a parcel aboard (to its drop-off)."""
    CHAINED = "chained"
    """A pick-up in the room the robot already is in (no leg: it finds the parcel)."""
    FOUND = "found"
    """A pick-up after a leg into the room (the robot starts at the door)."""


def leg_key(kind: LegKind, came_from: str, room: str, way_in: str | None = None) -> tuple[str, str]:
    """The learned-cost key of a leg from ``came_from`` to ``room``; with ``way_in``, of
    the same leg when the robot had come into ``came_from`` from there (``kind:A<W``)."""
    origin = f"{kind.value}:{came_from}"
    return (origin if way_in is None else f"{origin}{WAY_IN_MARK}{way_in}", room)


def find_key(room: str, *, chained: bool, way_in: str | None = None) -> tuple[str, str]:
    """The learned-cost key of finding a parcel in ``room`` (chained or after a leg);
    with ``way_in``, after coming into ``room`` from there."""
    kind = LegKind.CHAINED if chained else LegKind.FOUND
    origin = f"{kind.value}:{room}"
    way = "" if way_in is None else f"{WAY_IN_MARK}{way_in}"
    return (origin + way, ModuleName.FIND_OBJECT.value)


WAY_IN_MARK = "<"
"""Separates a learned cost's place from the way the robot came into it (``kind:A<W``)."""

KEY_CHARS = 80
"""The longest place a learned cost is stored under (``travel_costs.origin``).  Room
names have at most 32 characters, so the longest key (``chained:A<W``, 73) fits; a
way-in key longer than this (a world file with longer names) is not learned, its
room-only key is."""


def way_in_after(history: Iterable[tuple[str, Mapping[str, Any]]]) -> str | None:
    """The way the robot came into the room it is in after one task's events.

    ``history`` is the task's events in order, as (kind, data).  The way in is the room
    a ``navigate`` left before the ``go_to_room`` that brought the robot in (the
    corridor when that ``go_to_room`` began without one, e.g. from the corridor's
    start); a claim says the way in the robot had then (``way_in``, when known).  None
    when unknown (a resume, a take-over, or a claim that did not say).
    """
    way: str | None = None
    left: str | None = None
    for kind, data in history:
        if kind in ("claimed", "resumed", "taken_over"):
            value = data.get("way_in")
            way = value if isinstance(value, str) else None
            left = None
        elif kind == "module_done":
            module = data.get("module")
            started = data.get("started_in")
            if module == ModuleName.NAVIGATE.value:
                left = started if isinstance(started, str) else None
            elif module == ModuleName.GO_TO_ROOM.value:
                came = left if left is not None else started
                way = came if isinstance(came, str) else None
                left = None
            else:
                left = None
    return way


@dataclass(frozen=True, slots=True)
class MapPrior:
    """What the map's geometry says a leg costs before the robot has run it.

    ``legs`` maps ``(from, to)`` — from a room's door or the corridor start, to a room —
    to prior steps of ``navigate`` + ``go_to_room``.  Built at the composition root from
    the world file (door positions and corridor distances); the scheduler never reads
    the world itself.
    """

    legs: Mapping[tuple[str, str], float] = field(default_factory=dict)

    @staticmethod
    def from_lengths(lengths: Mapping[tuple[str, str], float]) -> MapPrior:
        """Scale leg lengths (any unit) so their mean is :data:`LEG_PRIOR_STEPS`."""
        if not lengths:
            return MapPrior()
        mean = sum(lengths.values()) / len(lengths)
        return MapPrior({k: LEG_PRIOR_STEPS * v / mean for k, v in lengths.items()})


def cost_key(call: ModuleCall, origin: str | None) -> tuple[str, str]:
    """The ``(origin, target)`` pair a module run is learned under."""
    return (origin or UNKNOWN_PLACE, call.params.get("room", call.module))


def place_after(call: ModuleCall, origin: str | None) -> str | None:
    """Where the robot is after a module succeeds (for estimating what follows)."""
    if call.module == ModuleName.GO_TO_ROOM:
        return call.params["room"]
    if call.module == ModuleName.NAVIGATE:
        return CORRIDOR
    return origin


def observe(stat: TravelStat | None, steps: float) -> TravelStat:
    """The running mean after one more observation of ``steps`` (>= 0)."""
    if stat is None:
        return TravelStat(mean_steps=float(steps), samples=1)
    samples = stat.samples + 1
    return TravelStat(stat.mean_steps + (steps - stat.mean_steps) / samples, samples)


@dataclass(frozen=True, slots=True)
class TravelCosts:
    """A snapshot of the learned costs; ``stats`` maps ``(origin, target)`` to a mean."""

    stats: Mapping[tuple[str, str], TravelStat] = field(default_factory=dict)
    prior: MapPrior = field(default_factory=MapPrior)
    _memo: dict[tuple[object, ...], float] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )
    """Legs and searches already estimated (the snapshot never changes: a decision asks
    for the same ones from many places)."""

    def _blend(self, prior: float, *keys: tuple[str, str], weight: float = PRIOR_WEIGHT) -> float:
        """The first learned key's mean blended with ``prior`` counted as ``weight``
        observations (the prior alone if no key is learned)."""
        for key in keys:
            stat = self.stats.get(key)
            if stat is not None and stat.samples > 0:
                return (weight * prior + stat.samples * stat.mean_steps) / (weight + stat.samples)
        return prior

    def room_only(self) -> TravelCosts | None:
        """The same costs without any way-in key (None when there is none: the same)."""
        kept = {k: v for k, v in self.stats.items() if WAY_IN_MARK not in k[0]}
        if len(kept) == len(self.stats):
            return None
        return TravelCosts(kept, self.prior)

    def _by_way_in(self, base: float, *keys: tuple[str, str]) -> float:
        """``base`` (a room-only estimate) blended with the first learned way-in key."""
        return self._blend(base, *keys, weight=WAY_IN_WEIGHT)

    def leg(self, kind: LegKind, came_from: str, room: str, way_in: str | None = None) -> float:
        """Expected steps of leaving ``came_from`` (a room, or the corridor) for ``room``.

        Learned per kind (empty, loaded); the other kind's runs count when this one has
        none (the wheels do not know what the gripper holds); the map's prior first.
        With ``way_in`` (the robot came into ``came_from`` from there: where it stands in
        the room depends on it), the mean of the leg after that way in, blended with the
        room-only estimate as if that were :data:`WAY_IN_WEIGHT` observations.
        """
        memo = (kind, came_from, room, way_in)
        known = self._memo.get(memo)
        if known is not None:
            return known
        self._memo[memo] = value = self._leg(kind, came_from, room, way_in)
        return value

    def _leg(self, kind: LegKind, came_from: str, room: str, way_in: str | None) -> float:
        prior = self.prior.legs.get((came_from, room))
        if prior is None:
            prior = PRIOR_STEPS[ModuleName.GO_TO_ROOM] if came_from == CORRIDOR else LEG_PRIOR_STEPS
        other = LegKind.LOADED if kind is LegKind.EMPTY else LegKind.EMPTY
        base = self._blend(prior, leg_key(kind, came_from, room), leg_key(other, came_from, room))
        if way_in is None:
            return base
        return self._by_way_in(
            base, leg_key(kind, came_from, room, way_in), leg_key(other, came_from, room, way_in)
        )

    def find(self, room: str, *, chained: bool, way_in: str | None = None) -> float:
        """Expected steps of finding a parcel in ``room`` (chained: already inside);
        with ``way_in``, blended like :meth:`leg`."""
        memo = (room, chained, way_in)
        known = self._memo.get(memo)
        if known is not None:
            return known
        self._memo[memo] = value = self._find(room, chained, way_in)
        return value

    def _find(self, room: str, chained: bool, way_in: str | None) -> float:
        prior = PRIOR_STEPS[ModuleName.FIND_OBJECT]
        base = self._blend(
            prior, find_key(room, chained=chained), (room, ModuleName.FIND_OBJECT.value)
        )
        if way_in is None:
            return base
        return self._by_way_in(base, find_key(room, chained=chained, way_in=way_in))

    def estimate(self, call: ModuleCall, origin: str | None) -> float:
        """Expected steps of ``call`` started at ``origin`` (prior blended with the mean)."""
        prior = PRIOR_STEPS.get(call.module, DEFAULT_PRIOR_STEPS)
        stat = self.stats.get(cost_key(call, origin))
        if stat is None or stat.samples <= 0:
            return prior
        return (PRIOR_WEIGHT * prior + stat.samples * stat.mean_steps) / (
            PRIOR_WEIGHT + stat.samples
        )

    def remaining_steps(
        self, plan: Plan, checkpoint: int, module_index: int, origin: str | None
    ) -> float:
        """Expected steps to finish a task from its position, the robot being at ``origin``.

        Counts the rest of subtask ``checkpoint + 1`` from ``module_index`` and every later
        subtask, skipping modules the planner skips (see :func:`skip_count`).
        """
        total = 0.0
        place = origin
        for s_index in range(checkpoint + 1, len(plan.subtasks)):
            subtask = plan.subtasks[s_index]
            start = module_index if s_index == checkpoint + 1 else 0
            if start == 0:
                start = skip_count(subtask, place)
            for call in subtask.modules[start:]:
                total += self.estimate(call, place)
                place = place_after(call, place)
        return total
