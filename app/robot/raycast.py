"""Every ray of one robot's step, cast in one compiled pass: IR, light and camera.

:func:`sense_rays` is the fast path of the sensor models in :mod:`app.robot.sensors`
and :mod:`app.robot.camera`, which stay as the readable numpy reference.  It computes
the same quantities with the same floating-point operations in the same order, so its
results equal theirs bit for bit (``tests/unit/robot/test_raycast.py`` checks it on
random scenes):

* the eight IR readings — each ray of each sensor's beam against the walls and
  closed doors (``blocks``), minus the walls' half thickness, and against the discs
  (objects on the floor, other robots); a sensor reads its strongest weighted ray;
* the light contributions — for each sensor and lamp, the lamp's reading unless a
  wall or closed door lies on the line between them (the caller adds them up with
  the ambient light, as :meth:`LightModel.ideal` does);
* the camera image — one ray a column against every wall and door (an open doorway
  shows its colour) and the other robots, drawn as a band of the surface's colour
  between ceiling and floor, plus the frame's pixel noise, written into ``image``.

Compiled with numba (a maintained package with wheels for every supported Python: no
compiler needed; compiled code is cached beside the module, so only the first run on
a machine pays the compile time).  The noise draws stay with the caller's numpy
generator, so the random stream is the same as the reference's.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from app.robot.sensors import FloatArray

SEGMENT_COLUMNS = 6
"""Columns of the segment table: ax, ay, bx − ax, by − ay, length, blocks (1.0 / 0.0)."""

_EPS = 1e-9
"""Parallel-ray tolerance, as in :func:`app.robot.sensors.cast_segments`."""


@njit(cache=True, nogil=True)
def _segment_hit(
    ox: float, oy: float, dx: float, dy: float, seg: FloatArray, k: int, best: float
) -> float:  # pragma: no cover - compiled
    """Distance along the ray to segment ``k`` if it is hit nearer than ``best``, else ``inf``.

    The arithmetic of :func:`app.robot.sensors.cast_segments`; a segment at ``best`` or
    farther cannot change the nearest hit (ties go to the first segment, as argmin's),
    so its second quotient is not worked out.
    """
    sx = seg[k, 2]
    sy = seg[k, 3]
    qx = seg[k, 0] - ox
    qy = seg[k, 1] - oy
    denom = dx * sy - dy * sx
    if abs(denom) < _EPS:
        return math.inf
    along = qx * sy - qy * sx
    # Opposite signs: the segment lies behind the ray's origin (the quotient is
    # negative; nothing here is small enough to underflow to -0), no need to divide.
    if along != 0.0 and (along < 0.0) != (denom < 0.0):
        return math.inf
    t = along / denom
    if not (t >= 0.0 and t < best):
        return math.inf
    u = (qx * dy - qy * dx) / denom
    if u >= 0.0 and u <= 1.0:
        return float(t)
    return math.inf


@njit(cache=True, nogil=True)
def _disc_hit(
    ox: float, oy: float, dx: float, dy: float, discs: FloatArray, k: int
) -> float:  # pragma: no cover - compiled
    """Distance along the ray to disc ``k`` (0 from inside, ``inf`` when it misses)."""
    px = discs[k, 0] - ox
    py = discs[k, 1] - oy
    along = px * dx + py * dy
    perp2 = px * px + py * py - along * along
    r2 = discs[k, 2] * discs[k, 2]
    if px * px + py * py <= r2:
        return 0.0
    half = math.sqrt(max(r2 - perp2, 0.0))
    t = along - half
    if perp2 <= r2 and t >= 0.0:
        return float(t)
    return math.inf


# Scalar parameters of sense_rays, by position in its ``params`` array.
P_RADIUS = 0
P_WALL_RADIUS = 1
P_LIGHT_PEAK = 2
P_LIGHT_FALLOFF = 3
P_LIGHT_AMBIENT = 4
P_LIGHT_NOISE_FLOOR = 5
P_LIGHT_NOISE_REL = 6
P_IR_RANGE = 7
P_IR_PEAK = 8
P_IR_NOISE_FLOOR = 9
P_IR_NOISE_REL = 10
P_NOISE = 11
P_READING_MAX = 12
P_BAND = 13
PARAMS = 14


@njit(cache=True, nogil=True)
def _pairwise_sum(row: FloatArray, n: int) -> float:  # pragma: no cover - compiled
    """numpy's pairwise summation of ``row[:n]`` (n ≤ 128), so sums equal ``row.sum()``."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += row[i]
        return float(res)
    r0, r1, r2, r3 = row[0], row[1], row[2], row[3]
    r4, r5, r6, r7 = row[4], row[5], row[6], row[7]
    i = 8
    while i < n - (n % 8):
        r0 += row[i]
        r1 += row[i + 1]
        r2 += row[i + 2]
        r3 += row[i + 3]
        r4 += row[i + 4]
        r5 += row[i + 5]
        r6 += row[i + 6]
        r7 += row[i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += row[i]
        i += 1
    return float(res)


MAX_LAMPS = 128
"""Most lamps :func:`sense_rays` sums (numpy's pairwise blocks beyond it are not mirrored)."""


@njit(cache=True, nogil=True)
def sense_rays(
    x: float,
    y: float,
    heading: float,
    params: FloatArray,
    sensor_angles: FloatArray,
    beam_offsets: FloatArray,
    beam_weights: FloatArray,
    seg: FloatArray,
    colours: FloatArray,
    discs: FloatArray,
    robots: FloatArray,
    lamps: FloatArray,
    cam_rel: FloatArray,
    cam_cos_rel: FloatArray,
    row_offset: FloatArray,
    background_levels: FloatArray,
    robot_colour: FloatArray,
    frame_noise: FloatArray,
    ir_normal: FloatArray,
    light_normal: FloatArray,
    with_light: bool,
    with_camera: bool,
    with_frame_noise: bool,
    ir_out: FloatArray,
    light_out: FloatArray,
    light_parts: FloatArray,
    columns: FloatArray,
    image: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """Cast every ray of one step for a robot at ``(x, y)`` facing ``heading``.

    ``seg`` is the ``(S, SEGMENT_COLUMNS)`` table of every wall and door (the camera
    sees them all; IR and light only those whose ``blocks`` column is 1), ``colours``
    their ``(S, 3)`` BGR colours.  ``discs`` ``(D, 3)`` are what the IR beams meet
    besides walls (objects on the floor, other robots), ``robots`` ``(R, 3)`` what the
    camera sees besides walls (other robots), ``lamps`` ``(L ≤ MAX_LAMPS, 3)`` the
    lamps' x, y and intensity; ``params`` the models' scalars (``P_*``);
    ``beam_offsets`` and ``beam_weights`` are each IR ray's angle off its sensor's axis and
    its weight (:meth:`IrModel.beam_offsets`, :meth:`IrModel.beam_weights`);
    ``background_levels`` ``(H, 3)`` each row's rounded level where no surface is seen.  The noise
    draws come in: ``ir_normal`` and ``light_normal`` (one standard normal a sensor)
    and ``frame_noise`` (the camera's noise frame, used when ``with_frame_noise``).
    Writes the eight IR readings into ``ir_out``, the eight light readings into
    ``light_out`` (``light_parts`` ``(8, L)`` and ``columns`` ``(W, 4)`` are scratch)
    and the camera frame into ``image`` (``H × W × 3`` uint8).
    """
    radius = params[P_RADIUS]
    noise = params[P_NOISE]
    top = params[P_READING_MAX]
    n_seg = seg.shape[0]
    n_lamps = lamps.shape[0]
    reach = params[P_IR_RANGE] + params[P_WALL_RADIUS]
    for i in range(sensor_angles.shape[0]):
        sdir = heading + sensor_angles[i]
        cs = math.cos(sdir)
        sn = math.sin(sdir)
        sx = x + radius * cs
        sy = y + radius * sn
        # IR: each ray of the beam to the nearest wall or closed door (to its surface),
        # object or robot; the sensor reads the strongest weighted ray (IrModel.beam_ideal).
        ideal = -math.inf
        for j in range(beam_offsets.shape[0]):
            rdir = sdir + beam_offsets[j]
            rc = math.cos(rdir)
            rs = math.sin(rdir)
            # A surface beyond the sensor's range reads 0 however far it is: the search
            # starts at the range, so farther segments are not worked out.
            best = reach
            for k in range(n_seg):
                if seg[k, 5] != 0.0:
                    t = _segment_hit(sx, sy, rc, rs, seg, k, best)
                    if t < best:
                        best = t
            if best >= reach:
                best = math.inf
            best = best - params[P_WALL_RADIUS]
            for k in range(discs.shape[0]):
                t = _disc_hit(sx, sy, rc, rs, discs, k)
                if t < best:
                    best = t
            frac = min(max(1.0 - max(best, 0.0) / params[P_IR_RANGE], 0.0), 1.0)
            ray_ideal = params[P_IR_PEAK] * frac * frac * beam_weights[j]
            if ray_ideal > ideal:
                ideal = ray_ideal
        # IrModel.with_noise
        sigma = (params[P_IR_NOISE_FLOOR] + params[P_IR_NOISE_REL] * ideal) * noise
        ir_out[i] = min(max(ideal + ir_normal[i] * sigma, 0.0), top)
        if not with_light:
            continue
        # LightModel.ideal: every lamp no wall or closed door hides.
        for j in range(n_lamps):
            vx = lamps[j, 0] - sx
            vy = lamps[j, 1] - sy
            r = math.hypot(vx, vy)
            cos_theta = (vx * cs + vy * sn) / max(r, 1.0)
            half = (1.0 + cos_theta) / 2.0
            response = half * half
            q = r / params[P_LIGHT_FALLOFF]
            falloff = 1.0 / (1.0 + q * q)
            shaded = False
            for k in range(n_seg):
                if seg[k, 5] == 0.0:
                    continue
                ex = seg[k, 2]
                ey = seg[k, 3]
                denom = vx * ey - vy * ex
                if abs(denom) < _EPS:
                    continue
                wx = seg[k, 0] - sx
                wy = seg[k, 1] - sy
                t = (wx * ey - wy * ex) / denom
                if not (t > 0.0 and t < 1.0):
                    continue
                u = (wx * vy - wy * vx) / denom
                if u >= 0.0 and u <= 1.0:
                    shaded = True
                    break
            value = params[P_LIGHT_PEAK] * lamps[j, 2] * response * falloff
            light_parts[i, j] = 0.0 * value if shaded else value
        # LightModel.with_noise
        ideal = params[P_LIGHT_AMBIENT] + _pairwise_sum(light_parts[i], n_lamps)
        sigma = (params[P_LIGHT_NOISE_FLOOR] + params[P_LIGHT_NOISE_REL] * ideal) * noise
        light_out[i] = min(max(ideal + light_normal[i] * sigma, 0.0), top)
    if not with_camera:
        return
    band_k = params[P_BAND]
    height = image.shape[0]
    width = image.shape[1]
    for c in range(width):
        angle = heading + cam_rel[c]
        dx = math.cos(angle)
        dy = math.sin(angle)
        dist = math.inf
        idx = -1
        for k in range(n_seg):
            t = _segment_hit(x, y, dx, dy, seg, k, dist)
            if t < dist:
                dist = t
                idx = k
        hit = idx >= 0
        z = dist * cam_cos_rel[c] if hit else math.inf
        safe = idx if hit else 0
        square_on = abs(dx * seg[safe, 3] - dy * seg[safe, 2]) / seg[safe, 4]
        shade = 0.75 + 0.25 * square_on
        b = colours[safe, 0] * shade
        g = colours[safe, 1] * shade
        rr = colours[safe, 2] * shade
        # Another robot nearer than any wall hides it (a mid-grey cylinder).
        disc_d = math.inf
        for k in range(robots.shape[0]):
            t = _disc_hit(x, y, dx, dy, robots, k)
            if t < disc_d:
                disc_d = t
        if disc_d < dist:
            hit = True
            z = disc_d * cam_cos_rel[c]
            hx = x + dx * disc_d
            hy = y + dy * disc_d
            near = 0
            gap = math.inf
            for k in range(robots.shape[0]):
                off = abs(math.hypot(hx - robots[k, 0], hy - robots[k, 1]) - robots[k, 2])
                if off < gap:
                    gap = off
                    near = k
            nx = (hx - robots[near, 0]) / robots[near, 2]
            ny = (hy - robots[near, 1]) / robots[near, 2]
            facing = 0.75 + 0.25 * abs(dx * nx + dy * ny)
            b = robot_colour[0] * facing
            g = robot_colour[1] * facing
            rr = robot_colour[2] * facing
        # The column: where its band ends and its surface's levels, rounded as
        # CameraRenderer rounds them (the background's are fixed).
        columns[c, 0] = (band_k / max(z, 1.0)) / 2.0 if hit else -1.0
        columns[c, 1] = math.floor(min(max(b + 0.5, 0.0), 255.0))
        columns[c, 2] = math.floor(min(max(g + 0.5, 0.0), 255.0))
        columns[c, 3] = math.floor(min(max(rr + 0.5, 0.0), 255.0))
    # The frame, row by row (the order the image and the noise lie in memory).
    for row in range(height):
        offset = row_offset[row]
        back0 = background_levels[row, 0]
        back1 = background_levels[row, 1]
        back2 = background_levels[row, 2]
        for c in range(width):
            if offset < columns[c, 0]:
                l0, l1, l2 = columns[c, 1], columns[c, 2], columns[c, 3]
            else:
                l0, l1, l2 = back0, back1, back2
            if with_frame_noise:
                l0 = math.floor(min(max(l0 + frame_noise[row, c, 0], 0.0), 255.0))
                l1 = math.floor(min(max(l1 + frame_noise[row, c, 1], 0.0), 255.0))
                l2 = math.floor(min(max(l2 + frame_noise[row, c, 2], 0.0), 255.0))
            image[row, c, 0] = l0
            image[row, c, 1] = l1
            image[row, c, 2] = l2
