"""A fleet vehicle's claimed plume ends its search on MOOS-IvP's own pHelmIvP (skipped without a
MOOS-IvP build on PATH or in AUVPLUME_MOOS_BIN): pSurveyPlanner's SEARCH_END_REQ makes the
helm's search_end (missions/fleet/vehicle.bhv) post SEARCH_COMPLETE and withdraw the lawnmower
request posted at start-up, so the survey the planner then publishes starts at its waypoint, not
with the lawnmower's default square at 0,0."""
from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from auvplume.moos.nsplug import preprocess
from auvplume.testing import Watcher, free_port, moos_ivp_program, wait_for_port

pytestmark = pytest.mark.slow

FLEET = Path(__file__).resolve().parents[2] / "missions" / "fleet"
NAV = (("NAV_X", 35.0), ("NAV_Y", 0.0), ("NAV_HEADING", 90.0), ("NAV_SPEED", 1.5), ("NAV_DEPTH", 30.0),
       ("NAV_ALTITUDE", 30.0))


@pytest.mark.timeout(150)
def test_search_end_req_ends_the_search_and_the_survey_starts_at_its_waypoint(tmp_path):
    programs = [moos_ivp_program("MOOSDB"), moos_ivp_program("pHelmIvP")]
    if not all(programs):
        pytest.skip("needs MOOS-IvP's MOOSDB and pHelmIvP on PATH or in AUVPLUME_MOOS_BIN")
    moosdb, helm_program = programs
    behaviours = tmp_path / "targ_alpha.bhv"
    behaviours.write_text(preprocess(FLEET / "vehicle.bhv", {"SEARCH_POINTS": "0,0 : 70,0 : 70,70 : 0,70"}))
    port = free_port()
    mission = tmp_path / "alpha.moos"
    mission.write_text(f"ServerHost = localhost\nServerPort = {port}\nCommunity = alpha\nMOOSTimeWarp = 1\n"
                       "LatOrigin = 71.376\nLongOrigin = -70.077\n\n"
                       "ProcessConfig = pHelmIvP\n{\n  AppTick = 4\n  CommsTick = 4\n"
                       f"  behaviors = {behaviours}\n  domain = course:0:359:360\n  domain = speed:0:2:21\n"
                       "  domain = depth:0:100:101\n  park_on_allstop = false\n}\n")
    procs = [subprocess.Popen([moosdb, str(mission)], cwd=tmp_path, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)]
    try:
        wait_for_port(port, timeout=20)
        procs.append(subprocess.Popen([helm_program, str(mission), "pHelmIvP"], cwd=tmp_path,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True))
        watched = ["BHV_ERROR", "MODE", "SEARCH_COMPLETE", "SURVEY_LAWNMOWER_REQ", "LOITER_RESET", "IVPHELM_STATE"]
        with Watcher(port, watched, name="uFleetHelmTest") as w:
            w.wait_for("IVPHELM_STATE", timeout=30)
            deadline = time.monotonic() + 40
            while time.monotonic() < deadline and not (w.latest("MODE") and "SEARCH" in w.latest("MODE").text):
                for name, value in (*NAV, ("DEPLOY", "true"), ("MOOS_MANUAL_OVERRIDE", "false")):
                    w.notify(name, value)
                time.sleep(0.5)
            assert "ACTIVE:SEARCH" in w.latest("MODE").text
            # at start-up the survey lawnmower's configflag requested the lawnmower mode
            assert w.wait_for("SURVEY_LAWNMOWER_REQ", lambda m: m.text == "true", timeout=10)
            assert not w.messages("SEARCH_COMPLETE") or w.latest("SEARCH_COMPLETE").text == "false"
            claimed = len(w.mail)
            w.notify("SEARCH_END_REQ", "true")                     # pSurveyPlanner's claim
            assert w.wait_for("SEARCH_COMPLETE", lambda m: m.text == "true", timeout=20, since=claimed)
            assert w.wait_for("SURVEY_LAWNMOWER_REQ", lambda m: m.text == "false", timeout=5, since=claimed)
            assert w.wait_for("LOITER_RESET", lambda m: m.text == "true", timeout=5, since=claimed)
            surveyed_from = len(w.messages("MODE"))
            w.notify("SURVEY_UPDATES", "polygon = 70,8 : 70,8")    # the planner plans now
            w.notify("SURVEY_REQ", "true")
            assert w.wait_for("MODE", lambda m: "SURVEY" in m.text, timeout=20).text == "ACTIVE:SURVEY:SURVEY_WAYPOINT"
            for name, value in NAV:
                w.notify(name, value)
            time.sleep(2)
            modes = [m.text for m in w.messages("MODE")[surveyed_from:]]
            assert "ACTIVE:SURVEY:SURVEY_LAWNMOWER" not in modes, modes
            assert not w.messages("BHV_ERROR"), [m.text for m in w.messages("BHV_ERROR")]
    finally:
        for proc in reversed(procs):
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(10)
