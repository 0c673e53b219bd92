"""pHelmIvP: MOOS-IvP's helm, for missions run where MOOS-IvP is not installed.

``auvplume launch`` starts it for ``Run = pHelmIvP`` when the real one is not found. It flies
the block's ``behaviors`` file with the helm stand-in (``auvplume.sim.helm``), reads its nav
and the behaviours' variables from the MOOSDB and posts what pHelmIvP posts: MODE, every flag,
``DESIRED_*``, ``IVPHELM_STATE``. As pHelmIvP it holds until it has a nav solution, and posts
the ``initialize_`` (deferred) lines only once its own first ``IVPHELM_STATE`` has come back
from the DB, for variables the DB does not hold: a helm restarted mid-mission resumes it.
"""
from __future__ import annotations

from auvplume.moos.app import REQUIRED, ConfigError, MOOSApp, Param, Var, on_message, run_app
from auvplume.missions import MISSIONS_DIR
from auvplume.moos.bhv import BehaviorFile
from auvplume.sim.helm import NAV_NEEDED, OVERRIDE_VARIABLES, Helm, Nav


class PHelmIvP(MOOSApp):
    NAME = "pHelmIvP"
    SUMMARY = "The helm stand-in: flies a .bhv file as pHelmIvP 24.8 does (auvplume.sim.helm)"
    PARAMETERS = [
        Param("behaviors", "string", REQUIRED, "The .bhv file to fly (relative to the mission file, or "
              "absolute)", example=str(MISSIONS_DIR / "sim" / "plume_sim.bhv")),  # the simulated mission's
        Param("ownship", "string", None, "Name used for $[OWNSHIP] in flags (default: the community)"),
    ]
    SUBSCRIBES = [Var("<every variable the .bhv reads>", "string|double",
                      "Conditions and updates of the behaviours, e.g. SURVEY_UPDATES, SAMPLE_REQ"),
                  Var("NAV_X, NAV_Y, NAV_HEADING, NAV_SPEED, NAV_DEPTH", "double",
                      "The vehicle's nav: the helm holds until each has come once"),
                  Var("NAV_ALTITUDE", "double", "Metres above the seabed (BHV_OpRegion's min_altitude)"),
                  Var(", ".join(OVERRIDE_VARIABLES), "string", "'false' (any case) lets the helm drive "
                      "(pBSDOverride, uSimAUV or a shoreside), 'true' parks it, other words change nothing; "
                      "parked until the first 'false', as pHelmIvP (the second name is its legacy spelling)"),
                  Var("IVPHELM_STATE", "string", "Its own, back from the DB: the DB has answered its "
                      "registrations, so the initialize_ lines can be judged")]
    PUBLISHES = [
        Var("MODE", "string", "The helm's hierarchical mode, e.g. ACTIVE:SEARCH:SEARCH_WAYPOINT"),
        Var("<every flag of the .bhv>", "string|double", "initialize lines, run/idle/end/wpt flags"),
        Var("DESIRED_HEADING", "double", "Course of the behaviour in charge, every iteration it has one"),
        Var("DESIRED_SPEED", "double", "m/s, every iteration it has a course"),
        Var("DESIRED_DEPTH", "double", "metres, every iteration a depth behaviour runs"),
        Var("IVPHELM_STATE", "string", "DRIVE or PARK, every iteration"),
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
        if not bhv_path.is_file():
            raise ConfigError(f"behaviors = {path!r} in ProcessConfig = {config.name} of {config.source}: "
                              "needs an existing .bhv file (relative to the mission file, or absolute)")
        self.helm = Helm(BehaviorFile.load(bhv_path, {}), ownship=self.param("ownship") or mission.community)
        self.db_answered = False
        for message in self.helm.warnings:
            self.report_config_warning(message)

    def mail_table(self):
        deferred = {variable for variable, _, later in self.helm.file.initialize if later}  # as HelmIvP registers them
        names = (self.helm.file.variables_read() | deferred | set(NAV_NEEDED.values()) | {"NAV_ALTITUDE"}
                 | set(OVERRIDE_VARIABLES))
        table = {name: on_message(self._post) for name in sorted(names)}
        table["IVPHELM_STATE"] = on_message(self._on_own_state)
        return table

    def _post(self, msg):
        self.helm.post(msg.key(), msg.double() if msg.is_double() else msg.string())

    def _on_own_state(self, msg):
        self.db_answered = self.db_answered or msg.source() == self.moos_name

    def iterate(self):
        self.notify("IVPHELM_STATE", self.helm.state)
        nav = self.helm.nav()
        if not self.db_answered or nav is None:
            return  # HelmIvP::holdForNavSolution, and phase 2 of the initial variables not yet due
        self.helm.initialize_deferred()
        posts, course = self.helm.step(self.curr_time, nav)
        for name, value in posts:
            self.notify(name, value)
        if course is not None:
            self.notify("DESIRED_HEADING", course.heading)
            self.notify("DESIRED_SPEED", course.speed)
        if self.helm.desired_depth is not None:
            self.notify("DESIRED_DEPTH", self.helm.desired_depth)

    def build_report(self):
        nav = self.helm.nav() or Nav()
        running = [s.behavior.name for s in self.helm.states if s.running]
        return "\n".join([
            f"MODE: {self.helm.vars.get('MODE', '')}",
            f"Nav: x={nav.x:.1f} y={nav.y:.1f} hdg={nav.heading:.0f} spd={nav.speed:.2f} depth={nav.depth:.1f}"
            + ("" if self.helm.nav() else " (waiting for the nav solution)"),
            f"Running behaviours: {', '.join(running) or 'none'}",
            f"All-stop: {self.helm.allstop or '-'}",
        ])


def main(argv=None) -> int:
    return run_app(PHelmIvP, argv)


if __name__ == "__main__":
    raise SystemExit(main())
