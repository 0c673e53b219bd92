"""`auvplume replay`: log -> replay -> log round trips and replay semantics, with real processes."""
from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

import pytest

from auvplume.moos.alog import ALogWriter, read_alog
from auvplume.moos.codec import DataType, Message, MsgType
from auvplume.moos.player import split_source
from auvplume.testing import MoosDB, Watcher, auvplume_command, run_process

pytestmark = [pytest.mark.slow, pytest.mark.timeout(120)]

ALPHA = ("data/moos-examples/alog/moosivp-pr51-s1_alpha-2025/MOOSLog_19_6_2025_____17_34_50/"
         "MOOSLog_19_6_2025_____17_34_50.alog")
VARS = ["NAV_X", "TEXT", "NUMSTR", "EMPTY", "MODE", "PING", "MULTI"]


def logger_mission(tmp_path: Path) -> Path:
    mission = tmp_path / "logger.moos"
    mission.write_text("ProcessConfig = pLogger\n{\n  LogAuxSrc = true\n  FileTimeStamp = false\n}\n")
    return mission


def run_logged(tmp_path: Path, name: str, action) -> Path:
    """Run ``action(db)`` against a fresh DB while a logger records VARS; returns the alog."""
    out = tmp_path / name
    out.mkdir()
    with MoosDB() as db:
        cmd = auvplume_command("log", logger_mission(tmp_path), "--port", db.port, "--path", out,
                               "--file", name, "--vars", *VARS)
        with run_process(cmd, cwd=out) as logger:
            with Watcher(db.port, subscribe=["LOGGER_DIRECTORY"], name=f"probe_{name}") as w:
                w.wait_for("LOGGER_DIRECTORY", timeout=20)
                action(db)
            # wait for the logger to have written everything it was sent
            deadline = time.monotonic() + 20
            alog = out / name / f"{name}.alog"
            expected = getattr(action, "expected", None)
            while expected is not None and time.monotonic() < deadline:
                if len(read_alog(alog, report=False).entries) >= expected:
                    break
                time.sleep(0.05)
            logger.signal(signal.SIGTERM)
            assert logger.wait(10) == 0, logger.output()
    return alog


def publish_originals(db):
    with Watcher(db.port, name="pHelmIvP") as w:
        t = w.moos_time()
        for i in range(40):
            w.notify("NAV_X", i * 0.25, time=t + i * 0.01)
            w.notify("TEXT", f"value {i}, with = signs # and !@#", time=t + i * 0.01)
            w.notify("NUMSTR", "12", time=t + i * 0.01)
            w.notify("EMPTY", "", time=t + i * 0.01)
            w.send(Message(MsgType.NOTIFY, DataType.STRING, "MODE", id=1000 + i, source="pHelmIvP",
                           source_aux="63:loiter", time=t + i * 0.01, payload=b"ACTIVE:LOITERING"))
            w.notify("PING", bytes([i]) * 1224 + b"\n\x00", time=t + i * 0.01)
            w.notify("MULTI", f"line one\nline two {i}", time=t + i * 0.01)
        # Closing before the DB has read everything could reset the connection and lose the tail:
        # wait for our own last message to come back.
        w.register("PUBLISHED_ALL")
        w.notify("PUBLISHED_ALL", 1.0)
        w.wait_for("PUBLISHED_ALL", timeout=10)


publish_originals.expected = 40 * len(VARS)


def entries_of(alog: Path):
    return [e for e in read_alog(alog).entries if e.name in VARS]


