"""The simulated mission on MOOS-IvP's own helm, vehicle simulator and controller (`auvplume demo
--helm real`), and the real pLogger under `auvplume launch`: skipped unless a MOOS-IvP build is
on PATH or in AUVPLUME_MOOS_BIN. The helm must never report an error or all-stop while it
drives, on every path of the mission."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from auvplume.moos.alog import read_alog
from auvplume.testing import free_port, moos_ivp_program

pytestmark = pytest.mark.slow

REAL_HELM = ("pHelmIvP", "uSimMarine", "pMarinePID")
SHORT = ["--warp", "10", "--search-points", "0,0 : 100,0", "--define", "SURVEY_WIDTH=20",
         "--seep", "70,8", "--quiet", "--timeout", "300"]


def moos_ivp_env(*programs: str) -> dict[str, str]:
    """The environment with the MOOS-IvP build first on PATH; skips the test without it."""
    found = [moos_ivp_program(p) for p in programs]
    if not all(found):
        pytest.skip(f"needs MOOS-IvP's {', '.join(programs)} on PATH or in AUVPLUME_MOOS_BIN")
    dirs = dict.fromkeys(str(Path(p).parent) for p in found)
    return {**os.environ, "PATH": os.pathsep.join([*dirs, os.environ.get("PATH", "")])}


def helm_record(alog: Path):
    """The MODE sequence, BHV_ERRORs and all-stops of a log (each posting once)."""
    modes, errors, allstops, seen = [], [], [], set()
    for e in read_alog(alog, report=False).sorted_entries():
        key = (round(e.time, 4), e.name, str(e.value))
        if key in seen:
            continue
        seen.add(key)
        if e.name == "MODE" and (not modes or modes[-1] != e.value):
            modes.append(e.value)
        elif e.name == "BHV_ERROR":
            errors.append((e.time, e.value))
        elif e.name == "IVPHELM_ALLSTOP" and e.value != "clear":
            allstops.append(e.value)
    return modes, errors, allstops


def fly_real(out: Path, *extra: str) -> tuple[str, list[str]]:
    result = subprocess.run([sys.executable, "-m", "auvplume", "demo", "--helm", "real", "--out", str(out),
                             *SHORT, *extra], capture_output=True, text=True, timeout=800,
                            env=moos_ivp_env(*REAL_HELM, "MOOSDB", "pLogger"))
    assert result.returncode == 0, result.stdout + result.stderr + (out / "launch.log").read_text()[-3000:]
    (alog,) = (out / "logs").rglob("*.alog")
    modes, errors, allstops = helm_record(alog)
    assert not errors, errors
    # the only all-stops: parked before deployment (when pLogger is up in time to log it) and
    # after the return hands control back
    assert set(allstops) == {"ManualOverride"} and len(allstops) <= 2, allstops
    assert modes[-1] == "ACTIVE:RETURN" and "INACTIVE" not in modes
    return result.stdout, modes


@pytest.mark.timeout(900)
def test_full_path_on_the_real_helm(tmp_path):
    stdout, modes = fly_real(tmp_path)
    assert "helm:                pHelmIvP + uSimMarine + pMarinePID (MOOS-IvP)" in stdout
    assert "mission complete:    yes" in stdout
    assert modes.count("ACTIVE:SURVEY:SURVEY_LAWNMOWER") == 1  # one survey point, one lawnmower
    assert "ACTIVE:SAMPLE:SAMPLE_BOWTIE" in modes


@pytest.mark.timeout(900)
def test_fluorescence_fallback_on_the_real_helm(tmp_path):
    stdout, modes = fly_real(tmp_path, "--no-sonar-target")
    assert "(from pProbMapper)" in stdout and "mission complete:    yes" in stdout
    assert modes.count("ACTIVE:SURVEY:SURVEY_LAWNMOWER") == 1
    # no acoustic target holds the estimate: the closer survey, once, between the survey and the sample
    assert modes.count("ACTIVE:REFINE") == 1
    assert modes.index("ACTIVE:SURVEY:SURVEY_LAWNMOWER") < modes.index("ACTIVE:REFINE") < modes.index(
        "ACTIVE:SAMPLE:SAMPLE_WAYPOINT")


@pytest.mark.timeout(900)
def test_no_signal_returns_on_the_real_helm(tmp_path):
    stdout, modes = fly_real(tmp_path, "--no-sonar-target", "--no-fluorescence")
    assert "mission complete:    yes" in stdout and "sample waypoint:     none" in stdout
    assert not [m for m in modes if "SAMPLE" in m]


def test_launch_makes_the_real_ploggers_folder(tmp_path):
    """The real pLogger makes only its session folder inside PATH; launch makes PATH."""
    env = moos_ivp_env("pLogger")
    logs = tmp_path / "deep" / "logs"
    mission = tmp_path / "log.moos"
    mission.write_text(f"ServerHost = localhost\nServerPort = {free_port()}\nCommunity = logtest\n\n"
                       "ProcessConfig = ANTLER\n{\n  MSBetweenLaunches = 100\n  Run = MOOSDB @ NewConsole = false\n"
                       "  Run = pLogger @ NewConsole = false\n}\n\n"
                       f"ProcessConfig = pLogger\n{{\n  File = logtest\n  PATH = {logs}\n  FileTimeStamp = false\n"
                       "  WildCardLogging = true\n}\n")
    launch = subprocess.Popen([sys.executable, "-m", "auvplume", "launch", str(mission)], cwd=tmp_path, env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and launch.poll() is None and not list(logs.rglob("*.alog")):
            time.sleep(0.2)
    finally:
        os.killpg(launch.pid, signal.SIGINT)
        launch.wait(20)
    assert list(logs.rglob("logtest*/*.alog")), "the real pLogger did not log into its PATH"
    assert not list(tmp_path.glob("logtest*"))  # nothing fell back into the current directory


@pytest.mark.timeout(120)
@pytest.mark.parametrize("folder, moos, bhv", [("scott_inlet", "scott_inlet.moos", "scott_inlet.bhv"),
                                                ("sim", "plume_sim.moos", "plume_sim.bhv")])
def test_the_real_helm_loads_the_mission_with_its_op_region_running(tmp_path, folder, moos, bhv):
    """pHelmIvP 24.8 on each mission's expanded .bhv, driving with the vehicle inside its region:
    no BHV_ERROR, and op_region and the watchdogs among the running behaviours."""
    from auvplume.moos.mission import preprocess
    from auvplume.testing import Watcher, wait_for_port

    env = moos_ivp_env("pHelmIvP", "MOOSDB")
    port = free_port()
    missions = Path(__file__).resolve().parents[2] / "missions" / folder
    behaviours = tmp_path / f"targ_{bhv}"
    behaviours.write_text(preprocess(missions / bhv, {}))
    mission = tmp_path / "helm.moos"
    mission.write_text(f"ServerHost = localhost\nServerPort = {port}\nCommunity = helmtest\nMOOSTimeWarp = 1\n"
                       "LatOrigin = 71.376\nLongOrigin = -70.077\n\n"
                       "ProcessConfig = pHelmIvP\n{\n  AppTick = 4\n  CommsTick = 4\n"
                       f"  behaviors = {behaviours}\n  domain = course:0:359:360\n  domain = speed:0:2:21\n"
                       "  domain = depth:0:100:101\n  park_on_allstop = false\n}\n")
    db = subprocess.Popen([moos_ivp_program("MOOSDB"), str(mission)], env=env, cwd=tmp_path,
                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    helm = None
    try:
        wait_for_port(port, timeout=20)
        helm = subprocess.Popen([moos_ivp_program("pHelmIvP"), str(mission), "pHelmIvP"], env=env, cwd=tmp_path,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        with Watcher(port, ["BHV_ERROR", "IVPHELM_BHV_RUNNING", "IVPHELM_STATE", "MODE", "OPREG_TIME_REMAINING"],
                     name="uPokeHelm") as watcher:
            watcher.wait_for("IVPHELM_STATE", timeout=30)
            deadline = time.monotonic() + 40
            running = ""
            while time.monotonic() < deadline and "op_region" not in running:
                for name, value in (("NAV_X", 0.0), ("NAV_Y", -20.0), ("NAV_HEADING", 0.0), ("NAV_SPEED", 0.0),
                                    ("NAV_DEPTH", 0.0), ("NAV_ALTITUDE", 60.0), ("DEPLOY", "true"),
                                    ("MOOS_MANUAL_OVERRIDE", "false")):
                    watcher.notify(name, value)
                time.sleep(0.5)
                latest = watcher.latest("IVPHELM_BHV_RUNNING")
                running = latest.text if latest else ""
            assert "op_region" in running, running
            assert "ACTIVE" in watcher.latest("MODE").text
            assert watcher.wait_for("OPREG_TIME_REMAINING", timeout=10)
            assert not watcher.messages("BHV_ERROR"), [m.text for m in watcher.messages("BHV_ERROR")]
    finally:
        for proc in (helm, db):
            if proc is not None:
                os.killpg(proc.pid, signal.SIGTERM)
                proc.wait(10)
