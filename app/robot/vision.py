"""Door recognition in camera images with OpenCV.

The image is converted to HSV; each known door colour is a hue band with high
saturation and value, and a closed door is anything very dark.  Connected blobs of
one class that are big enough become :class:`DoorSighting` s with a bearing (from
the blob's horizontal centre) and an apparent width and height (fractions of the
image).  Walls, floor and ceiling are unsaturated and bright enough to fall in no
class.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import cv2
import numpy as np

from app.core.percept import BLACK, DoorSighting
from app.robot.camera import CameraModel, Image
from app.robot.colours import BGR, DOOR_COLOURS


@dataclass(frozen=True, slots=True)
class VisionConfig:
    """Thresholds, in OpenCV's HSV scale (hue 0..179, saturation and value 0..255)."""

    hue_tolerance: int = 12
    min_saturation: int = 110
    min_value: int = 80
    black_max_value: int = 55
    min_area: int = 6
    """Blobs with fewer pixels are noise, not doors."""
    min_height: int = 2
    """Blobs fewer rows tall are noise (a far door is still a few rows tall)."""


def _hue(bgr: BGR) -> int:
    pixel = np.array([[bgr]], dtype=np.uint8)
    return int(cv2.cvtColor(pixel, cv2.COLOR_BGR2HSV)[0, 0, 0])


class DoorDetector:
    """Finds door-coloured and black blobs in images from one camera model.

    ``palette`` maps colour names to BGR; the world's door colours must be in it.
    """

    def __init__(
        self,
        camera: CameraModel,
        palette: Mapping[str, BGR] = DOOR_COLOURS,
        config: VisionConfig | None = None,
    ) -> None:
        self.camera = camera
        self.config = config or VisionConfig()
        cfg = self.config
        self._bands: list[tuple[str, list[tuple[np.ndarray, np.ndarray]]]] = []
        for name, bgr in palette.items():
            h = _hue(bgr)
            lo, hi = h - cfg.hue_tolerance, h + cfg.hue_tolerance
            ranges: list[tuple[int, int]] = []
            # Hue is circular (red sits at both ends of 0..179), so split wrapping bands.
            if lo < 0:
                ranges += [(0, hi), (180 + lo, 179)]
            elif hi > 179:
                ranges += [(lo, 179), (0, hi - 180)]
            else:
                ranges.append((lo, hi))
            self._bands.append(
                (
                    name,
                    [
                        (
                            np.array([a, cfg.min_saturation, cfg.min_value], dtype=np.uint8),
                            np.array([b, 255, 255], dtype=np.uint8),
                        )
                        for a, b in ranges
                    ],
                )
            )
        self._black = (
            np.array([0, 0, 0], dtype=np.uint8),
            np.array([179, 255, cfg.black_max_value], dtype=np.uint8),
        )
        # Every door colour needs this saturation and value whatever its hue.
        self._coloured = (
            np.array([0, cfg.min_saturation, cfg.min_value], dtype=np.uint8),
            np.array([179, 255, 255], dtype=np.uint8),
        )
        shape = (camera.height, camera.width)
        self._hsv = np.zeros((*shape, 3), dtype=np.uint8)
        self._mask = np.zeros(shape, dtype=np.uint8)
        self._part = np.zeros(shape, dtype=np.uint8)
        self._hue = np.zeros(shape, dtype=np.uint8)
        self._classes = np.zeros(shape, dtype=np.uint8)
        # With at most eight colours, one look-up table gives every pixel's hue bands as
        # bits (a band's pixels are then those with its bit and enough saturation and
        # value): the same pixels as one inRange per band, in fewer OpenCV calls.
        self._bits: list[tuple[str, np.ndarray]] = []
        self._hue_bits = np.zeros((1, 256), dtype=np.uint8)
        if len(self._bands) <= 8:
            for k, (name, band_ranges) in enumerate(self._bands):
                for lo_hsv, hi_hsv in band_ranges:
                    self._hue_bits[0, int(lo_hsv[0]) : int(hi_hsv[0]) + 1] |= 1 << k
                self._bits.append((name, np.full(shape, 1 << k, dtype=np.uint8)))

    def detect(self, image: Image) -> tuple[DoorSighting, ...]:
        """Door sightings in a BGR image from this camera, largest (nearest) first."""
        if image.shape[:2] != self._mask.shape:
            return self._detect(image, cv2.cvtColor(image, cv2.COLOR_BGR2HSV), fresh=True)
        return self._detect(image, cv2.cvtColor(image, cv2.COLOR_BGR2HSV, dst=self._hsv))

    def _detect(
        self, image: Image, hsv: np.ndarray, *, fresh: bool = False
    ) -> tuple[DoorSighting, ...]:
        found: list[tuple[int, DoorSighting]] = []
        mask = None if fresh else self._mask
        part = None if fresh else self._part
        # Fewer saturated, bright pixels than a blob needs: no door colour can be seen,
        # so the hue bands need not be looked at (their blobs would all be too small).
        coloured = cv2.inRange(hsv, *self._coloured, dst=mask)
        if cv2.countNonZero(coloured) < self.config.min_area:
            pass
        elif self._bits and not fresh:
            hue = cv2.extractChannel(hsv, 0, dst=self._hue)
            classes = cv2.LUT(hue, self._hue_bits, dst=self._classes)
            classes = cv2.bitwise_and(classes, coloured, dst=self._classes)
            for name, bit in self._bits:
                found.extend(self._blobs(name, cv2.bitwise_and(classes, bit, dst=part)))
        else:
            for name, ranges in self._bands:
                band = cv2.inRange(hsv, ranges[0][0], ranges[0][1], dst=mask)
                for lo, hi in ranges[1:]:
                    band = cv2.bitwise_or(band, cv2.inRange(hsv, lo, hi, dst=part), dst=mask)
                found.extend(self._blobs(name, band))
        found.extend(self._blobs(BLACK, cv2.inRange(hsv, *self._black, dst=mask)))
        found.sort(key=lambda item: (-item[0], item[1].colour, item[1].bearing))
        return tuple(s for _, s in found)

    def _blobs(self, colour: str, mask: np.ndarray) -> list[tuple[int, DoorSighting]]:
        if cv2.countNonZero(mask) < self.config.min_area:
            return []
        count, _, stats, _ = cv2.connectedComponentsWithStats(
            mask, connectivity=4, ltype=cv2.CV_16U
        )
        cam = self.camera
        out: list[tuple[int, DoorSighting]] = []
        for i in range(1, count):
            left, _top, w, h, area = (int(v) for v in stats[i])
            if area < self.config.min_area or h < self.config.min_height:
                continue
            bearing = cam.bearing_of(left + w / 2.0)
            out.append(
                (
                    area,
                    DoorSighting(
                        colour=colour,
                        bearing=bearing,
                        width=w / cam.width,
                        height=h / cam.height,
                    ),
                )
            )
        return out
