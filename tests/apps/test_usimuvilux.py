"""uSimUviLux as a real process on the embedded MOOSDB: its readings follow the vehicle into the
plume, in the puff sea and in the steady one, and a bad setting stops it, named."""
from __future__ import annotations

import sys

import numpy as np
import pytest

from auvplume.testing import Watcher, run_process, write_mission

pytestmark = pytest.mark.slow

OUTPUTS = ["UVILUX_PAH_FLUORESCENCE", "UVILUX_CDOM_FLUORESCENCE", "UVILUX_PAH_QUALITY_FLAG",
           "UVILUX_CDOM_QUALITY_FLAG"]
WATCHED = [*OUTPUTS, "APPCAST"]
STARTUP = 60.0  # s for the process to import and connect on a loaded machine
APP = [sys.executable, "-m", "auvplume.apps.uSimUviLux.app"]
# a calm sea, so that a few seconds at one place say what the field there is
CALM = {"seep_x": 0, "seep_y": 0, "current_towards": 90, "burst_off": 0, "meander_speed": 0, "heave": 0,
        "current_turn": 0, "response_time": 0.5, "noise": 0.05, "error_rate": 0, "sample_rate": 5, "seed": 3}


def readings_at(watcher, x, y, count=10):
    """The PAH, CDOM and flag readings after the vehicle is put at (x, y), 30 m deep: the last
    ``count`` of twice as many, so the sensor has settled."""
    start = len(watcher.mail)
    for name, value in (("NAV_X", x), ("NAV_Y", y), ("NAV_DEPTH", 30.0)):
        watcher.notify(name, value)
    for _ in range(2 * count):
        found = watcher.wait_for("UVILUX_CDOM_QUALITY_FLAG", timeout=STARTUP, since=start)
        start = watcher.mail.index(found) + 1
    return {name: np.array([m.double for m in watcher.messages(name)[-count:]]) for name in OUTPUTS}


@pytest.mark.parametrize("plume", ["puffs", "steady"])
def test_readings_rise_in_the_plume_downstream_of_the_seep(tmp_path, fresh_db, plume):
    mission = write_mission(tmp_path / "uvilux.moos", fresh_db.port, "uSimUviLux", {"plume": plume, **CALM})
    with Watcher(fresh_db.port, WATCHED) as watcher, run_process([*APP, mission], log_path=tmp_path / "app.log"):
        upstream = readings_at(watcher, -300.0, 0.0)
        downstream = readings_at(watcher, 4.0, 0.0)
        since = len(watcher.mail)
        watcher.notify("APPCAST_REQ", "node=all,app=all,duration=3.0,key=test,thresh=any")
        report = watcher.wait_for("APPCAST", lambda m: "Readings published" in m.text, since=since).text
    assert f"Plume: {plume}" in report
    assert ("puffs, layer centre at 30.0 m" in report) == (plume == "puffs")     # no heave here
    assert np.median(upstream["UVILUX_PAH_FLUORESCENCE"]) == pytest.approx(1.0, abs=0.1)   # the background
    raised = np.median(downstream["UVILUX_PAH_FLUORESCENCE"]) - 1.0
    assert raised > 2.0
    cdom = np.median(downstream["UVILUX_CDOM_FLUORESCENCE"]) - np.median(upstream["UVILUX_CDOM_FLUORESCENCE"])
    assert cdom == pytest.approx(0.3 * raised, abs=0.2)
    for name in ("UVILUX_PAH_QUALITY_FLAG", "UVILUX_CDOM_QUALITY_FLAG"):
        assert not np.concatenate([upstream[name], downstream[name]]).any()


def test_a_bad_sea_setting_stops_the_app_naming_it(tmp_path, fresh_db):
    mission = write_mission(tmp_path / "uvilux.moos", fresh_db.port, "uSimUviLux", {"current_speed": -0.2})
    with run_process([*APP, mission], log_path=tmp_path / "app.log") as app:
        assert app.wait(STARTUP) == 1
    assert "current_speed" in (tmp_path / "app.log").read_text()