@pytest.mark.parametrize("warp", ["0", "20"])
def test_log_replay_log_gives_the_same_entries(tmp_path, warp):
    first = run_logged(tmp_path, "first", publish_originals)
    original = entries_of(first)
    assert len(original) == 40 * len(VARS)

    def replay(db):
        result = subprocess.run(auvplume_command("replay", first, "--port", db.port, "--warp", warp,
                                                 "--no-progress"), capture_output=True, text=True, timeout=60)
        assert result.returncode == 0, result.stderr
        assert f"published {len(read_alog(first).entries)} of" in result.stderr

    replay.expected = len(original)
    second = run_logged(tmp_path, "second", replay)
    again = entries_of(second)
    assert [(e.name, e.source, e.value) for e in again] == [(e.name, e.source, e.value) for e in original]
    # stamps are the scheduled times: the logged spacing, divided by the warp
    scale = 1.0 if warp == "0" else 1.0 / float(warp)
    for a, b in zip(original, again):
        assert (b.time - again[0].time) == pytest.approx((a.time - original[0].time) * scale, abs=2e-5)
    types = {e.name: e.data_type for e in again}
    assert types["NUMSTR"] == "string" and types["PING"] == "binary" and types["NAV_X"] == "double"
    assert {e.source for e in again if e.name == "MODE"} == {"pHelmIvP:63:loiter"}


def write_synthetic_log(path: Path, marked: bool = True) -> Path:
    with ALogWriter(path, 1000.0, mark_datatype=marked) as w:
        w.write_relative(-0.5, "EARLY", "uSimMarine", "before the logger")
        w.write_relative(0.0, "NUMSTR", "pA", "1e5")
        w.write_relative(0.0, "NAV_X", "uSimMarine", 1.5)
        w.write_relative(0.25, "MODE", "pHelmIvP:HELM_MODE@shore", "ACTIVE")
        w.write_relative(0.5, "PING", "iPing360", bytes(range(200)) * 6 + bytes(24))
        w.write_relative(0.75, "EMPTY", "pA", "")
        w.write_relative(1.0, "NAV_X", "uSimMarine", 2.5)
    return path


def test_replay_publishes_types_sources_and_playback_time(tmp_path):
    alog = write_synthetic_log(tmp_path / "syn.alog")
    with MoosDB() as db:
        with Watcher(db.port, subscribe=["EARLY", "NUMSTR", "NAV_X", "MODE", "PING", "EMPTY",
                                         "PLAYBACK_DB_TIME"]) as w:
            result = subprocess.run(auvplume_command("replay", alog, "--port", db.port, "--warp", "4",
                                                     "--no-progress"), capture_output=True, text=True, timeout=60)
            assert result.returncode == 0, result.stderr
            last = w.wait_for("NAV_X", lambda m: m.double == 2.5, timeout=10)
            w.wait_for("PLAYBACK_DB_TIME", lambda m: m.double == 1001.0, timeout=10)
            got = {m.key: m for m in w.mail if m.key != "PLAYBACK_DB_TIME"}
            assert got["EARLY"].text == "before the logger"                  # negative times replayed
            assert got["NUMSTR"].data_type == DataType.STRING and got["NUMSTR"].text == "1e5"
            assert got["PING"].data_type == DataType.BINARY and got["PING"].payload == bytes(range(200)) * 6 + bytes(24)
            assert got["EMPTY"].data_type == DataType.STRING and got["EMPTY"].text == ""
            mode = got["MODE"]
            assert (mode.source, mode.source_aux, mode.text) == ("pHelmIvP", "HELM_MODE", "ACTIVE")
            assert split_source("pHelmIvP:HELM_MODE@shore") == ("pHelmIvP", "HELM_MODE", "shore")
            assert got["NAV_X"].source == "uSimMarine"
            early = got["EARLY"]
            assert last.time - early.time == pytest.approx(1.5 / 4, abs=1e-6)   # warp 4
            clock = [m for m in w.mail if m.key == "PLAYBACK_DB_TIME"]
            assert clock and all(999.5 <= m.double <= 1001.0 for m in clock) and clock[0].source == "uPlayback"


def test_start_end_and_excluded_sources(tmp_path):
    alog = write_synthetic_log(tmp_path / "syn.alog")
    with MoosDB() as db:
        with Watcher(db.port, subscribe=["EARLY", "NUMSTR", "NAV_X", "MODE", "PING", "EMPTY"]) as w:
            result = subprocess.run(auvplume_command("replay", alog, "--port", db.port, "--warp", "0",
                                                     "--start", "0", "--end", "0.8", "--exclude-source",
                                                     "uSimMarine", "--progress"),
                                    capture_output=True, text=True, timeout=60)
            assert result.returncode == 0, result.stderr
            assert "replay: 100%" in result.stderr and "4/4" in result.stderr     # the tqdm bar
            w.wait_for("EMPTY", timeout=10)
            w.poke()
            time.sleep(0.3)
            assert sorted({m.key for m in w.mail}) == ["EMPTY", "MODE", "NUMSTR", "PING"]


