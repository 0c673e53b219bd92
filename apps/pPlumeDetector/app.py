"""pPlumeDetector: finds plume-like high-density clusters in Ping360 sweeps and publishes them.

A thin MOOS shell over ``auvplume.detection`` with the interface of the thesis' app (Appendix
C.5.4). Its mail feeds the library's sweep pipeline (:class:`SweepPipeline`, which ``auvplume
detect --alog`` runs too): pings are range-gated and segmented as they arrive (cheap, on the mail
thread), each beam gets the nav at its own ping time, and a finished sweep is handed to a worker
thread that grids, clusters and georeferences it, so mail keeps flowing meanwhile. Results are
published from the app thread.
"""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path

from auvplume import moos as pymoos
from auvplume.apps.conventions import ORIGIN_VARS, StateVars, default_log_dir, on_origin
from auvplume.detection import DetectorConfig, SonarMount, TrackerConfig, confirmed_list
from auvplume.detection.pipeline import SONAR_PREFIX, FinishedSweep, SweepPipeline
from auvplume.detection.products import ClusterRecord, ProductWriter, Track, cluster_records
from auvplume.detection.worker import SweepWorker
from auvplume.formats import format_cluster_list
from auvplume.moos.app import ConfigError, MOOSApp, Param, Var, on_flag, on_nav, on_number, run_app
from auvplume.moos.interface import params_from
from auvplume.moos.mail import sonar_prefix
from auvplume.ping360.messages import MalformedPing, decode_ping
from auvplume.ping360.settings import SonarSettings
from auvplume.tunable import bounds_of

STATES = {"DB_CONNECTED": 1, "STANDBY": 2, "ACTIVE": 3}
STATUSES = {"GOOD": 1, "DB_REGISTRATION_ERROR": -1, "TIMEOUT": -2, "PROCESSING_ERROR": -3}

# Sonar variables, named [PREFIX_]<suffix> like iPing360Device's (Appendix C.5.3).
SONAR_SUFFIXES = ("NUMBER_OF_SAMPLES", "NUM_STEPS", "START_ANGLE_GRADS", "STOP_ANGLE_GRADS",
                  "RANGE", "PING_DATA", "TRANSMIT_ENABLE", "SPEED_OF_SOUND")
CONFIRM_PARAMS = {"confirm_hits": "confirm_hits", "confirm_window": "window",   # -> TrackerConfig
                  "confirm_gate": "gate_m"}   # (its defaults are benchmarks/detection.py's)
MAX_BACKLOG = 3           # queued sweeps before a run warning says processing is behind
# ProcessConfig key -> DetectorConfig field (thesis Table 3.1): defaults, bounds, descriptions
DETECTOR_PARAMS = {"segmentation_threshold": "segmentation_threshold_percent",
                   "block_width": "block_width_m", "min_fill": "min_fill_percent",
                   "noise_range": "noise_range_m", "image_width": "image_width_px",
                   "instrument_offset_x": "instrument_offset_x_m",
                   "instrument_offset_y": "instrument_offset_y_m"}
METHOD_PARAMS = {"clustering_method": "clustering_method", "reject_extended": "reject_extended"}
MOUNT_PARAMS = {"sonar_bow_angle": "bow_angle_grads", "sonar_clockwise": "clockwise"}   # -> SonarMount


