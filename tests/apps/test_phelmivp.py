"""The pHelmIvP stand-in as a real process: IVPHELM_STATE and the decision follow one rule, the
engine's (HelmIvP's m_has_control): parked at start with no MOOS_MANUAL_OVERRIDE in the DB,
driving from a FALSE in any case, parked again by a TRUE, unmoved by any other word; the same
sequence is flown by MOOS-IvP's own pHelmIvP where it is installed (AUVPLUME_MOOS_BIN or PATH)."""
from __future__ import annotations

import subprocess
import sys

import pytest

from auvplume.testing import Watcher, moos_ivp_program, run_process, write_mission

pytestmark = pytest.mark.slow

STARTUP = 60.0  # s for a process to import and connect on a loaded machine
HELM = [sys.executable, "-m", "auvplume.apps.pHelmIvP.app"]
NAV = {"NAV_X": 0.0, "NAV_Y": 0.0, "NAV_HEADING": 90.0, "NAV_SPEED": 1.0, "NAV_DEPTH": 10.0}
BHV = "".join(f"Behavior = BHV_{kind}\n{{\n  name = {name}\n  duration = no-time-limit\n  {setting}\n}}\n"
              for kind, name, setting in (("ConstantSpeed", "go", "speed = 1.2"),
                                          ("ConstantHeading", "hdg", "heading = 45"),
                                          ("ConstantDepth", "dive", "depth = 10")))
# the real helm needs its decision domain (the stand-in takes these lines as config warnings)
DOMAIN = "  domain = course:0:359:360\n  domain = speed:0:2:21\n  domain = depth:0:100:101\n"


def helm_command(which: str, mission) -> list:
    if which == "stand-in":
        return [*HELM, mission]
    program = moos_ivp_program("pHelmIvP")
    if program is None:
        pytest.skip("needs MOOS-IvP's pHelmIvP on PATH or in AUVPLUME_MOOS_BIN")
    return [program, mission, "pHelmIvP"]


@pytest.mark.parametrize("which", ["stand-in", "MOOS-IvP"])
def test_park_and_drive_follow_the_override_as_phelmivp(tmp_path, fresh_db, which):
    (tmp_path / "go.bhv").write_text(BHV)
    mission = write_mission(tmp_path / "helm.moos", fresh_db.port, "pHelmIvP", {"behaviors": tmp_path / "go.bhv"},
                            LatOrigin=43.8253, LongOrigin=-70.3304)   # the real helm's MALCONFIG without
    mission.write_text(mission.read_text().replace("}", DOMAIN + "}"))
    mine = lambda m: m.source == "pHelmIvP"
    with Watcher(fresh_db.port, ["IVPHELM_STATE", "IVPHELM_ALLSTOP", "DESIRED_SPEED"]) as watcher:
        for name, value in NAV.items():
            watcher.notify(name, value)
        with run_process(helm_command(which, mission), log_path=tmp_path / "helm.log", cwd=tmp_path):

            def after(value, state, count=3):
                """Post the override (None: nothing), then the helm's next ``count`` states."""
                since = len(watcher.mail)
                if value is not None:
                    watcher.notify("MOOS_MANUAL_OVERRIDE", value)
                first = watcher.wait_for("IVPHELM_STATE", lambda m: mine(m) and m.text == state,
                                         timeout=STARTUP, since=since)
                states = [first]
                for _ in range(count - 1):
                    states.append(watcher.wait_for("IVPHELM_STATE", mine, timeout=STARTUP,
                                                   since=watcher.mail.index(states[-1]) + 1))
                return since, [m.text for m in states]

            # the engine has stepped (it has its nav and the DB's answer): parked, it all-stops
            assert watcher.wait_for("IVPHELM_ALLSTOP", mine, timeout=STARTUP).text == "ManualOverride"
            _, parked = after(None, "PARK")
            # (MOOS-IvP's helm posts each DESIRED_* = 0 once at an all-stop; the stand-in posts none)
            assert not [m for m in watcher.mail if m.key == "DESIRED_SPEED" and m.double], "drove unasked"
            since, driving = after("FALSE", "DRIVE")
            speed = watcher.wait_for("DESIRED_SPEED", lambda m: mine(m) and m.double, timeout=STARTUP, since=since)
            _, still = after("maybe", "DRIVE", count=4)
            since, parked_again = after("True", "PARK")
    assert parked == ["PARK"] * 3
    assert driving == ["DRIVE"] * 3 and speed.double == pytest.approx(1.2)
    assert still == ["DRIVE"] * 4      # another word changes nothing
    assert parked_again == ["PARK"] * 3


def test_the_example_block_flies_the_shipped_mission_from_anywhere(tmp_path, fresh_db):
    """--example names an installed .bhv, so the block runs as printed (benchmarks/startup.py
    starts every app so) from a mission in any directory, with no config warning."""
    text = subprocess.run([*HELM, "--example"], capture_output=True, text=True, timeout=STARTUP,
                          check=True).stdout
    mission = tmp_path / "elsewhere" / "example.moos"
    mission.parent.mkdir()
    mission.write_text(f"ServerHost = 127.0.0.1\nServerPort = {fresh_db.port}\nCommunity = ex\n\n"
                       + text[text.index("ProcessConfig"):])
    with Watcher(fresh_db.port, ["IVPHELM_STATE", "APPCAST"]) as watcher:
        with run_process([*HELM, mission], log_path=tmp_path / "helm.log") as helm:
            state = watcher.wait_for("IVPHELM_STATE", lambda m: m.source == "pHelmIvP", timeout=STARTUP)
            watcher.notify("APPCAST_REQ", "node=all,app=pHelmIvP,duration=10,key=test,thresh=any")
            appcast = watcher.wait_for("APPCAST", lambda m: m.source == "pHelmIvP", timeout=STARTUP)
            assert helm.alive()
    assert state.text == "PARK"
    assert "config_warnings=" not in appcast.text


@pytest.mark.parametrize("which", ["stand-in", "MOOS-IvP"])
def test_a_constant_behaviour_without_a_duration_ends_at_once(tmp_path, fresh_db, which):
    """BHV_ConstantSpeed's duration defaults to 0 (a mission must give one): it ends at its first
    run, posting its endflag, and the helm has nothing to do."""
    (tmp_path / "short.bhv").write_text(BHV.replace("  duration = no-time-limit\n  speed = 1.2\n",
                                                    "  endflag = GO_ENDED = true\n  speed = 1.2\n"))
    mission = write_mission(tmp_path / "helm.moos", fresh_db.port, "pHelmIvP", {"behaviors": tmp_path / "short.bhv"},
                            LatOrigin=43.8253, LongOrigin=-70.3304)
    mission.write_text(mission.read_text().replace("}", DOMAIN + "}"))
    mine = lambda m: m.source == "pHelmIvP"
    with Watcher(fresh_db.port, ["GO_ENDED", "IVPHELM_ALLSTOP"]) as watcher:
        for name, value in {**NAV, "MOOS_MANUAL_OVERRIDE": "false"}.items():
            watcher.notify(name, value)
        with run_process(helm_command(which, mission), log_path=tmp_path / "helm.log", cwd=tmp_path):
            ended = watcher.wait_for("GO_ENDED", mine, timeout=STARTUP)
            stop = watcher.wait_for("IVPHELM_ALLSTOP", lambda m: mine(m) and m.text.startswith("Missing"),
                                    timeout=STARTUP)
    assert ended.text == "true" and stop.text == "MissingDecVars:speed"
