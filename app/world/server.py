"""``errand world``: one simulated office with all its robots, ticked for remote controllers.

The world owns a :class:`~app.robot.fleet.Fleet` (physics, doors, parcels and every
robot of the world file) and listens for WebSocket clients (:mod:`app.world.protocol`).

**Ticks.**  A controller that sends a command is *engaged*: the next tick waits for it.
A tick runs when every engaged controller has a command waiting, or when the tick
deadline has passed since the first command of the tick arrived; an engaged
controller without a command by then is *late* — its robot holds still in that tick
(wheels stopped, gripper idle) and the world stops waiting for it until its next
command arrives (which then runs in the next tick).  A robot without a controller,
or whose controller released it (parked), holds still and is never waited for.  With
no command waiting at all the world does not tick: a parked office costs nothing.
After each tick every controller gets its robot's new percept.  So one slow, stalled
or dead worker never holds the others up for longer than one deadline.

**Pacing.**  At speed factor ``s > 0`` a tick takes at least ``step_s / s`` of wall
time; at 0 the world runs as fast as its controllers answer.  The factor is read
again every ``speed_poll_s``.

**Checkpoints.**  The whole office (:meth:`~app.robot.fleet.Fleet.snapshot`) is
written every ``checkpoint_every`` ticks, and *before* the results of a tick in which a
robot's believed room or held object changed, or after a door or parcel changed: the
states a module's goal is made of.  A controller can only report a goal reached once
the world that reached it is stored, so a world restarted from its checkpoint is at
least as far as the planner believes (the rule the single-process worker keeps with
its own snapshots).  A restarted world resumes from the newest checkpoint.

**Observers** get every robot's true pose, held object, controller state and the
latest telemetry record its worker sent, the doors and objects, and the smallest
distance between two robot centres seen over every tick (``min_distance``), at most
``observe_hz`` times a second.

**Authentication.**  Every connection must carry the world token in its handshake
(:mod:`app.world.protocol`); one that does not is closed with code 1008 and a reason,
before anything it sends is read.

Every client has a mailbox holding only its newest message: a reader that falls behind
(or is stopped) skips old states instead of filling buffers or slowing the tick.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time
import uuid
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from itertools import combinations
from typing import Any, Protocol
from urllib.parse import urlsplit

from websockets.asyncio.server import ServerConnection, serve
from websockets.exceptions import ConnectionClosed

from app.core.percept import MotorCommand
from app.robot.fleet import Fleet
from app.robot.types import GroundTruth, ParcelError, StepResult
from app.world import protocol

log = logging.getLogger("errand.world")

DEFAULT_WORLD_URL = "ws://127.0.0.1:8765"


def listen_address(url: str) -> tuple[str, int]:
    """``(host, port)`` of a ``ws://host:port`` URL (port 8765 when absent)."""
    parts = urlsplit(url)
    if parts.scheme not in ("ws", "wss") or not parts.hostname:
        raise ValueError(f"a world URL is ws://host:port, got {url!r}")
    return parts.hostname, parts.port if parts.port is not None else 8765


class WorldCheckpoints(Protocol):
    """Where the world keeps its latest checkpoint (one per world name)."""

    async def load(self, world: str) -> dict[str, Any] | None: ...

    async def save(self, world: str, step: int, state: dict[str, Any]) -> None: ...


@dataclass
class WorldConfig:
    """The world process's tunables."""

    tick_deadline_s: float = 0.25
    """Longest a tick waits for an engaged controller's command (wall seconds)."""
    checkpoint_every: int = 250
    """Ticks between periodic checkpoints."""
    observe_hz: float = 10.0
    """Most observer messages a wall second."""
    speed_poll_s: float = 1.0
    """Wall seconds between reads of the speed factor."""
    step_s: float = 0.064
    """Simulated seconds per tick (pacing)."""
    retry_s: float = 1.0
    """Wall seconds between tries of a checkpoint that must be stored (database outage)."""


