"""pProbMapper: a probability map of oil from PAH fluorescence; the sample (and fallback survey)
waypoint generator.

A thin MOOS shell over ``auvplume.probmap`` with the interface of the thesis' app (Appendix
C.5.7). Readings taken while SEARCH_ACTIVE or SURVEY_ACTIVE is 'true' are paired with their
quality flags and placed at the vehicle's position on a local grid. GEN_FLUOR_SURVEY_WAYPOINTS_CMD
asks for one survey waypoint at the highest PAH reading of the search; SURVEY_COMPLETE asks for
the sample waypoint at the most probable cell, and saves the map (PNG and CSV).
"""
from __future__ import annotations

import sys
import time
import traceback
from pathlib import Path

from auvplume import moos as pymoos
from auvplume.apps.conventions import default_log_dir
from auvplume.moos.app import ConfigError, MOOSApp, Param, Var, nav_into, on_flag, on_message, on_number, run_app
from auvplume.moos.mail import message_number
from auvplume.probmap import ALL_BITS, SEARCH, SURVEY, FluorescenceMap, MapConfig, QualityGate, save_csv, save_png
from auvplume.survey import format_polygon

PAH = "UVILUX_PAH_FLUORESCENCE"
CDOM = "UVILUX_CDOM_FLUORESCENCE"
FLAG_SUFFIX = "_QUALITY_FLAG"
PAH_FLAG = "UVILUX_PAH" + FLAG_SUFFIX
CDOM_FLAG = "UVILUX_CDOM" + FLAG_SUFFIX


