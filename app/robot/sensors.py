"""Vectorised ray casting and the IR and light sensor models.

All geometry is 2-D, in mm, on numpy arrays: one call casts every ray of a sensor
against every segment and disc at once, which keeps a full sensor sweep to a
handful of array operations.  Nothing here knows about pymunk; the simulator hands
in the current segments and discs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from app.core.percept import IR_MAX

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

_EPS = 1e-9


@dataclass(frozen=True, slots=True)
class Segments:
    """Line segments from ``(ax, ay)`` to ``(bx, by)`` (mm), one entry per segment."""

    ax: FloatArray
    ay: FloatArray
    bx: FloatArray
    by: FloatArray

    @staticmethod
    def from_points(points: list[tuple[float, float, float, float]]) -> Segments:
        """Build from ``(ax, ay, bx, by)`` tuples."""
        arr = np.asarray(points, dtype=np.float64).reshape(-1, 4)
        return Segments(arr[:, 0].copy(), arr[:, 1].copy(), arr[:, 2].copy(), arr[:, 3].copy())

    def __len__(self) -> int:
        return int(self.ax.shape[0])


def cast_segments(
    ox: FloatArray, oy: FloatArray, dx: FloatArray, dy: FloatArray, segs: Segments
) -> tuple[FloatArray, IntArray]:
    """Cast rays from ``(ox, oy)`` along unit directions ``(dx, dy)`` against ``segs``.

    Returns, per ray, the distance (mm) to the nearest segment hit (``inf`` when none)
    and that segment's index (``-1`` when none).  Rays start at their origin; a
    segment behind the origin is not hit.
    """
    n = ox.shape[0]
    if len(segs) == 0:
        return np.full(n, np.inf), np.full(n, -1, dtype=np.int64)
    sx = (segs.bx - segs.ax)[None, :]
    sy = (segs.by - segs.ay)[None, :]
    qx = segs.ax[None, :] - ox[:, None]
    qy = segs.ay[None, :] - oy[:, None]
    rx = dx[:, None]
    ry = dy[:, None]
    denom = rx * sy - ry * sx
    parallel = np.abs(denom) < _EPS
    safe = np.where(parallel, 1.0, denom)
    t = (qx * sy - qy * sx) / safe
    u = (qx * ry - qy * rx) / safe
    hit = (~parallel) & (t >= 0.0) & (u >= 0.0) & (u <= 1.0)
    t = np.where(hit, t, np.inf)
    idx = np.argmin(t, axis=1)
    dist = t[np.arange(n), idx]
    return dist, np.where(np.isfinite(dist), idx, -1).astype(np.int64)


def cast_discs(
    ox: FloatArray,
    oy: FloatArray,
    dx: FloatArray,
    dy: FloatArray,
    cx: FloatArray,
    cy: FloatArray,
    r: FloatArray,
) -> FloatArray:
    """Distance (mm) along each ray to the nearest disc ``(cx, cy, r)``; ``inf`` when none.

    A ray starting inside a disc hits it at distance 0.
    """
    n = ox.shape[0]
    if cx.shape[0] == 0:
        return np.full(n, np.inf)
    px = cx[None, :] - ox[:, None]
    py = cy[None, :] - oy[:, None]
    along = px * dx[:, None] + py * dy[:, None]
    perp2 = px * px + py * py - along * along
    r2 = (r * r)[None, :]
    inside = px * px + py * py <= r2
    half = np.sqrt(np.maximum(r2 - perp2, 0.0))
    t = along - half
    hit = (perp2 <= r2) & (t >= 0.0)
    t = np.where(inside, 0.0, np.where(hit, t, np.inf))
    result: FloatArray = t.min(axis=1)
    return result


def blocked(
    px: FloatArray, py: FloatArray, qx: FloatArray, qy: FloatArray, segs: Segments
) -> npt.NDArray[np.bool_]:
    """Whether the straight line from each ``p`` to its ``q`` crosses any segment."""
    if len(segs) == 0:
        return np.zeros(px.shape[0], dtype=bool)
    ex = (qx - px)[:, None]
    ey = (qy - py)[:, None]
    sx = (segs.bx - segs.ax)[None, :]
    sy = (segs.by - segs.ay)[None, :]
    wx = segs.ax[None, :] - px[:, None]
    wy = segs.ay[None, :] - py[:, None]
    denom = ex * sy - ey * sx
    parallel = np.abs(denom) < _EPS
    safe = np.where(parallel, 1.0, denom)
    t = (wx * sy - wy * sx) / safe
    u = (wx * ey - wy * ex) / safe
    cross = (~parallel) & (t > 0.0) & (t < 1.0) & (u >= 0.0) & (u <= 1.0)
    result: npt.NDArray[np.bool_] = np.any(cross, axis=1)
    return result


def ir_beam_distances(
    x: float,
    y: float,
    heading: float,
    sensor_angles: FloatArray,
    radius: float,
    wall_radius: float,
    offsets: FloatArray,
    blockers: Segments,
    discs: FloatArray,
) -> FloatArray:
    """Distance (mm) along every ray of every IR beam to what it meets, ``(sensors, rays)``.

    Each sensor sits on the rim at its angle and casts one ray per entry of ``offsets``
    (angles off its axis) against ``blockers`` (walls and closed doors, measured to their
    surface: ``wall_radius`` less) and ``discs`` ``(D, 3)`` (objects on the floor, other
    robots).  Negative distances (the sensor pressed into a surface) read as 0.
    """
    sdir = heading + sensor_angles
    sx = x + radius * np.cos(sdir)
    sy = y + radius * np.sin(sdir)
    rays = (sdir[:, None] + offsets[None, :]).ravel()
    ox = np.repeat(sx, offsets.shape[0])
    oy = np.repeat(sy, offsets.shape[0])
    dx, dy = np.cos(rays), np.sin(rays)
    dist, _ = cast_segments(ox, oy, dx, dy, blockers)
    dist = dist - wall_radius
    if discs.shape[0]:
        dist = np.minimum(dist, cast_discs(ox, oy, dx, dy, discs[:, 0], discs[:, 1], discs[:, 2]))
    result: FloatArray = np.maximum(dist, 0.0).reshape(sensor_angles.shape[0], offsets.shape[0])
    return result


@dataclass(frozen=True, slots=True)
class IrModel:
    """Khepera II-like IR response.

    A reading is ``1000·(1 − d/range)²`` for an obstacle ``d`` mm from the sensor
    (about 1000 at contact, 0 at ``range`` and beyond), plus Gaussian noise with
    standard deviation ``noise_floor + noise_rel·reading``, clipped to 0..1023.  A
    sensor's beam has a width: it casts ``beam_rays`` rays spread over
    ``±beam_half_width`` and reads the strongest weighted ray, so an obstacle's edge
    off the axis (a door post's end met end-on) is sensed, not only what lies on it.
    """

    range: float = 60.0
    peak: float = 1000.0
    noise_floor: float = 4.0
    noise_rel: float = 0.02
    beam_rays: int = 1
    """Rays a sensor casts, spread evenly over its beam (1: a single ray along its axis).
    One ray measured best with the modules' present IR thresholds (docs/PERFORMANCE.md,
    "IR beam width"): wider beams made four robots deliver fewer random pairs."""
    beam_half_width: float = 0.0
    """Half the beam's opening angle (radians): the outer rays' angle off the axis."""
    beam_edge_weight: float = 1.0
    """The outermost rays' share of a reading (1: the nearest obstacle in the beam counts
    whole; in between, a ray at angle φ off the axis weighs ``1 − (1 − w)·(φ/half)²``)."""

    def beam_offsets(self) -> FloatArray:
        """Each ray's angle (radians) off its sensor's axis."""
        if self.beam_rays <= 1:
            return np.zeros(1, dtype=np.float64)
        result: FloatArray = np.linspace(
            -self.beam_half_width, self.beam_half_width, self.beam_rays
        )
        return result

    def beam_weights(self) -> FloatArray:
        """Each ray's weight (1 on the axis, ``beam_edge_weight`` at the beam's edge)."""
        offsets = self.beam_offsets()
        if self.beam_rays <= 1 or self.beam_half_width <= 0.0:
            return np.ones(offsets.shape[0], dtype=np.float64)
        rel = offsets / self.beam_half_width
        result: FloatArray = 1.0 - (1.0 - self.beam_edge_weight) * (rel * rel)
        return result

    def ideal(self, distance: FloatArray) -> FloatArray:
        """Noise-free readings for obstacle distances (mm); ``inf`` means nothing in range."""
        frac = np.clip(1.0 - distance / self.range, 0.0, 1.0)
        result: FloatArray = self.peak * frac * frac
        return result

    def beam_ideal(self, distance: FloatArray) -> FloatArray:
        """Noise-free readings of sensors from their rays' distances ``(sensors, rays)``.

        Each ray's reading times its weight; the sensor reads the largest (with equal
        weights: the nearest obstacle anywhere in its beam).
        """
        weighted = self.ideal(distance) * self.beam_weights()[None, :]
        result: FloatArray = weighted.max(axis=1)
        return result

    def read(self, distance: FloatArray, rng: np.random.Generator, noise: float) -> FloatArray:
        """Readings 0..1023 with noise scaled by ``noise`` (0 = exact)."""
        return self.with_noise(distance, rng.standard_normal((distance.shape[0],)), noise)

    def with_noise(self, distance: FloatArray, normal: FloatArray, noise: float) -> FloatArray:
        """:meth:`read` with its standard-normal draws given (one per reading).

        ``distance`` is one per sensor, or ``(sensors, rays)`` for the rays of each beam.
        """
        ideal = self.beam_ideal(distance) if distance.ndim == 2 else self.ideal(distance)
        sigma = (self.noise_floor + self.noise_rel * ideal) * noise
        noisy = ideal + normal * sigma
        result: FloatArray = np.clip(noisy, 0.0, IR_MAX)
        return result


@dataclass(frozen=True, slots=True)
class LightModel:
    """Light-sensor response to lamps over the floor.

    Each visible lamp adds ``peak·intensity·response(θ)/(1 + (r/falloff)²)``, where
    ``r`` (mm) is the horizontal distance from the sensor to the lamp and θ the angle
    between the sensor's direction and the direction to the lamp;
    ``response(θ) = ((1 + cos θ)/2)²`` (1 facing it, 0.25 side-on, 0 facing away).
    A lamp is invisible when a wall or closed door lies on the line to it.  Readings
    add ``ambient`` and Gaussian noise (``noise_floor + noise_rel·reading``), clipped
    to 0..1023.
    """

    peak: float = 1000.0
    falloff: float = 250.0
    ambient: float = 20.0
    noise_floor: float = 3.0
    noise_rel: float = 0.01

    def ideal(
        self,
        sx: FloatArray,
        sy: FloatArray,
        sdir: FloatArray,
        lights: FloatArray,
        occluders: Segments,
    ) -> FloatArray:
        """Noise-free readings for sensors at ``(sx, sy)`` facing ``sdir`` (radians).

        ``lights`` is an ``(L, 3)`` array of lamp ``x, y, intensity``.
        """
        n = sx.shape[0]
        if lights.shape[0] == 0:
            return np.full(n, self.ambient)
        lx = lights[None, :, 0]
        ly = lights[None, :, 1]
        vx = lx - sx[:, None]
        vy = ly - sy[:, None]
        r = np.hypot(vx, vy)
        cos_theta = (vx * np.cos(sdir)[:, None] + vy * np.sin(sdir)[:, None]) / np.maximum(r, 1.0)
        response = ((1.0 + cos_theta) / 2.0) ** 2
        falloff = 1.0 / (1.0 + (r / self.falloff) ** 2)
        pair_blocked = blocked(
            np.repeat(sx, lights.shape[0]),
            np.repeat(sy, lights.shape[0]),
            np.tile(lights[:, 0], n),
            np.tile(lights[:, 1], n),
            occluders,
        ).reshape(n, -1)
        contrib = self.peak * lights[None, :, 2] * response * falloff * ~pair_blocked
        result: FloatArray = self.ambient + contrib.sum(axis=1)
        return result

    def read(self, ideal: FloatArray, rng: np.random.Generator, noise: float) -> FloatArray:
        """Add noise scaled by ``noise`` (0 = exact) and clip to 0..1023."""
        return self.with_noise(ideal, rng.standard_normal((ideal.shape[0],)), noise)

    def with_noise(self, ideal: FloatArray, normal: FloatArray, noise: float) -> FloatArray:
        """:meth:`read` with its standard-normal draws given (one per reading)."""
        sigma = (self.noise_floor + self.noise_rel * ideal) * noise
        result: FloatArray = np.clip(ideal + normal * sigma, 0.0, IR_MAX)
        return result