class _Mailbox:
    """The newest message for one client, sent by a task of its own."""

    def __init__(self, ws: ServerConnection) -> None:
        self._ws = ws
        self._latest: str | None = None
        self._ready = asyncio.Event()
        self._task = asyncio.create_task(self._run())

    def put(self, text: str) -> None:
        self._latest = text
        self._ready.set()

    async def _run(self) -> None:
        with contextlib.suppress(ConnectionClosed):
            while True:
                await self._ready.wait()
                self._ready.clear()
                text, self._latest = self._latest, None
                if text is not None:
                    await self._ws.send(text)

    async def close(self) -> None:
        self._task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await self._task


@dataclass
class _Controller:
    robot_id: str
    mailbox: _Mailbox
    engaged: bool = False
    pending: tuple[int, MotorCommand] | None = None
    executed: int = -1
    sent_objects: str = ""
    sent_doors: str = ""


class WorldServer:
    """One office and its robots, served to controllers and observers (see the module)."""

    def __init__(
        self,
        fleet: Fleet,
        *,
        token: str,
        url: str = DEFAULT_WORLD_URL,
        checkpoints: WorldCheckpoints | None = None,
        speed: float | Callable[[], Awaitable[float]] = 0.0,
        config: WorldConfig | None = None,
        min_distance: float | None = None,
        outage: Callable[[BaseException], bool] | None = None,
    ) -> None:
        if not token:
            raise ValueError("a world needs a token (ERRAND_WORLD_TOKEN)")
        self.fleet = fleet
        self._token = token
        self.refused = 0
        """Connections closed for a missing or wrong token."""
        self._outage = outage or (lambda exc: isinstance(exc, ConnectionError | TimeoutError))
        self.url = url
        self.config = config or WorldConfig()
        self._checkpoints = checkpoints
        self._speed_source = speed
        self._speed = float(speed) if isinstance(speed, int | float) else 0.0
        self._controllers: dict[str, _Controller] = {}
        self._observers: set[_Mailbox] = set()
        self._telemetry: dict[str, dict[str, Any]] = {}
        self._changed = asyncio.Event()
        self._first_command_at: float | None = None
        self._last_tick_end = 0.0
        self._dirty = False
        self._since_checkpoint = 0
        self._last_observe = 0.0
        self._observe_timer: asyncio.TimerHandle | None = None
        self._beliefs = self._belief_state()
        self._results: dict[str, StepResult] = {}
        self.ticks = 0
        """Ticks this process has run."""
        self.late: dict[str, int] = {}
        """Per robot: ticks that ran without its engaged controller's command."""
        self.min_distance = min_distance
        """Smallest distance (mm) between two robot centres over every tick, or None."""
        self.instance = uuid.uuid4().hex[:12]
        """This process's run of the world (observers tell a restarted world by it)."""
        self.port: int | None = None
        """The port actually listened on (known once :attr:`ready` is set)."""
        self.ready = asyncio.Event()

    # --- the loop -----------------------------------------------------------------------

    async def run(self, stop: asyncio.Event) -> None:
        """Serve and tick until ``stop`` is set; the last checkpoint is written on the way out."""
        host, port = listen_address(self.url)
        async with serve(
            self._handle, host, port, compression=None, max_size=2**20, server_header=None
        ) as server:
            self.port = int(next(iter(server.sockets)).getsockname()[1])
            self.ready.set()
            log.info(
                "world %s listening on ws://%s:%d (step %d, robots %s)",
                self.fleet.world.name,
                host,
                self.port,
                self.fleet.step_count,
                ", ".join(self.fleet.robot_ids),
            )
            speed_task = asyncio.create_task(self._poll_speed(stop))
            try:
                await self._loop(stop)
            except Exception:
                log.exception("world %s: the tick loop failed", self.fleet.world.name)
                raise
            finally:
                if self._observe_timer is not None:
                    self._observe_timer.cancel()
                speed_task.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await speed_task
                for mailbox in [c.mailbox for c in self._controllers.values()]:
                    await mailbox.close()
                for mailbox in list(self._observers):
                    await mailbox.close()
                try:
                    await self._checkpoint()
                except Exception as exc:
                    if not self._outage(exc):
                        raise
                    log.warning("world: the last checkpoint failed (%s)", exc)

    async def _loop(self, stop: asyncio.Event) -> None:
        loop = asyncio.get_running_loop()
        origin, paced = loop.time(), 0
        while not stop.is_set():
            if not await self._await_commands(stop):
                break
            self._tick()
            await self._checkpoint_if_due(stop)
            self._send_results()
            self._last_tick_end = loop.time()
            if self._speed > 0:
                paced += 1
                due = origin + paced * self.config.step_s / self._speed
                delay = due - loop.time()
                if delay < -1.0:  # far behind: do not sprint to catch up
                    origin, paced, delay = loop.time(), 0, 0.0
                await _sleep_or_stop(stop, delay)
            else:
                origin, paced = loop.time(), 0

    async def _await_commands(self, stop: asyncio.Event) -> bool:
        """Wait until the next tick may run (see the module docstring); False on stop."""
        loop = asyncio.get_running_loop()
        while not stop.is_set():
            controllers = list(self._controllers.values())
            waiting = [c for c in controllers if c.pending is not None]
            engaged = [c for c in controllers if c.engaged]
            if waiting and all(c.pending is not None for c in engaged):
                return True
            timeout: float | None = None
            if waiting:
                start = max(self._first_command_at or 0.0, self._last_tick_end)
                timeout = start + self.config.tick_deadline_s - loop.time()
                if timeout <= 0:
                    for c in engaged:
                        if c.pending is None:  # late: holds still, not waited for again
                            c.engaged = False
                            self.late[c.robot_id] = self.late.get(c.robot_id, 0) + 1
                    return True
            self._changed.clear()
            waiter = asyncio.ensure_future(self._changed.wait())
            stopper = asyncio.ensure_future(stop.wait())
            try:
                await asyncio.wait(
                    {waiter, stopper}, timeout=timeout, return_when="FIRST_COMPLETED"
                )
            finally:
                waiter.cancel()
                stopper.cancel()
        return False

    def _tick(self) -> None:
        commands: dict[str, MotorCommand] = {}
        for c in self._controllers.values():
            if c.pending is not None:
                c.executed, command = c.pending
                commands[c.robot_id] = command
                c.pending = None
        self._first_command_at = None
        self._results = self.fleet.step(commands)
        self.ticks += 1
        self._since_checkpoint += 1
        poses = [self.fleet.pose(r) for r in self.fleet.robot_ids]
        for a, b in combinations(poses, 2):
            d = math.hypot(a.x - b.x, a.y - b.y)
            if self.min_distance is None or d < self.min_distance:
                self.min_distance = d
        beliefs = self._belief_state()
        if beliefs != self._beliefs:
            self._beliefs = beliefs
            self._dirty = True

    def _belief_state(self) -> tuple[tuple[str | None, str | None], ...]:
        """Per robot: (believed room, held object) — what goals are made of."""
        return tuple((r.percept().believed_room, r.held_object()) for r in self.fleet.robots())

    def _send_results(self) -> None:
        fleet = self.fleet
        if self._controllers:
            truths = {rid: fleet.robot(rid).ground_truth() for rid in self._controllers}
            any_truth = next(iter(truths.values()))
            objects = protocol.dumps({"o": protocol.objects_json(any_truth.objects)})
            doors = protocol.dumps(dict(any_truth.doors))
            for c in self._controllers.values():
                c.mailbox.put(self._state_text(c, truths[c.robot_id], objects, doors))
        self._observe()

    def _state_text(
        self, c: _Controller, truth: GroundTruth, objects: str, doors: str, *, fresh: bool = False
    ) -> str:
        """``c``'s robot after the last tick (``fresh``: as it stands, no step outcome)."""
        result = None if fresh else self._results.get(c.robot_id)
        if result is None:
            view = self.fleet.robot(c.robot_id)
            result = StepResult(view.step_count, view.percept(), None, False)
        message = protocol.tick_message(result, truth, c.executed, result.grip)
        if objects != c.sent_objects:
            c.sent_objects = objects
            message["objects"] = protocol.objects_json(truth.objects)
        if doors != c.sent_doors:
            c.sent_doors = doors
            message["doors"] = dict(truth.doors)
        return protocol.dumps(message)

    def _observe(self) -> None:
        """Send observers the newest state, at most ``observe_hz`` times a second; a
        state held back by that limit goes out when the limit allows (so the last
        tick before a pause is always seen)."""
        if not self._observers or self._observe_timer is not None:
            return
        wait = self._last_observe + 1.0 / self.config.observe_hz - time.monotonic()
        if wait > 0:
            self._observe_timer = asyncio.get_running_loop().call_later(wait, self._observe_now)
            return
        self._observe_now()

    def _observe_now(self) -> None:
        self._observe_timer = None
        self._last_observe = time.monotonic()
        text = protocol.dumps(self.observation())
        for mailbox in self._observers:
            mailbox.put(text)

    def controllers(self) -> dict[str, str]:
        """Each connected controller's robot: ``"engaged"`` (waited for) or ``"idle"``."""
        return {r: "engaged" if c.engaged else "idle" for r, c in self._controllers.items()}

    def observation(self) -> dict[str, Any]:
        """What observers are sent: every robot's truth and telemetry, doors, objects."""
        fleet = self.fleet
        robots: dict[str, Any] = {}
        truth = None
        for rid in fleet.robot_ids:
            truth = fleet.robot(rid).ground_truth()
            c = self._controllers.get(rid)
            robots[rid] = {
                "pose": [truth.pose.x, truth.pose.y, truth.pose.heading],
                "region": truth.region,
                "believed_room": truth.believed_room,
                "held": truth.holding,
                "controller": None if c is None else ("engaged" if c.engaged else "idle"),
                "late": self.late.get(rid, 0),
                "telemetry": self._telemetry.get(rid),
            }
        assert truth is not None
        return {
            "t": "observe",
            "world": fleet.world.name,
            "instance": self.instance,
            "step": fleet.step_count,
            "ticks": self.ticks,
            "robots": robots,
            "doors": dict(truth.doors),
            "objects": protocol.objects_json(truth.objects),
            "min_distance": self.min_distance,
        }

    # --- checkpoints --------------------------------------------------------------------

    def state(self) -> dict[str, Any]:
        """What a checkpoint stores: the whole office and the run's smallest distance."""
        return {"fleet": self.fleet.snapshot(), "min_distance": self.min_distance}

    async def _checkpoint_if_due(self, stop: asyncio.Event) -> None:
        """Store the office when due.  A goal-state change must be stored before the
        tick's results go out: during a database outage the world waits (retrying every
        ``retry_s``) rather than let a controller report a state that is not stored; a
        periodic checkpoint that fails is skipped until the next one."""
        must = self._dirty
        if not must and self._since_checkpoint < self.config.checkpoint_every:
            return
        while True:
            try:
                await self._checkpoint()
                return
            except Exception as exc:
                if not self._outage(exc):
                    raise  # a bug, not an outage
                self._dirty = must
                if not must:
                    log.warning("world: checkpoint failed (%s); trying at the next one", exc)
                    return
                log.warning(
                    "world: checkpoint failed (%s); the tick's results wait, retrying in %.1fs",
                    exc,
                    self.config.retry_s,
                )
                await _sleep_or_stop(stop, self.config.retry_s)
                if stop.is_set():
                    return

    async def _checkpoint(self) -> None:
        self._dirty = False
        self._since_checkpoint = 0
        if self._checkpoints is not None:
            await self._checkpoints.save(self.fleet.world.name, self.fleet.step_count, self.state())

    async def _poll_speed(self, stop: asyncio.Event) -> None:
        source = self._speed_source
        if isinstance(source, int | float):
            return
        while not stop.is_set():
            try:
                self._speed = float(await source())
            except Exception as exc:  # the database may be away for a moment
                log.warning("world: reading the speed failed (%s); keeping %.2f", exc, self._speed)
            await _sleep_or_stop(stop, self.config.speed_poll_s)

    # --- clients ------------------------------------------------------------------------

    async def _handle(self, ws: ServerConnection) -> None:
        headers = ws.request.headers if ws.request is not None else None
        problem = protocol.token_problem(
            None if headers is None else headers.get("Authorization"), self._token
        )
        if problem is not None:
            self.refused += 1
            log.warning("world: refused a connection from %s: %s", _peer(ws), problem)
            await ws.close(protocol.REFUSED, problem)
            return
        try:
            hello = protocol.loads(await asyncio.wait_for(ws.recv(), timeout=10))
        except (TimeoutError, ValueError, ConnectionClosed):
            return
        role = hello.get("role")
        if role == protocol.OBSERVER:
            await self._serve_observer(ws)
        elif role == protocol.CONTROLLER:
            await self._serve_controller(ws, hello)
        else:
            await ws.send(protocol.dumps({"t": "error", "reason": f"unknown role {role!r}"}))

    async def _serve_observer(self, ws: ServerConnection) -> None:
        mailbox = _Mailbox(ws)
        self._observers.add(mailbox)
        mailbox.put(protocol.dumps(self.observation()))
        try:
            async for _ in ws:
                pass  # observers only listen
        except ConnectionClosed:
            pass
        finally:
            self._observers.discard(mailbox)
            await mailbox.close()

    async def _serve_controller(self, ws: ServerConnection, hello: dict[str, Any]) -> None:
        robot_id = str(hello.get("robot"))
        world = hello.get("world")
        reason = None
        if robot_id not in self.fleet.robot_ids:
            reason = f"no robot {robot_id!r} in world {self.fleet.world.name!r}"
        elif world is not None and world != self.fleet.world.name:
            reason = f"this is world {self.fleet.world.name!r}, not {world!r}"
        elif robot_id in self._controllers:
            reason = f"robot {robot_id!r} already has a controller"
        if reason is not None:
            await ws.send(protocol.dumps({"t": "error", "reason": reason}))
            return
        controller = _Controller(robot_id, _Mailbox(ws))
        self._controllers[robot_id] = controller
        try:
            truth = self.fleet.robot(robot_id).ground_truth()
            state = protocol.loads(
                self._state_text(
                    controller,
                    truth,
                    protocol.dumps({"o": protocol.objects_json(truth.objects)}),
                    protocol.dumps(dict(truth.doors)),
                    fresh=True,
                )
            )
            await ws.send(
                protocol.dumps(
                    {
                        "t": "welcome",
                        "world": self.fleet.world.name,
                        "robot": robot_id,
                        "state": state,
                    }
                )
            )
            log.info("robot %s: controller connected", robot_id)
            self._observe()
            async for text in ws:
                self._on_controller_message(controller, text)
        except ConnectionClosed:
            pass
        finally:
            del self._controllers[robot_id]
            self._changed.set()
            self._observe()
            await controller.mailbox.close()
            log.info("robot %s: controller gone; the robot holds still", robot_id)

    def _on_controller_message(self, c: _Controller, text: str | bytes) -> None:
        try:
            message = protocol.loads(text)
            kind = message["t"]
            if kind == "cmd":
                if c.pending is None and self._first_command_at is None:
                    self._first_command_at = asyncio.get_running_loop().time()
                c.pending = protocol.command_from(message)
                c.engaged = True
                self._changed.set()
            elif kind == "release":
                c.engaged = False
                self._changed.set()
                self._observe()
            elif kind == "telemetry":
                data = message.get("data")
                if isinstance(data, dict):
                    self._telemetry[c.robot_id] = data
            elif kind == "door":
                room, open_ = str(message["room"]), bool(message["open"])
                if self.fleet.door_open(room) != open_:
                    self.fleet.set_door(room, open_)
                    self._dirty = True
            elif kind == "place":
                self.fleet.place_parcel(
                    str(message["room"]),
                    None if message.get("claim") is None else str(message["claim"]),
                )
                self._dirty = True
            elif kind == "collect":
                self.fleet.collect(str(message["id"]))
                self._dirty = True
            else:
                raise ValueError(f"unknown message {kind!r}")
        except (ValueError, KeyError, TypeError, ParcelError) as exc:
            # a parcel already gone, a door of an unknown room: the office stays as it is
            log.info("robot %s: ignored a message (%s)", c.robot_id, exc)


def _peer(ws: ServerConnection) -> str:
    address = ws.remote_address
    return f"{address[0]}:{address[1]}" if isinstance(address, tuple) else "?"


async def _sleep_or_stop(stop: asyncio.Event, seconds: float) -> None:
    if seconds <= 0:
        await asyncio.sleep(0)
        return
    with contextlib.suppress(TimeoutError):
        await asyncio.wait_for(stop.wait(), timeout=seconds)
