"""uSimAUV and the pHelmIvP stand-in as real processes on the embedded MOOSDB: the vehicle starts
where the DB last saw it (a restart resumes), deploys once the helm has initialized, and its
front seat aborts when the helm falls silent; the helm holds for its nav and keeps the DB's
mission state for its initialize_ lines."""
from __future__ import annotations

import sys

import pytest

from auvplume.testing import Watcher, run_process, write_mission

pytestmark = pytest.mark.slow

STARTUP = 60.0  # s for a process to import and connect on a loaded machine
VEHICLE = [sys.executable, "-m", "auvplume.apps.uSimAUV.app"]
HELM = [sys.executable, "-m", "auvplume.apps.pHelmIvP.app"]
NAV = {"NAV_X": 55.0, "NAV_Y": 7.0, "NAV_HEADING": 90.0, "NAV_SPEED": 1.0, "NAV_DEPTH": 30.0}
SEEN = [*NAV, "DEPLOY", "MOOS_MANUAL_OVERRIDE", "VEHICLE_ABORT", "MODE", "DESIRED_SPEED", "DESIRED_HEADING",
        "IVPHELM_STATE", "GAIN", "PHASE"]


def from_app(app):
    return lambda m: m.source == app


def test_a_new_vehicle_starts_at_start_pos(tmp_path, fresh_db):
    mission = write_mission(tmp_path / "auv.moos", fresh_db.port, "uSimAUV", {"start_pos": "-4,-20"})
    with Watcher(fresh_db.port, SEEN) as watcher, run_process([*VEHICLE, mission], log_path=tmp_path / "auv.log"):
        first = watcher.wait_for("NAV_Y", from_app("uSimAUV"), timeout=STARTUP)
        x = watcher.wait_for("NAV_X", from_app("uSimAUV"))
    assert (x.double, first.double) == (-4.0, -20.0)


def test_a_restarted_vehicle_resumes_deploys_and_aborts_when_the_helm_is_silent(tmp_path, fresh_db):
    mission = write_mission(tmp_path / "auv.moos", fresh_db.port, "uSimAUV",
                            {"start_pos": "0,-20", "deploy_delay": 0.5, "helm_timeout": 2})
    with Watcher(fresh_db.port, SEEN) as watcher:
        for name, value in NAV.items():              # where the vehicle was when its simulator died
            watcher.notify(name, value)
        with run_process([*VEHICLE, mission], log_path=tmp_path / "auv.log"):
            x = watcher.wait_for("NAV_X", from_app("uSimAUV"), timeout=STARTUP)
            assert (x.double, watcher.wait_for("NAV_DEPTH", from_app("uSimAUV")).double) == (55.0, 30.0)
            for name, value in (("MISSION", "pending"), ("DEPLOY", "false"), ("IVPHELM_STATE", "PARK")):
                watcher.notify(name, value)          # a helm is up and has initialized the mission
            deploy = watcher.wait_for("DEPLOY", lambda m: m.text == "true", timeout=STARTUP)
            handed = watcher.wait_for("MOOS_MANUAL_OVERRIDE", lambda m: m.text == "false", timeout=STARTUP)
            since = len(watcher.mail)
            watcher.notify("DESIRED_DEPTH", 30.0)    # then nothing: the helm is silent
            abort = watcher.wait_for("VEHICLE_ABORT", timeout=STARTUP, since=since)
            back = watcher.wait_for("MOOS_MANUAL_OVERRIDE", lambda m: m.text == "true", since=since)
            rising = watcher.wait_for("NAV_DEPTH", lambda m: m.double < 29.0, timeout=STARTUP, since=since)
    assert deploy.source == handed.source == abort.source == back.source == "uSimAUV"
    assert abort.text == "helm_silent" and rising.source == "uSimAUV"
    assert watcher.mail.index(deploy) < watcher.mail.index(handed)     # pBSDOverride's order


def test_the_helm_holds_for_its_nav_and_resumes_the_dbs_mission_state(tmp_path, fresh_db):
    bhv = tmp_path / "resume.bhv"
    bhv.write_text("initialize_ DEPLOY = false, MOOS_MANUAL_OVERRIDE = true, PHASE = one\n"
                   "initialize GAIN = 1\n"
                   "set MODE = ACTIVE {\n  DEPLOY = true\n} INACTIVE\n"
                   + "".join(f"Behavior = BHV_{kind}\n{{\n  name = {name}\n  condition = MODE == ACTIVE\n"
                             f"  duration = no-time-limit\n  {setting}\n}}\n"
                             for kind, name, setting in (("ConstantSpeed", "go", "speed = 1.2"),
                                                         ("ConstantHeading", "hdg", "heading = 45"),
                                                         ("ConstantDepth", "dive", "depth = 30"))))
    mission = write_mission(tmp_path / "helm.moos", fresh_db.port, "pHelmIvP", {"behaviors": bhv.name})
    with Watcher(fresh_db.port, SEEN) as watcher:
        for name, value in (("DEPLOY", "true"), ("MOOS_MANUAL_OVERRIDE", "false"), ("PHASE", "two")):
            watcher.notify(name, value)              # the mission's state when the helm died
        with run_process([*HELM, mission], log_path=tmp_path / "helm.log"):
            watcher.wait_for("IVPHELM_STATE", from_app("pHelmIvP"), timeout=STARTUP)
            since = len(watcher.mail)
            for name, value in NAV.items():
                watcher.notify(name, value)
            speed = watcher.wait_for("DESIRED_SPEED", timeout=STARTUP, since=since)
            heading = watcher.wait_for("DESIRED_HEADING", timeout=STARTUP, since=since)
            gain = watcher.wait_for("GAIN", from_app("pHelmIvP"), timeout=STARTUP)
            mode = watcher.wait_for("MODE", from_app("pHelmIvP"))
    assert (speed.double, heading.double, gain.double, mode.text) == (1.2, 45.0, 1.0, "ACTIVE")
    helm_posts = [m for m in watcher.mail if m.source == "pHelmIvP"]
    assert not [m for m in helm_posts[:helm_posts.index(gain)] if m.key in ("MODE", "DESIRED_SPEED")], \
        "decided before it had a nav solution"
    assert not [m for m in helm_posts if m.key in ("DEPLOY", "MOOS_MANUAL_OVERRIDE", "PHASE")]
