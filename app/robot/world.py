"""The world file: an office described as data, and its loader.

A world file is JSON (see ``docs/SIMULATOR.md`` for the full format).  Coordinates
are in mm with x to the right (east) and y up (north); headings are radians,
counter-clockwise from +x.  Regions are axis-aligned rectangles
``[x0, y0, x1, y1]``.

``parse_world`` checks everything a simulator relies on and raises one
:class:`WorldError` naming the first problem and where it is, e.g.
``office.json: doors[2] 'room3': not on any wall``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from app.robot.colours import DOOR_COLOURS
from app.robot.khepera import KHEPERA_II

Point = tuple[float, float]

_TOUCH = 1.0
"""Two points closer than this (mm) count as the same point (door jambs, corners)."""

DOOR_MARGIN = 20.0
"""A door must be at least the robot's diameter plus this (mm) wide."""


class WorldError(ValueError):
    """A world file is malformed or describes an impossible office.

    The message names the file, the offending entry and the problem.
    """


@dataclass(frozen=True, slots=True)
class Wall:
    """A straight wall from ``a`` to ``b`` (mm); walls block robots, IR, light and sight."""

    a: Point
    b: Point


@dataclass(frozen=True, slots=True)
class Region:
    """A named rectangle ``(x0, y0, x1, y1)`` in mm; ``kind`` is ``"room"`` or ``"corridor"``.

    ``display_name`` is what people call it ("Mail room"); the id ``name`` when the
    world file gives none.
    """

    name: str
    kind: str
    rect: tuple[float, float, float, float]
    display_name: str = ""

    @property
    def label(self) -> str:
        """The display name, or the id when there is none."""
        return self.display_name or self.name

    def contains(self, x: float, y: float) -> bool:
        """Whether the point (mm) lies inside or on the edge of the rectangle."""
        x0, y0, x1, y1 = self.rect
        return x0 <= x <= x1 and y0 <= y <= y1

    @property
    def centre(self) -> Point:
        """The rectangle's centre in mm."""
        x0, y0, x1, y1 = self.rect
        return (x0 + x1) / 2.0, (y0 + y1) / 2.0


@dataclass(frozen=True, slots=True)
class Door:
    """The one door of ``room``, a segment from ``a`` to ``b`` (mm) in a gap between walls.

    ``colour`` is shown on both faces while the door is open; a closed door is black
    and blocks.  ``open`` is the state at the start of a run.
    """

    room: str
    colour: str
    a: Point
    b: Point
    open: bool

    @property
    def width(self) -> float:
        """The door's width in mm."""
        return math.dist(self.a, self.b)

    @property
    def centre(self) -> Point:
        """The middle of the doorway (mm)."""
        return (self.a[0] + self.b[0]) / 2.0, (self.a[1] + self.b[1]) / 2.0


@dataclass(frozen=True, slots=True)
class Light:
    """A lamp over ``at`` (mm) in ``room``; ``intensity`` 1.0 is a standard lamp."""

    room: str
    at: Point
    intensity: float


@dataclass(frozen=True, slots=True)
class ObjectSpot:
    """A deliverable object, a disc of ``radius`` mm, placed at ``at`` in ``room`` at the start."""

    name: str
    room: str
    at: Point
    radius: float


@dataclass(frozen=True, slots=True)
class StartPose:
    """A named place to put the robot: position (mm) and heading (radians)."""

    name: str
    x: float
    y: float
    heading: float


@dataclass(frozen=True, slots=True)
class RobotPlacement:
    """A robot of the office: its id and the name of the start pose it is put down at."""

    id: str
    start: str


DEFAULT_ROBOTS: tuple[RobotPlacement, ...] = (RobotPlacement("r1", "corridor"),)
"""The robots of a world file without a ``robots`` section: one robot ``r1`` at ``corridor``."""

START_CLEARANCE = 10.0
"""Two robots' start positions must be at least two radii plus this (mm) apart."""


