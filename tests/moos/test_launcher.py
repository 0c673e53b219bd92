"""`auvplume launch`: real child processes, the embedded DB, stopping and failure reporting."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from auvplume.moos.launcher import parse_run_line
from auvplume.testing import Watcher, auvplume_command, free_port, run_process

CHILD = """#!{python}
import json, os, sys, time
out = os.path.join({out!r}, os.path.basename(sys.argv[0]) + "-" + (sys.argv[2] if len(sys.argv) > 2 else "x") + ".json")
with open(out + ".tmp", "w") as f:
    json.dump({{"argv": sys.argv[1:], "pid": os.getpid()}}, f)
os.rename(out + ".tmp", out)
if os.path.basename(sys.argv[0]) == "crasher":
    time.sleep(0.5)
    sys.exit(3)
for _ in range(600):
    time.sleep(0.1)
"""


def make_programs(tmp_path: Path, names=("pAlpha", "pBeta", "crasher")) -> Path:
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    out = tmp_path / "out"
    out.mkdir()
    for name in names:
        path = bin_dir / name
        path.write_text(CHILD.format(python=sys.executable, out=str(out)))
        path.chmod(0o755)
    return bin_dir


def write_mission(tmp_path: Path, port: int, runs: str, extra: str = "") -> Path:
    mission = tmp_path / "m.moos"
    mission.write_text(f"""ServerHost = localhost
ServerPort = {port}
Community = launchtest

ProcessConfig = ANTLER
{{
  MSBetweenLaunches = 50
  ExecutablePath = {tmp_path / 'bin'}
{runs}
  Args = one,two
{extra}
}}
""")
    return mission


def wait_for_files(out: Path, count: int, proc, timeout=20.0) -> dict[str, dict]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        found = {p.name: json.loads(p.read_text()) for p in out.glob("*.json")}
        if len(found) >= count:
            return found
        assert proc.alive(), proc.output()
        time.sleep(0.05)
    raise TimeoutError(f"children did not start: {list(out.iterdir())}\n{proc.output()}")


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is dead for our purposes
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except OSError:
        return False


def wait_dead(pids, timeout=10.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not any(alive(p) for p in pids):
            return
        time.sleep(0.05)
    raise AssertionError(f"still alive: {[p for p in pids if alive(p)]}")


def test_parse_run_line():
    spec = parse_run_line("pLogger       @ NewConsole = false ~ LOG2")
    assert (spec.program, spec.alias, spec.option("newconsole")) == ("pLogger", "LOG2", "false")
    spec = parse_run_line("../bin/pX @ NewConsole=true, ExtraProcessParams=P, InhibitMOOSParams=true")
    assert spec.program == "../bin/pX" and spec.alias == "pX" and spec.flag("InhibitMOOSParams")
    assert parse_run_line("MOOSDB").alias == "MOOSDB"
    assert parse_run_line("pA ~ B").alias == "B"


@pytest.mark.timeout(60)
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
@pytest.mark.slow
def test_launch_runs_db_and_apps_and_stops_them_all(tmp_path, sig):
    make_programs(tmp_path)
    port = free_port()
    mission = write_mission(tmp_path, port, """
  Run = MOOSDB @ NewConsole = false
  Run = pAlpha @ NewConsole = false
  Run = pBeta  @ NewConsole = false ~ pBeta_2
  Run = pBeta  @ NewConsole = false, ExtraProcessParams = Args ~ pBeta_3
  Run = pAlpha @ InhibitMOOSParams = true, ExtraProcessParams = Args
""")
    with run_process(auvplume_command("launch", mission), cwd=tmp_path) as proc:
        found = wait_for_files(tmp_path / "out", 4, proc)
        assert found["pAlpha-pAlpha.json"]["argv"] == [str(mission), "pAlpha"]
        assert found["pBeta-pBeta_2.json"]["argv"] == [str(mission), "pBeta_2"]
        assert found["pBeta-pBeta_3.json"]["argv"] == [str(mission), "pBeta_3", "one", "two"]
        assert found["pAlpha-two.json"]["argv"] == ["one", "two"]        # InhibitMOOSParams
        with Watcher(port, name="probe") as watcher:                      # the embedded DB serves
            watcher.notify("LAUNCH_TEST", 1.0)
        pids = [info["pid"] for info in found.values()]
        proc.signal(sig)
        assert proc.wait(15) == 0, proc.output()
        wait_dead(pids)
        with pytest.raises(OSError):
            Watcher(port, name="late", timeout=0.5)
        out = proc.output()
        assert "pBeta ~ pBeta_2 launched" in out and "stopping every process" in out


@pytest.mark.slow
@pytest.mark.timeout(60)
def test_a_child_that_dies_is_reported_posted_and_the_others_keep_running(tmp_path):
    """As pAntler: the dead child is named ('has quit') and posted as ANTLER_STATUS; the DB and
    the other apps run on until the launch is stopped, which then exits 1 naming it."""
    make_programs(tmp_path)
    port = free_port()
    mission = write_mission(tmp_path, port, """
  Run = MOOSDB @ NewConsole = false
  Run = pAlpha @ NewConsole = false
  Run = crasher @ NewConsole = false ~ pCrash
