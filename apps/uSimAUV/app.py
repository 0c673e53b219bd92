"""uSimAUV: the vehicle in simulation, following the helm's DESIRED_* (pHelmIvP or its stand-in).

It stands in for the vehicle, its control computer and pBSDOverride, as uSimMarine and
pMarinePID do for MOOS-IvP: a kinematic AUV (auvplume.sim.vehicle) publishing NAV_* at AppTick,
deploying the mission once the helm is up, and a front seat (FrontSeat) that aborts when the
helm in control falls silent. A restarted uSimAUV resumes from the last NAV_* the MOOSDB holds.
"""
from __future__ import annotations

import time

from auvplume.geodesy import LocalGrid
from auvplume.moos.app import ConfigError, MOOSApp, Param, Var, on_message, on_number, on_text, run_app
from auvplume.moos.clock import get_moos_timewarp
from auvplume.moos.interface import params_from
from auvplume.ping360.scene import Scene
from auvplume.sim.helm import NAV_NEEDED, Nav
from auvplume.sim.vehicle import FrontSeat, FrontSeatConfig, KinematicVehicle, VehicleLimits

DECISIONS = {"DESIRED_HEADING": "heading", "DESIRED_SPEED": "speed", "DESIRED_DEPTH": "depth"}
ONCE = 1e9     # registration period, s: the DB's value on registration, then none of our own echoes


