"""The world's wire format: JSON text messages over one WebSocket per client.

Every connection carries the world's shared secret (``ERRAND_WORLD_TOKEN``) in its
opening handshake, as ``Authorization: Bearer <token>`` (:func:`auth_headers`).  A
connection without it, or with another, is closed before its first message is read,
with close code 1008 (policy violation) and a reason saying which; the world is left as
it was.  The token is never part of a URL.

A client's first message says who it is; everything after depends on that role.

Controller (one robot's software, at most one per robot)::

    → {"t": "hello", "role": "controller", "robot": "r1", "world": "office-two-robots"}
    ← {"t": "welcome", "world": ..., "robot": "r1", "state": TICK}      (or {"t": "error"})
    → {"t": "cmd", "seq": 7, "l": 0.5, "r": 0.4, "g": "none"}   wheel speeds for the next tick
    → {"t": "release"}                         do not wait for me (parked); I hold still
    → {"t": "door", "room": "room1", "open": false}      office actions, applied on receipt
    → {"t": "place", "room": "room2", "claim": "d7"}   /   {"t": "collect", "id": "parcel3"}
    → {"t": "telemetry", "data": {...}}        the worker's display record, for observers
    ← TICK after every tick (only the newest is delivered to a slow reader)

``TICK`` is the robot's percept after the tick — exactly what its sensors give the
behaviours: eight IR and eight light readings, the recognised doors, gripper state,
believed room, odometry — plus its ground truth for display (pose, region, held object, energy,
collisions) and ``seq``, the last command of this robot the world has executed
(``grip`` is that tick's gripper outcome when its command ran in it).  ``objects`` and
``doors`` come only when they changed since this client's last message.  A command may
carry ``"dq": "room2"`` (the doorway the robot asks for) and a tick then ``"dg"`` (whether
it may pass), when the world's fleet reserves doorways.

Observer (an API process; read only)::

    → {"t": "hello", "role": "observer"}
    ← {"t": "observe", "instance": id, "step": n, "ticks": n, "robots": {...},
       "doors": {...}, "objects": [...], "min_distance": mm | null}
                                               at most a few times a second

``instance`` names the world process's run (a restarted world has a new one);
``ticks`` counts that run's ticks, ``step`` the office's since its very start.

Floats travel as JSON numbers, which round-trip a float64 exactly: a controller far
away decides on the very numbers a controller in the office's own process would.
"""

from __future__ import annotations

import hmac
import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

from app.core.percept import DoorSighting, GripperAction, MotorCommand, Percept
from app.robot.types import GroundTruth, ObjectTruth, Pose, StepResult

CONTROLLER = "controller"
OBSERVER = "observer"

REFUSED = 1008
"""The close code of a connection refused for its token (RFC 6455: policy violation)."""
NO_TOKEN = "no world token: send Authorization: Bearer <ERRAND_WORLD_TOKEN>"
WRONG_TOKEN = "wrong world token (ERRAND_WORLD_TOKEN differs from the world's)"


def auth_headers(token: str) -> dict[str, str]:
    """The handshake header that carries the world token."""
    return {"Authorization": f"Bearer {token}"}


def token_problem(authorization: str | None, token: str) -> str | None:
    """Why a handshake's ``Authorization`` header does not open the world (None: it does).

    Compared in constant time, so the answer's timing tells nothing of the token.
    """
    if not authorization:
        return NO_TOKEN
    scheme, _, given = authorization.partition(" ")
    if scheme.lower() != "bearer" or not given:
        return NO_TOKEN
    if not hmac.compare_digest(given.strip().encode(), token.encode()):
        return WRONG_TOKEN
    return None


def dumps(message: Mapping[str, Any]) -> str:
    """One message as compact JSON text."""
    return json.dumps(message, separators=(",", ":"))


def loads(text: str | bytes) -> dict[str, Any]:
    """One message; ``ValueError`` when it is not a JSON object with a ``t`` field."""
    message = json.loads(text)
    if not isinstance(message, dict) or not isinstance(message.get("t"), str):
        raise ValueError("a message is a JSON object with a string field 't'")
    return message


# --- commands -------------------------------------------------------------------------


