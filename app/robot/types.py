"""The simulator's values: its configuration, poses, ground truth and step results.

Plain data shared by the office's parts (physics, sensing, snapshots) and by their
callers; nothing here touches pymunk.  Units: mm, mm/s, radians, grams; seconds for
physics time, steps for everything the robot's software sees.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from app.core.percept import Percept
from app.robot.camera import CameraModel
from app.robot.khepera import KHEPERA_II, RobotSpec
from app.robot.localisation import TrackerConfig
from app.robot.sensors import IrModel, LightModel
from app.robot.vision import VisionConfig

PARCEL_SPOT_TOLERANCE = 30.0
"""An object whose centre is this close (mm) to a room's object spot "lies at the spot"."""


@dataclass(frozen=True, slots=True)
class SimConfig:
    """How the simulator runs.

    ``step_seconds`` is one control step (64 ms); ``substeps`` fixed physics steps
    make one control step.  ``noise`` scales every sensor's noise (0 = exact
    readings).  ``light`` and ``camera`` switch those sensors (and vision and the
    tracker's input) off for IR-only runs.
    """

    step_seconds: float = 0.064
    substeps: int = 16
    noise: float = 1.0
    light: bool = True
    camera: bool = True
    robot: RobotSpec = KHEPERA_II
    ir_model: IrModel = field(default_factory=IrModel)
    light_model: LightModel = field(default_factory=LightModel)
    camera_model: CameraModel = field(default_factory=CameraModel)
    vision: VisionConfig = field(default_factory=VisionConfig)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    wall_radius: float = 2.0
    """Half the thickness (mm) of walls and doors."""
    object_mass: float = 10.0
    """Mass (g) of each deliverable object."""
    floor_deceleration: float = 500.0
    """How fast (mm/s²) the floor's friction stops a sliding object."""
    drive_force: float = 5.0e6
    """Largest force (g·mm/s²) the wheels exert; enough to reach top speed in one sub-step."""
    trail_length: int = 20000
    """How many past positions the trail keeps."""
    hash_cell: float = 200.0
    """Cell size (mm) of pymunk's spatial hash, which finds the contacts."""
    hash_cells: int = 100
    """Least number of cells of the spatial hash (more: fewer false pairs, slower to clear)."""
    solver_iterations: int = 20
    """pymunk's solver iterations a sub-step."""


@dataclass(frozen=True, slots=True)
class Pose:
    """Position (mm) and heading (radians, counter-clockwise from +x)."""

    x: float
    y: float
    heading: float


@dataclass(frozen=True, slots=True)
class ObjectTruth:
    """Where an object really is: position (mm), region name (or ``None``), whether held."""

    name: str
    x: float
    y: float
    region: str | None
    held: bool


@dataclass(frozen=True, slots=True)
class GroundTruth:
    """The true state, for display and metrics only (never for the robot's software).

    ``energy`` is Σ over steps of ``|left| + |right|`` (commanded wheel fractions after
    clipping); ``collisions`` counts the times the robot came into contact with a wall
    or closed door (or, in a fleet, another robot).  ``objects`` and ``doors`` are the
    shared office's; the rest is this robot's.
    """

    step: int
    pose: Pose
    region: str | None
    objects: tuple[ObjectTruth, ...]
    holding: str | None
    doors: Mapping[str, bool]
    energy: float
    collisions: int
    believed_room: str | None


@dataclass(frozen=True, slots=True)
class StepResult:
    """What one step produced.

    ``grip`` is ``True``/``False`` when the command asked to grip or release and it
    succeeded or failed, ``None`` when it asked nothing.  ``bumped`` is whether the
    robot hit a wall, closed door or (in a fleet) another robot during this step.
    """

    step: int
    percept: Percept
    grip: bool | None
    bumped: bool


class ParcelError(ValueError):
    """A parcel action that cannot be done: unknown room or object, or the robot holds it."""


def robot_seed(seed: int, index: int) -> int | list[int]:
    """The seed of the noise generator of robot number ``index`` (0-based) of an office.

    The first robot uses ``seed`` itself, so a one-robot office is the classic
    single-robot simulator bit for bit; robot ``k > 0`` uses ``[seed, k]``.
    """
    return int(seed) if index == 0 else [int(seed), int(index)]