def test_real_log_replays_completely(shared_file, tmp_path):
    alog = shared_file(ALPHA)
    log = read_alog(alog)
    nav_x = [e.value for e in log.sorted_entries() if e.name == "NAV_X"]
    with MoosDB() as db:
        with Watcher(db.port, subscribe=["NAV_X", "DEPLOY"]) as w:
            result = subprocess.run(auvplume_command("replay", alog, "--port", db.port, "--warp", "0",
                                                     "--no-progress"), capture_output=True, text=True, timeout=90)
            assert result.returncode == 0, result.stderr
            assert f"published {len(log.entries)} of {len(log.entries)}" in result.stderr
            w.wait_for("NAV_X", lambda m: len(w.messages("NAV_X")) >= len(nav_x), timeout=20)
            assert [m.double for m in w.messages("NAV_X")] == nav_x
            deploy = w.messages("DEPLOY")
            assert deploy[0].source == "pHelmIvP" and deploy[0].source_aux == "HELM_VAR_INIT"


def test_sigint_stops_a_slow_replay(tmp_path):
    alog = tmp_path / "long.alog"
    with ALogWriter(alog, 0.0) as w:
        for i in range(100):
            w.write_relative(i * 1.0, "TICK", "pA", float(i))
    with MoosDB() as db:
        with run_process(auvplume_command("replay", alog, "--port", db.port, "--no-progress")) as player:
            player.wait_for_output("connected", timeout=20)
            player.signal(signal.SIGINT)
            assert player.wait(10) == 130
            assert "stopped before the end" in player.output()


