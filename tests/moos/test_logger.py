"""`auvplume log`: pLogger files from real processes (DB, launcher, logger, publishers)."""
from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest

from auvplume.moos.alog import read_alog
from auvplume.moos.codec import DataType, Message, MsgType
from auvplume.moos.logger import parse_log_request
from auvplume.testing import MoosDB, Watcher, auvplume_command, free_port, run_process

pytestmark = pytest.mark.timeout(90)


def wait_until(predicate, timeout=15.0, what="condition", proc=None):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        if proc is not None:
            assert proc.alive(), proc.output()
        time.sleep(0.05)
    raise TimeoutError(f"{what} not met within {timeout} s" + (f"\n{proc.output()}" if proc else ""))


def count_lines(path: Path, name: str) -> int:
    try:
        return sum(1 for line in path.read_text(errors="replace").splitlines() if f" {name} " in line)
    except OSError:
        return 0


def test_parse_log_request():
    request = parse_log_request("NAV_X @ 0.2 NOSYNC")
    assert (request.name, request.period) == ("NAV_X", 0.2)
    assert parse_log_request("IVPHELM_LIFE_EVENT @ 0 nosync").period == 0.0
    assert parse_log_request("DB_CLIENTS").period == 2.0           # no '@': pLogger's 2 s default
    assert parse_log_request("X @ 1 MONITOR").monitor
    # "Log = CONTACTS_RECAP = 1.0" (a real typo) logs a variable literally named so, as pLogger does
    assert parse_log_request("CONTACTS_RECAP = 1.0").name == "CONTACTS_RECAP=1.0"


MISSION = """ServerHost = localhost
ServerPort = {port}
Community  = logtest

ProcessConfig = ANTLER
{{
  MSBetweenLaunches = 0
  Run = MOOSDB  @ NewConsole = false
  Run = pLogger @ NewConsole = false ~ pLogger_2
}}

ProcessConfig = pLogger_2
{{
  AppTick   = 8
  CommsTick = 8
  File          = LOG_TEST
  PATH          = {path}/
  FileTimeStamp = false
  AsyncLog = true
  MarkDataType = true
  LogAuxSrc = true
  Log = SLOW @ 1.0 NOSYNC
  WildCardLogging = true
  WildCardOmitPattern = OMIT_*, DB_*
  WildCardExclusionLog = true
}}
"""


