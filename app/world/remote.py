"""The clients of a world process: a robot driven from afar, and a read-only observer.

:class:`RemoteBody` is a :class:`~app.robot.body.RobotBody` whose office runs in an
``errand world`` process.  ``await step_async(command)`` sends the command and returns
when the world has run a tick with it (a late command runs in the world's next tick;
meanwhile the robot held still).  ``percept``, ``pose``, ``ground_truth``, ``doors`` and
``step_count`` answer from the newest state the world sent.  Doors and parcels are
office actions sent to the world in order and applied there on receipt (from the next
tick on); :meth:`~RemoteBody.place_parcel` cannot know the id the world gives a new
parcel and returns ``""`` (the worker never needs it).  :meth:`~RemoteBody.snapshot`
is ``None``: the world keeps its own checkpoints.

The connection is kept up by a task of its own: when the world goes away (a restart,
a kill), the body reconnects with a short back-off, and a step in flight is sent again
once the world is back, so the worker simply waits in ``step_async`` meanwhile.
Office actions made while disconnected are sent after the reconnection.

:class:`WorldObserver` receives the world's observations (every robot's pose and its
worker's telemetry, doors, objects) and hands each to a callback; it reconnects too.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections import deque
from collections.abc import Callable, Mapping
from datetime import datetime
from typing import Any

from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import ConnectionClosed, InvalidHandshake, InvalidURI

from app.core.percept import MotorCommand, Percept
from app.core.robot_state import RobotStatus
from app.core.telemetry import ObjectMark, RobotTelemetry, TelemetryPose
from app.robot.types import GroundTruth, ObjectTruth, Pose, StepResult
from app.robot.world import World
from app.world import protocol

log = logging.getLogger("errand.world")

_CONNECT_ERRORS = (OSError, TimeoutError, ConnectionClosed, InvalidHandshake, ValueError)


class WorldRefused(RuntimeError):
    """The world refused this client for good: a missing or wrong token, another world,
    an unknown or taken robot."""


def refusal(exc: ConnectionClosed) -> str | None:
    """The world's reason when it closed the connection for the token, else None."""
    rcvd = exc.rcvd
    return rcvd.reason if rcvd is not None and rcvd.code == protocol.REFUSED else None


