"""The vehicle's position source: pNavXY turns NAV_LAT/NAV_LONG into NAV_X/NAV_Y, which no
MOOS-IvP app does (the real pNodeReporter, when built, is shown to post none)."""
from __future__ import annotations

import subprocess
import sys
import time

import pytest

from auvplume.geodesy import LocalGrid
from auvplume.testing import MoosDB, Watcher, moos_ivp_program, run_process, write_mission

ORIGIN = (71.3760, -70.0770)  # the Scott Inlet mission's LatOrigin/LongOrigin
TIMEOUT = 20.0


def nav_mission(path, port, process="pNavXY", **params):
    return write_mission(path, port, process, params, community="explorer",
                         LatOrigin=ORIGIN[0], LongOrigin=ORIGIN[1])


@pytest.fixture
def navxy(tmp_path):
    with MoosDB() as db:
        mission = nav_mission(tmp_path / "nav.moos", db.port)
        with Watcher(db.port, ["NAV_X", "NAV_Y", "PNAVXY_STATUS"]) as watcher:
            with run_process([sys.executable, "-m", "auvplume.apps.pNavXY.app", mission],
                         log_path=tmp_path / "pNavXY.log"):
                watcher.wait_for("PNAVXY_STATUS", timeout=TIMEOUT)
                yield watcher


@pytest.mark.slow
def test_each_fix_becomes_nav_x_and_nav_y_of_the_mission_origin_at_the_fix_time(navxy):
    grid = LocalGrid(*ORIGIN)
    fixes = [(70.0, 8.0), (-35.5, 120.25), (0.0, -20.0)]
    stamp = navxy.moos_time() - 5.0
    for i, (x, y) in enumerate(fixes):
        lat, lon = grid.to_latlon(x, y)
        navxy.notify("NAV_LAT", lat, stamp + i)
        navxy.notify("NAV_LONG", lon, stamp + i + 0.01)
    navxy.wait_for("NAV_Y", since=0, timeout=TIMEOUT, predicate=lambda m: abs(m.double - fixes[-1][1]) < 0.01)
    xs, ys = navxy.messages("NAV_X"), navxy.messages("NAV_Y")
    assert [round(m.double, 2) for m in xs] == [x for x, _ in fixes]
    assert [round(m.double, 2) for m in ys] == [y for _, y in fixes]
    assert [round(m.time - stamp, 2) for m in xs] == [0.01, 1.01, 2.01]  # the fix's time, not the arrival's
    assert {m.source for m in xs} == {"pNavXY"}


@pytest.mark.slow
def test_bad_latitudes_are_skipped_and_the_origin_follows_lat_long_origin_mail(navxy):
    navxy.notify("NAV_LAT", float("nan"))
    navxy.notify("NAV_LONG", ORIGIN[1])
    navxy.notify("NAV_LAT", 95.0)
    time.sleep(1.0)
    assert not navxy.messages("NAV_X")
    navxy.notify("LAT_ORIGIN", 71.0)
    navxy.notify("LONG_ORIGIN", -70.0)
    time.sleep(0.5)
    navxy.notify("NAV_LAT", 71.0)
    navxy.notify("NAV_LONG", -70.0)
    x = navxy.wait_for("NAV_X", timeout=TIMEOUT)
    assert abs(x.double) < 1e-6 and abs(navxy.wait_for("NAV_Y", timeout=TIMEOUT).double) < 1e-6


@pytest.mark.slow
def test_no_origin_is_a_config_error(tmp_path):
    mission = tmp_path / "no_origin.moos"
    mission.write_text("ServerPort = 9\nProcessConfig = pNavXY\n{\n  AppTick = 4\n}\n")
    result = subprocess.run([sys.executable, "-m", "auvplume.apps.pNavXY.app", str(mission)],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 1 and "LatOrigin and LongOrigin" in result.stderr


@pytest.mark.slow
@pytest.mark.skipif(moos_ivp_program("pNodeReporter") is None,
                    reason="MOOS-IvP's pNodeReporter is not on PATH or in AUVPLUME_MOOS_BIN")
def test_the_real_pnodereporter_posts_no_nav_x(tmp_path):
    """It reports the lat/long it is given (its crossfill_policy can fill the x/y of its own
    NODE_REPORT_LOCAL, nothing else) and posts no NAV_X/NAV_Y: the vehicle needs pNavXY."""
    with MoosDB() as db:
        mission = nav_mission(tmp_path / "nr.moos", db.port, "pNodeReporter",
                              platform_type="UUV", crossfill_policy="global")
        with Watcher(db.port, ["NAV_X", "NAV_Y", "NODE_REPORT_LOCAL"]) as watcher:
            with run_process([moos_ivp_program("pNodeReporter"), mission], log_path=tmp_path / "nr.log"):
                lat, lon = LocalGrid(*ORIGIN).to_latlon(70.0, 8.0)
                deadline = time.monotonic() + TIMEOUT
                while time.monotonic() < deadline and not watcher.messages("NODE_REPORT_LOCAL"):
                    for name, value in (("NAV_LAT", lat), ("NAV_LONG", lon), ("NAV_HEADING", 90.0),
                                        ("NAV_SPEED", 1.5), ("NAV_DEPTH", 30.0)):
                        watcher.notify(name, value)
                    time.sleep(0.5)
                report = watcher.wait_for("NODE_REPORT_LOCAL", timeout=TIMEOUT).text
                time.sleep(2.0)
    assert "LAT=" in report and "LON=" in report
    assert not watcher.messages("NAV_X") and not watcher.messages("NAV_Y")
