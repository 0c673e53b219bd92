"""pSurveyPlanner: turns the plume detections of the search phase into survey waypoints.

A thin MOOS shell over ``auvplume.survey`` with the interface of the thesis' app (Appendix
C.5.6). While SEARCH_ACTIVE is 'true' every cluster in PLUME_DETECTOR_CLUSTER_CENTERS_LIST is
recorded (or, with ``plan_from = confirmed``, the default, the latest PLUME_DETECTOR_CONFIRMED_LIST:
only the plumes pPlumeDetector saw in N of M sweeps, so that a fish school crossing the search
does not become a survey; every cluster while no such list came); when SEARCH_COMPLETE becomes
'true' they are grouped
into survey areas no wider than SURVEY_AREA_WIDTH and the area centres are published, nearest to
the vehicle first.
With nothing recorded, pProbMapper is asked for a fluorescence-based survey waypoint instead.

In a fleet (``missions/fleet``), PEER_CONFIRMED_LIST carries the plumes the other vehicles
confirmed: one a peer confirmed first is theirs (``auvplume.survey.PeerClaims``), and this vehicle
plans only from the detections no peer has claimed; when all it saw was claimed, it asks to
return (RETURN_REQ) instead of falling back to the fluorescence survey. With
``survey_on_confirmation``, the first plume this vehicle confirms that no peer has claimed asks the
helm to end its search at once (SEARCH_END_REQ; missions/fleet/vehicle.bhv ends it as the search's
own end does, SEARCH_COMPLETE), so it surveys and samples while the others finish their strips.
"""
from __future__ import annotations

import sys

from auvplume.apps.conventions import StateVars
from auvplume.moos.app import MOOSApp, Param, Var, nav_into, on_flag, on_number, on_text, run_app
from auvplume.formats import CONFIRMED_FIELDS, Detection, WaypointFormat, format_polygon, parse_cluster_list
from auvplume.formats import view_point, view_polygon
from auvplume.moos.interface import params_from
from auvplume.survey import PeerClaims, plan_survey, preload_grouping

STATES = {"DB_CONNECTED": 1, "STANDBY": 2, "ACTIVE": 3}
STATUSES = {"GOOD": 1, "DB_REGISTRATION_ERROR": -1, "PROCESSING_ERROR": -2}