""")
    with run_process(auvplume_command("launch", mission), cwd=tmp_path) as proc:
        found = wait_for_files(tmp_path / "out", 2, proc)
        with Watcher(port, ["ANTLER_STATUS"], name="probe") as watcher:
            proc.wait_for_output("crasher ~ pCrash has quit: it died, it exited with code 3", timeout=20)
            quit_notice = watcher.wait_for("ANTLER_STATUS", lambda m: "Action=Quit" in m.text, timeout=10)
            assert quit_notice.text == "Action=Quit,Process=pCrash,AntlerID=pAntler"
            time.sleep(1.5)  # well past the death: nothing else stops
            assert alive(found["pAlpha-pAlpha.json"]["pid"]) and proc.alive()
            watcher.notify("LAUNCH_TEST", 1.0)  # the DB still serves
        proc.signal(signal.SIGTERM)
        assert proc.wait(20) == 1
        assert "finished" not in proc.output() and "restarting" not in proc.output()
        wait_dead([info["pid"] for info in found.values()])


@pytest.mark.slow
@pytest.mark.timeout(60)
def test_restart_is_a_per_app_choice_with_a_limit(tmp_path):
    make_programs(tmp_path)
    port = free_port()
    mission = write_mission(tmp_path, port, """
  Run = MOOSDB @ NewConsole = false
  Run = pAlpha @ NewConsole = false
  Run = crasher @ NewConsole = false, Restart = 2 ~ pCrash
""")
    with run_process(auvplume_command("launch", mission), cwd=tmp_path) as proc:
        found = wait_for_files(tmp_path / "out", 2, proc)
        with Watcher(port, ["ANTLER_STATUS"], name="probe") as watcher:
            proc.wait_for_output("the others keep running without pCrash", timeout=30)
            # the last notice is posted as the launcher prints; it reaches the probe a moment later
            quit_notice = "Action=Quit,Process=pCrash,AntlerID=pAntler"
            deadline = time.monotonic() + 10.0
            while getattr(watcher.latest("ANTLER_STATUS"), "text", None) != quit_notice and time.monotonic() < deadline:
                time.sleep(0.1)
            notices = [m.text for m in watcher.messages("ANTLER_STATUS")]
        out = proc.output()
        assert out.count("crasher ~ pCrash has quit: it died") == 3
        assert "restarting crasher ~ pCrash (restart 2)" in out and "(restart 3)" not in out
        # the two restarts at least (the first launch too when the probe came in time), each quit
        assert notices.count("Action=Launched,Process=pCrash,AntlerID=pAntler") >= 2
        assert notices.count("Action=Quit,Process=pCrash,AntlerID=pAntler") >= 2
        assert notices[-1] == "Action=Quit,Process=pCrash,AntlerID=pAntler"
        assert alive(found["pAlpha-pAlpha.json"]["pid"])
        proc.signal(signal.SIGINT)
        assert proc.wait(20) == 1
    bad = write_mission(tmp_path, port, "  Run = pAlpha @ Restart = often\n")
    result = subprocess.run(auvplume_command("launch", bad, "--dry-run"), capture_output=True, text=True, timeout=30)
    assert result.returncode == 2 and "Restart = 'often'" in result.stderr and "m.moos:" in result.stderr


@pytest.mark.slow
@pytest.mark.timeout(60)
def test_stop_on_death_stops_the_others(tmp_path):
    """The old behaviour, on request: the first death stops the launch, which names it."""
    make_programs(tmp_path)
    port = free_port()
    mission = write_mission(tmp_path, port, """
  Run = MOOSDB @ NewConsole = false
  Run = pAlpha @ NewConsole = false
  Run = crasher @ NewConsole = false, Restart = true ~ pCrash