def command_message(seq: int, command: MotorCommand) -> dict[str, Any]:
    message: dict[str, Any] = {
        "t": "cmd",
        "seq": seq,
        "l": command.left,
        "r": command.right,
        "g": str(command.gripper),
    }
    if command.door_request is not None:
        message["dq"] = command.door_request
    return message


def command_from(message: Mapping[str, Any]) -> tuple[int, MotorCommand]:
    """``(seq, command)``; ``ValueError``/``KeyError``/``TypeError`` when malformed.

    Wheel speeds must be finite numbers (the robot clips them to [-1, 1]); a NaN or an
    infinity would poison the shared physics, so it is refused.
    """
    left, right = float(message["l"]), float(message["r"])
    if not (math.isfinite(left) and math.isfinite(right)):
        raise ValueError(f"wheel speeds must be finite, got {left!r}, {right!r}")
    request = message.get("dq")
    if request is not None and not (isinstance(request, str) and request):
        raise ValueError(f"dq (door request) must be a room name, got {request!r}")
    gripper = GripperAction(message.get("g", "none"))
    return int(message["seq"]), MotorCommand(left, right, gripper, door_request=request)


# --- percepts and truth ---------------------------------------------------------------


def objects_json(objects: Sequence[ObjectTruth]) -> list[list[Any]]:
    return [[o.name, o.x, o.y, o.region, o.held] for o in objects]


def objects_from(rows: Sequence[Sequence[Any]]) -> tuple[ObjectTruth, ...]:
    return tuple(
        ObjectTruth(str(n), float(x), float(y), None if r is None else str(r), bool(h))
        for n, x, y, r, h in rows
    )


def tick_message(
    result: StepResult, truth: GroundTruth, seq: int, grip: bool | None
) -> dict[str, Any]:
    """One robot's state after a tick (``objects``/``doors`` are added by the sender)."""
    p = result.percept
    pose = truth.pose
    door = {} if p.door_granted is None else {"dg": p.door_granted}
    return {
        **door,
        "t": "tick",
        "step": result.step,
        "seq": seq,
        "ir": list(p.ir),
        "li": list(p.light),
        "dr": [[d.colour, d.bearing, d.width, d.height] for d in p.doors],
        "h": p.holding,
        "re": p.object_in_reach,
        "br": p.believed_room,
        "od": list(p.odometry),
        "g": grip,
        "bu": result.bumped,
        "pose": [pose.x, pose.y, pose.heading],
        "reg": truth.region,
        "held": truth.holding,
        "en": truth.energy,
        "co": truth.collisions,
        "tb": truth.believed_room,
    }


def percept_from(message: Mapping[str, Any]) -> Percept:
    return Percept(
        ir=tuple(float(v) for v in message["ir"]),
        light=tuple(float(v) for v in message["li"]),
        doors=tuple(
            DoorSighting(str(c), float(b), float(w), float(h)) for c, b, w, h in message["dr"]
        ),
        holding=bool(message["h"]),
        object_in_reach=bool(message["re"]),
        believed_room=message["br"],
        odometry=_odometry(message.get("od")),
        door_granted=None if message.get("dg") is None else bool(message["dg"]),
    )


def _odometry(value: Any) -> tuple[float, float, float]:
    if value is None:
        return (0.0, 0.0, 0.0)
    x, y, heading = value
    return (float(x), float(y), float(heading))


def step_result_from(message: Mapping[str, Any], percept: Percept) -> StepResult:
    grip = message.get("g")
    return StepResult(
        int(message["step"]), percept, None if grip is None else bool(grip), bool(message["bu"])
    )


def truth_from(
    message: Mapping[str, Any], objects: tuple[ObjectTruth, ...], doors: Mapping[str, bool]
) -> GroundTruth:
    x, y, heading = message["pose"]
    return GroundTruth(
        step=int(message["step"]),
        pose=Pose(float(x), float(y), float(heading)),
        region=message["reg"],
        objects=objects,
        holding=message["held"],
        doors=dict(doors),
        energy=float(message["en"]),
        collisions=int(message["co"]),
        believed_room=message["tb"],
    )
