from __future__ import annotations

import json

from app.core.percept import GripperAction, MotorCommand
from app.robot import Simulator, World


def _script(n: int) -> list[MotorCommand]:
    """Open-loop wheel speeds that wander, scrape walls and turn."""
    pattern = [(1.0, 1.0), (1.0, 0.6), (-0.4, 0.9), (1.0, 0.95), (0.7, -0.7), (1.0, 1.0)]
    return [MotorCommand(*pattern[(i // 23) % len(pattern)]) for i in range(n)]


def test_same_seed_and_commands_give_identical_poses_after_2000_steps(office: World) -> None:
    a = Simulator(office, seed=11, start="room2")
    b = Simulator(office, seed=11, start="room2")
    for command in _script(2000):
        ra, rb = a.step(command), b.step(command)
    assert a.pose() == b.pose()
    assert ra.percept == rb.percept
    assert a.ground_truth().collisions >= 3  # the script really hit walls
    # Another seed changes the sensor noise, not the physics.
    c = Simulator(office, seed=12, start="room2")
    for command in _script(50):
        rc = c.step(command)
    d = Simulator(office, seed=11, start="room2")
    for command in _script(50):
        rd = d.step(command)
    assert c.pose() == d.pose()
    assert rc.percept.ir != rd.percept.ir


def test_restoring_a_snapshot_continues_exactly_as_the_original(office: World) -> None:
    script = _script(900)
    original = Simulator(office, seed=5, start="corridor")
    snaps: dict[int, str] = {}
    for i, command in enumerate(script):
        if i == 150:
            original.set_door("room2", False)
        if i in (200, 420, 650):
            snaps[i] = json.dumps(original.snapshot())
        original.step(command)
        if i == 300:
            original.set_door("room2", True)
    for taken, text in snaps.items():
        restored = Simulator.restore(office, json.loads(text))
        replay = Simulator(office, seed=5, start="corridor")
        for i, command in enumerate(script):
            if i == 150:
                replay.set_door("room2", False)
            if i >= taken:
                ra, rb = replay.step(command), restored.step(command)
                assert ra == rb, f"diverged at step {i} after restoring step {taken}"
            else:
                replay.step(command)
            if i == 300:
                replay.set_door("room2", True)
                if i >= taken:
                    restored.set_door("room2", True)
        assert restored.pose() == original.pose()
        assert restored.ground_truth() == original.ground_truth()


def test_a_snapshot_carries_the_held_object_doors_and_belief(office: World) -> None:
    sim = Simulator(office, seed=3, start="room1")
    sim.set_door("room4", False)
    # Drive from room1's start towards parcel1 and grip it.
    while not sim.percept().object_in_reach:
        x, y = sim.pose().x, sim.pose().y
        assert sim.step_count < 400
        turn = 0.3 if (1120 - y) * 1.0 > (520 - x) * 0.3 else -0.3
        sim.step(MotorCommand(0.5 - turn, 0.5 + turn))
    assert sim.step(MotorCommand(0, 0, GripperAction.GRIP)).grip
    snap = json.loads(json.dumps(sim.snapshot()))
    restored = Simulator.restore(office, snap)
    assert restored.ground_truth() == sim.ground_truth()
    assert restored.percept() == sim.percept()
    assert restored.door_open("room4") is False
    assert restored.percept().believed_room == "room1"
    for _ in range(50):
        assert restored.step(MotorCommand(-0.6, 0.2)) == sim.step(MotorCommand(-0.6, 0.2))
    assert restored.ground_truth().holding == "parcel1"
