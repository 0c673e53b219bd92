"""A kinematic AUV: turn-rate, acceleration and depth-rate limited, no dynamics beyond that.

Good enough to fly a mission's waypoints at the thesis' 1.5 m/s survey speed and to give the
sonar and fluorometer simulators a realistic pose history. ``FrontSeat`` is the vehicle control
computer's side of the backseat interface: what the vehicle does with the helm's commands, and
without them.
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


@dataclass
class FrontSeatConfig:
    """How long the vehicle control computer waits for a silent helm."""
    helm_timeout_s: float = tunable(30.0, "Seconds without a DESIRED_* from the helm in control before the "
                                    "vehicle aborts: surfaces, stops and takes control back", lo=0.1)

    def __post_init__(self) -> None:
        check_tunables(self)


HELM_SILENT = "helm_silent"       # the abort's reason


class FrontSeat:
    """Follow the helm's DESIRED_* while it has control (``MOOS_MANUAL_OVERRIDE = false``); abort
    for good when they stop coming for ``helm_timeout_s``, as a vehicle's backseat watchdog
    does: the helm died, hangs or halted (a BHV_OpRegion breach posts no decision). Parked or
    handed back, the vehicle stops where it is. Times are the vehicle's own clock, not MOOS time.
    """

    def __init__(self, config: FrontSeatConfig | None = None):
        self.config = config or FrontSeatConfig()
        self.helm_in_control = False
        self.heading: float | None = None
        self.speed = 0.0
        self.depth: float | None = None
        self.last_command: float | None = None
        self.aborted: str | None = None

    def control(self, helm_has_it: bool, now: float) -> None:
        if helm_has_it and not self.helm_in_control:
            self.last_command = now      # the helm's silence counts from when it was given control
        self.helm_in_control = helm_has_it

    def command(self, decision: str, value: float, now: float) -> None:
        """A DESIRED_HEADING/SPEED/DEPTH decision ('heading', 'speed', 'depth')."""
        setattr(self, decision, value)
        self.last_command = now

    def decide(self, now: float) -> tuple[float | None, float, float | None]:
        """(heading or None to hold, speed, depth or None to hold) for the vehicle this step."""
        if self.aborted is None and self.helm_in_control and self.last_command is not None \
                and now - self.last_command > self.config.helm_timeout_s:
            self.aborted = HELM_SILENT
        if self.aborted is not None:
            return None, 0.0, 0.0
        if not self.helm_in_control:
            return None, 0.0, None
        return self.heading, self.speed, self.depth
