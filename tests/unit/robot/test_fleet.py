"""Several robots in one office: world file, physics between robots, sensors, snapshots."""

from __future__ import annotations

import asyncio
import hashlib
import json
import math
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from app.core.percept import MotorCommand
from app.robot import (
    Pose,
    RobotBody,
    Simulator,
    World,
    WorldError,
    parse_world,
    render_png,
    world_data,
)
from app.robot.driver import ModuleSession, run_module
from app.robot.fleet import Fleet
from app.robot.world import RobotPlacement

RADIUS = 35.0
GO = MotorCommand(1.0, 1.0)


def _script(n: int, phase: int = 0) -> list[MotorCommand]:
    """Open-loop wheel speeds that wander, scrape walls and turn."""
    pattern = [(1.0, 1.0), (1.0, 0.6), (-0.4, 0.9), (1.0, 0.95), (0.7, -0.7), (1.0, 1.0)]
    return [MotorCommand(*pattern[((i + phase) // 23) % len(pattern)]) for i in range(n)]


def _gap(fleet: Fleet, a: str = "r1", b: str = "r2") -> float:
    pa, pb = fleet.pose(a), fleet.pose(b)
    return math.hypot(pa.x - pb.x, pa.y - pb.y)


# --- the world file's robots section ----------------------------------------------------


def test_a_world_without_robots_has_one_robot_r1_in_the_corridor(office: World) -> None:
    assert office.robots == (RobotPlacement("r1", "corridor"),)
    fleet = Fleet(office, seed=1)
    assert fleet.robot_ids == ("r1",)
    assert fleet.pose("r1") == Pose(750.0, 650.0, 0.0)


def test_the_world_file_places_n_robots_in_order() -> None:
    data = world_data()
    data["robots"] = [
        {"id": "r1", "start": "corridor_west"},
        {"id": "r2", "start": "corridor_east"},
        {"id": "r3", "start": "room1"},
    ]
    world = parse_world(data, source="office.json")
    fleet = Fleet(world, seed=1)
    assert fleet.robot_ids == ("r1", "r2", "r3")
    assert [fleet.pose(r).x for r in fleet.robot_ids] == [80.0, 1420.0, 300.0]
    assert fleet.percept("r3").believed_room == "room1"


def _with_robots(robots: Any, **starts: Any) -> dict[str, Any]:
    data = world_data()
    data["starts"].update(starts)
    data["robots"] = robots
    return data


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (
            _with_robots([{"id": "r1", "start": "corridor"}, {"id": "r1", "start": "room1"}]),
            "robots[1] 'r1': id used twice (robots[0] has it)",
        ),
        (
            _with_robots([{"id": "r1", "start": "corridor"}, {"id": "r2", "start": "lobby"}]),
            "robots[1] 'r2': unknown start 'lobby'",
        ),
        (
            _with_robots(
                [{"id": "r1", "start": "corridor"}, {"id": "r2", "start": "next_to_r1"}],
                next_to_r1={"at": [820, 650], "heading": 0.0},
            ),
            "robots[1] 'r2': start overlaps robots[0] 'r1' (centres 70 mm apart, need 80 mm)",
        ),
        (
            _with_robots([{"id": "r1", "start": "corridor"}, {"id": "r2", "start": "corridor"}]),
            "robots[1] 'r2': start overlaps robots[0] 'r1'",
        ),
        (_with_robots([]), "robots: must be a non-empty list"),
        (_with_robots([{"start": "corridor"}]), "robots[0]: missing field 'id'"),
    ],
)
def test_bad_robots_sections_are_refused_naming_the_entry(
    data: dict[str, Any], message: str
) -> None:
    with pytest.raises(WorldError) as info:
        parse_world(data, source="office.json")
    assert str(info.value).startswith(f"office.json: {message}")


def test_a_fleet_given_overlapping_or_unknown_starts_is_refused(office: World) -> None:
    with pytest.raises(WorldError, match=r"robots\[1\] 'r2': start overlaps"):
        Fleet(office, robots={"r1": "corridor", "r2": Pose(790.0, 650.0, 0.0)})
    with pytest.raises(WorldError, match=r"robots\[0\] 'r1': unknown start 'roof'"):
        Fleet(office, robots={"r1": "roof"})


# --- robots meet each other -------------------------------------------------------------


def test_two_robots_driving_head_on_are_stopped_by_physics_and_see_each_other(
    office: World,
) -> None:
    fleet = Fleet(office, seed=3, robots={"r1": "corridor", "r2": "corridor_east"})
    gaps: list[float] = []
    front: list[float] = []
    for _ in range(150):
        results = fleet.step({"r1": GO, "r2": GO})
        gaps.append(_gap(fleet))
        ir = results["r1"].percept.ir
        front.append(max(ir[2], ir[3]))
    assert min(gaps) >= 2 * RADIUS - 0.5  # never overlap
    assert gaps[-1] == pytest.approx(2 * RADIUS, abs=0.5)  # pressed together, still
    # Front IR as the other approaches: quiet far away, rising, then about 1000 in contact.
    far = [f for f, g in zip(front, gaps, strict=True) if g > 2 * RADIUS + 70]
    assert max(far) < 40
    near = [f for f, g in zip(front, gaps, strict=True) if 2 * RADIUS + 10 < g < 2 * RADIUS + 40]
    assert near == sorted(near) and len(near) == 3  # rising step by step as it closes in
    assert min(near) > 50
    assert min(front[-50:]) > 850
    truth = fleet.ground_truth()
    assert truth["r1"].collisions >= 1 and truth["r2"].collisions >= 1
    assert truth["r1"].pose.y == pytest.approx(650.0, abs=1.0)  # stopped, not pushed aside


def test_a_robot_pushes_a_still_robot_only_by_contact(office: World) -> None:
    fleet = Fleet(office, seed=3, robots={"r1": "corridor", "r2": Pose(900.0, 650.0, 0.0)})
    for _ in range(60):
        fleet.step({"r1": GO})  # r2 has no command: it holds its wheels still
    # The drive's bounded force pushes against r2's held wheels; neither passes through.
    assert _gap(fleet) >= 2 * RADIUS - 0.5
    assert fleet.pose("r1").x < fleet.pose("r2").x


def test_the_camera_sees_another_robot_as_grey_never_as_a_door(office: World) -> None:
    # r1 faces room4's yellow door (x 820..980 on y = 500) from 220 mm away.
    facing = Pose(900.0, 720.0, -math.pi / 2)
    alone = Fleet(office, seed=2, robots={"r1": facing})
    assert any(s.colour == "yellow" and s.width > 0.6 for s in alone.percept("r1").doors)

    # r2 stands right in front of r1, hiding the door: no door of any colour, no black.
    blocked = Fleet(office, seed=2, robots={"r1": facing, "r2": Pose(900.0, 635.0, 0.0)})
    assert blocked.percept("r1").doors == ()
    hsv = cv2.cvtColor(blocked.robot("r1").camera_image(), cv2.COLOR_BGR2HSV)
    middle = hsv[:, 30:50]
    assert middle[..., 1].max() < 60  # unsaturated: below every door-colour threshold
    assert middle[12:18, :, 2].min() > 90  # and far brighter than a closed door

    # Further off, r2 covers only the middle: the door shows beside it, never where it is.
    partly = Fleet(office, seed=2, robots={"r1": facing, "r2": Pose(900.0, 600.0, 0.0)})
    doors = partly.percept("r1").doors
    assert doors and all(s.colour == "yellow" for s in doors)
    assert all(abs(s.bearing) > 0.25 for s in doors)  # r2 is at bearing 0, ±0.3 wide


def test_the_ir_ray_casts_hit_another_robot_from_behind_too(office: World) -> None:
    fleet = Fleet(
        office,
        seed=4,
        robots={"r1": Pose(700.0, 650.0, 0.0), "r2": Pose(700.0 - 2 * RADIUS - 15.0, 650.0, 0.0)},
    )
    ir = fleet.percept("r1").ir
    assert min(ir[6], ir[7]) > 400  # back sensors: r2 is 15 mm behind
    assert max(ir[1:5]) < 40  # nothing in front


def test_one_robot_of_a_fleet_runs_a_module_through_the_simulator_interface(
    office: World,
) -> None:
    fleet = Fleet(office, seed=1, robots={"r1": "corridor", "r2": "room3"})
    r1 = fleet.robot("r1")
    run = run_module(r1, "go_to_room", {"room": "room2"}, budget=800)
    assert run.succeeded
    assert r1.ground_truth().region == "room2"
    assert fleet.step_count == run.steps == r1.step_count
    assert fleet.pose("r2") == Pose(300.0, 250.0, 0.0)  # the other held still
    assert fleet.ground_truth()["r2"].energy == 0.0


# --- determinism and snapshots ----------------------------------------------------------


def _drive_pair(fleet: Fleet, n: int, start: int = 0) -> list[dict[str, Any]]:
    a, b = _script(start + n), _script(start + n, phase=40)
    out = []
    for i in range(start, start + n):
        out.append(fleet.step({"r1": a[i], "r2": b[i]}))
    return out


def test_same_seed_gives_the_same_fleet_after_1000_steps(office: World) -> None:
    starts: dict[str, str | Pose] = {"r1": "corridor", "r2": "corridor_east"}
    one = Fleet(office, seed=9, robots=starts)
    two = Fleet(office, seed=9, robots=starts)
    ra, rb = _drive_pair(one, 1000), _drive_pair(two, 1000)
    assert ra == rb
    assert [one.pose(r) for r in one.robot_ids] == [two.pose(r) for r in two.robot_ids]
    assert one.ground_truth() == two.ground_truth()
    # Each robot has its own noise stream: the same reading twice would be a shared one.
    still = Fleet(office, seed=9, robots={"r1": "room1", "r2": "room4"})
    p1, p2 = still.percept("r1"), still.percept("r2")
    assert p1.ir != p2.ir
    other_seed = Fleet(office, seed=10, robots=starts).percept("r2").ir
    assert other_seed != Fleet(office, seed=9, robots=starts).percept("r2").ir


def test_a_one_robot_fleet_is_exactly_the_single_robot_simulator(office: World) -> None:
    sim = Simulator(office, seed=11, start="room2")
    fleet = Fleet(office, seed=11, robots={"r1": "room2"})
    for command in _script(400):
        assert sim.step(command) == fleet.step({"r1": command})["r1"]
    assert sim.pose() == fleet.pose("r1")


def test_restoring_a_fleet_snapshot_continues_exactly(office: World) -> None:
    starts: dict[str, str | Pose] = {"r1": "corridor", "r2": "corridor_east"}
    original = Fleet(office, seed=5, robots=starts)
    # Head-on until they press together (cached robot-robot contacts), then wander.
    for _ in range(60):
        original.step({"r1": GO, "r2": GO})
    assert _gap(original) < 2 * RADIUS + 0.5
    original.set_door("room2", False)
    parcel = original.place_parcel("room1")
    text = json.dumps(original.snapshot())
    restored = Fleet.restore(office, json.loads(text))
    assert restored.robot_ids == ("r1", "r2")
    assert restored.ground_truth() == original.ground_truth()
    ra = _drive_pair(original, 300, start=60)
    rb = _drive_pair(restored, 300, start=60)
    assert ra == rb
    assert restored.snapshot() == original.snapshot()
    assert parcel in restored.object_ids() and restored.door_open("room2") is False


def test_a_fleet_robot_is_saved_and_restored_with_its_fleet(office: World) -> None:
    fleet = Fleet(office, seed=5, robots={"r1": "corridor", "r2": "room1"})
    r1 = fleet.robot("r1")
    assert r1.snapshot() == fleet.snapshot()
    # One robot interface, two implementations: a fleet's robot is no simulator, and
    # only the whole fleet restores.
    assert isinstance(r1, RobotBody) and not isinstance(r1, Simulator)
    assert not hasattr(r1, "restore")
    with pytest.raises(ValueError, match="unknown snapshot format"):
        Simulator.restore(office, fleet.snapshot())


_RECORDED_POSE = Pose(1248.0029932437624, 902.4509984835313, -1.7963541147024262)
# The snapshot's digest moved when the tracker's odometry joined the snapshot (the pose,
# energy and collisions above did not), and again when the tracker's one-colour rule
# added its two fields (without them the digest is the one before, 7742252e…).
_RECORDED_SNAPSHOT = "db8f8039cdf910617a4f0ea6da7e109638668b3d4a32caa2a629800da8ba39ab"


def test_the_single_robot_simulator_gives_the_results_recorded_before_fleets(
    office: World,
) -> None:
    # Recorded with the single-robot simulator as it was before offices held fleets.
    sim = Simulator(office, seed=11, start="room2")
    for command in _script(1000):
        sim.step(command)
    assert sim.pose() == _RECORDED_POSE
    truth = sim.ground_truth()
    assert (truth.energy, truth.collisions) == (1713.8500000000013, 2)
    digest = hashlib.sha256(json.dumps(sim.snapshot(), sort_keys=True).encode()).hexdigest()
    assert digest == _RECORDED_SNAPSHOT


# --- several loops, one office ----------------------------------------------------------


async def test_asyncio_loops_share_the_office_in_lockstep_like_one_driver(
    office: World,
) -> None:
    starts: dict[str, str | Pose] = {"r1": "corridor", "r2": "room1"}
    plans = {"r1": ("go_to_room", {"room": "room4"}), "r2": ("navigate", {})}

    reference = Fleet(office, seed=6, robots=starts)
    sessions = {r: ModuleSession(reference.robot(r), *plans[r]) for r in reference.robot_ids}
    for _ in range(200):
        controls = {r: s.decide() for r, s in sessions.items()}
        results = reference.step({r: c.command for r, c in controls.items()})
        for r, s in sessions.items():
            s.apply(controls[r], results[r])

    shared = Fleet(office, seed=6, robots=starts)

    async def worker(robot_id: str, steps: int, pause_every: int) -> None:
        view = shared.robot(robot_id)
        session = ModuleSession(view, *plans[robot_id])
        for i in range(steps):
            control = session.decide()
            session.apply(control, await view.step_async(control.command))
            for _ in range(i % pause_every):  # loops run at different paces
                await asyncio.sleep(0)
        view.disengage()

    await asyncio.wait_for(asyncio.gather(worker("r1", 200, 3), worker("r2", 200, 5)), 30)
    assert shared.step_count == 200
    assert [shared.pose(r) for r in starts] == [reference.pose(r) for r in starts]

    # A parked (disengaged) robot never holds the others up.
    await asyncio.wait_for(worker("r1", 50, 2), 30)
    assert shared.step_count == 250
    assert shared.pose("r2") == reference.pose("r2")


# --- pictures ---------------------------------------------------------------------------


def test_the_picture_of_a_fleet_draws_every_robot_with_its_own_outline(
    office: World, tmp_path: Path
) -> None:
    fleet = Fleet(office, seed=1, robots={"r1": "corridor_west", "r2": "corridor_east"})
    for _ in range(30):
        fleet.step({"r1": GO, "r2": MotorCommand(1.0, 0.8)})
    img = cv2.imread(str(render_png(fleet.robot("r2"), tmp_path / "fleet.png")))
    assert img is not None

    def pixel(x: float, y: float) -> np.ndarray:
        value: np.ndarray = img[round(690 - 20 - y * 0.5), round(20 + x * 0.5)].astype(int)
        return value

    outlines = []
    for robot_id in fleet.robot_ids:
        pose = fleet.pose(robot_id)
        assert pixel(pose.x - 20 * math.cos(pose.heading), pose.y).min() > 200  # white body
        outlines.append(pixel(pose.x, pose.y - RADIUS))  # the rim below the centre
    assert np.abs(outlines[0] - outlines[1]).max() > 60  # two different outline colours
    trail = fleet.robot("r1").trail
    assert len(trail) == 31 and trail[0] == (80.0, 650.0)