class USimAUV(MOOSApp):
    NAME = "uSimAUV"
    SUMMARY = "Kinematic AUV following the helm's DESIRED_*, with a front-seat watchdog (vehicle + pBSDOverride)"
    PARAMETERS = [
        Param("start_pos", "string", "0,0", "Start position x,y in local metres (unless the DB has NAV_*)"),
        Param("start_heading", "double", 0.0, "Start heading, compass degrees"),
        *params_from(Scene, {"water_depth": "water_depth"}),   # the seabed the sonar sees too
        Param("deploy_delay", "double", 2.0, "Seconds after the helm's DEPLOY = false before DEPLOY=true / "
              "MOOS_MANUAL_OVERRIDE=false", lo=0),
        *params_from(VehicleLimits, {"max_turn_rate": "max_turn_rate_dps"}),
        *params_from(FrontSeatConfig, {"helm_timeout": "helm_timeout_s"}),
    ]
    SUBSCRIBES = [
        Var("DESIRED_HEADING", "double", "The helm's course, compass degrees"),
        Var("DESIRED_SPEED", "double", "The helm's speed, m/s"),
        Var("DESIRED_DEPTH", "double", "The helm's depth, m"),
        Var("MOOS_MANUAL_OVERRIDE", "string", "'false': the helm has control (posted here after deploy_delay, "
            "or by a shoreside); 'true': it handed control back"),
        Var("IVPHELM_STATE", "string", "The helm is up: the mission may be deployed"),
        Var("DEPLOY", "string", "The helm's initialize DEPLOY = false is what deploy_delay counts from"),
        Var("MISSION", "string", "'complete': never deploy again"),
        Var("NAV_X, NAV_Y, NAV_HEADING, NAV_SPEED, NAV_DEPTH", "double",
            "Once, on registration: where a restarted vehicle is"),
        Var("USIMAUV_STATUS", "string", "Once, its own: the DB has answered the registrations"),
    ]
    PUBLISHES = [
        Var("NAV_X", "double", "East of the origin, metres"),
        Var("NAV_Y", "double", "North of the origin, metres"),
        Var("NAV_HEADING", "double", "Compass degrees"),
        Var("NAV_SPEED", "double", "m/s"),
        Var("NAV_DEPTH", "double", "metres"),
        Var("NAV_ALTITUDE", "double", "metres above the seabed"),
        Var("NAV_LAT", "double", "degrees"),
        Var("NAV_LONG", "double", "degrees"),
        Var("DEPLOY", "string", "'true' once the helm is up (pBSDOverride's)"),
        Var("MOOS_MANUAL_OVERRIDE", "string", "'false' with DEPLOY (pBSDOverride's); 'true' when the front "
            "seat aborts"),
        Var("VEHICLE_ABORT", "string", "helm_silent: no DESIRED_* for helm_timeout s while the helm had "
            "control; the vehicle surfaces and stops"),
    ]

    def on_startup(self, config, mission):
        x, _, y = self.param("start_pos").partition(",")
        try:
            self.start = Nav(float(x), float(y), self.param("start_heading"))
        except ValueError:
            raise ConfigError(f"start_pos in ProcessConfig = {config.name} of {config.source} must be x,y, "
                              f"got {self.param('start_pos')!r}") from None
        self.limits = VehicleLimits(max_turn_rate_dps=self.param("max_turn_rate"))
        self.vehicle: KinematicVehicle | None = None       # until the DB has answered
        self.front_seat = FrontSeat(FrontSeatConfig(helm_timeout_s=self.param("helm_timeout")))
        self.water_depth = self.param("water_depth")
        self.deploy_delay = self.param("deploy_delay")
        self.grid = LocalGrid.from_mission(mission)
        self.db_nav: dict[str, float] = {}
        self.db_answered = False
        self.helm_up = False
        self.mission_flags: dict[str, str] = {}
        self.deploy_due: float | None = None
        self.deployed = False
        self.abort_posted = False
        self.last_clock: float | None = None
        self.marker = f"{self.alias.upper()}_STATUS"
        for name in (*NAV_NEEDED.values(), self.marker):
            self.register(name, ONCE)
        self.post_on_connect(self.post_abort)      # an abort while the DB was away is posted on return

    def mail_table(self):
        table = {name: on_number(lambda v, d=decision: self.front_seat.command(d, v, self.clock()))
                 for name, decision in DECISIONS.items()}
        table["MOOS_MANUAL_OVERRIDE"] = on_text(self._on_override)
        table["IVPHELM_STATE"] = on_message(lambda msg: setattr(self, "helm_up", True))
        for name in ("DEPLOY", "MISSION"):
            table[name] = on_text(lambda text, n=name: self.mission_flags.__setitem__(n, text))
        table.update({name: on_number(lambda v, f=field: self.db_nav.__setitem__(f, v))
                      for field, name in NAV_NEEDED.items()})
        table[self.marker] = on_message(lambda msg: setattr(self, "db_answered", True))
        return table

    def subscriptions(self):
        once = {*NAV_NEEDED.values(), self.marker}
        return [name for name in self._mail_table if name not in once]   # those registered ONCE

    def _on_override(self, text: str) -> None:
        self.mission_flags["MOOS_MANUAL_OVERRIDE"] = text
        self.front_seat.control(text.lower() == "false", self.clock())

    @staticmethod
    def clock() -> float:
        """The vehicle's own clock, warped: a step of the payload's wall clock does not move it."""
        return time.monotonic() * get_moos_timewarp()

    def iterate(self):
        if self.vehicle is None:
            if not self.db_answered:
                return
            resumed = len(self.db_nav) == len(NAV_NEEDED)
            self.vehicle = KinematicVehicle(Nav(**self.db_nav) if resumed else self.start, self.limits)
            if resumed:
                self.report_event(f"resumed from the DB's nav: x={self.vehicle.nav.x:.1f} y={self.vehicle.nav.y:.1f}")
            self.publish_nav(self.vehicle.nav)  # the helm knows the vehicle's nav before it first drives
        now = self.clock()
        dt, self.last_clock = (0.0 if self.last_clock is None else now - self.last_clock), now
        self.deploy_when_due(now)
        heading, speed, depth = self.front_seat.decide(now)
        if self.front_seat.aborted and not self.abort_posted:
            self.abort_posted = True
            self.report_run_warning(f"front seat abort: {self.front_seat.aborted} (no DESIRED_* for "
                                    f"{self.front_seat.config.helm_timeout_s:g} s); surfacing")
            self.post_abort()
        self.publish_nav(self.vehicle.step(dt, heading, speed, depth))

    def post_abort(self) -> None:
        if self.front_seat.aborted:
            self.notify("VEHICLE_ABORT", self.front_seat.aborted)
            self.notify("MOOS_MANUAL_OVERRIDE", "true")

    def deploy_when_due(self, now: float) -> None:
        """pBSDOverride: DEPLOY, then MOOS_MANUAL_OVERRIDE, deploy_delay after the helm (up) has
        initialized DEPLOY = false; once, and never after the mission completed."""
        ready = self.helm_up and self.mission_flags.get("DEPLOY") == "false" and self.mission_flags.get("MISSION") != "complete"
        if self.deployed or not ready:
            self.deploy_due = None
            return
        if self.deploy_due is None:
            self.deploy_due = now + self.deploy_delay
        elif now >= self.deploy_due:
            for name, value in (("DEPLOY", "true"), ("MOOS_MANUAL_OVERRIDE", "false")):
                self.notify(name, value)
            self._on_override("false")
            self.deployed = True

    def publish_nav(self, nav: Nav) -> None:
        for name, value in (("NAV_X", nav.x), ("NAV_Y", nav.y), ("NAV_HEADING", nav.heading),
                            ("NAV_SPEED", nav.speed), ("NAV_DEPTH", nav.depth),
                            ("NAV_ALTITUDE", max(0.0, self.water_depth - nav.depth))):
            self.notify(name, value)
        if self.grid is not None:
            lat, lon = self.grid.to_latlon(nav.x, nav.y)
            self.notify("NAV_LAT", lat)
            self.notify("NAV_LONG", lon)

    def build_report(self):
        if self.vehicle is None:
            return "Waiting for the DB's answer (a restarted vehicle resumes from its NAV_*)"
        nav, seat = self.vehicle.nav, self.front_seat
        return "\n".join([
            f"Nav: x={nav.x:.1f} y={nav.y:.1f} hdg={nav.heading:.0f} spd={nav.speed:.2f} depth={nav.depth:.1f}",
            f"Helm in control: {seat.helm_in_control}; commands: heading={seat.heading} speed={seat.speed} "
            f"depth={seat.depth}",
            f"Front seat: {'ABORTED (' + seat.aborted + ')' if seat.aborted else 'ok'}",
        ])


def main(argv=None) -> int:
    return run_app(USimAUV, argv)


if __name__ == "__main__":
    raise SystemExit(main())