class RemoteBody:
    """One robot of a world process (see the module docstring).

    Call :meth:`start` (it returns once the world has welcomed the robot) before using
    the body, and :meth:`close` at the end.
    """

    def __init__(
        self, url: str, robot_id: str, world: World, *, token: str, retry_s: float = 0.5
    ) -> None:
        self.url = url
        self._headers = protocol.auth_headers(token)
        self._robot_id = robot_id
        self._world = world
        self.retry_s = retry_s
        self._state: dict[str, Any] | None = None
        self._percept: Percept | None = None
        self._objects: tuple[ObjectTruth, ...] = ()
        self._doors: dict[str, bool] = {d.room: d.open for d in world.doors}
        self._seq = 0
        self._waiter: tuple[int, asyncio.Future[StepResult]] | None = None
        self._pending: str | None = None
        self._released = True
        self._outbox: deque[tuple[str, str]] = deque()
        self._outbox_ready = asyncio.Event()
        self._connected = asyncio.Event()
        self._refused: str | None = None
        self._task: asyncio.Task[None] | None = None
        self.connections = 0
        """How many times the world has welcomed this body (1 + reconnections)."""

    # --- lifecycle ----------------------------------------------------------------------

    async def start(self) -> None:
        """Connect (retrying until the world is up) and return once welcomed.

        Raises :class:`WorldRefused` when the world refuses this robot for good
        (a missing or wrong token, another world, an unknown robot).
        """
        if self._task is None:
            self._task = asyncio.create_task(self._supervise(), name=f"world-{self._robot_id}")
        waiter = asyncio.ensure_future(self._connected.wait())
        await asyncio.wait({waiter, self._task}, return_when="FIRST_COMPLETED")
        waiter.cancel()
        if self._task.done():
            self._task.result()  # raises what ended it

    async def close(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None

    async def _supervise(self) -> None:
        last_problem = ""
        while True:
            try:
                async with connect(
                    self.url,
                    additional_headers=self._headers,
                    compression=None,
                    max_size=2**22,
                    open_timeout=5,
                ) as ws:
                    await ws.send(
                        protocol.dumps(
                            {
                                "t": "hello",
                                "role": protocol.CONTROLLER,
                                "robot": self._robot_id,
                                "world": self._world.name,
                            }
                        )
                    )
                    welcome = protocol.loads(await asyncio.wait_for(ws.recv(), timeout=10))
                    if welcome["t"] != "welcome":
                        reason = str(welcome.get("reason"))
                        if "already has a controller" not in reason:
                            raise WorldRefused(f"world {self.url}: {reason}")
                        raise ConnectionError(reason)  # the old connection is not gone yet
                    await self._serve(ws, welcome)
            except asyncio.CancelledError:
                raise
            except WorldRefused:
                raise
            except (*_CONNECT_ERRORS, ConnectionError) as exc:
                refused = refusal(exc) if isinstance(exc, ConnectionClosed) else None
                if refused is not None:  # the token: retrying would not change it
                    raise WorldRefused(f"world {self.url}: {refused}") from None
                problem = f"{type(exc).__name__}: {exc}"
                if problem != last_problem:  # each new reason once, not every retry
                    log.warning(
                        "robot %s: world %s unreachable (%s); retrying",
                        self._robot_id,
                        self.url,
                        problem,
                    )
                    last_problem = problem
            self._connected.clear()
            await asyncio.sleep(self.retry_s)

    async def _serve(self, ws: ClientConnection, welcome: dict[str, Any]) -> None:
        self._on_state(welcome["state"], welcome=True)
        # what was in flight goes again, after the office actions queued before it
        kept = [(k, t) for k, t in self._outbox if k not in ("cmd", "telemetry", "release")]
        self._outbox = deque(kept)
        if self._pending is not None:
            self._outbox.append(("cmd", self._pending))
        elif self._released:
            self._outbox.append(("release", protocol.dumps({"t": "release"})))
        self._outbox_ready.set()
        self.connections += 1
        self._connected.set()
        log.info("robot %s: connected to world %s", self._robot_id, self.url)
        writer = asyncio.create_task(self._write(ws))
        try:
            async for text in ws:
                message = protocol.loads(text)
                if message["t"] == "tick":
                    self._on_state(message)
        finally:
            writer.cancel()
            with contextlib.suppress(asyncio.CancelledError, ConnectionClosed):
                await writer

    async def _write(self, ws: ClientConnection) -> None:
        while True:
            await self._outbox_ready.wait()
            self._outbox_ready.clear()
            while self._outbox:
                _kind, text = self._outbox[0]
                await ws.send(text)
                self._outbox.popleft()

    def _send(self, kind: str, message: Mapping[str, Any]) -> str:
        text = protocol.dumps(message)
        if kind == "telemetry" and not self._connected.is_set():
            return text  # a display record is worth nothing later
        self._outbox.append((kind, text))
        self._outbox_ready.set()
        return text

    def _on_state(self, message: dict[str, Any], *, welcome: bool = False) -> None:
        self._state = message
        self._percept = protocol.percept_from(message)
        if "objects" in message:
            self._objects = protocol.objects_from(message["objects"])
        if "doors" in message:
            self._doors = {str(k): bool(v) for k, v in message["doors"].items()}
        if welcome or self._waiter is None:
            return
        seq, future = self._waiter
        if int(message["seq"]) >= seq and not future.done():
            future.set_result(protocol.step_result_from(message, self._percept))

    # --- RobotBody ----------------------------------------------------------------------

    @property
    def robot_id(self) -> str:
        return self._robot_id

    @property
    def world(self) -> World:
        return self._world

    @property
    def step_count(self) -> int:
        return int(self._require()["step"])

    @property
    def connected(self) -> bool:
        """Whether the world is reachable now."""
        return self._connected.is_set()

    def _require(self) -> dict[str, Any]:
        if self._state is None:
            raise RuntimeError("RemoteBody.start() first: the world has sent nothing yet")
        return self._state

    def percept(self) -> Percept:
        self._require()
        assert self._percept is not None
        return self._percept

    async def step_async(self, command: MotorCommand) -> StepResult:
        self._seq += 1
        seq = self._seq
        self._released = False
        future: asyncio.Future[StepResult] = asyncio.get_running_loop().create_future()
        self._waiter = (seq, future)
        self._pending = self._send("cmd", protocol.command_message(seq, command))
        try:
            return await future
        except asyncio.CancelledError:
            self.release()
            raise
        finally:
            self._waiter = None
            self._pending = None

    def release(self) -> None:
        if not self._released:
            self._released = True
            self._send("release", {"t": "release"})

    def pose(self) -> Pose:
        x, y, heading = self._require()["pose"]
        return Pose(float(x), float(y), float(heading))

    def ground_truth(self) -> GroundTruth:
        return protocol.truth_from(self._require(), self._objects, self._doors)

    def doors(self) -> dict[str, bool]:
        return dict(self._doors)

    def door_open(self, room: str) -> bool:
        return self._doors[room]

    def set_door(self, room: str, open: bool) -> None:
        if room not in self._doors:
            raise KeyError(room)
        self._doors[room] = open
        self._send("door", {"t": "door", "room": room, "open": open})

    def place_parcel(self, room: str, claim: str | None = None) -> str:
        self._send("place", {"t": "place", "room": room, "claim": claim})
        return ""

    def collect(self, object_id: str) -> None:
        self._send("collect", {"t": "collect", "id": object_id})

    def snapshot(self) -> dict[str, Any] | None:
        return None

    def send_telemetry(self, data: Mapping[str, Any]) -> None:
        """Hand the worker's display record to the world, for its observers."""
        self._send("telemetry", {"t": "telemetry", "data": dict(data)})


class WorldObserver:
    """Receives a world's observations and hands each to ``on_observation``."""

    def __init__(
        self,
        url: str,
        on_observation: Callable[[dict[str, Any]], None],
        *,
        token: str,
        retry_s: float = 1.0,
    ) -> None:
        self.url = url
        self._headers = protocol.auth_headers(token)
        self.refused: str | None = None
        """The world's reason when it last refused this observer's token (None: never)."""
        self._on_observation = on_observation
        self.retry_s = retry_s
        self.latest: dict[str, Any] | None = None

    async def run(self, stop: asyncio.Event) -> None:
        """Observe until ``stop`` is set, reconnecting whenever the world goes away."""
        announced = False
        while not stop.is_set():
            try:
                async with connect(
                    self.url, additional_headers=self._headers, compression=None, max_size=2**22
                ) as ws:
                    await ws.send(protocol.dumps({"t": "hello", "role": protocol.OBSERVER}))
                    announced = False
                    reader = asyncio.ensure_future(self._read(ws))
                    stopper = asyncio.ensure_future(stop.wait())
                    await asyncio.wait({reader, stopper}, return_when="FIRST_COMPLETED")
                    stopper.cancel()
                    reader.cancel()
                    with contextlib.suppress(asyncio.CancelledError):
                        await reader  # a connection the world closed raises below
            except (*_CONNECT_ERRORS, InvalidURI) as exc:
                refused = refusal(exc) if isinstance(exc, ConnectionClosed) else None
                if refused is not None:
                    # said once per reason; it goes on trying: the world's token may change
                    if refused != self.refused:
                        log.error("world %s refused this observer: %s", self.url, refused)
                    self.refused = refused
                elif not announced:
                    log.warning("world %s unreachable (%s); retrying", self.url, exc)
                    announced = True
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), timeout=self.retry_s)

    async def _read(self, ws: ClientConnection) -> None:
        async for text in ws:
            message = protocol.loads(text)
            if message["t"] == "observe":
                self.latest = message
                self._on_observation(message)


