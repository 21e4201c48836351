"""An in-process world and its controllers over real WebSockets on 127.0.0.1."""

from __future__ import annotations

import asyncio
import contextlib
import io
import logging
import math
from collections.abc import AsyncIterator
from typing import Any

import pytest
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed

from app.core.logging import RedactingFilter
from app.core.percept import GripperAction, MotorCommand
from app.robot.fleet import Fleet
from app.robot.world import World, load_world
from app.world import protocol
from app.world.remote import RemoteBody, WorldObserver, WorldRefused, robot_telemetry
from app.world.server import WorldConfig, WorldServer

DEADLINE = 0.2
TOKEN = "world-token-for-tests"


@pytest.fixture(scope="module")
def two() -> World:
    return load_world(name="office-two-robots")


class MemoryCheckpoints:
    def __init__(self) -> None:
        self.saved: dict[str, dict[str, Any]] = {}
        self.saves = 0

    async def load(self, world: str) -> dict[str, Any] | None:
        return self.saved.get(world)

    async def save(self, world: str, step: int, state: dict[str, Any]) -> None:
        self.saved[world] = state
        self.saves += 1


@contextlib.asynccontextmanager
async def running(server: WorldServer) -> AsyncIterator[str]:
    stop = asyncio.Event()
    task = asyncio.create_task(server.run(stop))
    await asyncio.wait_for(server.ready.wait(), timeout=10)
    try:
        yield f"ws://127.0.0.1:{server.port}"
    finally:
        stop.set()
        await asyncio.wait_for(task, timeout=10)


@contextlib.asynccontextmanager
async def bodies(url: str, world: World, *ids: str) -> AsyncIterator[list[RemoteBody]]:
    out = [RemoteBody(url, i, world, token=TOKEN, retry_s=0.05) for i in ids]
    try:
        for body in out:
            await asyncio.wait_for(body.start(), timeout=10)
        yield out
    finally:
        for body in out:
            await body.close()


def world_server(world: World, **kwargs: Any) -> WorldServer:
    kwargs.setdefault("config", WorldConfig(tick_deadline_s=DEADLINE, checkpoint_every=50))
    return WorldServer(Fleet(world, seed=3), token=TOKEN, url="ws://127.0.0.1:0", **kwargs)


COMMANDS = {"r1": MotorCommand(0.6, 0.5), "r2": MotorCommand(0.4, 0.7)}


async def test_two_remote_robots_get_exactly_the_percepts_of_the_same_fleet_in_one_process(
    two: World,
) -> None:
    server = world_server(two)
    local = Fleet(two, seed=3)
    async with running(server) as url, bodies(url, two, "r1", "r2") as (r1, r2):
        for _ in range(60):
            a, b = await asyncio.gather(
                r1.step_async(COMMANDS["r1"]), r2.step_async(COMMANDS["r2"])
            )
            want = local.step(COMMANDS)
            assert a.step == b.step == want["r1"].step
            assert a.percept == want["r1"].percept and b.percept == want["r2"].percept
        assert r1.pose() == local.pose("r1") and r2.pose() == local.pose("r2")
        assert r1.step_count == 60 and server.ticks == 60
        assert server.late == {}  # both answered every tick: the world never waited them out
        truth = r2.ground_truth()
        assert truth.pose == local.pose("r2") and truth.doors == local.doors()
        assert r1.percept().ir == local.percept("r1").ir


async def test_a_stalled_controller_holds_its_robot_still_and_the_other_goes_on(
    two: World,
) -> None:
    server = world_server(two)
    async with running(server) as url, bodies(url, two, "r1", "r2") as (r1, r2):
        await asyncio.gather(r1.step_async(COMMANDS["r1"]), r2.step_async(COMMANDS["r2"]))
        still = r2.pose()
        # r2 goes silent (engaged: it sent a command before): each of r1's ticks waits
        # one deadline for it at most, then r1 goes on alone.
        # (The world's own count, not wall-clock gaps: a loaded machine must not fail it.)
        for _ in range(8):
            await r1.step_async(MotorCommand(1.0, 1.0))
        assert server.late == {"r2": 1}  # waited out once; not waited for again
        held = server.fleet.pose("r2")  # wheels stopped: it only settles from its last move
        assert math.dist((held.x, held.y), (still.x, still.y)) < 1.0
        assert r1.step_count == 9 and r1.ground_truth().energy > 8 * 2 - 1e-9
        # r2 comes back: its next command runs in the next tick
        result = await r2.step_async(MotorCommand(0.5, 0.5))
        assert result.step == 10 and r2.pose() != still


