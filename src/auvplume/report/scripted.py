"""A short dive written out by hand as pLogger would log it, for the report's and GIS layers' tests.

The vehicle runs east along y = 10 at 1 m/s from x = -20 (heading 90), its sonar (prefix SONAR,
3 m ahead of the nav reference) sweeps 150..250 gradians and sees an echo 3.12 m ahead; the
detector posts that cluster and confirms it, pSurveyPlanner a survey waypoint on it, pProbMapper
a sample waypoint with its 90 % radius and a saved map; flags, MODE, the apps' status variables,
two start-of-dive appcasts with run warnings and two values that cannot be read complete it.
The mission file pLogger copies beside the log (``dive._moos``) gives the origin and the survey
width. Every number a test checks is a constant here.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from auvplume.moos.alog import ALogWriter
from auvplume.view.scripted import ping_frame

ORIGIN = (47.5, -52.7)               # LatOrigin, LongOrigin
LOGSTART = 1_767_268_800.0           # 2026-01-01 12:00:00 UTC, MOOSTimeWarp 1
SURVEY_WIDTH = 30.0
SWEEP_AT = 30.0                      # the sonar sweep, then its cluster list at LIST_AT
LIST_AT = 36.0
DETECTION = (22.12, 10.0, 0.8)       # the vehicle at (16, 10) heading east: sonar at 19, echo 3.12 ahead
SURVEY = (22.0, 10.0)
SAMPLE = (22.4, 10.3)
SAMPLE_RADIUS = 1.75
SAMPLE_AT = 99.0
END = 140.0
SCANS = 7
PAH_READINGS = 40
BAD_VALUES = 2
MODES = [(1.0, "ACTIVE:SEARCH:SEARCH_WAYPOINT"), (60.0, "ACTIVE:SURVEY:SURVEY_LAWNMOWER"),
         (100.0, "ACTIVE:SAMPLE:SAMPLE_WAYPOINT"), (130.0, "ACTIVE:RETURN")]
FLAGS = [(0.5, "DEPLOY", "true"), (1.0, "SEARCH_ACTIVE", "true"), (59.0, "SEARCH_ACTIVE", "false"),
         (59.0, "SEARCH_COMPLETE", "true"), (59.5, "SURVEY_REQ", "true"), (98.0, "SURVEY_COMPLETE", "true"),
         (99.5, "SAMPLE_REQ", "true"), (129.0, "RETURN_REQ", "true"), (END, "MISSION", "complete")]
APPCAST_AT = 3.0
RUN_WARNING = "ping with 300 samples, 600 requested"
PROB_MAP = "prob_map_20260101_120200.csv"

MISSION = f"""ServerHost = localhost
ServerPort = 9000
Community  = scripted
MOOSTimeWarp = 1
LatOrigin  = {ORIGIN[0]}
LongOrigin = {ORIGIN[1]}

ProcessConfig = pSurveyPlanner
{{
  survey_area_width = {SURVEY_WIDTH:g}
}}
"""


def appcast(proc: str, messages: str, warnings: dict[str, int]) -> str:
    runs = "".join(f"{n}:{w}" for w, n in warnings.items())
    return (f"proc={proc}!@#iter=1!@#node=scripted!@#messages={messages}!@#config_warnings=!@#"
            f"events_total=0!@#events=!@#run_warning_total={sum(warnings.values())}!@#run_warnings={runs}")


def write_prob_map(folder: Path) -> Path:
    """pProbMapper's CSV (6 x 4 cells of 2 m, most probable at SAMPLE) and its PNG beside it."""
    path = folder / PROB_MAP
    lines = ["x_m,y_m,row,col,observations,log_likelihood,probability,posterior"]
    for row in range(4):
        for col in range(6):
            x, y = 17.0 + 2 * col, 7.0 + 2 * row
            p = float(np.exp(-((x - SAMPLE[0]) ** 2 + (y - SAMPLE[1]) ** 2) / 8.0))
            lines.append(f"{x},{y},{row},{col},3,{np.log(p):.4f},{p:.4f},{p / 10:.5f}")
    path.write_text("\n".join(lines) + "\n")
    picture = np.zeros((40, 60, 3), np.uint8)
    picture[:, :, 2] = 180
    cv2.imwrite(str(path.with_suffix(".png")), picture)
    return path


