"""pProbMapper on a fleet vehicle (sample_from = survey), as a real process: its search crossed the
plume of a neighbour's seep upstream, its survey covered the plume it claimed; the sample
waypoint is its own seep's, where the thesis' estimate from every reading (sample_from = all)
follows the neighbour's stronger plume."""
from __future__ import annotations

import math
import re
import sys

import numpy as np
import pytest

from auvplume.testing import MoosDB, Watcher, run_process, write_mission

pytestmark = pytest.mark.slow

TIMEOUT = 30.0
OWN_SEEP, NEIGHBOUR_SEEP = (20.0, 5.0), (-45.0, 0.0)


def _plume(seep, amplitude, width):
    return lambda x, y: amplitude * math.exp(-((x - seep[0]) ** 2 + (y - seep[1]) ** 2) / (2 * width ** 2))


OWN, NEIGHBOUR = _plume(OWN_SEEP, 1.0, 5.0), _plume(NEIGHBOUR_SEEP, 4.0, 10.0)


def _lines(ys, x0, x1, step):
    return [(float(x), float(y)) for y in ys for x in np.arange(x0, x1 + 1e-9, step)]


def _sample(tmp_path, sample_from: str) -> tuple[float, float]:
    rng = np.random.default_rng(5)
    with MoosDB() as db:
        mission = write_mission(tmp_path / "mapper.moos", db.port, "pProbMapper",
                                {"cell_size": 2.0, "log_dir": tmp_path, "sensor_lag": 0, "sample_from": sample_from,
                                 "refine": "false"})  # the sample at SURVEY_COMPLETE, no closer survey
        with Watcher(db.port, ["FLUORESCENCE_WAYPOINTS", "SAMPLE_REQ", "APPCAST"]) as w:
            with run_process([sys.executable, "-m", "auvplume.apps.pProbMapper.app", mission],
                             log_path=tmp_path / f"pProbMapper_{sample_from}.log"):
                w.wait_for("APPCAST", lambda m: "proc=pProbMapper" in m.text, timeout=TIMEOUT)
                t = w.moos_time()

                def fly(points):
                    nonlocal t
                    for x, y in points:
                        t += 0.01
                        w.notify("NAV_X", x)
                        w.notify("NAV_Y", y)
                        w.notify("UVILUX_PAH_QUALITY_FLAG", 0.0, time=t)
                        w.notify("UVILUX_PAH_FLUORESCENCE", 1.0 + OWN(x, y) + NEIGHBOUR(x, y) + rng.normal(0, 0.15),
                                 time=t)

                w.notify("SEARCH_ACTIVE", "true")
                fly(_lines([-10.0, 10.0], -60, 50, 2.0))          # across both plumes
                w.notify("SEARCH_ACTIVE", "false")
                w.notify("SURVEY_ACTIVE", "true")
                for _ in range(6):                                 # the sonar's target: its own seep
                    w.notify("PLUME_DETECTOR_CLUSTER_CENTERS_LIST", "20.3,4.8,1.0")
                fly(_lines(np.arange(-15.0, 25.1, 5.0), 0, 40, 1.5))
                w.notify("SURVEY_ACTIVE", "false")
                w.notify("SURVEY_COMPLETE", "true")
                assert w.wait_for("SAMPLE_REQ", timeout=TIMEOUT).text == "true"
                match = re.match(r"polygon = (-?[\d.]+),(-?[\d.]+) :", w.latest("FLUORESCENCE_WAYPOINTS").text)
                return float(match[1]), float(match[2])


def test_a_fleet_vehicle_samples_its_own_seep_from_its_survey(tmp_path):
    own = _sample(tmp_path, "survey")
    assert math.dist(own, OWN_SEEP) < 2.0, own
    every = _sample(tmp_path, "all")     # the same readings, the thesis' way: the scenario tells them apart
    assert math.dist(every, OWN_SEEP) > 5.0, every