async def test_office_actions_reach_the_world_and_every_robot_sees_them(two: World) -> None:
    server = world_server(two)
    async with running(server) as url, bodies(url, two, "r1", "r2") as (r1, r2):
        r1.set_door("room1", False)
        r1.place_parcel("room2")
        await asyncio.gather(r1.step_async(MotorCommand.stop()), r2.step_async(MotorCommand.stop()))
        assert server.fleet.door_open("room1") is False
        assert r2.door_open("room1") is False and r2.doors()["room1"] is False
        names = [o.name for o in r2.ground_truth().objects]
        assert names == list(server.fleet.object_ids()) and len(names) >= 1
        r2.collect(names[-1])
        await asyncio.gather(r1.step_async(MotorCommand.stop()), r2.step_async(MotorCommand.stop()))
        assert [o.name for o in r1.ground_truth().objects] == names[:-1]
        # a grip with nothing in reach fails, and the step result says so
        result = await r1.step_async(MotorCommand(0.0, 0.0, GripperAction.GRIP))
        assert result.grip is False


def test_a_command_with_a_non_finite_wheel_speed_is_refused() -> None:
    with pytest.raises(ValueError, match="finite"):
        protocol.command_from({"t": "cmd", "seq": 1, "l": float("nan"), "r": 0.0})
    with pytest.raises(ValueError):
        protocol.command_from({"t": "cmd", "seq": 1, "l": 0.5, "r": 0.5, "g": "throw"})
    seq, command = protocol.command_from(protocol.command_message(3, MotorCommand(2.0, -0.5)))
    assert (seq, command) == (3, MotorCommand(2.0, -0.5))


def test_door_requests_and_grants_cross_the_wire() -> None:
    ask = MotorCommand(0.5, 0.5, door_request="room2")
    assert protocol.command_from(protocol.command_message(4, ask)) == (4, ask)
    assert "dq" not in protocol.command_message(4, MotorCommand(0.5, 0.5))
    with pytest.raises(ValueError, match="dq"):
        protocol.command_from({"t": "cmd", "seq": 1, "l": 0.0, "r": 0.0, "dq": 7})
    base = {"ir": [0.0] * 8, "li": [0.0] * 8, "dr": [], "h": False, "re": False, "br": None}
    assert protocol.percept_from(base).door_granted is None
    assert protocol.percept_from({**base, "dg": False}).door_granted is False


async def test_refused_controllers(two: World) -> None:
    server = world_server(two)
    async with running(server) as url, bodies(url, two, "r1"):
        with pytest.raises(WorldRefused, match="no robot 'r9'"):
            await asyncio.wait_for(RemoteBody(url, "r9", two, token=TOKEN).start(), timeout=10)
        other = load_world(name="office")
        with pytest.raises(WorldRefused, match="not 'office'"):
            await asyncio.wait_for(RemoteBody(url, "r1", other, token=TOKEN).start(), timeout=10)
        # a second controller for r1 is kept waiting until the first one is gone
        second = RemoteBody(url, "r1", two, token=TOKEN, retry_s=0.05)
        starting = asyncio.create_task(second.start())
        await asyncio.sleep(0.3)
        assert not starting.done()
        starting.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await starting
        await second.close()


async def test_a_parked_robot_is_not_waited_for(two: World) -> None:
    server = world_server(two)
    async with running(server) as url, bodies(url, two, "r1", "r2") as (r1, r2):
        await asyncio.gather(r1.step_async(COMMANDS["r1"]), r2.step_async(COMMANDS["r2"]))
        r2.release()
        # wait until the world has read the release (bounded), then tick without r2
        for _ in range(200):
            if not server._controllers["r2"].engaged:
                break
            await asyncio.sleep(0.01)
        assert not server._controllers["r2"].engaged
        for _ in range(20):
            await r1.step_async(COMMANDS["r1"])
        assert server.late == {}  # no tick waited out a deadline for the parked robot
        assert r1.step_count == 21


async def test_checkpoints_resume_a_restarted_world_and_controllers_reconnect(
    two: World,
) -> None:
    store = MemoryCheckpoints()
    server = world_server(two, checkpoints=store)
    r1 = RemoteBody("ws://127.0.0.1:0", "r1", two, token=TOKEN, retry_s=0.05)
    async with running(server) as url:
        r1.url = url
        await asyncio.wait_for(r1.start(), timeout=10)
        for _ in range(120):
            await r1.step_async(MotorCommand(0.8, 0.6))
        pose, step = server.fleet.pose("r1"), server.fleet.step_count
    # the last checkpoint is written on the way out; the restart resumes from it
    state = store.saved[two.name]
    assert state["fleet"]["step"] == step == 120
    fleet = Fleet.restore(two, state["fleet"])
    assert fleet.pose("r1") == pose
    again = WorldServer(
        fleet,
        token=TOKEN,
        url=r1.url,
        checkpoints=store,
        config=WorldConfig(tick_deadline_s=DEADLINE),
        min_distance=state["min_distance"],
    )
    try:
        async with running(again):
            result = await asyncio.wait_for(r1.step_async(MotorCommand(0.8, 0.6)), timeout=10)
            assert result.step == 121 and r1.connections == 2
            assert again.min_distance == server.min_distance
    finally:
        await r1.close()