@dataclass(frozen=True, slots=True)
class World:
    """A validated office.  Build it with :func:`load_world` or :func:`parse_world`."""

    name: str
    size: Point
    walls: tuple[Wall, ...]
    regions: tuple[Region, ...]
    doors: tuple[Door, ...]
    lights: tuple[Light, ...]
    objects: tuple[ObjectSpot, ...]
    starts: tuple[StartPose, ...]
    robots: tuple[RobotPlacement, ...] = DEFAULT_ROBOTS
    """The robots the office starts with, in fleet order (see :class:`RobotPlacement`)."""

    @property
    def rooms(self) -> tuple[str, ...]:
        """Room names in file order (the corridor is not a room)."""
        return tuple(r.name for r in self.regions if r.kind == "room")

    @property
    def corridor(self) -> str:
        """The corridor region's name."""
        return next(r.name for r in self.regions if r.kind == "corridor")

    def door(self, room: str) -> Door:
        """The door of ``room``; ``KeyError`` for an unknown room."""
        for d in self.doors:
            if d.room == room:
                return d
        raise KeyError(room)

    def display_names(self) -> dict[str, str]:
        """Every region's display name (its id when the world file gives none)."""
        return {r.name: r.label for r in self.regions}

    def door_colour(self, room: str) -> str:
        """The colour of ``room``'s door (its colour when open)."""
        return self.door(room).colour

    def colour_to_room(self) -> dict[str, str]:
        """Which room each door colour leads to: the robot's only prior knowledge."""
        return {d.colour: d.room for d in self.doors}

    def room_colours(self) -> dict[str, str]:
        """Each room's door colour (the same knowledge, by room): what the modules are told."""
        return {d.room: d.colour for d in self.doors}

    def region(self, name: str) -> Region:
        """The region called ``name``; ``KeyError`` when there is none."""
        for r in self.regions:
            if r.name == name:
                return r
        raise KeyError(name)

    def region_at(self, x: float, y: float) -> str | None:
        """The name of the region containing the point (mm), or ``None`` (e.g. inside a wall)."""
        for r in self.regions:
            if r.contains(x, y):
                return r.name
        return None

    def start(self, name: str) -> StartPose:
        """The start pose called ``name``; ``KeyError`` when there is none."""
        for s in self.starts:
            if s.name == name:
                return s
        raise KeyError(name)


def load_world(path: str | Path | None = None, *, name: str = "office") -> World:
    """Load and validate a world file.

    With ``path`` the file is read from disk; otherwise the packaged world
    ``app/robot/worlds/<name>.json`` is used.  Raises :class:`WorldError` for a bad
    file (including one that is not valid JSON) and ``FileNotFoundError`` for a
    missing one.
    """
    if path is not None:
        p = Path(path)
        text = p.read_text(encoding="utf-8")
        source = p.name
    else:
        res = resources.files("app.robot").joinpath("worlds", f"{name}.json")
        if not res.is_file():
            raise FileNotFoundError(f"no packaged world called {name!r}")
        text = res.read_text(encoding="utf-8")
        source = f"{name}.json"
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise WorldError(f"{source}: not valid JSON: {exc}") from None
    return parse_world(data, source=source)


def world_data(name: str = "office") -> dict[str, Any]:
    """The raw JSON data of a packaged world (a fresh copy each call, safe to modify)."""
    res = resources.files("app.robot").joinpath("worlds", f"{name}.json")
    data: dict[str, Any] = json.loads(res.read_text(encoding="utf-8"))
    return data


# --- parsing ---------------------------------------------------------------------


