"""pProbMapper: where the seep is, from PAH fluorescence fused with the sonar's targets; the
sample (and fallback survey) waypoint generator.

A thin MOOS shell over ``auvplume.probmap`` with the interface of the thesis' app (Appendix
C.5.7). Readings taken while SEARCH_ACTIVE or SURVEY_ACTIVE is 'true' are paired with their
quality flags and placed at the vehicle's position; so are the plume detector's clusters.
GEN_FLUOR_SURVEY_WAYPOINTS_CMD asks for one survey waypoint where the seep is likely from the
search's readings (``probmap.fallback``: up the current from the raised ones, or at the highest);
SURVEY_COMPLETE asks for the sample waypoint at the posterior's best estimate of the
source, with its uncertainty, and saves the map (PNG and CSV). Where no acoustic target holds
that estimate, a closer survey up the current from it comes first (``probmap.refine``:
REFINE_UPDATES, REFINE_REQ), and REFINE_COMPLETE asks for the sample waypoint; so does one down
the current from an acoustic target where the PAH saw no plume.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from auvplume import moos as pymoos
from auvplume.apps.conventions import CURRENT_VARS, MAX_CURRENT_M_S, default_log_dir
from auvplume.moos.app import (ConfigError, MOOSApp, Param, Var, nav_into, on_flag, on_message, on_number,
                               on_text, run_app)
from auvplume.moos.interface import params_from
from auvplume.moos.mail import message_number
from auvplume.probmap import (NO_SONAR, SEARCH, SURVEY, FluorescenceMap, MapConfig, QualityGate, SonarPrior,
                              SourceConfig, locate_source, save_csv, save_png)
from auvplume.probmap.fallback import FallbackConfig, fallback_centre
from auvplume.probmap.quality import FlagRule
from auvplume.probmap.refine import RefineConfig, plan_refine
from auvplume.formats import WaypointFormat, format_polygon, parse_cluster_list
from auvplume.formats import view_circle, view_colour, view_point
from auvplume.survey import preload_grouping

PAH = "UVILUX_PAH_FLUORESCENCE"
CDOM = "UVILUX_CDOM_FLUORESCENCE"
FLAG_SUFFIX = "_QUALITY_FLAG"
PAH_FLAG = "UVILUX_PAH" + FLAG_SUFFIX
CDOM_FLAG = "UVILUX_CDOM" + FLAG_SUFFIX
CLUSTERS = "PLUME_DETECTOR_CLUSTER_CENTERS_LIST"
# ProcessConfig key -> SourceConfig field: defaults, bounds and descriptions are the field's
SOURCE_PARAMS = {"cell_size": "grid_m", "bin_size": "bin_m", "current_towards": "current_towards_deg",
                 "prior_probability": "prior_probability", "target_probability": "target_probability",
                 "min_probability": "min_probability", "sonar_position_sd": "sonar_sd_m",
                 "sonar_miss": "sonar_miss", "sonar_group": "sonar_group_m", "min_noise": "min_noise",
                 "sensor_lag": "sensor_lag_s", "unread_probability": "unread_probability",
                 "target_unread_probability": "target_unread_probability"}
FALLBACK_PARAMS = {"fallback_centre": "centre", "fallback_upstream": "upstream_m", "fallback_reach": "reach_m"}
REFINE_PARAMS = {"refine": "enabled", "refine_upstream": "upstream_m", "refine_length": "length_m",
                 "refine_width": "width_m", "refine_lane": "lane_m", "refine_min_probability": "min_probability",
                 "refine_target_detections": "target_detections", "refine_wait": "wait_s"}


class ProbMapper(MOOSApp):
    NAME = "pProbMapper"
    SUMMARY = "Estimates the seep position from PAH fluorescence and sonar targets; publishes the sample waypoint"

    PARAMETERS = [
        *params_from(SourceConfig, SOURCE_PARAMS),
        *params_from(MapConfig, {"min_background_readings": "min_background_readings"}),
        *params_from(FallbackConfig, FALLBACK_PARAMS),
        *params_from(RefineConfig, REFINE_PARAMS),
        *params_from(FlagRule, {"quality_flag_tolerance": "tolerance_s", "quality_flag_mask": "mask"}),
        *params_from(WaypointFormat, {"waypoint_decimals": "decimals"}),
        Param("post_view", "bool", True, "Also post the sample waypoint (VIEW_POINT), its 90 % region "
              "(VIEW_CIRCLE) and each PAH reading coloured low to high (VIEW_POINT), for pMarineViewer"),
        *params_from(MapConfig, {"sample_from": "sample_from"}),
        Param("log_dir", "string", None, "Where the map is saved (prob_map_YYYYMMDD_HHMMSS.png and "
              ".csv); default: /log if it exists, else the working directory"),
    ]

    SUBSCRIBES = [
        Var(PAH, "double", "PAH fluorescence, QSU: the map's input"),
        Var(CDOM, "double", "CDOM fluorescence, QSU: recorded (quality-checked), not used: it is not specific to oil"),
        Var(PAH_FLAG, "double", "Bit-packed UviLux quality flags of the PAH sensor; a reading with "
            "a flag set is not used (and is counted)"),
        Var(CDOM_FLAG, "double", "Quality flags of the CDOM sensor, likewise"),
        Var("SEARCH_ACTIVE", "string", "'true' while the search runs: readings are recorded"),
        Var("SURVEY_ACTIVE", "string", "'true' while the surveys run: readings are recorded"),
        Var("REFINE_ACTIVE", "string", "(new) 'true' while the closer survey runs: readings are recorded (as "
            "the survey's)"),
        Var("GEN_FLUOR_SURVEY_WAYPOINTS_CMD", "string", "'true': publish one survey waypoint where "
            "the search's PAH readings put the seep (fallback_centre; once)"),
        Var("SURVEY_COMPLETE", "string", "'true': compute the map, publish the sample waypoint, "
            "save the map (once); or, where no acoustic target holds the estimate, ask for the closer survey"),
        Var("REFINE_COMPLETE", "string", "(new) 'true' after the closer survey: compute the map, publish the "
            "sample waypoint, save the map (once)"),
        Var(CLUSTERS, "string", "Plume detector clusters 'x,y,r:x,y,r' (local m), recorded while SEARCH_ACTIVE, "
            "SURVEY_ACTIVE or REFINE_ACTIVE is 'true': the acoustic targets, a prior on the seep's position"),
        Var("NAV_X", "double", "Vehicle easting in the local frame, m (where readings are placed)"),
        Var("NAV_Y", "double", "Vehicle northing in the local frame, m"),
        *(Var(v.name, v.type, v.description + f" (optional; |value| <= {MAX_CURRENT_M_S:g}), averaged while "
              "SEARCH_ACTIVE, SURVEY_ACTIVE or REFINE_ACTIVE is 'true': bounds the plume's direction")
          for v in CURRENT_VARS),
    ]

    PUBLISHES = [
        Var("SURVEY_UPDATES", "string", "The fallback survey waypoint, up the current from the raised search "
            "readings or at the highest (fallback_centre): 'polygon = x,y : x,y' (written twice for the "
            "waypoint behaviour)"),
        Var("NUM_SURVEY_WAYPOINTS", "string", "'1' when SURVEY_UPDATES is published"),
        Var("SURVEY_REQ", "string", "'true' when the survey waypoint is published"),
        Var("REFINE_UPDATES", "string", "(new) The closer survey at SURVEY_COMPLETE where no acoustic target "
            "the PAH confirms holds the estimate, the PAH leaves it undecided, or the PAH saw no plume at an "
            "acoustic target (plan_refine): its lanes' "
            "ends in flying order, 'polygon = x,y : x,y : ...'"),
        Var("REFINE_REQ", "string", "(new) 'true' when REFINE_UPDATES is published"),
        Var("FLUORESCENCE_WAYPOINTS", "string", "The sample waypoint, the best estimate of the seep: "
            "'polygon = x,y : x,y' (two waypoints, the first is used)"),
        Var("SAMPLE_WAYPOINT_UNCERTAINTY", "double", "Radius around the sample waypoint holding 90 % of "
            "the posterior of the seep's position, m (published before FLUORESCENCE_WAYPOINTS)"),
        Var("SAMPLE_REQ", "string", "'true' with a sample waypoint, 'false' when the PAH does not make a "
            "seep min_probability probable"),
        Var("RETURN_REQ", "string", "'true' when there is no survey or sample waypoint"),
        Var("VIEW_POINT", "string", "(new) The sample waypoint, label=<vehicle>_sample, and each PAH "
            "reading, label=<vehicle>_pah_<n>, vertex_color dodger_blue..red low to high (post_view)"),
        Var("VIEW_CIRCLE", "string", "(new) The sample waypoint's 90 % region: x=..,y=..,radius=..,"
            "label=<vehicle>_sample_90 (post_view)"),
        Var("PROB_MAP_FILE", "string", "Path of the saved map's CSV (prob_map_<time>.csv, the PNG "
            "beside it), posted when it is saved: auvplume view draws it"),
    ]

    # -- start-up ------------------------------------------------------------------------------

    def on_startup(self, config, mission) -> None:
        self.source_config = SourceConfig(**{name: self.param(key) for key, name in SOURCE_PARAMS.items()})
        self.map_config = MapConfig(min_noise=self.param("min_noise"),
                                    min_background_readings=self.param("min_background_readings"),
                                    sample_from=self.param("sample_from"))
        self.fallback_config = FallbackConfig(**{name: self.param(key) for key, name in FALLBACK_PARAMS.items()})
        self.refine_config = RefineConfig(**{name: self.param(key) for key, name in REFINE_PARAMS.items()})
        tolerance, mask = self.param("quality_flag_tolerance"), self.param("quality_flag_mask")
        self.decimals = self.param("waypoint_decimals")
        log_dir = Path(self.param("log_dir") or default_log_dir()).expanduser()
        try:
            log_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"parameter 'log_dir' = {str(log_dir)!r}: {exc} ({config.source})") from None
        self.log_dir = log_dir
        self.post_view = self.param("post_view")
        self.sample_phase = self.map_config.sample_phase
        self.pah_seen: list[float] = []     # readings drawn so far (their range colours them)
        self.map = FluorescenceMap(self.map_config)
        self.gates = {PAH: QualityGate(tolerance, mask), CDOM: QualityGate(tolerance, mask)}
        self.flag_of = {PAH_FLAG: PAH, CDOM_FLAG: CDOM}
        self.ignored_inactive = {PAH: 0, CDOM: 0}
        self.ignored_no_position = {PAH: 0, CDOM: 0}
        self.invalid = {PAH: 0, CDOM: 0}
        self.search_active = False
        self.survey_active = False
        self.refine_active = False
        self.nav: dict[str, float] = {}
        self.detections: list[tuple[float, float, float]] = []
        self.current_sums = {v.name: [0.0, 0] for v in CURRENT_VARS}  # sum and count per axis
        self.sonar = NO_SONAR
        self.survey_done = False
        self.refining = False     # the closer survey asked for, its REFINE_COMPLETE awaited
        self.refine_started = False
        self.refine_asked_at = 0.0
        self.first = (None, 0.0)  # the estimate at SURVEY_COMPLETE and its seconds
        self.sample_done = False
        self.saved: list[Path] = []
        self.survey_result = "waiting for GEN_FLUOR_SURVEY_WAYPOINTS_CMD"
        self.sample_result = "waiting for SURVEY_COMPLETE"
        preload_grouping()   # the sonar prior groups detections

    # -- mail ----------------------------------------------------------------------------------

    def mail_table(self):
        return {
            PAH: on_number(lambda value, time: self._on_reading(PAH, value, time), stamped=True),
            CDOM: on_number(lambda value, time: self._on_reading(CDOM, value, time), stamped=True),
            PAH_FLAG: on_message(self._on_flag),
            CDOM_FLAG: on_message(self._on_flag),
            CLUSTERS: on_text(self._on_clusters),
            "SEARCH_ACTIVE": on_flag(lambda active: setattr(self, "search_active", active)),
            "SURVEY_ACTIVE": on_flag(lambda active: setattr(self, "survey_active", active)),
            "REFINE_ACTIVE": on_flag(self._on_refine_active),
            "GEN_FLUOR_SURVEY_WAYPOINTS_CMD": on_flag(self._on_survey_command),
            "SURVEY_COMPLETE": on_flag(self._on_survey_complete),
            "REFINE_COMPLETE": on_flag(self._on_refine_complete),
            **nav_into(self.nav, ("x", "y")),
            **{v.name: on_number(lambda value, name=v.name: self._on_current(name, value), -MAX_CURRENT_M_S,
                                 MAX_CURRENT_M_S) for v in CURRENT_VARS},
        }

    def on_bad_mail(self, name: str, text: str) -> None:
        if name in self.invalid:
            self.invalid[name] += 1
        self.report_error(f"{text} (skipped)")

    def _on_flag(self, msg) -> None:
        # a flag that is not a number rejects its reading (QualityGate treats NaN as all bits)
        value = message_number(msg)
        self.gates[self.flag_of[msg.key()]].add_flag(msg.time(), value)

    @property
    def recording(self) -> bool:
        """Readings, detections and currents count while the search or a survey runs."""
        return self.search_active or self.survey_active or self.refine_active

    def _on_reading(self, sensor: str, value: float, time: float) -> None:
        if not self.recording:
            self.ignored_inactive[sensor] += 1
            return
        if len(self.nav) < 2:
            if not self.ignored_no_position[sensor]:
                self.report_run_warning(f"{sensor} before NAV_X/NAV_Y: readings ignored until a position arrives")
            self.ignored_no_position[sensor] += 1
            return
        phase = SEARCH if self.search_active else SURVEY
        self.gates[sensor].add_reading(time, value, (self.nav["x"], self.nav["y"], phase))

    def _on_current(self, name: str, value: float) -> None:
        if self.recording:
            self.current_sums[name][0] += value
            self.current_sums[name][1] += 1

    def _current(self) -> tuple[float, float] | None:
        """The mean current estimate (m/s east, north) of the mission, or None without one."""
        if not all(count for _, count in self.current_sums.values()):
            return None
        east, north = (total / count for total, count in self.current_sums.values())
        return east, north

    def _on_clusters(self, text: str) -> None:
        if not self.recording:
            return
        detections, errors = parse_cluster_list(text)
        self.detections += [(d.x, d.y, d.radius) for d in detections]
        for error in errors:
            self.report_error(f"{CLUSTERS}: {error} (skipped)")

    def _release(self, now: float | None) -> None:
        """Move readings whose quality flag is settled into the map (all of them when now is None)."""
        for t, value, (x, y, phase) in self.gates[PAH].release(now):
            self.map.add_pah(x, y, value, phase, t)
            if self.post_view:
                self.pah_seen.append(value)
                colour = view_colour(value, min(self.pah_seen), max(self.pah_seen))
                self.notify("VIEW_POINT", view_point(x, y, f"{self.community}_pah_{len(self.pah_seen)}",
                                                     vertex_color=colour, vertex_size=4))
        for _, value, (x, y, phase) in self.gates[CDOM].release(now):
            self.map.add_cdom(x, y, value, phase)

    # -- the two commands ----------------------------------------------------------------------

    def _on_survey_command(self, requested: bool) -> None:
        if self.survey_done or not requested:
            return
        self.survey_done = True
        self._release(None)
        xy, values = self.map.pah_readings(SEARCH)
        background = self.map.background()
        centre = fallback_centre(xy, values, self.fallback_config, times=self.map.pah_times(SEARCH),
                                 lag_s=self.source_config.sensor_lag_s, current=self._current(),
                                 background=None if background is None else (background.level, background.noise))
        if centre is None:
            self.notify("RETURN_REQ", "true")
            self.survey_result = "no search reading: RETURN_REQ = true"
            self.report_event(self.survey_result)
            return
        update = format_polygon([(centre.x, centre.y)], self.decimals)
        self.notify("SURVEY_UPDATES", update)
        self.notify("NUM_SURVEY_WAYPOINTS", "1")
        self.notify("SURVEY_REQ", "true")
        self.survey_result = f"survey {centre.how} (highest PAH {centre.peak_value:.3g} QSU): {update}"
        self.report_event(self.survey_result)

    def _on_survey_complete(self, complete: bool) -> None:
        if self.sample_done or self.refining or not complete:
            return
        estimate, seconds = self._timed_estimate()
        position = (self.nav["x"], self.nav["y"]) if len(self.nav) == 2 else None
        plan = plan_refine(estimate, self.refine_config, current=self._current(), start=position,
                           sonar=self.sonar)
        if plan is None:
            self._publish_sample(estimate, seconds)
            return
        self.refining, self.refine_asked_at, self.first = True, pymoos.time(), (estimate, seconds)
        update = format_polygon(plan.points, self.decimals)
        self.notify("REFINE_UPDATES", update)
        self.notify("REFINE_REQ", "true")
        self.sample_result = (f"closer survey first ({_odds(estimate)}, 90 % within "
                              f"{estimate.radius_m:.2f} m, {estimate.regime}): {plan.how} [{seconds:.2f} s]; "
                              "waiting for REFINE_COMPLETE")
        self.report_event(self.sample_result)

    def _on_refine_active(self, active: bool) -> None:
        self.refine_active = active
        self.refine_started |= active

    def _on_refine_complete(self, complete: bool) -> None:
        if self.sample_done or not self.refining or not complete:
            return
        self._publish_sample(*self._timed_estimate())

    def _timed_estimate(self):
        """The estimate from every reading so far (None: too few, or it failed), and its seconds."""
        self._release(None)
        started = time.perf_counter()
        try:
            estimate = self._estimate()
        except Exception:  # reported; the vehicle is sent home rather than left loitering
            self.report_exception("the source estimate")
            estimate = None
        return estimate, time.perf_counter() - started

    def _publish_sample(self, estimate, seconds: float) -> None:
        """The sample waypoint (or RETURN without one), once; the map saved."""
        self.sample_done = True
        if estimate is None or not estimate.detected:
            self.notify("SAMPLE_REQ", "false")
            self.notify("RETURN_REQ", "true")
            found = "too few readings" if estimate is None else _odds(estimate)
            self.sample_result = (f"no seep in the PAH ({found}; a sample needs "
                                  f"{self.source_config.min_probability:g}): "
                                  "SAMPLE_REQ = false, RETURN_REQ = true")
        else:
            update = format_polygon([(estimate.x, estimate.y)], self.decimals)
            self.notify("SAMPLE_WAYPOINT_UNCERTAINTY", round(estimate.radius_m, 3))
            self.notify("FLUORESCENCE_WAYPOINTS", update)
            if self.post_view:
                self.notify("VIEW_POINT", view_point(estimate.x, estimate.y, f"{self.community}_sample",
                                                     vertex_color="green", vertex_size=8))
                self.notify("VIEW_CIRCLE", view_circle(estimate.x, estimate.y, estimate.radius_m,
                                                       f"{self.community}_sample_90", edge_color="green"))
            self.notify("SAMPLE_REQ", "true")
            sonar = ("near an acoustic target" if estimate.sonar_target is not None
                     else "no acoustic target near" if self.detections else "no acoustic target")
            self.sample_result = (f"sample at P(seep) = {estimate.probability:.3f}, 90 % within "
                                  f"{estimate.radius_m:.2f} m ({estimate.regime}), {sonar}: {update}")
        self.sample_result += f" [{seconds:.2f} s]"
        self.report_event(self.sample_result)
        if estimate is not None:
            self._save(estimate)

    def _estimate(self):
        """The fused source estimate from every reading and detection recorded (None: too few readings)."""
        background = self.map.background()
        if background is None:
            return None
        self.sonar = SonarPrior.from_detections(self.detections, self.source_config)
        xy, values = self.map.pah_readings(self.sample_phase)
        return locate_source(xy, values, self.source_config, self.sonar, noise=background.noise,
                             times=self.map.pah_times(self.sample_phase), current=self._current())

    def _save(self, estimate) -> None:
        stem = self.log_dir / time.strftime("prob_map_%Y%m%d_%H%M%S")
        try:
            self.saved = [save_png(estimate, stem.with_suffix(".png"), self.sonar.targets),
                          save_csv(estimate, stem.with_suffix(".csv"))]
        except OSError as exc:
            self.report_error(f"could not save the map: {exc}")
            return
        self.notify("PROB_MAP_FILE", str(self.saved[1].resolve()))
        self.report_event(f"map saved: {self.saved[0]} and {self.saved[1].name}")

    # -- loop, shutdown, appcast ---------------------------------------------------------------

    def iterate(self) -> None:
        now = pymoos.time()
        self._release(now)
        if (self.refining and not self.refine_started and not self.sample_done
                and now - self.refine_asked_at > self.refine_config.wait_s):
            self.report_run_warning(f"no REFINE_ACTIVE {self.refine_config.wait_s:g} s after REFINE_REQ: the "
                                    "mission flies no closer survey (refine = false skips it); sampling at the "
                                    "first estimate")
            self._publish_sample(*self.first)

    def on_quit(self) -> None:
        self._release(None)
        if not self.saved and self.map.num_readings:
            try:
                estimate = self._estimate()
            except Exception:  # at exit: reported, nothing more to lose
                self.report_exception("the source estimate at exit")
                return
            if estimate is not None:
                self._save(estimate)

    def build_report(self) -> str:
        background = self.map.background()
        nav = ("not received" if len(self.nav) < 2
               else f"x={self.nav['x']:.1f} y={self.nav['y']:.1f}")
        phase = ("search" if self.search_active else "survey" if self.survey_active
                 else "closer survey" if self.refine_active else "not recording")
        lines = [
            f"Phase: {phase}   Nav: {nav}",
            f"PAH readings in the map: {self.map.num_readings} (search {self.map.count(SEARCH)}, "
            f"survey {self.map.count(SURVEY)})",
            "Background: " + ("none yet" if background is None else
                              f"{background.level:.4g} +- {background.noise:.3g} QSU "
                              f"from {background.count} {background.phase} readings"),
        ]
        for sensor, gate in self.gates.items():
            lines.append(f"{sensor}: used {gate.accepted}, flagged {gate.rejected}, waiting {gate.pending}, "
                         f"outside search/survey {self.ignored_inactive[sensor]}, "
                         f"no position {self.ignored_no_position[sensor]}, invalid {self.invalid[sensor]}")
        lines.append(f"Sonar detections recorded: {len(self.detections)}")
        current = self._current()
        lines.append("Current estimate: " + ("none" if current is None else
                     f"{current[0]:+.3f}, {current[1]:+.3f} m/s east, north (mean of "
                     f"{min(count for _, count in self.current_sums.values())} estimates)"))
        lines += [f"Survey waypoint: {self.survey_result}", f"Sample waypoint: {self.sample_result}"]
        if self.saved:
            lines.append(f"Map: {self.saved[0]}")
        return "\n".join(lines)


def _odds(estimate) -> str:
    """P(seep) as the appcast says it: the chance of a plume the survey did not read counted, and
    from the plume alone (what the closer survey is decided on)."""
    return f"P(seep) = {estimate.probability:.3f}, {estimate.plume_probability:.3f} from the plume alone"


def main(argv: list[str] | None = None) -> int:
    return run_app(ProbMapper, argv)


if __name__ == "__main__":
    sys.exit(main())
