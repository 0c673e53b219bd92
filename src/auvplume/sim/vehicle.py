"""A kinematic AUV: turn-rate, acceleration and depth-rate limited, no dynamics beyond that.

Good enough to fly a mission's waypoints at the thesis' 1.5 m/s survey speed and to give the
sonar and fluorometer simulators a realistic pose history.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from auvplume.sim.helm import Nav


@dataclass
class VehicleLimits:
    max_turn_rate_dps: float = 20.0
    max_accel_mps2: float = 0.3
    max_depth_rate_mps: float = 0.5


class KinematicVehicle:
    """Integrate position from heading (compass degrees) and speed toward a desired course."""

    def __init__(self, nav: Nav | None = None, limits: VehicleLimits | None = None):
        self.nav = nav or Nav()
        self.limits = limits or VehicleLimits()

    def step(self, dt: float, heading: float | None, speed: float, depth: float | None) -> Nav:
        nav, lim = self.nav, self.limits
        if heading is not None:
            error = (heading - nav.heading + 180.0) % 360.0 - 180.0
            turn = max(-lim.max_turn_rate_dps * dt, min(lim.max_turn_rate_dps * dt, error))
            nav.heading = (nav.heading + turn) % 360.0
        dv = max(-lim.max_accel_mps2 * dt, min(lim.max_accel_mps2 * dt, speed - nav.speed))
        nav.speed = max(0.0, nav.speed + dv)
        if depth is not None:
            dz = max(-lim.max_depth_rate_mps * dt, min(lim.max_depth_rate_mps * dt, depth - nav.depth))
            nav.depth += dz
        rad = math.radians(nav.heading)
        nav.x += nav.speed * math.sin(rad) * dt
        nav.y += nav.speed * math.cos(rad) * dt
        return nav