class _Where:
    """Builds error messages that say which file and entry is wrong."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, where: str, problem: str) -> WorldError:
        return WorldError(f"{self.source}: {where}: {problem}")


def _field(obj: Any, key: str, where: str, w: _Where) -> Any:
    if not isinstance(obj, Mapping):
        raise w.fail(where, "must be an object")
    if key not in obj:
        raise w.fail(where, f"missing field {key!r}")
    return obj[key]


def _number(value: Any, where: str, w: _Where) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise w.fail(where, f"expected a number, got {value!r}")
    return float(value)


def _point(value: Any, where: str, w: _Where) -> Point:
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != 2:
        raise w.fail(where, f"expected a point [x, y], got {value!r}")
    return _number(value[0], where, w), _number(value[1], where, w)


def _string(value: Any, where: str, w: _Where) -> str:
    if not isinstance(value, str) or not value:
        raise w.fail(where, f"expected a non-empty string, got {value!r}")
    return value


def _list(data: Mapping[str, Any], key: str, w: _Where) -> list[Any]:
    value = _field(data, key, "world", w)
    if not isinstance(value, list):
        raise w.fail(key, "must be a list")
    return value


def parse_world(data: Any, *, source: str = "<world>") -> World:
    """Validate raw world data (as read from JSON) and build a :class:`World`.

    Raises :class:`WorldError` naming ``source``, the entry and the problem for:
    missing or mistyped fields, a degenerate wall, overlapping or duplicate regions,
    not exactly one corridor, a door whose room is unknown, whose colour is not a
    known door colour or is shared with another door, that is not in a gap between
    walls, not between its room and the corridor, or too narrow for the robot, a
    room without exactly one door, a light, object or start outside its region, a
    start pose where the robot would overlap a wall, or a ``robots`` entry with a
    duplicate id, an unknown start, or a start too close to another robot's.
    """
    w = _Where(source)
    if not isinstance(data, Mapping):
        raise w.fail("world", "must be a JSON object")
    name = _string(_field(data, "name", "world", w), "name", w)
    size = _point(_field(data, "size", "world", w), "size", w)

    walls: list[Wall] = []
    for i, raw in enumerate(_list(data, "walls", w)):
        where = f"walls[{i}]"
        a = _point(_field(raw, "from", where, w), where, w)
        b = _point(_field(raw, "to", where, w), where, w)
        if math.dist(a, b) < _TOUCH:
            raise w.fail(where, "has zero length")
        walls.append(Wall(a, b))

    regions = _parse_regions(_list(data, "regions", w), w)
    by_name = {r.name: r for r in regions}
    corridor = next(r for r in regions if r.kind == "corridor")
    doors = _parse_doors(_list(data, "doors", w), by_name, corridor, walls, w)

    lights: list[Light] = []
    for i, raw in enumerate(_list(data, "lights", w)):
        where = f"lights[{i}]"
        room = _string(_field(raw, "room", where, w), where, w)
        at = _point(_field(raw, "at", where, w), where, w)
        intensity = _number(raw.get("intensity", 1.0), where, w)
        _check_inside(room, at, by_name, f"{where} {room!r}", w)
        if intensity <= 0:
            raise w.fail(where, "intensity must be positive")
        lights.append(Light(room, at, intensity))

    objects: list[ObjectSpot] = []
    for i, raw in enumerate(_list(data, "objects", w)):
        obj_name = _string(_field(raw, "name", f"objects[{i}]", w), f"objects[{i}]", w)
        where = f"objects[{i}] {obj_name!r}"
        if any(o.name == obj_name for o in objects):
            raise w.fail(where, "name used twice")
        room = _string(_field(raw, "room", where, w), where, w)
        at = _point(_field(raw, "at", where, w), where, w)
        radius = _number(raw.get("radius", 10.0), where, w)
        if not 2.0 <= radius <= 30.0:
            raise w.fail(where, "radius must be between 2 and 30 mm")
        _check_inside(room, at, by_name, where, w)
        objects.append(ObjectSpot(obj_name, room, at, radius))

    starts = _parse_starts(_field(data, "starts", "world", w), by_name, walls, w)
    robots = _parse_robots(data.get("robots"), starts, w)
    return World(
        name=name,
        size=size,
        walls=tuple(walls),
        regions=tuple(regions),
        doors=tuple(doors),
        lights=tuple(lights),
        objects=tuple(objects),
        starts=tuple(starts),
        robots=robots,
    )


def _parse_regions(raws: list[Any], w: _Where) -> list[Region]:
    regions: list[Region] = []
    for i, raw in enumerate(raws):
        name = _string(_field(raw, "name", f"regions[{i}]", w), f"regions[{i}]", w)
        where = f"regions[{i}] {name!r}"
        kind = _string(_field(raw, "kind", where, w), where, w)
        if kind not in ("room", "corridor"):
            raise w.fail(where, f"kind must be 'room' or 'corridor', not {kind!r}")
        rect_raw = _field(raw, "rect", where, w)
        if not isinstance(rect_raw, list) or len(rect_raw) != 4:
            raise w.fail(where, "rect must be [x0, y0, x1, y1]")
        x0, y0, x1, y1 = (_number(v, where, w) for v in rect_raw)
        if not (x0 < x1 and y0 < y1):
            raise w.fail(where, "rect must have x0 < x1 and y0 < y1")
        display = raw.get("display_name", "") if isinstance(raw, dict) else ""
        if not isinstance(display, str) or len(display) > 40 or display != display.strip():
            raise w.fail(where, "display_name must be text of at most 40 characters, trimmed")
        region = Region(name, kind, (x0, y0, x1, y1), display)
        for j, other in enumerate(regions):
            if other.name == name:
                raise w.fail(where, "name used twice")
            if _overlap(region.rect, other.rect):
                raise w.fail(where, f"overlaps regions[{j}] {other.name!r}")
        regions.append(region)
    corridors = [r for r in regions if r.kind == "corridor"]
    if len(corridors) != 1:
        raise w.fail("regions", f"need exactly one corridor, found {len(corridors)}")
    if not any(r.kind == "room" for r in regions):
        raise w.fail("regions", "need at least one room")
    return regions


def _parse_doors(
    raws: list[Any],
    by_name: Mapping[str, Region],
    corridor: Region,
    walls: Sequence[Wall],
    w: _Where,
) -> list[Door]:
    doors: list[Door] = []
    min_width = 2.0 * KHEPERA_II.radius + DOOR_MARGIN
    for i, raw in enumerate(raws):
        room = _string(_field(raw, "room", f"doors[{i}]", w), f"doors[{i}]", w)
        where = f"doors[{i}] {room!r}"
        region = by_name.get(room)
        if region is None or region.kind != "room":
            raise w.fail(where, "not the name of a room")
        colour = _string(_field(raw, "colour", where, w), where, w)
        if colour not in DOOR_COLOURS:
            known = ", ".join(sorted(DOOR_COLOURS))
            raise w.fail(where, f"unknown colour {colour!r} (known: {known})")
        a = _point(_field(raw, "from", where, w), where, w)
        b = _point(_field(raw, "to", where, w), where, w)
        is_open = raw.get("open", True)
        if not isinstance(is_open, bool):
            raise w.fail(where, "open must be true or false")
        for j, other in enumerate(doors):
            if other.room == room:
                raise w.fail(where, f"second door for {room!r} (doors[{j}] is its door)")
            if other.colour == colour:
                raise w.fail(where, f"colour {colour!r} already used by doors[{j}]")
        door = Door(room, colour, a, b, is_open)
        if door.width < min_width:
            raise w.fail(where, f"{door.width:.0f} mm wide, the robot needs {min_width:.0f} mm")
        if not _door_in_wall_gap(door, walls):
            raise w.fail(where, "not on any wall (its ends must meet walls in line with it)")
        if not (_on_edge(door, region.rect) and _on_edge(door, corridor.rect)):
            raise w.fail(where, f"not on the boundary between {room!r} and the corridor")
        doors.append(door)
    for r in by_name.values():
        if r.kind == "room" and not any(d.room == r.name for d in doors):
            raise w.fail(f"regions {r.name!r}", "room has no door")
    return doors


def _parse_starts(
    raw: Any, by_name: Mapping[str, Region], walls: Sequence[Wall], w: _Where
) -> list[StartPose]:
    if not isinstance(raw, Mapping):
        raise w.fail("starts", "must be an object of name -> {at, heading}")
    starts: list[StartPose] = []
    for name, entry in raw.items():
        where = f"starts {name!r}"
        x, y = _point(_field(entry, "at", where, w), where, w)
        heading = _number(_field(entry, "heading", where, w), where, w)
        if name in by_name and not by_name[name].contains(x, y):
            raise w.fail(where, f"not inside region {name!r}")
        if not any(r.contains(x, y) for r in by_name.values()):
            raise w.fail(where, "not inside any region")
        for j, wall in enumerate(walls):
            if point_segment_distance((x, y), wall.a, wall.b) < KHEPERA_II.radius + 1.0:
                raise w.fail(where, f"the robot would overlap walls[{j}]")
        starts.append(StartPose(name, x, y, heading))
    names = {s.name for s in starts}
    for required in ["corridor", *(r.name for r in by_name.values() if r.kind == "room")]:
        if required not in names:
            raise w.fail("starts", f"missing start {required!r}")
    return starts


def _parse_robots(raw: Any, starts: Sequence[StartPose], w: _Where) -> tuple[RobotPlacement, ...]:
    if raw is None:
        return DEFAULT_ROBOTS
    if not isinstance(raw, list) or not raw:
        raise w.fail("robots", "must be a non-empty list of {id, start}")
    robots: list[RobotPlacement] = []
    by_start = {s.name: s for s in starts}
    for i, entry in enumerate(raw):
        robot_id = _string(_field(entry, "id", f"robots[{i}]", w), f"robots[{i}]", w)
        where = f"robots[{i}] {robot_id!r}"
        start = _string(_field(entry, "start", where, w), where, w)
        if start not in by_start:
            raise w.fail(where, f"unknown start {start!r}")
        robots.append(RobotPlacement(robot_id, start))
    check_robot_positions(
        [(r.id, by_start[r.start].x, by_start[r.start].y) for r in robots], w.source, "robots"
    )
    return tuple(robots)


def check_robot_positions(
    positions: Sequence[tuple[str, float, float]], source: str, where: str = "robots"
) -> None:
    """Check a fleet's robot ids and start positions (mm).

    Raises :class:`WorldError` (``"<source>: <where>[i] 'id': ..."``) for an empty id,
    an id used twice, or two robots whose centres are closer than two radii plus
    :data:`START_CLEARANCE` (they would overlap, or touch, when put down).
    """
    w = _Where(source)
    min_gap = 2.0 * KHEPERA_II.radius + START_CLEARANCE
    for i, (robot_id, x, y) in enumerate(positions):
        entry = f"{where}[{i}] {robot_id!r}"
        if not robot_id:
            raise w.fail(f"{where}[{i}]", "robot id must be a non-empty string")
        for j, (other, ox, oy) in enumerate(positions[:i]):
            if other == robot_id:
                raise w.fail(entry, f"id used twice ({where}[{j}] has it)")
            if math.hypot(x - ox, y - oy) < min_gap:
                raise w.fail(
                    entry,
                    f"start overlaps {where}[{j}] {other!r} "
                    f"(centres {math.hypot(x - ox, y - oy):.0f} mm apart, "
                    f"need {min_gap:.0f} mm)",
                )


def _check_inside(
    room: str, at: Point, by_name: Mapping[str, Region], where: str, w: _Where
) -> None:
    region = by_name.get(room)
    if region is None:
        raise w.fail(where, f"unknown region {room!r}")
    if not region.contains(*at):
        raise w.fail(where, f"{at} is not inside {room!r}")


def _overlap(p: tuple[float, float, float, float], q: tuple[float, float, float, float]) -> bool:
    # Shared edges are fine (rooms meet the corridor); only a positive area overlaps.
    return min(p[2], q[2]) - max(p[0], q[0]) > _TOUCH and min(p[3], q[3]) - max(p[1], q[1]) > _TOUCH


def point_segment_distance(p: Point, a: Point, b: Point) -> float:
    """The distance (mm) from point ``p`` to the segment ``a``–``b`` (a point if a = b)."""
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    length2 = dx * dx + dy * dy
    t = 0.0 if length2 == 0 else min(1.0, max(0.0, ((p[0] - ax) * dx + (p[1] - ay) * dy) / length2))
    return math.dist(p, (ax + t * dx, ay + t * dy))


def _collinear(door: Door, wall: Wall) -> bool:
    return (
        _line_distance(wall.a, door.a, door.b) < _TOUCH
        and _line_distance(wall.b, door.a, door.b) < _TOUCH
    )


def _line_distance(p: Point, a: Point, b: Point) -> float:
    dx, dy = b[0] - a[0], b[1] - a[1]
    return abs(dx * (p[1] - a[1]) - dy * (p[0] - a[0])) / math.hypot(dx, dy)


def _door_in_wall_gap(door: Door, walls: Sequence[Wall]) -> bool:
    """Each end of the door must meet the end of a wall in line with the door (its jamb)."""

    def jamb(end: Point) -> bool:
        return any(
            _collinear(door, wall)
            and (math.dist(end, wall.a) < _TOUCH or math.dist(end, wall.b) < _TOUCH)
            for wall in walls
        )

    return jamb(door.a) and jamb(door.b)


def _on_edge(door: Door, rect: tuple[float, float, float, float]) -> bool:
    x0, y0, x1, y1 = rect
    (ax, ay), (bx, by) = door.a, door.b
    lo_x, hi_x = min(ax, bx), max(ax, bx)
    lo_y, hi_y = min(ay, by), max(ay, by)
    horizontal = abs(ay - by) < _TOUCH and (abs(ay - y0) < _TOUCH or abs(ay - y1) < _TOUCH)
    vertical = abs(ax - bx) < _TOUCH and (abs(ax - x0) < _TOUCH or abs(ax - x1) < _TOUCH)
    if horizontal:
        return x0 - _TOUCH <= lo_x and hi_x <= x1 + _TOUCH
    if vertical:
        return y0 - _TOUCH <= lo_y and hi_y <= y1 + _TOUCH
    return False
