"""A scripted mission for the view's tests: what the apps would post, written out by hand.

The vehicle drives a line east, the sonar (prefix PING360) sweeps a sector with a bright echo,
the detector posts a cluster, the planners their waypoints; flags, MODE, the apps' state and
status variables, an appcast with a run warning and the saved probability map complete it.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from auvplume.formats import format_cluster_list, format_confirmed_list, format_polygon
from auvplume.ping360.messages import AUTO_DEVICE_DATA, Ping, encode_ping
from auvplume.testing import Watcher

# The vehicle ends at (49, 17) heading east, so its sonar (3 m ahead) is at (52, 17): the
# cluster is the sweep's echo, 3.1 m ahead of it.
DETECTION = (55.1, 17.3, 1.2)        # x, y, radius of the scripted cluster, local metres
SURVEY = [(55.0, 17.0), (75.0, 30.0)]
SAMPLE = (56.0, 18.0)
SONAR_PREFIX = "PING360"             # not the default SONAR: any prefix must work
MODE = "ACTIVE:SURVEY:SURVEY_WAYPOINT"


def ping_frame(angle: int, samples: int = 600, echo_at: float | None = 0.5, num_steps: int = 1) -> bytes:
    """A 2301 ping at ``angle`` gradians; a bright echo at ``echo_at`` of the range."""
    data = np.full(samples, 12, np.uint8)
    if echo_at is not None:
        i = int(echo_at * samples)
        data[i - 15:i + 15] = 230
    # sample period 555 ticks: range = 1500 m/s * 555 * 25 ns * 600 / 2 = 6.24 m
    return encode_ping(Ping(AUTO_DEVICE_DATA, 1, 1, angle, 20, 555, 750, samples, data,
                            start_angle=150, stop_angle=250, num_steps=num_steps, delay=0))


def write_prob_map(folder: Path) -> Path:
    """A pProbMapper-style CSV: a 6 x 4 grid of 5 m cells, most probable near SAMPLE."""
    path = folder / "prob_map_20260101_120000.csv"
    lines = ["x_m,y_m,row,col,count,mean_pah,mean_cdom,evidence,log_odds,probability"]
    for row in range(4):
        for col in range(6):
            x, y = 47.5 + 5 * col, 7.5 + 5 * row
            p = float(np.exp(-((x - SAMPLE[0]) ** 2 + (y - SAMPLE[1]) ** 2) / 60.0))
            lines.append(f"{x},{y},{row},{col},3,1.0,0.5,0.1,0.2,{p:.4f}")
    path.write_text("\n".join(lines) + "\n")
    return path


def appcast(proc: str, warning: str) -> str:
    return (f"proc={proc}!@#iter=7!@#node=sim!@#iter=7!@#messages=Phase: survey!@Readings: 12!@!@#"
            f"config_warnings=!@#events_total=1!@#events=[3.00]: map saved!@#run_warning_total=2!@#"
            f"run_warnings=2:{warning}")


@dataclass
class ScriptedMission:
    watcher: Watcher
    folder: Path

    def navigation(self, points: int = 30) -> None:
        for i in range(points):
            self.watcher.notify("NAV_X", 20.0 + i)
            self.watcher.notify("NAV_HEADING", 90.0)
            self.watcher.notify("NAV_Y", 17.0)

    def sonar_sweep(self, angles=range(150, 251, 2)) -> None:
        self.watcher.notify(f"{SONAR_PREFIX}_NUM_STEPS", 2.0)
        for angle in angles:  # the plume: an echo half way out, within 6 gradians of the bow
            echo = 0.5 if abs(angle - 200) <= 6 else None
            self.watcher.notify(f"{SONAR_PREFIX}_PING_DATA", ping_frame(angle, echo_at=echo, num_steps=2))

    def mission(self) -> None:
        w = self.watcher
        for flag in ("DEPLOY", "SEARCH_REQ", "SEARCH_ACTIVE"):
            w.notify(flag, "true")
        w.notify("MODE", "ACTIVE:SEARCH:SEARCH_WAYPOINT")
        w.notify("PLUME_DETECTOR_STATE_STRING", "ACTIVE")
        w.notify("PLUME_DETECTOR_STATUS_STRING", "GOOD")
        w.notify("SURVEY_PLANNER_STATUS_STRING", "PROCESSING_ERROR")
        w.notify(f"{SONAR_PREFIX}_STATE", "Transmitting")
        self.navigation()
        self.sonar_sweep()
        w.notify("PLUME_DETECTOR_CLUSTER_CENTERS_LIST", format_cluster_list([DETECTION]))
        w.notify("PLUME_DETECTOR_CONFIRMED_LIST", format_confirmed_list([(*DETECTION, 4, 0.25)]))
        for i in range(20):
            w.notify("UVILUX_PAH_FLUORESCENCE", 1.0 + 0.1 * i)
        w.notify("SEARCH_ACTIVE", "false")
        w.notify("SEARCH_COMPLETE", "true")
        w.notify("SURVEY_UPDATES", format_polygon(SURVEY))
        w.notify("SURVEY_REQ", "true")
        w.notify("MODE", MODE)
        w.notify("APPCAST", appcast("pProbMapper", "bad PAH value 'x'"))
        w.notify("FLUORESCENCE_WAYPOINTS", format_polygon([SAMPLE]))
        w.notify("PROB_MAP_FILE", str(write_prob_map(self.folder)))


