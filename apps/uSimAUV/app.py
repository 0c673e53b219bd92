"""uSimAUV: the vehicle and its helm in simulation, flying the mission's own .bhv file.

It stands in for pHelmIvP, the vehicle's control computer and pBSDOverride: a kinematic AUV
(auvplume.sim.vehicle) steered by the helm stand-in (auvplume.sim.helm), publishing NAV_* at
AppTick and every mode and flag the behaviours post, in the order they post them.
"""
from __future__ import annotations

from auvplume.geodesy import LocalGrid
from auvplume.moos.app import REQUIRED, ConfigError, MOOSApp, Param, Var, on_message, run_app
from auvplume.moos.bhv import BehaviorFile
from auvplume.moos.interface import params_from
from auvplume.ping360.scene import Scene
from auvplume.sim.helm import Helm, Nav
from auvplume.sim.vehicle import KinematicVehicle, VehicleLimits


class USimAUV(MOOSApp):
    NAME = "uSimAUV"
    SUMMARY = "Kinematic AUV flying a .bhv mission (stand-in for pHelmIvP + vehicle + pBSDOverride)"
    PARAMETERS = [
        Param("behaviors", "string", REQUIRED, "The .bhv file to fly (relative to the mission file)"),
        Param("start_pos", "string", "0,0", "Start position x,y in local metres"),
        Param("start_heading", "double", 0.0, "Start heading, compass degrees"),
        *params_from(Scene, {"water_depth": "water_depth"}),   # the seabed the sonar sees too
        Param("deploy_delay", "double", 2.0, "Seconds before DEPLOY=true / MOOS_MANUAL_OVERRIDE=false", lo=0),
        *params_from(VehicleLimits, {"max_turn_rate": "max_turn_rate_dps"}),
        Param("ownship", "string", None, "Name used for $[OWNSHIP] in flags (default: the community)"),
    ]
    SUBSCRIBES = [Var("<every variable the .bhv reads>", "string|double",
                      "Conditions and updates of the behaviours, e.g. SURVEY_UPDATES, SAMPLE_REQ"),
                  Var("MOOS_MANUAL_OVERRIDE", "string", "'false' lets the helm drive (posted here after "
                      "deploy_delay, or by a shoreside)")]
    PUBLISHES = [
        Var("NAV_X", "double", "East of the origin, metres"),
        Var("NAV_Y", "double", "North of the origin, metres"),
        Var("NAV_HEADING", "double", "Compass degrees"),
        Var("NAV_SPEED", "double", "m/s"),
        Var("NAV_DEPTH", "double", "metres"),
        Var("NAV_ALTITUDE", "double", "metres above the seabed"),
        Var("NAV_LAT", "double", "degrees"),
        Var("NAV_LONG", "double", "degrees"),
        Var("MODE", "string", "The helm's hierarchical mode, e.g. ACTIVE:SEARCH:SEARCH_WAYPOINT"),
        Var("<every flag of the .bhv>", "string|double", "initialize lines, run/idle/end/wpt flags"),
        Var("DESIRED_HEADING", "double", "Course of the behaviour in charge"),
        Var("DESIRED_SPEED", "double", "m/s"),
        Var("DESIRED_DEPTH", "double", "metres"),
        Var("IVPHELM_STATE", "string", "DRIVE or PARK"),
        Var("IVPHELM_ALLSTOP", "string", "clear, or why the helm stopped: ManualOverride, NothingToDo, "
            "MissingDecVars:speed,course, BehaviorError (an OpRegion breach; as pHelmIvP posts it, on change)"),
        Var("BHV_ERROR", "string", "MissingDecVars:... for each iteration of an ACTIVE mode with no "
            "course or speed behaviour, or bhv_opregion: ... for a BHV_OpRegion breach, as pHelmIvP posts it"),
        Var("OPREG_ABSOLUTE_PERIM_DIST", "double", "BHV_OpRegion: metres to the polygon's edge, on change"),
        Var("OPREG_TIME_REMAINING", "double", "BHV_OpRegion: seconds left of its max_time, on change"),
    ]

    def on_startup(self, config, mission):
        path = self.param("behaviors")
        bhv_path = (mission.path.parent / path).resolve()
        if not path or not bhv_path.is_file():
            raise ConfigError(f"behaviors = {path!r} in ProcessConfig = {config.name} of {config.source}: "
                              "needs an existing .bhv file (relative to the mission file)")
        self.helm = Helm(BehaviorFile.load(bhv_path, {}), ownship=self.param("ownship") or mission.community)
        x, _, y = self.param("start_pos").partition(",")
        try:
            start = Nav(float(x), float(y), self.param("start_heading"))
        except ValueError:
            raise ConfigError(f"start_pos in ProcessConfig = {config.name} of {config.source} must be x,y, "
                              f"got {self.param('start_pos')!r}") from None
        self.vehicle = KinematicVehicle(start, VehicleLimits(max_turn_rate_dps=self.param("max_turn_rate")))
        self.water_depth = self.param("water_depth")
        self.deploy_delay = self.param("deploy_delay")
        self.grid = LocalGrid.from_mission(mission)
        self.started = None
        self.last_time = None
        self.deployed = False
        for message in self.helm.warnings:
            self.report_config_warning(message)
        self.publish_nav(self.vehicle.nav)  # the helm knows the vehicle's nav before it first drives

    def mail_table(self):
        # MOOS_MANUAL_OVERRIDE too, as pHelmIvP: a shoreside lifts it (missions/fleet)
        names = self.helm.file.variables_read() | {"MOOS_MANUAL_OVERRIDE"}
        return {name: on_message(self._post) for name in sorted(names)}

    def _post(self, msg):
        self.helm.post(msg.key(), msg.double() if msg.is_double() else msg.string())

    def iterate(self):
        now = self.curr_time
        if self.started is None:
            self.started, self.last_time = now, now
        if not self.deployed and now - self.started >= self.deploy_delay:
            for name, value in (("MOOS_MANUAL_OVERRIDE", "false"), ("DEPLOY", "true")):
                self.helm.post(name, value)
                self.notify(name, value)
            self.deployed = True
        posts, course = self.helm.step(now, self.vehicle.nav)
        for name, value in posts:
            self.notify(name, value)
        dt, self.last_time = now - self.last_time, now
        nav = self.vehicle.step(dt, course and course.heading, course.speed if course else 0.0,
                                self.helm.desired_depth)
        self.publish_nav(nav)
        park = str(self.helm.vars.get("MOOS_MANUAL_OVERRIDE", "true")).lower() == "true"
        self.notify("IVPHELM_STATE", "PARK" if park else "DRIVE")
        if course is not None:
            self.notify("DESIRED_HEADING", course.heading)
            self.notify("DESIRED_SPEED", course.speed)
        if self.helm.desired_depth is not None:
            self.notify("DESIRED_DEPTH", self.helm.desired_depth)

    def publish_nav(self, nav: Nav) -> None:
        for name, value in (("NAV_X", nav.x), ("NAV_Y", nav.y), ("NAV_HEADING", nav.heading),
                            ("NAV_SPEED", nav.speed), ("NAV_DEPTH", nav.depth),
                            ("NAV_ALTITUDE", max(0.0, self.water_depth - nav.depth))):
            self.notify(name, value)
            self.helm.post(name, value)  # pHelmIvP has the NAV_* mail (BHV_OpRegion reads NAV_ALTITUDE)
        if self.grid is not None:
            lat, lon = self.grid.to_latlon(nav.x, nav.y)
            self.notify("NAV_LAT", lat)
            self.notify("NAV_LONG", lon)

    def build_report(self):
        nav = self.vehicle.nav
        running = [s.behavior.name for s in self.helm.states if s.running]
        return "\n".join([
            f"MODE: {self.helm.vars.get('MODE', '')}",
            f"Nav: x={nav.x:.1f} y={nav.y:.1f} hdg={nav.heading:.0f} spd={nav.speed:.2f} "
            f"depth={nav.depth:.1f}",
            f"Running behaviours: {', '.join(running) or 'none'}",
            f"Mission: {self.helm.vars.get('MISSION', '')}",
        ])


def main(argv=None) -> int:
    return run_app(USimAUV, argv)


if __name__ == "__main__":
    raise SystemExit(main())