def test_bad_arguments(tmp_path):
    result = subprocess.run(auvplume_command("replay", tmp_path / "none.alog"), capture_output=True, text=True,
                            timeout=30)
    assert result.returncode == 2 and "none.alog" in result.stderr
    result = subprocess.run(auvplume_command("replay", tmp_path / "none.alog", "--warp", "-1"),
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 2 and "--warp" in result.stderr


def test_replay_publishes_nothing_from_outside_the_logs_directory(tmp_path):
    secret = tmp_path / "secret.txt"
    secret.write_bytes(b"root:x:0:0")
    logdir = tmp_path / "log"
    logdir.mkdir()
    alog = logdir / "evil.alog"
    with ALogWriter(alog, 1000.0) as w:
        w.write(1000.0, "BEFORE", "pA", 1.0)
        w.write(1000.2, "PING", "pA", b"inside")
    with open(alog, "a") as f:
        for placeholder in ("File=../secret.txt,Offset=0,Bytes=10", f"File={secret},Offset=0,Bytes=10",
                            "File=evil.blog,Offset=-12,Bytes=1", "File=evil.blog,Offset=0,Bytes=" + "9" * 23):
            f.write(f"0.50000         EVIL                 pA              <MOOS_BINARY>{placeholder}</MOOS_BINARY>\n")
        f.write("0.60000         AFTER                pA              2.00000     \n")
    with MoosDB() as db:
        with Watcher(db.port, subscribe=["BEFORE", "PING", "EVIL", "AFTER"]) as w:
            result = subprocess.run(auvplume_command("replay", alog, "--port", db.port, "--warp", "0",
                                                     "--no-progress"), capture_output=True, text=True, timeout=60)
            assert result.returncode == 0, result.stderr
            w.wait_for("AFTER", timeout=10)
            w.poke()
            time.sleep(0.3)
            assert [m.key for m in w.mail] == ["BEFORE", "PING", "AFTER"]
            assert w.messages("PING")[0].payload == b"inside"
    assert "4 malformed line(s) skipped" in result.stderr
    assert "not a file in the log's directory" in result.stderr and "Traceback" not in result.stderr


def test_order_uplayback_delivers_each_tick_newest_first_stamped_on_delivery(tmp_path):
    """`--order uplayback`: the stock uPlayback's batches (issue 16), binaries included."""
    alog = tmp_path / "ticks.alog"
    with ALogWriter(alog, 1000.0) as w:
        for i, t in enumerate([0.0, 0.01, 0.02, 0.05, 0.25, 0.27]):  # at warp 10: ticks of 0.1 s of log
            w.write_relative(t, "PING" if i % 2 else "NAV_X", "uSim", bytes([i]) * 3 if i % 2 else float(i))
        w.write_relative(0.4, "DONE", "uSim", 1.0)
    with MoosDB() as db, Watcher(db.port, subscribe=["PING", "NAV_X", "DONE"]) as w:
        result = subprocess.run(auvplume_command("replay", alog, "--port", db.port, "--warp", "10", "--order",
                                                 "uplayback", "--no-progress"), capture_output=True, text=True,
                                timeout=60)
        assert result.returncode == 0, result.stderr
        w.wait_for("DONE", timeout=10)
        got = [(m.payload[0] if m.key == "PING" else int(m.double), m.time) for m in w.mail if m.key != "DONE"]
    assert [i for i, _ in got] == [3, 2, 1, 0, 5, 4]      # per tick, newest first
    first_tick, second_tick = {t for _, t in got[:4]}, {t for _, t in got[4:]}
    assert len(first_tick) == len(second_tick) == 1        # one stamp per tick: when it was posted
    assert second_tick.pop() - first_tick.pop() == pytest.approx(0.02, abs=1e-6)   # the third tick's


def test_order_uplayback_needs_a_warp(tmp_path):
    alog = write_synthetic_log(tmp_path / "syn.alog")
    result = subprocess.run(auvplume_command("replay", alog, "--warp", "0", "--order", "uplayback"),
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "--order uplayback needs a --warp" in result.stderr


def gzipped_logs(tmp_path: Path) -> tuple[Path, Path, int]:
    """(a .alog.gz whose gzip header is damaged, one cut at 60 %, the entries before the cut)."""
    import gzip

    plain = tmp_path / "plain.alog"
    with ALogWriter(plain, 1000.0) as w:
        for i in range(3000):
            w.write(1000.0 + i * 0.01, "NAV_X", "uSimAUV", float(i))
    packed = gzip.compress(plain.read_bytes())
    damaged = tmp_path / "damaged.alog.gz"
    damaged.write_bytes(packed[:2] + b"\x80" + packed[3:])          # 1f 8b 80: no such method
    cut = tmp_path / "cut.alog.gz"
    cut.write_bytes(packed[:int(len(packed) * 0.6)])
    return damaged, cut, len(read_alog(cut, report=False).entries)


@pytest.mark.parametrize("command", [["replay"], ["detect", "--alog"], ["view", "--alog"]])
def test_a_damaged_gzip_header_is_one_line_naming_the_file_and_a_failure(tmp_path, command):
    damaged, _, _ = gzipped_logs(tmp_path)
    result = subprocess.run(auvplume_command(*command, damaged), capture_output=True, text=True, timeout=60,
                            cwd=tmp_path)
    assert result.returncode != 0
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert str(damaged) in lines[0] and "not a readable gzip file" in lines[0], lines[0]
    assert "unknown compression method" in lines[0]


def test_a_gzip_cut_at_60_percent_is_replayed_up_to_the_cut(tmp_path):
    _, cut, before_cut = gzipped_logs(tmp_path)
    assert 1000 < before_cut < 3000
    with MoosDB() as db, Watcher(db.port, ["NAV_X"], name="probe") as watcher:
        result = subprocess.run(auvplume_command("replay", cut, "--port", db.port, "--warp", "0"),
                                capture_output=True, text=True, timeout=60)
        assert result.returncode == 0, result.stderr
        assert "compressed data truncated" in result.stderr and str(cut) in result.stderr
        watcher.wait_for("NAV_X", lambda m: m.double == before_cut - 1, timeout=20)
        assert [m.double for m in watcher.messages("NAV_X")] == [float(i) for i in range(before_cut)]