class ProbMapper(MOOSApp):
    NAME = "pProbMapper"
    SUMMARY = "Maps the probability of oil from PAH fluorescence and publishes the sample waypoint"

    PARAMETERS = [
        Param("cell_size", "double", 5.0, "Grid cell size, m (cells aligned to the local origin)", lo=1e-3),
        Param("plume_shift", "double", 3.0, "Plume model: a plume reading is the background raised "
              "by this many noise standard deviations", lo=1e-3),
        Param("prior_probability", "double", 0.01, "Prior probability of oil in a cell", lo=1e-9, hi=1 - 1e-9),
        Param("min_probability", "double", 0.9, "A sample waypoint needs a cell at least this probable",
              lo=1e-9, hi=1 - 1e-9),
        Param("smoothing", "double", 5.0, "Standard deviation (m) of the Gaussian that shares a "
              "reading's evidence with nearby cells; 0 = off", lo=0.0),
        Param("max_effective_readings", "double", 10.0, "Evidence per cell is capped at this many "
              "readings (successive readings are correlated)", lo=1e-3),
        Param("min_noise", "double", 0.01, "Lower bound of the background noise estimate, QSU", lo=1e-12),
        Param("min_background_readings", "int", 20, "Search readings needed to estimate the "
              "background from the search alone (else all readings are used)", lo=1),
        Param("quality_flag_tolerance", "double", 0.5, "A reading takes the quality flag stamped "
              "nearest to it within this many seconds (else the last one before it)", lo=0.0, hi=60.0),
        Param("quality_flag_mask", "int", ALL_BITS, "Quality flag bits that reject a reading "
              "(decimal or 0x hex; default all bits)", lo=0),
        Param("waypoint_decimals", "int", 2, "Decimals of the coordinates in the waypoint strings", lo=0, hi=6),
        Param("log_dir", "string", None, "Where the map is saved (prob_map_YYYYMMDD_HHMMSS.png and "
              ".csv); default: /log if it exists, else the working directory"),
    ]

    SUBSCRIBES = [
        Var(PAH, "double", "PAH fluorescence, QSU: the map's input"),
        Var(CDOM, "double", "CDOM fluorescence, QSU: mapped and exported, not used for the probability"),
        Var(PAH_FLAG, "double", "Bit-packed UviLux quality flags of the PAH sensor; a reading with "
            "a flag set is not used (and is counted)"),
        Var(CDOM_FLAG, "double", "Quality flags of the CDOM sensor, likewise"),
        Var("SEARCH_ACTIVE", "string", "'true' while the search runs: readings are recorded"),
        Var("SURVEY_ACTIVE", "string", "'true' while the surveys run: readings are recorded"),
        Var("GEN_FLUOR_SURVEY_WAYPOINTS_CMD", "string", "'true': publish one survey waypoint at "
            "the highest PAH reading of the search (once)"),
        Var("SURVEY_COMPLETE", "string", "'true': compute the map, publish the sample waypoint, "
            "save the map (once)"),
        Var("NAV_X", "double", "Vehicle easting in the local frame, m (where readings are placed)"),
        Var("NAV_Y", "double", "Vehicle northing in the local frame, m"),
    ]

    PUBLISHES = [
        Var("SURVEY_UPDATES", "string", "The fallback survey waypoint: 'polygon = x,y : x,y' "
            "(written twice for the waypoint behaviour)"),
        Var("NUM_SURVEY_WAYPOINTS", "string", "'1' when SURVEY_UPDATES is published"),
        Var("SURVEY_REQ", "string", "'true' when the survey waypoint is published"),
        Var("FLUORESCENCE_WAYPOINTS", "string", "The sample waypoint: 'polygon = x,y : x,y' "
            "(two waypoints, the first is used)"),
        Var("SAMPLE_REQ", "string", "'true' with a sample waypoint, 'false' when no cell reaches "
            "min_probability"),
        Var("RETURN_REQ", "string", "'true' when there is no survey or sample waypoint"),
        Var("PROB_MAP_FILE", "string", "Path of the saved map's CSV (prob_map_<time>.csv, the PNG "
            "beside it), posted when it is saved: auvplume view draws it"),
    ]

    # -- start-up ------------------------------------------------------------------------------

    def on_startup(self, config, mission) -> None:
        self.map_config = MapConfig(
            cell_size_m=self.param("cell_size"),
            plume_shift_sigmas=self.param("plume_shift"),
            prior_probability=self.param("prior_probability"),
            min_probability=self.param("min_probability"),
            smoothing_m=self.param("smoothing"),
            max_effective_readings=self.param("max_effective_readings"),
            min_noise=self.param("min_noise"),
            min_background_readings=self.param("min_background_readings"),
        )
        tolerance, mask = self.param("quality_flag_tolerance"), self.param("quality_flag_mask")
        self.decimals = self.param("waypoint_decimals")
        log_dir = Path(self.param("log_dir") or default_log_dir()).expanduser()
        try:
            log_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"parameter 'log_dir' = {str(log_dir)!r}: {exc} ({config.source})") from None
        self.log_dir = log_dir
        self.map = FluorescenceMap(self.map_config)
        self.gates = {PAH: QualityGate(tolerance, mask), CDOM: QualityGate(tolerance, mask)}
        self.flag_of = {PAH_FLAG: PAH, CDOM_FLAG: CDOM}
        self.ignored_inactive = {PAH: 0, CDOM: 0}
        self.ignored_no_position = {PAH: 0, CDOM: 0}
        self.invalid = {PAH: 0, CDOM: 0}
        self.search_active = False
        self.survey_active = False
        self.nav: dict[str, float] = {}
        self.survey_done = False
        self.sample_done = False
        self.saved: list[Path] = []
        self.survey_result = "waiting for GEN_FLUOR_SURVEY_WAYPOINTS_CMD"
        self.sample_result = "waiting for SURVEY_COMPLETE"
        self.last_error = ""

    # -- mail ----------------------------------------------------------------------------------

    def mail_table(self):
        return {
            PAH: on_number(lambda value, time: self._on_reading(PAH, value, time), stamped=True),
            CDOM: on_number(lambda value, time: self._on_reading(CDOM, value, time), stamped=True),
            PAH_FLAG: on_message(self._on_flag),
            CDOM_FLAG: on_message(self._on_flag),
            "SEARCH_ACTIVE": on_flag(lambda active: setattr(self, "search_active", active)),
            "SURVEY_ACTIVE": on_flag(lambda active: setattr(self, "survey_active", active)),
            "GEN_FLUOR_SURVEY_WAYPOINTS_CMD": on_flag(self._on_survey_command),
            "SURVEY_COMPLETE": on_flag(self._on_survey_complete),
            **nav_into(self.nav, ("x", "y")),
        }

    def on_bad_mail(self, name: str, text: str) -> None:
        if name in self.invalid:
            self.invalid[name] += 1
        self._error(f"{text} (skipped)")

    def _on_flag(self, msg) -> None:
        # a flag that is not a number rejects its reading (QualityGate treats NaN as all bits)
        value = message_number(msg)
        self.gates[self.flag_of[msg.key()]].add_flag(msg.time(), value)

    def _on_reading(self, sensor: str, value: float, time: float) -> None:
        if not (self.search_active or self.survey_active):
            self.ignored_inactive[sensor] += 1
            return
        if len(self.nav) < 2:
            if not self.ignored_no_position[sensor]:
                self.report_run_warning(f"{sensor} before NAV_X/NAV_Y: readings ignored until a position arrives")
            self.ignored_no_position[sensor] += 1
            return
        phase = SEARCH if self.search_active else SURVEY
        self.gates[sensor].add_reading(time, value, (self.nav["x"], self.nav["y"], phase))

    def _release(self, now: float | None) -> None:
        """Move readings whose quality flag is settled into the map (all of them when now is None)."""
        for sensor, gate in self.gates.items():
            add = self.map.add_pah if sensor == PAH else self.map.add_cdom
            for _, value, (x, y, phase) in gate.release(now):
                add(x, y, value, phase)

    # -- the two commands ----------------------------------------------------------------------

    def _on_survey_command(self, requested: bool) -> None:
        if self.survey_done or not requested:
            return
        self.survey_done = True
        self._release(None)
        peak = self.map.peak(SEARCH)
        if peak is None:
            self.notify("RETURN_REQ", "true")
            self.survey_result = "no search reading: RETURN_REQ = true"
            self.report_event(self.survey_result)
            return
        update = format_polygon([(peak.x, peak.y)], self.decimals)
        self.notify("SURVEY_UPDATES", update)
        self.notify("NUM_SURVEY_WAYPOINTS", "1")
        self.notify("SURVEY_REQ", "true")
        self.survey_result = f"survey at the search's highest PAH {peak.value:.3g} QSU: {update}"
        self.report_event(self.survey_result)

    def _on_survey_complete(self, complete: bool) -> None:
        if self.sample_done or not complete:
            return
        self.sample_done = True
        self._release(None)
        try:
            result = self.map.compute()
            best = result.most_probable(self.map_config.min_probability) if result is not None else None
        except Exception as exc:  # reported; the vehicle is sent home rather than left loitering
            traceback.print_exc(file=sys.stderr)
            self._error(f"probability map failed: {type(exc).__name__}: {exc}")
            result, best = None, None
        if best is None:
            self.notify("SAMPLE_REQ", "false")
            self.notify("RETURN_REQ", "true")
            top = float(result.probability.max()) if result is not None else 0.0
            self.sample_result = (f"no cell reaches P = {self.map_config.min_probability:g} "
                                  f"(highest {top:.3f}): SAMPLE_REQ = false, RETURN_REQ = true")
        else:
            x, y, probability = best
            update = format_polygon([(x, y)], self.decimals)
            self.notify("FLUORESCENCE_WAYPOINTS", update)
            self.notify("SAMPLE_REQ", "true")
            self.sample_result = f"sample at P = {probability:.3f}: {update}"
        self.report_event(self.sample_result)
        if result is not None:
            self._save(result, [best[:2]] if best else [])

    def _save(self, result, marks) -> None:
        stem = self.log_dir / time.strftime("prob_map_%Y%m%d_%H%M%S")
        try:
            self.saved = [save_png(result, stem.with_suffix(".png"), marks), save_csv(result, stem.with_suffix(".csv"))]
        except OSError as exc:
            self._error(f"could not save the map: {exc}")
            return
        self.notify("PROB_MAP_FILE", str(self.saved[1].resolve()))
        self.report_event(f"map saved: {self.saved[0]} and {self.saved[1].name}")

    # -- loop, shutdown, appcast ---------------------------------------------------------------

    def iterate(self) -> None:
        self._release(pymoos.time())

    def on_quit(self) -> None:
        self._release(None)
        if not self.saved and self.map.num_readings:
            result = self.map.compute()
            if result is not None:
                self._save(result, [])

    def _error(self, text: str) -> None:
        self.last_error = text
        self.report_run_warning(text)

    def build_report(self) -> str:
        background = self.map.background()
        nav = ("not received" if len(self.nav) < 2
               else f"x={self.nav['x']:.1f} y={self.nav['y']:.1f}")
        phase = "search" if self.search_active else "survey" if self.survey_active else "not recording"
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
        lines += [f"Survey waypoint: {self.survey_result}", f"Sample waypoint: {self.sample_result}"]
        if self.saved:
            lines.append(f"Map: {self.saved[0]}")
        if self.last_error:
            lines += ["", f"Last error: {self.last_error}"]
        return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    return run_app(ProbMapper, argv)


if __name__ == "__main__":
    sys.exit(main())