""")
    with run_process(auvplume_command("launch", mission, "--stop-on-death"), cwd=tmp_path) as proc:
        found = wait_for_files(tmp_path / "out", 2, proc)
        assert proc.wait(20) == 1
        out = proc.output()
        assert "crasher ~ pCrash has quit: it died, it exited with code 3" in out
        assert "stopping the others because pCrash died" in out and "restarting" not in out
        wait_dead([info["pid"] for info in found.values()])


@pytest.mark.timeout(60)
@pytest.mark.slow
def test_exit_with_parent_stops_an_orphaned_launch(tmp_path):
    """A demo or script killed outright must not leave its mission running unseen."""
    make_programs(tmp_path, names=("pAlpha",))
    port = free_port()
    mission = write_mission(tmp_path, port, """
  Run = MOOSDB @ NewConsole = false
  Run = pAlpha @ NewConsole = false
""")
    starter = f"{' '.join(auvplume_command('launch', mission, '--exit-with-parent'))} & echo $! ; wait"
    with run_process(["sh", "-c", starter], cwd=tmp_path) as proc:
        found = wait_for_files(tmp_path / "out", 1, proc)
        launch_pid = int(proc.output().split()[0])
        os.kill(proc.pid, signal.SIGKILL)             # the starter alone: the launch is orphaned
        wait_dead([launch_pid, found["pAlpha-pAlpha.json"]["pid"]], timeout=20)

@pytest.mark.slow
def test_dry_run_prints_commands_and_prefers_a_real_moosdb(tmp_path):
    bin_dir = make_programs(tmp_path, ("pAlpha", "MOOSDB"))
    mission = write_mission(tmp_path, 9000, """
  Run = MOOSDB @ NewConsole = false
  Run = pAlpha @ NewConsole = false ~ A1
""")
    result = subprocess.run(auvplume_command("launch", mission, "--dry-run"), capture_output=True, text=True,
                            timeout=30)
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines() == [f"{bin_dir}/MOOSDB {mission} MOOSDB", f"{bin_dir}/pAlpha {mission} A1"]
    (bin_dir / "MOOSDB").unlink()
    result = subprocess.run(auvplume_command("launch", mission, "--dry-run", "A1 MOOSDB"),
                            capture_output=True, text=True, timeout=30)
    first = result.stdout.splitlines()[0]
    assert first.endswith(f"-m auvplume db {mission} MOOSDB --exit-with-parent")
    # a ServerHost other than the loopback: the embedded DB listens on every interface
    mission.write_text(mission.read_text().replace("ServerHost = localhost", "ServerHost = 192.0.2.7"))
    result = subprocess.run(auvplume_command("launch", mission, "--dry-run"), capture_output=True, text=True,
                            timeout=30)
    assert result.stdout.splitlines()[0].endswith("MOOSDB --exit-with-parent --host 0.0.0.0")


@pytest.mark.slow
def test_overloads_write_a_plus_plus_copy(tmp_path):
    make_programs(tmp_path, ("pAlpha",))
    mission = write_mission(tmp_path, 9000, "  Run = pAlpha @ NewConsole = false\n")
    mission.write_text("MOOSTimeWarp = 1\n" + mission.read_text())
    result = subprocess.run(auvplume_command("launch", mission, "--MOOSTimeWarp=10", "--dry-run"),
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 0, result.stderr
    copy = Path(str(mission) + "++")
    assert result.stdout.split() == [str(tmp_path / "bin" / "pAlpha"), str(copy), "pAlpha"]
    from auvplume.moos.mission import MissionFile
    assert MissionFile.load(copy).time_warp == 10.0


@pytest.mark.slow
def test_errors_are_clear(tmp_path):
    make_programs(tmp_path, ("pAlpha",))
    mission = write_mission(tmp_path, 9000, "  Run = pMissing @ NewConsole = false\n")
    result = subprocess.run(auvplume_command("launch", mission), capture_output=True, text=True, timeout=30)
    assert result.returncode == 2 and "'pMissing' not found" in result.stderr and "m.moos:9" in result.stderr
    mission.write_text("ServerPort = 9000\n")
    result = subprocess.run(auvplume_command("launch", mission), capture_output=True, text=True, timeout=30)
    assert result.returncode == 2 and "no ProcessConfig = ANTLER" in result.stderr
    mission = write_mission(tmp_path, 9000, "  Run = pAlpha @ ExtraProcessParams = Nope\n")
    result = subprocess.run(auvplume_command("launch", mission), capture_output=True, text=True, timeout=30)
    assert result.returncode == 2 and "no Nope parameter" in result.stderr


@pytest.mark.slow
def test_macro_arguments_expand_a_template_first(tmp_path):
    make_programs(tmp_path, ("pAlpha",))
    template = tmp_path / "meta.moos"
    template.write_text(f"""ServerPort = $(PORT)
