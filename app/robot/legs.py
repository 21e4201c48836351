"""Leg lengths from the map: what the planner's travel estimates start from.

A leg leaves a room through its door and goes along the corridor to another room's
door and in.  Its length here is the straight line from the room's centre to its door,
door to door, and door to the other room's centre (mm); from the corridor's start pose
it begins at that pose.  The composition root scales these into the scheduler's
:class:`~app.scheduler.estimates.MapPrior` (the scheduler never reads the world).
"""

from __future__ import annotations

from math import dist

from app.robot.world import World


def leg_lengths(world: World) -> dict[tuple[str, str], float]:
    """``(from, to)`` → mm, for every pair of rooms and from the corridor to each room."""
    rooms = world.rooms
    inside = {r: dist(world.region(r).centre, world.door(r).centre) for r in rooms}
    lengths: dict[tuple[str, str], float] = {}
    corridor = world.corridor
    start = next((s for s in world.starts if s.name == corridor), None)
    for b in rooms:
        door_b = world.door(b).centre
        for a in rooms:
            if a != b:
                door_a = world.door(a).centre
                lengths[(a, b)] = inside[a] + dist(door_a, door_b) + inside[b]
        if start is not None:
            lengths[(corridor, b)] = dist((start.x, start.y), door_b) + inside[b]
    return lengths
