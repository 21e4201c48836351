"""Exact snapshots of an office as JSON-serialisable dicts, and their restore.

A snapshot holds the office's shared part (step, objects, doors, pymunk's cached
contacts) and one part per robot (body, gripper, noise generator, tracker, counters,
recent trail, latest percept).  A freshly built office of the same world, seed,
robots and config that :func:`load_office` puts into that state continues bit for bit
as the original would have (see :mod:`app.robot.physics` for why nothing else needs
saving).  :class:`~app.robot.sim.Simulator` and :class:`~app.robot.fleet.Fleet` wrap
these parts in their own formats.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pymunk

from app.core.percept import DoorSighting, Percept
from app.robot.office import Office
from app.robot.physics_state import load_contacts, save_contacts
from app.robot.world import World

SNAPSHOT_FORMAT = 2
"""Version of the one-robot snapshot layout (:meth:`app.robot.sim.Simulator.snapshot`)."""

SNAPSHOT_TRAIL = 500
"""How many recent trail points a snapshot keeps."""


def check_snapshot(world: World, snap: Mapping[str, Any], expected_format: object) -> None:
    """Raise ``ValueError`` unless ``snap`` has ``expected_format`` and is of ``world``."""
    if snap.get("format") != expected_format:
        raise ValueError(f"unknown snapshot format {snap.get('format')!r}")
    if snap.get("world") != world.name:
        raise ValueError(f"snapshot is of world {snap.get('world')!r}, not {world.name!r}")


def shared_state(office: Office) -> dict[str, Any]:
    """The office's part of a snapshot: step, objects, doors and pymunk's contacts."""
    physics = office.physics
    return {
        "step": physics.step,
        "objects": [
            {
                "name": o.name,
                "radius": float(o.shape.radius),
                **_body_state(o.body),
                **({"claim": o.claim} if o.claim is not None else {}),
            }
            for o in physics.objects
        ],
        "next_parcel": physics.next_parcel,
        "doors": dict(physics.door_open),
        "physics": save_contacts(physics.space),
    }


def robot_state(office: Office, index: int) -> dict[str, Any]:
    """Robot ``index``'s part of a snapshot (JSON-serialisable)."""
    robot = office.physics.robots[index]
    senses = office.senses[index]
    anchor = list(robot.grip_anchor) if robot.grip_anchor is not None else None
    p = office.percept(index)
    return {
        "robot": _body_state(robot.body),
        "held": robot.held.name if robot.held else None,
        "grip_anchor": anchor,
        "rng": _jsonable(senses.rng.bit_generator.state),
        "tracker": senses.tracker.state(),
        "energy": robot.energy,
        "collisions": robot.collisions,
        # Display only, so only the recent part travels with the snapshot.
        "trail": [list(xy) for xy in list(robot.trail)[-SNAPSHOT_TRAIL:]],
        "percept": {
            "ir": list(p.ir),
            "light": list(p.light),
            "doors": [[d.colour, d.bearing, d.width, d.height] for d in p.doors],
            "holding": p.holding,
            "object_in_reach": p.object_in_reach,
            "believed_room": p.believed_room,
            "odometry": list(p.odometry),
        },
    }


def load_office(
    office: Office, shared: Mapping[str, Any], robots: Sequence[Mapping[str, Any]]
) -> None:
    """Put a freshly built office (same world, seed, robots, config) into a saved state.

    ``shared`` is :func:`shared_state`'s dict, ``robots`` one :func:`robot_state` dict
    per robot in fleet order.
    """
    physics = office.physics
    for room, is_open in shared["doors"].items():
        office.set_door(room, bool(is_open))
    for robot, state in zip(physics.robots, robots, strict=True):
        _set_body(robot.body, state["robot"])
    # The world file's objects were built afresh; keep those still in the office and
    # add the placed ones, in the snapshot's order.
    kept = {o["name"] for o in shared["objects"]}
    for obj in [o for o in physics.objects if o.name not in kept]:
        physics.remove_object(obj)
    by_name = {o.name: o for o in physics.objects}
    for obj_state in shared["objects"]:
        name = str(obj_state["name"])
        if name not in by_name:
            x, y = float(obj_state["x"]), float(obj_state["y"])
            by_name[name] = physics.add_object(name, (x, y), float(obj_state["radius"]))
        _set_body(by_name[name].body, obj_state)
        by_name[name].claim = obj_state.get("claim")
    order = {str(o["name"]): i for i, o in enumerate(shared["objects"])}
    physics.objects.sort(key=lambda o: order[o.name])
    physics.next_parcel = int(shared["next_parcel"])
    for robot, state in zip(physics.robots, robots, strict=True):
        if state["held"] is not None:
            ax, ay = state["grip_anchor"]
            physics.attach(robot, by_name[state["held"]], (float(ax), float(ay)))
    load_contacts(physics.space, shared["physics"])
    physics.step = int(shared["step"])
    for robot, senses, state in zip(physics.robots, office.senses, robots, strict=True):
        robot.energy = float(state["energy"])
        robot.collisions = int(state["collisions"])
        senses.rng.bit_generator.state = state["rng"]
        senses.tracker.load_state(state["tracker"])
        robot.trail.clear()
        robot.trail.extend((float(x), float(y)) for x, y in state["trail"])
        p = state["percept"]
        senses.percept = Percept(
            ir=tuple(float(v) for v in p["ir"]),
            light=tuple(float(v) for v in p["light"]),
            doors=tuple(
                DoorSighting(str(c), float(b), float(w), float(h)) for c, b, w, h in p["doors"]
            ),
            holding=bool(p["holding"]),
            object_in_reach=bool(p["object_in_reach"]),
            believed_room=p["believed_room"],
            odometry=_odometry(p.get("odometry")),
        )


def _odometry(saved: Any) -> tuple[float, float, float]:
    """A saved percept's odometry; snapshots from before it was saved start at the origin."""
    if saved is None:
        return (0.0, 0.0, 0.0)
    x, y, heading = saved
    return (float(x), float(y), float(heading))


def _body_state(b: pymunk.Body) -> dict[str, float]:
    return {
        "x": float(b.position.x),
        "y": float(b.position.y),
        "angle": float(b.angle),
        "vx": float(b.velocity.x),
        "vy": float(b.velocity.y),
        "w": float(b.angular_velocity),
    }


def _set_body(body: pymunk.Body, state: Mapping[str, float]) -> None:
    body.position = (float(state["x"]), float(state["y"]))
    body.angle = float(state["angle"])
    body.velocity = (float(state["vx"]), float(state["vy"]))
    body.angular_velocity = float(state["w"])


def _jsonable(value: Any) -> Any:
    """numpy's bit-generator state as plain dicts and ints."""
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, np.integer):
        return int(value)
    return value