Community = $(VNAME)
ProcessConfig = ANTLER
{{
  ExecutablePath = {tmp_path / 'bin'}
#ifdef SIM yes
  Run = pAlpha @ NewConsole = false ~ pAlpha_%(VNAME)
#endif
}}
""")
    result = subprocess.run(auvplume_command("launch", template, "PORT=9123", "VNAME=abe", "SIM=yes", "--dry-run"),
                            capture_output=True, text=True, timeout=30, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    target = tmp_path / "targ_meta.moos"
    assert result.stdout.split() == [str(tmp_path / "bin" / "pAlpha"), str(target), "pAlpha_ABE"]
    assert "ServerPort = 9123" in target.read_text()


@pytest.mark.timeout(90)
@pytest.mark.slow
def test_a_python_app_under_the_launcher_with_db_and_logger(tmp_path):
    """The whole stack: embedded DB, logger and a real MOOSApp started as `python -m ...`."""
    from auvplume.moos.alog import read_alog

    port = free_port()
    mission = tmp_path / "stack.moos"
    python = Path(sys.executable)
    mission.write_text(f"""ServerHost = localhost
ServerPort = {port}
Community  = stack

ProcessConfig = ANTLER
{{
  MSBetweenLaunches = 0
  Run = MOOSDB  @ NewConsole = false
  Run = pLogger @ NewConsole = false
  Run = {python.name} @ Path = {python.parent}, InhibitMOOSParams = true, ExtraProcessParams = Planner ~ pSurveyPlanner_1
  Planner = -m, auvplume.apps.pSurveyPlanner.app, {mission}, pSurveyPlanner_1
}}

ProcessConfig = pLogger
{{
  File = STACK
  FileTimeStamp = false
  WildCardLogging = true
}}
""")
    alog = tmp_path / "STACK" / "STACK.alog"

    def planner_logged():
        return alog.exists() and any(e.source == "pSurveyPlanner_1"
                                     for e in read_alog(alog, report=False).entries)

    with run_process(auvplume_command("launch", mission), cwd=tmp_path) as launcher:
        deadline = time.monotonic() + 40
        while not planner_logged():
            assert launcher.alive(), launcher.output()
            assert time.monotonic() < deadline, launcher.output()
            time.sleep(0.2)
        launcher.signal(signal.SIGTERM)
        assert launcher.wait(20) == 0, launcher.output()
    log = read_alog(alog)
    assert not log.malformed
    # the planner's own entries came through the DB to the logger (planner_logged); which
    # DB_EVENTs the logger saw depends on whether the planner connected before its wildcard
    # registration (then only the latest is handed over): at least one, from this stack
    events = {e.value for e in log.entries if e.name == "DB_EVENT"}
    assert events & {"connected=pSurveyPlanner_1", "connected=pLogger"}, events


@pytest.mark.slow
def test_own_programs_run_from_this_python_when_not_on_path(tmp_path):
    """pSurveyPlanner & co. launch even when the scripts directory is not on PATH."""
    mission = tmp_path / "own.moos"
    mission.write_text(f"""ServerPort = {free_port()}
ProcessConfig = ANTLER
{{
  Run = MOOSDB @ NewConsole = false
  Run = pSurveyPlanner @ NewConsole = false ~ planner_2
}}
""")
    env = {**os.environ, "PATH": str(tmp_path)}  # neither MOOSDB nor pSurveyPlanner here
    result = subprocess.run(auvplume_command("launch", mission, "--dry-run"), capture_output=True, text=True,
                            env=env, timeout=30)
    assert result.returncode == 0, result.stderr
    db, planner = result.stdout.strip().splitlines()
    assert db.startswith(sys.executable) and " -m auvplume db " in db
    assert planner.startswith(sys.executable) and "auvplume.apps.pSurveyPlanner.app" in planner
    assert planner.endswith(f"{mission} planner_2")
