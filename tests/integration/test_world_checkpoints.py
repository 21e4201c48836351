"""The world process's checkpoints in the real database, and a world resumed from one."""

from __future__ import annotations

from app.core.clock import ManualClock
from app.core.percept import MotorCommand
from app.db.engine import Database
from app.db.world_repository import SqlWorldStore
from app.robot.fleet import Fleet
from app.robot.world import load_world


async def test_a_world_resumes_from_its_stored_checkpoint(db: Database, clock: ManualClock) -> None:
    world = load_world(name="office-two-robots")
    store = SqlWorldStore(db, clock)
    assert await store.load(world.name) is None
    fleet = Fleet(world, seed=2)
    for _ in range(40):
        fleet.step({"r1": MotorCommand(0.7, 0.6), "r2": MotorCommand(0.5, 0.8)})
    await store.save(world.name, fleet.step_count, {"fleet": fleet.snapshot(), "min_distance": 9.0})
    for _ in range(10):
        fleet.step({"r1": MotorCommand(0.7, 0.6)})
    await store.save(world.name, fleet.step_count, {"fleet": fleet.snapshot(), "min_distance": 8.0})

    state = await store.load(world.name)
    assert state is not None and state["min_distance"] == 8.0
    again = Fleet.restore(world, state["fleet"])
    assert again.step_count == 50
    assert again.pose("r1") == fleet.pose("r1") and again.pose("r2") == fleet.pose("r2")
    a = again.step({"r1": MotorCommand(1, 1)})
    b = fleet.step({"r1": MotorCommand(1, 1)})
    assert a["r1"].percept == b["r1"].percept  # the resumed office goes on exactly