@pytest.mark.slow
def test_logger_under_the_launcher_writes_every_file(tmp_path):
    port = free_port()
    mission = tmp_path / "logtest.moos"
    mission.write_text(MISSION.format(port=port, path=tmp_path))
    behaviour_file = tmp_path / "alpha.bhv"
    behaviour_file.write_text("Behavior = BHV_Waypoint\n{\n}\n")
    root = tmp_path / "LOG_TEST"
    alog = root / "LOG_TEST.alog"
    with run_process(auvplume_command("launch", mission), cwd=tmp_path) as launcher:
        with Watcher(port, subscribe=["LOGGER_DIRECTORY"], name="pHelmIvP") as w:
            w.wait_for("LOGGER_DIRECTORY", lambda m: m.text == f"{tmp_path}/LOG_TEST", timeout=20)
            base = w.moos_time()
            w.notify("NAV_X", 12.5, time=base)
            w.notify("TEXT", "12", time=base + 0.001)                 # a numeric-looking string
            w.send(Message(MsgType.NOTIFY, DataType.STRING, "MODE", id=90, source="pHelmIvP",
                           source_aux="HELM_MODE", time=base + 0.002, payload=b"ACTIVE:LOITERING"))
            w.notify("PING", bytes(range(256)) * 5, time=base + 0.003)
            w.notify("OMIT_ME", 1.0, time=base + 0.004)
            for dt in (0.0, 0.3, 0.6, 1.0, 1.2, 2.5):
                w.notify("SLOW", dt, time=base + 0.01 + dt)
            w.notify("MOOS_DEBUG", "gains set", time=base + 0.005)
            w.notify("PLOGGER_CMD", f"COPY_FILE_REQUEST = {behaviour_file}")
            w.notify("DONE", 1.0, time=base + 3.0)
            wait_until(lambda: count_lines(alog, "DONE"), what="DONE logged", proc=launcher)
            wait_until(lambda: (root / "alpha._bhv").exists(), what="alpha._bhv copied", proc=launcher)
        launcher.signal(signal.SIGTERM)
        assert launcher.wait(20) == 0, launcher.output()

    log = read_alog(alog)
    assert not log.malformed
    assert log.header.datatype_marking
    assert log.header.log_file == f"{tmp_path}/LOG_TEST/LOG_TEST.alog"
    by_name = {}
    for e in log.entries:
        by_name.setdefault(e.name, []).append(e)
    assert by_name["NAV_X"][0].value == 12.5 and by_name["NAV_X"][0].source == "pHelmIvP"
    assert by_name["TEXT"][0].value == "12"                        # D:/S: marks keep the type
    assert by_name["MODE"][0].source == "pHelmIvP:HELM_MODE" and by_name["MODE"][0].value == "ACTIVE:LOITERING"
    assert by_name["PING"][0].value == bytes(range(256)) * 5
    assert [round(e.value, 3) for e in by_name["SLOW"]] == [0.0, 1.0, 2.5]   # Log = SLOW @ 1.0
    assert "OMIT_ME" not in by_name and not any(n.startswith("DB_") for n in by_name)
    assert by_name["MOOS_DEBUG"][0].value == "gains set"
    assert by_name["LOGGER_DIRECTORY"][0].source == "pLogger_2"
    # the omitted variables go to the exclusion log
    xlog = read_alog(root / "LOG_TEST.xlog")
    assert {"OMIT_ME", "DB_EVENT"} <= {e.name for e in xlog.entries}
    assert not (root / "LOG_TEST.xlog").read_text().startswith("%")   # no banner on the xlog
    # the system log, the binary log, the mission copy and the copied behaviour file
    ylog = (root / "LOG_TEST.ylog").read_text().splitlines()
    assert ylog[3].startswith("%% LOGSTART") and any("MOOS_DEBUG" in l and "gains set" in l for l in ylog[5:])
    blog = (root / "LOG_TEST.blog").read_bytes()
    assert bytes(range(256)) * 5 in blog
    copy = (root / "LOG_TEST._moos").read_text().splitlines()
    assert copy[0] == "%" * 59 and copy[1] == f"%% LOG FILE:       {tmp_path}/LOG_TEST/LOG_TEST._moos"
    assert copy[5:] == mission.read_text().splitlines()
    assert (root / "alpha._bhv").read_text() == behaviour_file.read_text()
    assert (tmp_path / ".LastOpenedMOOSLogDirectory").read_text() == \
        f"LastOpenedLoggingDirectory={tmp_path}/LOG_TEST\n"


@pytest.mark.slow
def test_sigkill_loses_nothing_already_flushed(tmp_path):
    """Every line is on disk once the batch that carried it has been handled."""
    with MoosDB() as db:
        cmd = auvplume_command("log", "--port", db.port, "--path", tmp_path, "--file", "K",
                               "--no-timestamp", "--vars", "X", "BIN")
        with run_process(cmd, cwd=tmp_path) as logger:
            alog = tmp_path / "K" / "K.alog"
            with Watcher(db.port, subscribe=["LOGGER_DIRECTORY"]) as w:
                w.wait_for("LOGGER_DIRECTORY", timeout=20)
                for i in range(300):
                    w.notify("X", float(i))
                    if i % 10 == 0:
                        w.notify("BIN", bytes([i % 256]) * 1224)
                wait_until(lambda: count_lines(alog, "X") == 300, what="300 X lines", proc=logger)
                logger.kill()
    log = read_alog(alog)
    assert not log.malformed
    assert [e.value for e in log.entries if e.name == "X"] == [float(i) for i in range(300)]
    assert [e.value for e in log.entries if e.name == "BIN"] == [bytes([i % 256]) * 1224 for i in range(0, 300, 10)]
    assert alog.read_bytes().endswith(b"\n")


@pytest.mark.slow
def test_without_a_mission_everything_is_logged_and_sigterm_closes(tmp_path):
    with MoosDB() as db:
        cmd = auvplume_command("log", "--port", db.port, "--path", tmp_path, "--file", "W", "--no-timestamp")
        with run_process(cmd, cwd=tmp_path) as logger:
            alog = tmp_path / "W" / "W.alog"
            with Watcher(db.port, subscribe=["LOGGER_DIRECTORY"], name="pSomething") as w:
                w.wait_for("LOGGER_DIRECTORY", timeout=20)
                w.notify("ANYTHING", "at all")
                wait_until(lambda: count_lines(alog, "ANYTHING"), what="ANYTHING logged", proc=logger)
            logger.signal(signal.SIGTERM)
            assert logger.wait(10) == 0
            assert "closed" in logger.output()
    names = {e.name for e in read_alog(alog).entries}
    assert {"ANYTHING", "DB_EVENT", "LOGGER_DIRECTORY"} <= names
    assert (tmp_path / "W" / "W.blog").stat().st_size == 0              # always created


