"""The Ping360's units and how its head sits on the vehicle: one home for both.

* A sample period is counted in 25 ns ticks; the range of the last of N samples is thesis
  Eq. 3.2, ``R = c * T * 25 ns * N / 2``.
* Angles are gradians, 400 a turn; the device angle is the head's own.
* :class:`SonarMount`: which device angle points at the bow, which way the angles turn and where
  the transducer is, for the detector, the simulator and the operator's page alike.

>>> range_m(555, 600)          # 1500 m/s * 555 * 25 ns * 600 / 2
6.24375
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from auvplume.tunable import check_tunables, tunable

TICK_SECONDS = 25e-9           # the sample period's unit
GRADS_PER_TURN = 400
DEGREES_PER_GRAD = 360.0 / GRADS_PER_TURN
# Screen angle (gradians clockwise from the +column axis, rows growing downwards) of the bow:
# the polar row cv2.warpPolar draws straight up in the detector's grid.
BOW_SCREEN_GRADS = 300


def range_m(sample_period, number_of_samples, speed_of_sound: float = 1500.0):
    """Thesis Eq. 3.2: the range in metres of the last sample (numbers or arrays)."""
    return TICK_SECONDS * sample_period * speed_of_sound * number_of_samples / 2.0


@dataclass(frozen=True)
class SonarMount:
    """How the Ping360 head sits on the vehicle.

    Parameters
    ----------
    bow_angle_grads : float
        Device angle that points at the bow, rounded to whole gradians (the head's step). The
        default 200 reproduces the thesis' vehicle, whose device angle 0 points aft; it is also
        Ping Viewer's "forward".
    clockwise : bool
        Device angles increase clockwise seen from above (the upright Ping360); False for a head
        mounted upside down.
    offset_forward_m, offset_starboard_m : float
        The transducer's place relative to the navigation reference (the simulator and the
        page; the detector takes its own from ``DetectorConfig.instrument_offset_x_m/_y_m``).

    Examples
    --------
    >>> mount = SonarMount()
    >>> mount.bearing_grads(200), mount.bearing_grads(300), mount.bearing_grads(0)
    (0, 100, 200)
    >>> SonarMount(bow_angle_grads=0, clockwise=False).device_angle(100)   # starboard
    300
    >>> mount.bearing_deg(90.0, 300), mount.device_angle_toward(90.0, 180.0)  # heading east
    (180.0, 300.0)
    >>> mount.sonar_position(10.0, 20.0, 0.0)
    (10.0, 23.0)
    """

    bow_angle_grads: float = tunable(200.0, "Device angle (gradians) that points at the bow; 200 when "
                                     "the head is mounted with 0 aft", lo=0, hi=399.999)
    clockwise: bool = tunable(True, "Device angles increase clockwise seen from above")
    offset_forward_m: float = tunable(3.0, "Sonar position forward of the nav reference, m")
    offset_starboard_m: float = tunable(0.0, "Sonar position starboard of the nav reference, m")

    def __post_init__(self):
        check_tunables(self)

    @property
    def bow(self) -> int:
        return int(round(self.bow_angle_grads)) % GRADS_PER_TURN

    @property
    def sense(self) -> int:
        return 1 if self.clockwise else -1

    def bearing_grads(self, device_angle):
        """Bearing clockwise from the bow, in gradians 0..399, of a device angle (or array)."""
        return (self.sense * (device_angle - self.bow)) % GRADS_PER_TURN

    def device_angle(self, bearing_grads):
        """Device angle (0..399) of a bearing clockwise from the bow, in gradians."""
        return (self.bow + self.sense * bearing_grads) % GRADS_PER_TURN

    def bearing_deg(self, heading: float, device_angle: float) -> float:
        """Compass bearing (degrees, 0..360) of the beam at ``device_angle`` for a heading."""
        return (heading + self.bearing_grads(device_angle) * DEGREES_PER_GRAD) % 360.0

    def device_angle_toward(self, heading: float, bearing_deg: float) -> float:
        """Inverse of :meth:`bearing_deg`: the device angle (0..400) that looks at a compass
        bearing."""
        return float(self.device_angle(((bearing_deg - heading) % 360.0) / DEGREES_PER_GRAD))

    def sonar_position(self, x: float, y: float, heading: float) -> tuple[float, float]:
        """(east, north) of the transducer for the nav reference at x, y and a compass heading."""
        h = math.radians(heading)
        fwd, stbd = self.offset_forward_m, self.offset_starboard_m
        return (x + fwd * math.sin(h) + stbd * math.cos(h), y + fwd * math.cos(h) - stbd * math.sin(h))

    def device_angle_of_grid_row(self) -> np.ndarray:
        """For each of the 400 polar rows fed to the grid conversion, the device angle it holds.

        Polar row ``r`` is drawn at screen angle ``r`` (cv2.warpPolar), so the bow, at bearing 0,
        must be row 300 for the bow to be up.
        """
        rows = np.arange(GRADS_PER_TURN)
        return (self.bow + self.sense * (rows - BOW_SCREEN_GRADS)) % GRADS_PER_TURN
