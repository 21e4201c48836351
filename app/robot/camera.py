"""The forward colour camera: a small BGR image rendered by ray casting.

One ray per image column, from the camera (at the robot's centre) through the
column's centre on a pin-hole image plane.  Each column shows the colour of the
nearest wall, door or other robot, as a vertical band whose height is
``focal·surface_height/z`` pixels for a surface ``z`` mm away (perpendicular
distance, so straight walls look straight), centred on the horizon; above it is
ceiling, below it floor.  Another robot is a disc that hides whatever is behind it
in the columns it covers (it is close whenever it matters, so it fills them).
Objects on the floor are below the camera's view and are not drawn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from app.robot.colours import CEILING, FLOOR
from app.robot.sensors import FloatArray, Segments, cast_discs, cast_segments

Image = npt.NDArray[np.uint8]


@dataclass(frozen=True, slots=True)
class CameraModel:
    """Camera geometry and noise.

    ``width`` × ``height`` pixels, horizontal field of view ``fov`` (radians),
    surfaces ``surface_height`` mm tall as the camera sees them, pixel noise with
    standard deviation ``noise_sd`` (0..255 levels) per channel.
    """

    width: int = 80
    height: int = 30
    fov: float = math.radians(60.0)
    surface_height: float = 80.0
    noise_sd: float = 4.0

    @property
    def focal(self) -> float:
        """Focal length in pixels."""
        return (self.width / 2.0) / math.tan(self.fov / 2.0)

    def column_angles(self) -> FloatArray:
        """Each column's ray angle relative to the heading (radians, + = left); column 0 is left."""
        offsets = self.width / 2.0 - (np.arange(self.width, dtype=np.float64) + 0.5)
        result: FloatArray = np.arctan(offsets / self.focal)
        return result

    def bearing_of(self, x: float) -> float:
        """The bearing (radians, + = left) of image x ``x`` (pixels from the left edge)."""
        return math.atan((self.width / 2.0 - x) / self.focal)


class CameraRenderer:
    """Renders :class:`CameraModel` images; keeps the per-column constants between frames."""

    def __init__(self, model: CameraModel) -> None:
        self.model = model
        self.column_angles = model.column_angles()
        """Each column's ray angle relative to the heading (radians, + = left)."""
        self.column_cos = np.cos(self.column_angles)
        rows = np.arange(model.height, dtype=np.float64) + 0.5 - model.height / 2.0
        self.row_offset: FloatArray = np.abs(rows)
        """Each row's distance (pixels) from the horizon."""
        ceiling = np.asarray(CEILING, dtype=np.float64)
        floor = np.asarray(FLOOR, dtype=np.float64)
        upper = rows[:, None] < 0.0
        self.background_rows: FloatArray = np.where(upper, ceiling, floor)
        """Each row's colour where no surface is seen (ceiling above the horizon, floor below)."""
        self._background = np.broadcast_to(
            self.background_rows[:, None, :], (model.height, model.width, 3)
        ).copy()

    def render(
        self,
        x: float,
        y: float,
        heading: float,
        segs: Segments,
        colours: FloatArray,
        *,
        discs: tuple[FloatArray, FloatArray, FloatArray] | None = None,
        disc_colour: FloatArray | None = None,
    ) -> Image:
        """The image seen from ``(x, y)`` (mm) facing ``heading`` (radians).

        ``colours`` is an ``(S, 3)`` BGR array, one row per segment of ``segs``.
        ``discs`` are upright cylinders ``(cx, cy, r)`` (mm; other robots) drawn in
        ``disc_colour`` (BGR) where they are nearer than any segment.  Surfaces are
        shaded by the angle they are seen at (a wall seen edge-on is up to a quarter
        darker), which changes brightness but not hue.
        """
        m = self.model
        angles = heading + self.column_angles
        dx = np.cos(angles)
        dy = np.sin(angles)
        ox = np.full(m.width, x)
        oy = np.full(m.width, y)
        dist, idx = cast_segments(ox, oy, dx, dy, segs)
        hit = idx >= 0
        z = np.where(hit, dist * self.column_cos, np.inf)
        band = m.focal * m.surface_height / np.maximum(z, 1.0)
        sx = segs.bx - segs.ax
        sy = segs.by - segs.ay
        safe_idx = np.where(hit, idx, 0)
        seg_len = np.hypot(sx, sy)[safe_idx]
        # |sin| of the angle between the ray and the segment = how square-on it is seen.
        square_on = np.abs(dx * sy[safe_idx] - dy * sx[safe_idx]) / seg_len
        shade = 0.75 + 0.25 * square_on
        col_colour = colours[safe_idx] * shade[:, None]
        if discs is not None and discs[0].shape[0] > 0 and disc_colour is not None:
            cx, cy, r = discs
            disc_d = cast_discs(ox, oy, dx, dy, cx, cy, r)
            nearer = disc_d < dist
            if np.any(nearer):
                hit = hit | nearer
                z = np.where(nearer, disc_d * self.column_cos, z)
                band = m.focal * m.surface_height / np.maximum(z, 1.0)
                # A cylinder is seen square-on where the ray meets its surface head-on.
                along = np.where(nearer, disc_d, 0.0)  # finite everywhere: no inf - inf
                hx = x + dx * along
                hy = y + dy * along
                dist_c = np.hypot(hx[:, None] - cx[None, :], hy[:, None] - cy[None, :])
                near = np.argmin(np.abs(dist_c - r[None, :]), axis=1)
                nx = (hx - cx[near]) / r[near]
                ny = (hy - cy[near]) / r[near]
                facing = np.where(nearer, np.abs(dx * nx + dy * ny), 1.0)
                disc_rows = disc_colour[None, :] * (0.75 + 0.25 * facing)[:, None]
                col_colour = np.where(nearer[:, None], disc_rows, col_colour)
        in_band = (self.row_offset[:, None] < band[None, :] / 2.0) & hit[None, :]
        img = np.where(in_band[..., None], col_colour[None, :, :], self._background)
        result: Image = np.clip(img + 0.5, 0.0, 255.0).astype(np.uint8)
        return result