async def test_a_goal_state_change_is_checkpointed_before_the_controller_hears_of_it(
    two: World,
) -> None:
    store = MemoryCheckpoints()
    server = world_server(two, checkpoints=store, config=WorldConfig(checkpoint_every=10**6))
    async with running(server) as url, bodies(url, two, "r1") as (r1,):
        r1.set_door("room1", False)  # an office change: stored with the next tick
        await r1.step_async(MotorCommand.stop())
        assert store.saves == 1
        assert store.saved[two.name]["fleet"]["doors"]["room1"] is False
        for _ in range(5):
            await r1.step_async(MotorCommand(0.5, 0.5))
        assert store.saves == 1  # ordinary motion waits for the periodic checkpoint


class FlakyCheckpoints(MemoryCheckpoints):
    """A database that is away for the first ``failures`` writes."""

    def __init__(self, failures: int) -> None:
        super().__init__()
        self.failures = failures

    async def save(self, world: str, step: int, state: dict[str, Any]) -> None:
        if self.failures > 0:
            self.failures -= 1
            raise ConnectionError("the database is away")
        await super().save(world, step, state)


async def test_during_an_outage_a_goal_state_change_waits_until_it_is_stored(
    two: World,
) -> None:
    store = FlakyCheckpoints(failures=2)
    config = WorldConfig(checkpoint_every=10**6, retry_s=0.05)
    server = world_server(two, checkpoints=store, config=config)
    async with running(server) as url, bodies(url, two, "r1") as (r1,):
        r1.set_door("room2", False)
        result = await asyncio.wait_for(r1.step_async(MotorCommand.stop()), timeout=10)
        # the controller heard of the tick only once the office was stored
        assert store.failures == 0 and store.saves == 1
        assert store.saved[two.name]["fleet"]["step"] == result.step == 1


async def test_observers_see_every_robot_its_telemetry_and_the_closest_approach(
    two: World,
) -> None:
    server = world_server(two)
    seen: list[dict[str, Any]] = []
    got = asyncio.Event()

    def on(observation: dict[str, Any]) -> None:
        seen.append(observation)
        if observation["ticks"] >= 20:
            got.set()

    async with running(server) as url, bodies(url, two, "r1", "r2") as (r1, r2):
        observer = WorldObserver(url, on, token=TOKEN, retry_s=0.05)
        stop = asyncio.Event()
        task = asyncio.create_task(observer.run(stop))
        r1.send_telemetry(
            {
                "robot_id": "r1",
                "status": "working",
                "step": 0,
                "at": "2026-01-01T00:00:00+00:00",
                "module": "go_to_room",
            }
        )
        for _ in range(20):
            await asyncio.gather(r1.step_async(COMMANDS["r1"]), r2.step_async(COMMANDS["r2"]))
        await asyncio.wait_for(got.wait(), timeout=10)
        stop.set()
        await asyncio.wait_for(task, timeout=10)
    last = seen[-1]
    assert set(last["robots"]) == {"r1", "r2"}
    p1, p2 = server.fleet.pose("r1"), server.fleet.pose("r2")
    assert last["robots"]["r2"]["pose"] == [p2.x, p2.y, p2.heading]
    assert last["min_distance"] is not None
    assert last["min_distance"] <= math.dist((p1.x, p1.y), (p2.x, p2.y))
    assert last["min_distance"] > 2 * two_radius(server) - 1.0
    shown = {t.robot_id: t for t in robot_telemetry(last, server_now())}
    assert shown["r1"].module == "go_to_room" and shown["r2"].module is None
    assert shown["r2"].pose is not None and shown["r2"].pose.x == round(p2.x, 1)


def two_radius(server: WorldServer) -> float:
    return server.fleet.config.robot.radius


def server_now() -> Any:
    from datetime import UTC, datetime

    return datetime.now(UTC)


# --------------------------------------------------------------- the world token