class PlumeDetector(MOOSApp):
    NAME = "pPlumeDetector"
    SUMMARY = "Detects plume-like clusters in Ping360 sector scans and publishes their positions"

    PARAMETERS = [
        Param("sonar_prefix", "string", SONAR_PREFIX, "Prefix of the sonar variables ('' for none); "
              "an underscore is appended as iPing360Device does"),
        *params_from(DetectorConfig, DETECTOR_PARAMS),
        Param("num_cluster_outputs", "int", 5, "How many PLUME_DETECTOR_CLUSTER_<N>_* triples to post",
              lo=0, hi=100),
        *params_from(DetectorConfig, METHOD_PARAMS),
        *params_from(SonarMount, MOUNT_PARAMS),
        Param("ping_timeout", "double", 5.0, "Seconds without pings while ACTIVE before TIMEOUT", lo=0.01),
        Param("save_images", "bool", True, "Save the per-sweep images and Scan_N_Data.txt"),
        Param("log_dir", "string", None, "Where the plume_detector_data_<time> directory is "
              "created (default: /log if it exists, else the working directory)"),
        Param("view_circles", "bool", True, "Post VIEW_CIRCLE so pMarineViewer draws the detections"),
        *params_from(TrackerConfig, CONFIRM_PARAMS),
    ]

    SUBSCRIBES = [
        Var("[PREFIX_]NUMBER_OF_SAMPLES", "double", "Samples per ping requested; a ping carrying another "
            "count is used as it is, with a run warning"),
        Var("[PREFIX_]NUM_STEPS", "double", "Gradians between pings (default 1)"),
        Var("[PREFIX_]START_ANGLE_GRADS", "double", "Sector start angle, gradians (required)"),
        Var("[PREFIX_]STOP_ANGLE_GRADS", "double", "Sector stop angle, gradians (required)"),
        Var("[PREFIX_]RANGE", "double", "Sonar range, m (used when a ping's own range is unknown)"),
        Var("[PREFIX_]PING_DATA", "binary", "Raw 2300 device_data or 2301 auto_device_data frame"),
        Var("[PREFIX_]TRANSMIT_ENABLE", "double", "1 while the sonar pings: STANDBY -> ACTIVE"),
        Var("[PREFIX_]SPEED_OF_SOUND", "double", "Speed of sound, m/s (default 1500)"),
        Var("NAV_X", "double", "Vehicle easting in the local frame, m"),
        Var("NAV_Y", "double", "Vehicle northing in the local frame, m"),
        Var("NAV_HEADING", "double", "Vehicle heading, degrees true"),
        *ORIGIN_VARS,
        Var("PLUME_DETECTOR_CSV_WRITE_CMD", "double", "1: write the CSV of all cluster centres so far"),
    ]

    PUBLISHES = [
        Var("PLUME_DETECTOR_NUM_SCANS", "double", "Sector scans completed"),
        Var("PLUME_DETECTOR_CLUSTERING_BLOCK_WIDTH", "double", "Clustering block width, pixels"),
        Var("PLUME_DETECTOR_CLUSTER_<N>_X_M", "double", "Cluster N centre easting (local frame), m; "
            "N = 1..num_cluster_outputs, largest radius first, 0 when fewer clusters"),
        Var("PLUME_DETECTOR_CLUSTER_<N>_Y_M", "double", "Cluster N centre northing (local frame), m"),
        Var("PLUME_DETECTOR_CLUSTER_<N>_RADIUS_M", "double", "Cluster N radius, m"),
        Var("PLUME_DETECTOR_NUM_CLUSTERS", "double", "Clusters detected in the last sector scan"),
        Var("PLUME_DETECTOR_CLUSTER_CENTERS_LIST", "string", "All clusters of the last scan, largest "
            "first: x1,y1,r1:x2,y2,r2 (2 decimals; empty when none)"),
        *StateVars.variables("PLUME_DETECTOR", STATES, STATUSES),
        Var("PLUME_DETECTOR_CLUSTERING_TIME_SECS", "double", "Clustering time of the last scan, s"),
        Var("PLUME_DETECTOR_TOTAL_PROCESSING_TIME_SECS", "double", "Time to grid, cluster, "
            "georeference and save the images of the last scan, s (posted last for each scan)"),
        Var("VIEW_CIRCLE", "string", "One circle per cluster output for pMarineViewer "
            "(label plume_<N>; inactive when unused)"),
        Var("PLUME_DETECTOR_CONFIRMED_LIST", "string", "Every plume confirmed so far (seen in "
            "confirm_hits of the last confirm_window sweeps), in order of confirmation: "
            "x,y,radius,sightings,uncertainty:... (local m, centre and radius the means of all its "
            "sightings, uncertainty the 1-sigma of that centre; empty when none); after each scan"),
        Var("PLUME_DETECTOR_NUM_CONFIRMED", "double", "Plumes confirmed so far"),
    ]

    # -- start-up ------------------------------------------------------------------------------

    def on_startup(self, config, mission) -> None:
        prefix = sonar_prefix(self.param("sonar_prefix"))
        self.detector_config = DetectorConfig(
            **{name: self.param(key) for key, name in {**DETECTOR_PARAMS, **METHOD_PARAMS}.items()},
            mount=SonarMount(**{name: self.param(key) for key, name in MOUNT_PARAMS.items()}),
        )
        self.num_outputs = self.param("num_cluster_outputs")
        self.ping_timeout = self.param("ping_timeout")
        self.view_circles = self.param("view_circles")
        log_dir = Path(self.param("log_dir") or default_log_dir()).expanduser()
        try:  # as pLogger does with its Path: made when missing
            log_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"parameter 'log_dir' = {str(log_dir)!r} is not a usable directory: "
                              f"{exc.strerror} ({config.source})") from None

        self.sonar = {suffix: prefix + suffix for suffix in SONAR_SUFFIXES}
        self.products = ProductWriter.in_log_dir(log_dir, save_images=self.param("save_images"))
        self.worker = SweepWorker(self.products)
        try:
            confirmation = TrackerConfig(**{name: self.param(key) for key, name in CONFIRM_PARAMS.items()})
        except ValueError as exc:
            raise ConfigError(f"parameters confirm_hits/confirm_window: {exc} ({config.source})") from None
        # Its waits are for mail in transit, which a time warp does not speed up: wall seconds.
        # A MOOSDB hands a registering app the last ping and nav, maybe minutes old: sweeps are
        # built only from mail stamped after start-up.
        self.pipeline = SweepPipeline(self.detector_config, clock=time.monotonic, confirmation=confirmation,
                                      not_before=pymoos.time())
        self._cut_sweeps = 0
        if mission is not None:  # the LatOrigin/LongOrigin globals, until LAT_ORIGIN/LONG_ORIGIN mail
            self.pipeline.set_origin(mission.lat_origin, mission.long_origin)
        self.num_samples: int | None = None

        # published on every change and again after every (re)connect
        self.states = StateVars(self, "PLUME_DETECTOR", STATES, STATUSES, "DB_CONNECTED")
        self.last_ping_time: float | None = None
        self.active_since: float | None = None
        self.last_clusters: list = []
        self.detections: list[ClusterRecord] = []
        self.track = Track()
        self._circles_posted = 0

    def on_connect(self) -> None:
        self.states.connected()
        self._update_state()

    # -- mail ----------------------------------------------------------------------------------

    def mail_table(self):
        sonar, pipeline = self.sonar, self.pipeline

        def setting(name):
            return lambda value: pipeline.set_sonar(name, value)

        return {
            sonar["NUMBER_OF_SAMPLES"]: on_number(self._set_num_samples, lo=1),
            sonar["NUM_STEPS"]: on_number(setting("NUM_STEPS")),
            sonar["START_ANGLE_GRADS"]: on_number(setting("START_ANGLE_GRADS")),
            sonar["STOP_ANGLE_GRADS"]: on_number(setting("STOP_ANGLE_GRADS")),
            sonar["RANGE"]: on_number(setting("RANGE"), **bounds_of(SonarSettings, "range_m")),
            sonar["PING_DATA"]: self._on_ping_data,
            sonar["TRANSMIT_ENABLE"]: on_flag(setting("TRANSMIT_ENABLE")),
            sonar["SPEED_OF_SOUND"]: on_number(setting("SPEED_OF_SOUND"), **bounds_of(SonarSettings, "speed_of_sound")),
            **on_nav(self._set_nav),
            **on_origin(pipeline.set_origin),
            "PLUME_DETECTOR_CSV_WRITE_CMD": on_flag(self._on_csv_command),
        }

    def on_mail(self, msg) -> None:
        self._publish_finished()
        super().on_mail(msg)
        self._submit_finished()
        self._update_state()

    def on_bad_mail(self, name: str, text: str) -> None:
        self.report_error(f"{text}; keeping the last good value")

    def _set_num_samples(self, samples: float) -> None:
        self.num_samples = int(round(samples))

    def _set_nav(self, field: str, value: float, time: float) -> None:
        self.pipeline.add_nav(field, value, time)
        if field != "heading":
            nav = self.pipeline.nav.latest()
            self.track.add(nav.x, nav.y)

    def _on_csv_command(self, write: bool) -> None:
        if not write:
            return
        try:
            path = self.products.write_csv(self.detections)
        except OSError as exc:
            self.report_run_warning(f"could not write the cluster centres CSV: {exc}")
            return
        self.report_event(f"wrote {len(self.detections)} cluster centres to {path}")

    def _on_ping_data(self, msg) -> None:
        if self.states.state != "ACTIVE":
            return
        self.last_ping_time = pymoos.time()
        name = msg.key()
        try:
            ping = decode_ping(msg.binary_data())
        except MalformedPing as exc:
            self.report_error(f"{name}: {exc}")
            return
        if self.num_samples is not None and ping.number_of_samples != self.num_samples:
            # The device may change the count to fit its sample period limits; the ping says
            # what it carries (decode_ping checked that), so it is used as it is.
            self.report_run_warning(f"{name}: pings carry {ping.number_of_samples} samples, "
                                    f"{self.sonar['NUMBER_OF_SAMPLES']} is {self.num_samples}")
        try:
            self.pipeline.add_ping(ping, msg.time())
        except ValueError as exc:  # reported and skipped, the next ping is handled as usual
            self.report_error(f"{name} at angle {ping.angle}: {exc}")
            return
        self._set_good()

    def _submit_finished(self) -> None:
        """Hand the sweeps the pipeline has finished (their nav is in) to the worker."""
        for finished in self.pipeline.poll():
            self.notify("PLUME_DETECTOR_NUM_SCANS", finished.scan)
            self.worker.submit(finished)
        if self.pipeline.cut_sweeps != self._cut_sweeps:
            self._cut_sweeps = self.pipeline.cut_sweeps
            self.report_event(self.pipeline.last_cut)

    # -- state and status ----------------------------------------------------------------------

    def _update_state(self) -> None:
        if self.states.status == "DB_REGISTRATION_ERROR":
            return
        if not self.pipeline.configured:
            wanted = "DB_CONNECTED"
        else:
            wanted = "ACTIVE" if self.pipeline.transmitting else "STANDBY"
        if wanted == "ACTIVE" and self.states.state != "ACTIVE":
            self.active_since = pymoos.time()
            self.last_ping_time = None  # the timeout counts from now, not from an older ping
        if wanted != "ACTIVE" and self.states.status == "TIMEOUT":
            self._set_good()  # a quiet sonar is no timeout when it is meant to be
        self.states.set_state(wanted)

    # -- results -------------------------------------------------------------------------------

    def iterate(self) -> None:
        self._submit_finished()
        self._publish_finished()
        if self.worker.backlog > MAX_BACKLOG:
            self.report_run_warning("sweeps arrive faster than they are processed (queued: "
                                    f"more than {MAX_BACKLOG}); consider a smaller image_width")
        if self.states.state == "ACTIVE" and self.states.status in ("GOOD", "PROCESSING_ERROR"):
            since = self.last_ping_time if self.last_ping_time is not None else self.active_since
            if since is not None and pymoos.time() - since > self.ping_timeout:
                self.report_run_warning(self._timeout_text())
                self.states.set_status("TIMEOUT")

    def _timeout_text(self) -> str:
        return f"no {self.sonar['PING_DATA']} for {self.ping_timeout:g} s while ACTIVE"

    def _set_good(self) -> None:
        if self.states.status == "TIMEOUT":
            self.retract_run_warning(self._timeout_text())
        self.states.set_status("GOOD")

    def _publish_finished(self) -> None:
        for outcome in self.worker.finished():
            if outcome.error is not None:
                self.report_error(outcome.error)
                continue
            if outcome.product_error is not None:
                self.report_run_warning(outcome.product_error)
            self._publish_result(outcome.finished, outcome.result, outcome.products_secs)

    def _publish_result(self, finished: FinishedSweep, result, products_secs: float = 0.0) -> None:
        """A processed sweep's outputs, in scan order: where its clusters come out of the app."""
        clusters = list(result.clusters)
        self.last_clusters = clusters
        self.notify("PLUME_DETECTOR_CLUSTERING_BLOCK_WIDTH", result.block_width_px)
        self.notify("PLUME_DETECTOR_CLUSTERING_TIME_SECS", result.clustering_secs)
        self.notify("PLUME_DETECTOR_NUM_CLUSTERS", len(clusters))
        self.notify("PLUME_DETECTOR_CLUSTER_CENTERS_LIST",
                    format_cluster_list((c.x_m, c.y_m, c.radius_m) for c in clusters))
        for n in range(1, self.num_outputs + 1):
            c = clusters[n - 1] if n <= len(clusters) else None
            self.notify(f"PLUME_DETECTOR_CLUSTER_{n}_X_M", c.x_m if c else 0.0)
            self.notify(f"PLUME_DETECTOR_CLUSTER_{n}_Y_M", c.y_m if c else 0.0)
            self.notify(f"PLUME_DETECTOR_CLUSTER_{n}_RADIUS_M", c.radius_m if c else 0.0)
        if self.view_circles:
            self._post_circles(clusters)
        confirmed = self.pipeline.confirm(result)
        self.notify("PLUME_DETECTOR_CONFIRMED_LIST", confirmed_list(confirmed))
        self.notify("PLUME_DETECTOR_NUM_CONFIRMED", len(confirmed))
        self.notify("PLUME_DETECTOR_TOTAL_PROCESSING_TIME_SECS", result.total_secs + products_secs)
        self.detections += cluster_records(finished, result)

    def _post_circles(self, clusters) -> None:
        shown = min(len(clusters), self.num_outputs)
        for n in range(1, shown + 1):
            c = clusters[n - 1]
            self.notify("VIEW_CIRCLE", f"x={c.x_m:.2f},y={c.y_m:.2f},radius={max(c.radius_m, 0.1):.2f},"
                        f"label=plume_{n},edge_color=orange,fill_color=orange,fill_transparency=0.3")
        for n in range(shown + 1, self._circles_posted + 1):
            self.notify("VIEW_CIRCLE", f"x=0,y=0,radius=1,label=plume_{n},active=false")
        self._circles_posted = shown

    # -- shutdown and appcast ------------------------------------------------------------------

    def on_quit(self) -> None:
        if not self.worker.stop(timeout=30.0):
            print(f"{self.alias}: sweeps still being processed at exit were dropped", file=sys.stderr)
        for outcome in self.worker.finished():
            if outcome.result is not None:
                self._publish_result(outcome.finished, outcome.result, outcome.products_secs)
        try:
            if self.detections:
                self.products.write_csv(self.detections)
            if self.pipeline.tracker.confirmed:
                self.products.write_confirmed_csv(self.pipeline.tracker.confirmed)
            picture = self.products.write_track_picture(self.track.points(), self.detections)
        except OSError as exc:
            print(f"{self.alias}: could not write the track picture: {exc}", file=sys.stderr)
            return
        if picture is not None:
            print(f"{self.alias}: track picture {picture}", file=sys.stderr)

    def build_report(self) -> str:
        pipeline = self.pipeline
        sector = ("unknown" if not pipeline.configured
                  else f"{pipeline.start_grads}-{pipeline.stop_grads} grads, step {pipeline.num_steps}")
        nav = pipeline.nav.latest()
        lines = [
            f"State: {self.states.state}   Status: {self.states.status}",
            f"Sector: {sector}   Range: {pipeline.range_m if pipeline.range_m is not None else 'from pings'} m"
            f"   Transmit: {'on' if pipeline.transmitting else 'off'}",
            f"Scans: {pipeline.num_scans}   Queued sweeps: {self.worker.backlog}"
            f"   Detections so far: {len(self.detections)}",
            f"Nav: x={nav.x:.1f} y={nav.y:.1f} hdg={nav.heading:.1f}"
            + ("" if pipeline.nav.newest_time() > -math.inf else " (no nav received yet)")
            + (f"   Player batches reordered: {pipeline.order.reordered_batches}" if pipeline.order.player else ""),
            f"Sweeps cut at a nav jump: {pipeline.cut_sweeps}   Pings and nav stamped "
            f"before start-up, ignored: {pipeline.stale_entries}",
            f"Products: {self.products.root}",
            "",
            "Clusters of the last scan (largest first):",
        ]
        lines += [f"  {i}: x={c.x_m:.2f} y={c.y_m:.2f} r={c.radius_m:.2f}"
                  for i, c in enumerate(self.last_clusters, 1)] or ["  none"]
        tracking = pipeline.tracker.config
        lines += ["", f"Confirmed plumes ({tracking.confirm_hits} of {tracking.window} sweeps, gate "
                      f"{tracking.gate_m:g} m + {tracking.gate_radius_fraction:g} x radius + "
                      f"{tracking.gate_range_fraction:g} x range):"]
        lines += [f"  {p.track_id}: x={p.x:.2f} y={p.y:.2f} r={p.radius:.2f} sightings={p.sightings} "
                  f"+-{p.uncertainty_m:.2f} m" for p in pipeline.tracker.confirmed] or ["  none"]
        return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    return run_app(PlumeDetector, argv)


if __name__ == "__main__":
    sys.exit(main())