def write_dive_log(folder) -> Path:
    """Write ``folder/dive/dive.alog`` (.blog, ._moos) and the saved map in ``folder``; the .alog."""
    folder = Path(folder)
    logs = folder / "dive"
    logs.mkdir(parents=True, exist_ok=True)
    (logs / "dive._moos").write_text(MISSION)
    prob_map = write_prob_map(folder)
    alog = logs / "dive.alog"
    lines: list[tuple[float, str, str, object]] = []
    for step in range(int(END * 2) + 1):
        t = step / 2.0
        lines += [(t, "NAV_X", "uSimAUV", -20.0 + t), (t, "NAV_HEADING", "uSimAUV", 90.0),
                  (t, "NAV_Y", "uSimAUV", 10.0)]
    lines += [(t, "MODE", "pHelmIvP", mode) for t, mode in MODES]
    lines += [(t, name, "pHelmIvP", value) for t, name, value in FLAGS]
    lines += [(0.2, "SONAR_NUM_STEPS", "pHelmIvP", 2.0), (0.2, "SONAR_SPEED_OF_SOUND", "pHelmIvP", 1500.0)]
    for k, angle in enumerate(range(150, 251, 2)):   # one sweep; the echo within 6 gradians of the bow
        echo = 0.5 if abs(angle - 200) <= 6 else None
        lines.append((SWEEP_AT + 0.1 * k, "SONAR_PING_DATA", "iPing360Device", ping_frame(angle, echo_at=echo, num_steps=2)))
    cluster = ",".join(f"{v:.2f}" for v in DETECTION)
    lines += [(LIST_AT, "PLUME_DETECTOR_CLUSTER_CENTERS_LIST", "pPlumeDetector", cluster),
              (LIST_AT, "PLUME_DETECTOR_CONFIRMED_LIST", "pPlumeDetector", cluster + ",3,0.20"),
              (40.0, "PLUME_DETECTOR_CLUSTER_CENTERS_LIST", "pPlumeDetector", "")]
    for scan in range(1, SCANS + 1):
        lines.append((5.0 * scan, "PLUME_DETECTOR_NUM_SCANS", "pPlumeDetector", float(scan)))
    lines += [(2.0, "PLUME_DETECTOR_STATE_STRING", "pPlumeDetector", "ACTIVE"),
              (2.0, "PLUME_DETECTOR_STATUS_STRING", "pPlumeDetector", "GOOD"),
              (2.0, "SURVEY_PLANNER_STATUS_STRING", "pSurveyPlanner", "GOOD"),
              (APPCAST_AT, "APPCAST", "pPlumeDetector",
               appcast("pPlumeDetector", "State: ACTIVE!@Scans: 0", {RUN_WARNING: 2})),
              (APPCAST_AT, "APPCAST", "pProbMapper", appcast("pProbMapper", "Phase: search", {})),
              (59.5, "SURVEY_UPDATES", "pSurveyPlanner", f"polygon = {SURVEY[0]:g},{SURVEY[1]:g} : "
                                                          f"{SURVEY[0]:g},{SURVEY[1]:g}"),
              (SAMPLE_AT - 0.1, "SAMPLE_WAYPOINT_UNCERTAINTY", "pProbMapper", SAMPLE_RADIUS),
              (SAMPLE_AT, "FLUORESCENCE_WAYPOINTS", "pProbMapper",
               f"polygon = {SAMPLE[0]:g},{SAMPLE[1]:g} : {SAMPLE[0]:g},{SAMPLE[1]:g}"),
              (SAMPLE_AT + 0.5, "PROB_MAP_FILE", "pProbMapper", str(prob_map)),
              (50.0, "PLUME_DETECTOR_CLUSTER_CENTERS_LIST", "pPlumeDetector", "1,2:<b>3</b>"),
              (51.0, "UVILUX_PAH_FLUORESCENCE", "uSimUviLux", float("nan"))]
    for i in range(PAH_READINGS):
        lines.append((10.0 + 2.0 * i + 0.25, "UVILUX_PAH_FLUORESCENCE", "uSimUviLux", 1.0 + (i % 10) / 5.0))
    with ALogWriter(alog, LOGSTART) as writer:
        for t, name, source, value in sorted(lines, key=lambda line: line[0]):
            writer.write_relative(t, name, source, value)
    return alog