class SurveyPlanner(MOOSApp):
    NAME = "pSurveyPlanner"
    SUMMARY = "Groups the search phase's plume detections into survey areas and publishes their waypoints"

    PARAMETERS = [
        Param("survey_area_width", "double", 40.0,
              "Width of one survey area, m: the grouping cut-off until SURVEY_AREA_WIDTH mail arrives", lo=1e-3),
        *params_from(WaypointFormat, {"waypoint_decimals": "decimals"}),
        Param("plan_from", "string", "confirmed", "confirmed: the plumes of the last "
              "PLUME_DETECTOR_CONFIRMED_LIST received during the search (every cluster when none came: "
              "a detector that does not confirm); all: every cluster of the search's "
              "PLUME_DETECTOR_CLUSTER_CENTERS_LIST (the thesis)", choices=("confirmed", "all")),
        Param("peer_radius", "double", 20.0, "A peer's confirmed plume within this distance of one of "
              "this vehicle's is the same plume, m (PEER_CONFIRMED_LIST)", lo=0),
        Param("post_view", "bool", True, "Also post the survey areas (VIEW_POLYGON) and waypoints "
              "(VIEW_POINT) in MOOS-IvP's spec format, for pMarineViewer"),
        Param("survey_on_confirmation", "bool", False, "Ask the helm to end the search (SEARCH_END_REQ) at "
              "the first plume this vehicle confirms that no peer has claimed (a fleet's vehicles)"),
    ]

    SUBSCRIBES = [
        Var("PLUME_DETECTOR_CLUSTER_CENTERS_LIST", "string", "Clusters of the last sector scan, "
            "x1,y1,r1:x2,y2,r2 (local frame, m); recorded while SEARCH_ACTIVE is 'true'"),
        Var("PLUME_DETECTOR_CONFIRMED_LIST", "string", "Plumes confirmed across sweeps, "
            "x,y,radius,sightings,uncertainty:... (plan_from = confirmed: the last one received "
            "while SEARCH_ACTIVE is 'true' is planned from)"),
        Var("SEARCH_ACTIVE", "string", "'true' while the search phase runs: clusters are recorded"),
        Var("SEARCH_COMPLETE", "string", "'true' once the search is over: the waypoints are "
            "computed and published (once)"),
        Var("SURVEY_AREA_WIDTH", "double", "Width of the area one survey covers, m: no group of "
            "clusters is wider (overrides survey_area_width)"),
        Var("NAV_X", "double", "Vehicle easting in the local frame, m (start of the greedy order)"),
        Var("NAV_Y", "double", "Vehicle northing in the local frame, m"),
        Var("PEER_CONFIRMED_LIST", "string", "(new, fleet) A peer vehicle's PLUME_DETECTOR_CONFIRMED_LIST "
            "(same format): its plumes that this vehicle had not confirmed first are left to it"),
    ]

    PUBLISHES = [
        Var("SURVEY_UPDATES", "string", "The survey waypoints, nearest first: "
            "'polygon = X1,Y1 : X2,Y2' (a single waypoint is written twice)"),
        Var("NUM_SURVEY_WAYPOINTS", "double", "Number of survey waypoints"),
        Var("SURVEY_REQ", "string", "'true' once the survey waypoints are published"),
        Var("GEN_FLUOR_SURVEY_WAYPOINTS_CMD", "string", "'true' when the search recorded no "
            "cluster: pProbMapper makes the survey waypoint"),
        Var("VIEW_POLYGON", "string", "(new) Each survey area: pts={x,y:x,y:x,y:x,y},label=<vehicle>_survey_area_<i> "
            "(post_view)"),
        Var("VIEW_POINT", "string", "(new) Each survey waypoint: x=..,y=..,label=<vehicle>_survey_<i> (post_view)"),
        Var("SEARCH_END_REQ", "string", "(new, fleet) 'true' with survey_on_confirmation, at this "
            "vehicle's first confirmed plume no peer has claimed: the helm ends the search (SEARCH_COMPLETE) "
            "and the survey is planned then"),
        Var("RETURN_REQ", "string", "(fleet) 'true' when every detection of the search was a plume "
            "a peer vehicle confirmed first"),
        *StateVars.variables("SURVEY_PLANNER", STATES, STATUSES),
    ]

    # -- start-up ------------------------------------------------------------------------------

    def on_startup(self, config, mission) -> None:
        self.survey_area_width = self.param("survey_area_width")
        self.decimals = self.param("waypoint_decimals")
        self.plan_from = self.param("plan_from")
        self.states = StateVars(self, "SURVEY_PLANNER", STATES, STATUSES, "DB_CONNECTED")
        self.detections: list[Detection] = []
        self.confirmed_lists = 0   # PLUME_DETECTOR_CONFIRMED_LIST received during the search
        self.list_messages = 0
        self.search_active = False
        self.completed = False
        self.nav: dict[str, float] = {}
        self.waypoints: list[tuple[float, float]] = []
        self.result = "waiting for SEARCH_COMPLETE"
        self.claims = PeerClaims(self.param("peer_radius"))
        self.survey_on_confirmation = self.param("survey_on_confirmation")
        self.end_requested = False
        self.post_view = self.param("post_view")
        preload_grouping()   # so that SEARCH_COMPLETE is answered at once

    def on_connect(self) -> None:
        self.states.set_state("DB_CONNECTED")
        self.states.connected()
        self._update_state()

    # -- mail ----------------------------------------------------------------------------------

    def mail_table(self):
        return {
            "PLUME_DETECTOR_CLUSTER_CENTERS_LIST": on_text(self._on_cluster_list),
            "PLUME_DETECTOR_CONFIRMED_LIST": on_text(self._on_confirmed_list),
            "SEARCH_ACTIVE": on_flag(self._on_search_active),
            "SEARCH_COMPLETE": on_flag(self._on_search_complete),
            "SURVEY_AREA_WIDTH": on_number(self._on_survey_area_width, lo=1e-3),
            "PEER_CONFIRMED_LIST": on_text(self._on_peer_list),
            **nav_into(self.nav, ("x", "y")),
        }

    def on_mail(self, msg) -> None:
        super().on_mail(msg)
        self._update_state()

    def on_bad_mail(self, name: str, text: str) -> None:
        self.report_error(f"{text}; keeping the last good value")

    def _on_cluster_list(self, text: str) -> None:
        # plan_from = confirmed: recorded only until the detector shows it confirms
        if self.search_active and (self.plan_from == "all" or not self.confirmed_lists):
            self._record("PLUME_DETECTOR_CLUSTER_CENTERS_LIST", *parse_cluster_list(text))

    def _on_confirmed_list(self, text: str) -> None:
        """Each list holds every plume confirmed so far, refined: the latest replaces the record
        (a list with a malformed entry only adds its good ones, so nothing is lost)."""
        if not self.search_active:
            return
        detections, errors = parse_cluster_list(text, CONFIRMED_FIELDS)
        self.claims.own((d.x, d.y) for d in detections)
        if self.plan_from == "confirmed":
            self.confirmed_lists += 1
            if not errors:
                self.detections = []
            self._record("PLUME_DETECTOR_CONFIRMED_LIST", detections, errors)
        # the helm ends the search (its lawnmower request reset with it) before the survey is planned
        if self.survey_on_confirmation and not self.end_requested and self.claims.new_own():
            self.end_requested = True
            self.report_event(f"confirmed a plume no peer has claimed at {self.claims.new_own()[0]}: "
                              "SEARCH_END_REQ = true, to survey it")
            self.notify("SEARCH_END_REQ", "true")

    def _on_peer_list(self, text: str) -> None:
        plumes, errors = parse_cluster_list(text, CONFIRMED_FIELDS)
        before = len(self.claims.claimed)
        self.claims.peer((d.x, d.y) for d in plumes)
        for error in errors:
            self.report_error(f"PEER_CONFIRMED_LIST: {error} (skipped)")
        if len(self.claims.claimed) > before:
            self.report_event(f"peer plumes left to their vehicles: {self.claims.claimed}")

    def _record(self, name: str, detections: list[Detection], errors: list[str]) -> None:
        self.list_messages += 1
        self.detections.extend(detections)
        for error in errors:
            self.report_error(f"{name}: {error} (skipped)")
        if not errors and self.states.status == "PROCESSING_ERROR":
            self.states.set_status("GOOD")

    def _on_search_active(self, active: bool) -> None:
        self.search_active = active

    def _on_survey_area_width(self, width: float) -> None:
        self.survey_area_width = width

    def _on_search_complete(self, complete: bool) -> None:
        if self.completed or not complete:
            return
        self.completed = True
        recorded = len(self.detections)
        self.detections = self.claims.unclaimed(self.detections)
        if recorded and not self.detections:
            self.notify("RETURN_REQ", "true")
            self.result = f"all {recorded} detections are plumes peers confirmed first: RETURN_REQ = true"
            self.report_event(self.result)
            return
        if not self.detections and self.claims.claimed:
            self.notify("RETURN_REQ", "true")
            self.result = "no detection; peers have confirmed plumes: RETURN_REQ = true"
            self.report_event(self.result)
            return
        if not self.detections:
            self.notify("GEN_FLUOR_SURVEY_WAYPOINTS_CMD", "true")
            self.result = "no cluster recorded: GEN_FLUOR_SURVEY_WAYPOINTS_CMD = true"
            self.report_event(self.result)
            return
        if len(self.nav) < 2:
            self.report_run_warning("no NAV_X/NAV_Y received: ordering the waypoints from the origin")
        start = (self.nav.get("x", 0.0), self.nav.get("y", 0.0))
        try:
            waypoints = plan_survey(self.detections, self.survey_area_width, start)
            update = format_polygon(waypoints, self.decimals)
        except Exception:  # reported, and the vehicle still gets a fallback request
            self.report_exception("survey planning")
            self.notify("GEN_FLUOR_SURVEY_WAYPOINTS_CMD", "true")
            self.result = "planning failed: GEN_FLUOR_SURVEY_WAYPOINTS_CMD = true"
            return
        self.waypoints = [tuple(p) for p in waypoints.tolist()]
        self.notify("SURVEY_UPDATES", update)
        if self.post_view:
            half = self.survey_area_width / 2
            for i, (x, y) in enumerate(self.waypoints, 1):
                area = [(x - half, y - half), (x + half, y - half), (x + half, y + half), (x - half, y + half)]
                self.notify("VIEW_POLYGON", view_polygon(area, f"{self.community}_survey_area_{i}", edge_color="orange"))
                self.notify("VIEW_POINT", view_point(x, y, f"{self.community}_survey_{i}", vertex_color="orange"))
        self.notify("NUM_SURVEY_WAYPOINTS", len(self.waypoints))
        self.notify("SURVEY_REQ", "true")
        what = "confirmed plumes" if self.plan_from == "confirmed" and self.confirmed_lists else "clusters"
        self.result = (f"{len(self.detections)} {what} -> {len(self.waypoints)} survey waypoints "
                       f"(width {self.survey_area_width:g} m)")
        self.report_event(f"{self.result}: {update}")

    # -- state and status ----------------------------------------------------------------------

    def _update_state(self) -> None:
        if self.states.status == "DB_REGISTRATION_ERROR":
            return
        self.states.set_state("ACTIVE" if self.search_active else "STANDBY")

    def build_report(self) -> str:
        nav = ("not received" if len(self.nav) < 2
               else f"x={self.nav['x']:.1f} y={self.nav['y']:.1f}")
        lines = [
            f"State: {self.states.state}   Status: {self.states.status}",
            f"Search active: {str(self.search_active).lower()}   Survey area width: {self.survey_area_width:g} m",
            f"Cluster lists recorded: {self.list_messages}   Clusters recorded: {len(self.detections)}",
            f"Nav: {nav}",
            f"Result: {self.result}",
        ]
        lines += [f"  {i}: x={x:.2f} y={y:.2f}" for i, (x, y) in enumerate(self.waypoints, 1)]
        return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    return run_app(SurveyPlanner, argv)


if __name__ == "__main__":
    sys.exit(main())