@pytest.mark.slow
def test_bad_configuration_is_reported(tmp_path):
    import subprocess

    mission = tmp_path / "bad.moos"
    mission.write_text("ProcessConfig = pLogger\n{\n  DoublePrecision = many\n}\n")
    result = subprocess.run(auvplume_command("log", mission, "--port", "1"), capture_output=True, text=True,
                            timeout=30, cwd=tmp_path)
    assert result.returncode == 2
    assert "DoublePrecision" in result.stderr and "bad.moos:3" in result.stderr


@pytest.mark.slow
def test_sync_log_table(tmp_path):
    mission = tmp_path / "sync.moos"
    mission.write_text("""ProcessConfig = pLogger
{
  FileTimeStamp = false
  File = SYNC
  SyncLog = true @ 0.2
  Log = NAV_X @ 0
  Log = NAV_Y @ 0
  Log = NOTE @ 0
  Log = SKIPPED @ 0 NOSYNC
}
""")
    with MoosDB() as db:
        cmd = auvplume_command("log", mission, "--port", db.port, "--path", tmp_path)
        with run_process(cmd, cwd=tmp_path) as logger:
            slog = tmp_path / "SYNC" / "SYNC.slog"
            with Watcher(db.port, subscribe=["LOGGER_DIRECTORY"]) as w:
                w.wait_for("LOGGER_DIRECTORY", timeout=20)
                w.notify("NAV_X", 1.25)
                w.notify("NOTE", "strings are NaN")
                wait_until(lambda: " 1.25 " in slog.read_text(), what="a NAV_X row", proc=logger)
                rows_before = len(slog.read_text().splitlines())
                wait_until(lambda: len(slog.read_text().splitlines()) > rows_before + 2, what="more rows",
                           proc=logger)
            logger.signal(signal.SIGTERM)
            assert logger.wait(10) == 0
    lines = slog.read_text().splitlines()
    assert lines[0] == "%" * 59 and lines[3].startswith("%% LOGSTART")
    assert lines[5:10] == ["%%   (1) TIME ", "%%   (2) NAV_X", "%%   (3) NAV_Y", "%%   (4) NOTE", "%" * 56]
    assert lines[10] == f"{'%% TIME':<18} {'NAV_X':<18} {'NAV_Y':<18} {'NOTE':<18} "
    assert lines[11].startswith("%% TIME            [")
    data = [line.split() for line in lines if not line.startswith("%")]
    assert all(len(row) == 4 for row in data)
    with_x = [row for row in data if row[1] != "NaN"]
    assert len(with_x) == 1 and with_x[0][1] == "1.25"           # printed once: only when fresh
    assert all(row[2] == "NaN" and row[3] == "NaN" for row in data)
    assert float(data[-1][0]) > float(data[0][0])


@pytest.mark.slow
def test_copy_file_requests_are_limited_to_the_mission_directory(tmp_path):
    (tmp_path / "secret.txt").write_text("root:x:0:0\n")
    home = tmp_path / "mission"
    home.mkdir()
    (home / "alpha.bhv").write_text("Behavior = BHV_Waypoint\n{\n}\n")
    mission = home / "copy.moos"
    mission.write_text(f"ProcessConfig = pLogger\n{{\n  File = C\n  FileTimeStamp = false\n  PATH = {home}\n}}\n")
    root = home / "C"
    with MoosDB() as db:
        with run_process(auvplume_command("log", mission, "--port", db.port), cwd=home) as logger:
            with Watcher(db.port, subscribe=["LOGGER_DIRECTORY"], name="pAnyone") as w:
                w.wait_for("LOGGER_DIRECTORY", timeout=20)
                for path in ("../secret.txt", tmp_path / "secret.txt", "/etc/passwd", "alpha.bhv"):
                    w.notify("PLOGGER_CMD", f"COPY_FILE_REQUEST = {path}")
                wait_until(lambda: (root / "alpha._bhv").exists(), what="alpha._bhv copied", proc=logger)
            logger.signal(signal.SIGTERM)
            assert logger.wait(10) == 0
            out = logger.output()
    assert sorted(p.name for p in root.iterdir() if p.name.startswith(("secret", "passwd"))) == []
    assert out.count("refused, only files under") == 3