async def raw_refusal(url: str, headers: dict[str, str]) -> tuple[int, str]:
    """Connect with ``headers``, send a door change, and return how the world closed."""
    async with connect(url, additional_headers=headers) as ws:
        with pytest.raises(ConnectionClosed) as closed:
            await ws.send(protocol.dumps({"t": "hello", "role": "controller", "robot": "r1"}))
            await ws.send(protocol.dumps({"t": "door", "room": "room1", "open": False}))
            await asyncio.wait_for(ws.recv(), timeout=10)
    rcvd = closed.value.rcvd
    assert rcvd is not None
    return rcvd.code, rcvd.reason


async def test_a_connection_without_the_world_token_is_closed_and_changes_nothing(
    two: World,
) -> None:
    server = world_server(two)
    async with running(server) as url:
        doors = server.fleet.doors()
        assert await raw_refusal(url, {}) == (1008, protocol.NO_TOKEN)
        assert await raw_refusal(url, {"Authorization": "Basic cjE6eA=="}) == (
            1008,
            protocol.NO_TOKEN,
        )
        assert await raw_refusal(url, protocol.auth_headers(TOKEN + "x")) == (
            1008,
            protocol.WRONG_TOKEN,
        )
        # nothing it sent was read: no controller, no tick, the door still open
        assert server.refused == 3 and server.controllers() == {} and server.ticks == 0
        assert server.fleet.doors() == doors and doors["room1"] is True
        # the right token opens it
        async with bodies(url, two, "r1") as (r1,):
            await r1.step_async(MotorCommand(0.5, 0.5))
            assert server.ticks == 1 and server.controllers() == {"r1": "engaged"}


async def test_a_worker_with_a_wrong_token_is_refused_for_good_and_an_observer_sees_nothing(
    two: World,
) -> None:
    server = world_server(two)
    async with running(server) as url:
        with pytest.raises(WorldRefused, match=r"wrong world token"):
            await asyncio.wait_for(
                RemoteBody(url, "r1", two, token="not-the-world-token").start(), timeout=10
            )
        seen: list[dict[str, Any]] = []
        observer = WorldObserver(url, seen.append, token="not-the-world-token", retry_s=0.05)
        stop = asyncio.Event()
        task = asyncio.create_task(observer.run(stop))
        for _ in range(500):  # bounded: until the world has refused it twice
            if server.refused >= 3:
                break
            await asyncio.sleep(0.01)
        stop.set()
        await asyncio.wait_for(task, timeout=10)
        assert server.refused >= 3 and seen == [] and observer.latest is None
        assert observer.refused == protocol.WRONG_TOKEN


async def test_the_token_is_never_logged_even_at_debug(two: World) -> None:
    lines = io.StringIO()
    handler = logging.StreamHandler(lines)
    handler.addFilter(RedactingFilter())  # what every handler of the service carries
    root = logging.getLogger()
    level = root.level
    root.addHandler(handler)
    root.setLevel(logging.DEBUG)  # websockets logs each handshake header at DEBUG
    try:
        server = world_server(two)
        async with running(server) as url, bodies(url, two, "r1") as (r1,):
            await r1.step_async(MotorCommand(0.5, 0.5))
            await raw_refusal(url, protocol.auth_headers("a-wrong-token-of-some-length"))
    finally:
        root.removeHandler(handler)
        root.setLevel(level)
    text = lines.getvalue()
    assert "Authorization" in text and "[redacted]" in text  # the header was logged, masked
    assert TOKEN not in text and "a-wrong-token-of-some-length" not in text
    assert "refused a connection from 127.0.0.1" in text


def test_a_world_needs_a_token() -> None:
    with pytest.raises(ValueError, match="ERRAND_WORLD_TOKEN"):
        WorldServer(Fleet(load_world(name="office-two-robots"), seed=3), token="")


async def test_the_world_reserves_doorways_for_its_remote_robots(two: World) -> None:
    server = world_server(two)
    async with running(server) as url, bodies(url, two, "r1", "r2") as (r1, r2):
        ask = MotorCommand(0.0, 0.0, door_request="room1")
        # r1 asks first: it holds the doorway; r2, asking in the next tick, waits behind it
        await asyncio.gather(r1.step_async(ask), r2.step_async(MotorCommand.stop()))
        first, second = await asyncio.gather(r1.step_async(ask), r2.step_async(ask))
        assert first.percept.door_granted is True and second.percept.door_granted is False
        # r1 asks for another doorway: room1 passes to r2
        other = MotorCommand(0.0, 0.0, door_request="room2")
        a, b = await asyncio.gather(r1.step_async(other), r2.step_async(ask))
        assert a.percept.door_granted is True and b.percept.door_granted is True
