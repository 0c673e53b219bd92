"""A kinematic AUV: turn-rate, acceleration and depth-rate limited, no dynamics beyond that.

Good enough to fly a mission's waypoints at the thesis' 1.5 m/s survey speed and to give the
sonar and fluorometer simulators a realistic pose history.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from auvplume.sim.helm import Nav
from auvplume.tunable import check_tunables, tunable


@dataclass
class VehicleLimits:
    """How fast the vehicle can turn, speed up and change depth."""
    max_turn_rate_dps: float = tunable(20.0, "Turn-rate limit, degrees per second", lo=1)
    max_accel_mps2: float = tunable(0.3, "Acceleration limit, m/s^2", lo=0.01)
    max_depth_rate_mps: float = tunable(0.5, "Depth-rate limit, m/s", lo=0.01)

    def __post_init__(self) -> None:
        check_tunables(self)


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
