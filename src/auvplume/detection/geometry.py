"""Where the pixels are: the sonar mount, polar-to-Cartesian gridding and georeferencing.

Frames (thesis §3.9, Fig. 3.21), all seen from above:

- *device*: the head angle in gradians 0..399 as the Ping360 reports it. Where 0 points and
  which way angles turn depends on the mount (:class:`SonarMount`).
- *image*: the square Cartesian grid, row and column in pixels from the top-left pixel. The bow
  is up and starboard is right; the sonar is at the centre, ((width - 1) / 2, (width - 1) / 2),
  and the grid spans twice the range, so a pixel is ``k = 2 * range / width`` metres (Eq. 3.10).
- *instrument*: metres from the sonar, x forward and y to starboard (Eq. 3.6-3.7, which rotate
  the image frame by 180 degrees about its centre).
- *body*: the instrument frame moved by the sonar's offset from the navigation reference
  (Eq. 3.8-3.9).
- *local*: metres east (x) and north (y) of the mission origin, rotated by the compass heading
  (Eq. 3.11-3.13, with theta = 90 deg - heading).
"""
from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import cv2
import numpy as np

from auvplume.ping360.units import BOW_SCREEN_GRADS, SonarMount  # noqa: F401  (SonarMount re-exported)
from auvplume.ping360.units import GRADS_PER_TURN as FULL_TURN

GRADS_PER_RAD = FULL_TURN / (2 * math.pi)


@dataclass(frozen=True)
class NavState:
    """Vehicle navigation when a beam was received: local metres and compass heading.

    Attributes
    ----------
    x, y : float
        Metres east and north of the mission origin (MOOS ``NAV_X``, ``NAV_Y``).
    heading : float
        Degrees clockwise from true north (MOOS ``NAV_HEADING``).
    """

    x: float
    y: float
    heading: float


WARP_FLAGS = cv2.INTER_LINEAR | cv2.WARP_FILL_OUTLIERS | cv2.WARP_INVERSE_MAP | cv2.WARP_POLAR_LINEAR


def grid_center(width_px: int) -> float:
    return (width_px - 1) / 2.0


def warp_polar(polar: np.ndarray, width_px: int) -> np.ndarray:
    """The thesis' grid conversion: cv2.warpPolar, bilinear, inverse map (for tests and pictures).

    ``polar`` rows are screen angles (400 per turn), columns range samples; the result is
    ``width_px`` square with the sonar at the centre and the last sample at the edge.
    """
    c = grid_center(width_px)
    return cv2.warpPolar(polar, (width_px, width_px), (c, c), width_px / 2.0, WARP_FLAGS)


class PolarGrid:
    """cv2.warpPolar's own remapping tables, computed once per (samples, width) and reused.

    ``cv2.warpPolar`` (inverse, bilinear, filling outliers) builds the same tables on every call
    and then runs ``cv2.remap`` over the polar image with one row wrapped on each side; this class
    builds them once, the same way, so :meth:`convert` gives the very same image in a fraction of
    the time. It is safe to share between threads.

    Examples
    --------
    >>> polar = np.zeros((400, 100), np.uint8); polar[280:321, 50:] = 1   # ahead, far half
    >>> image = PolarGrid(100, 8).convert(polar)
    >>> np.array_equal(image, warp_polar(polar, 8))
    True
    >>> image[:3]
    array([[0, 0, 0, 1, 1, 0, 0, 0],
           [0, 0, 0, 1, 1, 0, 0, 0],
           [0, 0, 0, 0, 0, 0, 0, 0]], dtype=uint8)
    """

    _cache: dict[tuple[int, int], "PolarGrid"] = {}
    _lock = threading.Lock()

    def __init__(self, num_samples: int, width_px: int):
        self.num_samples = int(num_samples)
        self.width_px = int(width_px)
        self.maps = self._build_maps()

    @classmethod
    def get(cls, num_samples: int, width_px: int) -> "PolarGrid":
        key = (int(num_samples), int(width_px))
        with cls._lock:
            grid = cls._cache.get(key)
            if grid is None:
                if len(cls._cache) > 16:
                    cls._cache.clear()
                grid = cls._cache[key] = cls(*key)
        return grid

    def _build_maps(self) -> np.ndarray:
        # As OpenCV's warpPolar: float32 offsets, cartToPolar, rho * Kmag, phi * Kangle + 1.
        w = self.width_px
        c = np.float32(grid_center(w))
        max_radius = w / 2.0
        k_mag = self.num_samples / max_radius
        k_angle = FULL_TURN / (2 * math.pi)
        dx = np.arange(w, dtype=np.float32) - c
        maps = np.empty((w, w, 2), np.float32)
        for row in range(w):
            dy = np.full(w, np.float32(row) - c, np.float32)
            rho, phi = cv2.cartToPolar(dx[None, :], dy[None, :])
            maps[row, :, 0] = (rho[0].astype(np.float64) * k_mag).astype(np.float32)
            maps[row, :, 1] = (phi[0].astype(np.float64) * k_angle).astype(np.float32) + 1.0
        maps.setflags(write=False)
        return maps

    def convert(self, polar: np.ndarray) -> np.ndarray:
        """Grid a (400, num_samples) polar image whose row r is screen angle r."""
        if polar.shape != (FULL_TURN, self.num_samples):
            raise ValueError(f"polar image must be {(FULL_TURN, self.num_samples)}, got {polar.shape}")
        wrapped = cv2.copyMakeBorder(polar, 1, 1, 0, 0, cv2.BORDER_WRAP)
        return self.convert_wrapped(wrapped)

    def convert_wrapped(self, wrapped: np.ndarray, box: tuple[slice, slice] | None = None) -> np.ndarray:
        """Grid a (402, num_samples) polar image: screen rows 399, 0..399, 0; only the grid's
        ``box`` (rows, columns), with the same values, when given."""
        maps = self.maps if box is None else np.ascontiguousarray(self.maps[box])
        return cv2.remap(wrapped, maps, None, cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def image_to_instrument(row, col, width_px: int, range_m: float):
    """Image pixel (row, col) to instrument metres (forward, starboard), Eq. 3.6-3.7 and 3.10.

    Examples
    --------
    >>> image_to_instrument(0.0, 199.5, 400, 10.0)   # the top row, straight ahead
    (9.975000000000001, 0.0)
    """
    k = 2.0 * range_m / width_px
    c = grid_center(width_px)
    return (c - row) * k, (col - c) * k


def instrument_bearing_grads(forward, starboard):
    """Bearing clockwise from the bow, gradians in [0, 400), of an instrument-frame point."""
    return (math.atan2(starboard, forward) * GRADS_PER_RAD) % FULL_TURN


def body_to_local(forward, starboard, nav: NavState):
    """Body metres (forward, starboard) to local metres (east, north), Eq. 3.11-3.13.

    Examples
    --------
    >>> [round(v, 9) for v in body_to_local(10.0, 1.0, NavState(100.0, 50.0, 90.0))]
    [110.0, 49.0]
    """
    heading = math.radians(nav.heading)
    sin_h, cos_h = math.sin(heading), math.cos(heading)
    east = nav.x + forward * sin_h + starboard * cos_h
    north = nav.y + forward * cos_h - starboard * sin_h
    return east, north