def robot_telemetry(observation: Mapping[str, Any], now: datetime) -> list[RobotTelemetry]:
    """Every robot of an observation as a telemetry record for the dashboard.

    A robot whose worker sent telemetry gets that record with the world's newer pose,
    rooms and step; a robot without a controller shows as offline where it stands.
    """
    out = []
    objects = tuple(
        ObjectMark(round(float(x), 1), round(float(y), 1), bool(held))
        for _n, x, y, _r, held in observation["objects"]
    )
    for robot_id, robot in observation["robots"].items():
        x, y, heading = robot["pose"]
        pose = TelemetryPose(round(float(x), 1), round(float(y), 1), round(float(heading), 4))
        sent = robot.get("telemetry")
        base = (
            RobotTelemetry.from_json(sent)
            if sent is not None and robot.get("controller") is not None
            else RobotTelemetry(robot_id=str(robot_id), status=RobotStatus.OFFLINE, step=0, at=now)
        )
        out.append(
            RobotTelemetry(
                robot_id=str(robot_id),
                status=base.status,
                step=int(observation["step"]),
                at=base.at if sent is not None else now,
                pose=pose,
                believed_room=robot.get("believed_room"),
                true_room=robot.get("region"),
                module=base.module,
                behaviour=base.behaviour,
                reason=base.reason,
                carrying=base.carrying,
                delivery_id=base.delivery_id,
                activations=base.activations,
                threshold=base.threshold,
                objects=objects,
                doors={str(k): bool(v) for k, v in observation["doors"].items()},
            )
        )
    return out
