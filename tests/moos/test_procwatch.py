"""uProcessWatch's rules (auvplume.moos.procwatch, no MOOS) and the stand-in app under a real
launch: a client that leaves the DB is reported missing, then resurrected."""
from __future__ import annotations

import signal
import sys

import pytest

from auvplume.moos.procwatch import NOTED_GONE_WAIT, ProcessWatch, WatchConfigError, antler_names
from auvplume.testing import Watcher, auvplume_command, free_port, run_process


def posts(watch: ProcessWatch, elapsed: float) -> dict[str, str]:
    return dict(watch.iterate(elapsed))


def test_antler_names_are_the_aliases_without_the_db_and_the_watcher():
    runs = ["MOOSDB @ NewConsole = false", "pLogger @ NewConsole = false",
            "pBeta @ NewConsole = false ~ pBeta_2", "uProcessWatch @ NewConsole = false", "pGamma"]
    assert antler_names(runs) == ["pLogger", "pBeta_2", "pGamma"]


def test_a_missing_process_is_reported_after_the_start_up_wait_and_resurrected():
    watch = ProcessWatch()
    watch.set_watch_all("antler")
    watch.watch("pDetector:DETECTOR_PRESENT")
    watch.watch_antler(["pLogger", "pDetector"])
    assert watch.watch_list == ["pDetector", "pLogger"]
    watch.db_clients("pLogger,uDemoWatch,", elapsed=2.0)           # still starting: not yet missing
    first = posts(watch, 2.0)
    assert first["PROC_WATCH_SUMMARY"] == "All Present" and first["PROC_WATCH_ALL_OK"] == "true"
    assert first["DETECTOR_PRESENT"] == "true"
    assert "uDemoWatch" not in watch.watch_list                     # WATCH_ALL = antler
    watch.db_clients("pLogger,", elapsed=NOTED_GONE_WAIT + 1)
    gone = posts(watch, NOTED_GONE_WAIT + 1)
    assert gone == {"PROC_WATCH_EVENT": "Process [pDetector] is missing.", "PROC_WATCH_SUMMARY": "AWOL: pDetector",
                    "PROC_WATCH_ALL_OK": "false", "DETECTOR_PRESENT": "false",
                    "PROC_WATCH_FULL_SUMMARY": "pDetector(1/1),pLogger(1/0)"}
    assert watch.warnings == ["Process [pDetector] is missing."]
    watch.db_clients("pLogger,", elapsed=NOTED_GONE_WAIT + 2)      # no change: nothing posted
    assert posts(watch, NOTED_GONE_WAIT + 2) == {}
    watch.db_clients("pLogger,pDetector,", elapsed=NOTED_GONE_WAIT + 3)
    back = posts(watch, NOTED_GONE_WAIT + 3)
    assert back["PROC_WATCH_EVENT"] == "Resurrected: [pDetector]" and back["DETECTOR_PRESENT"] == "true"
    assert back["PROC_WATCH_SUMMARY"] == "All Present" and watch.warnings == []


def test_excused_nowatch_prefix_mapping_and_summary_wait():
    watch = ProcessWatch(summary_wait=5.0)
    watch.nowatch("uDemo*")
    watch.watch("uDemoKeep")
    watch.add_post_mapping("PROC_WATCH_SUMMARY,PW_SUMMARY")
    watch.db_clients("uDemoWatch,uDemoKeep,pA,pB,", elapsed=1.0)   # WATCH_ALL = true: DB clients too
    assert watch.watch_list == ["uDemoKeep", "pA", "pB"]
    assert posts(watch, 1.0)["PW_SUMMARY"] == "All Present"
    watch.exited_normally("pB")
    watch.db_clients("uDemoKeep,pA,", elapsed=20.0)
    out = posts(watch, 20.0)
    assert out["PROC_WATCH_EVENT"] == "Process [pB] is gone but excused."
    assert out["PW_SUMMARY"] == "All Present"                        # excused: not AWOL (a heartbeat post)
    assert posts(watch, 21.0) == {}                                 # unchanged, within summary_wait
    assert posts(watch, 25.5)["PW_SUMMARY"] == "All Present"        # the next heartbeat


def test_bad_values_are_named():
    watch = ProcessWatch()
    for call, arg, text in ((watch.set_watch_all, "sometimes", "WATCH_ALL"), (watch.watch, " , ", "WATCH"),
                            (watch.watch, "p A", "WATCH list"), (watch.set_allow_retractions, "x", "ALLOW_RETRACTIONS")):
        with pytest.raises(WatchConfigError, match=text):
            call(arg)
    watch.set_allow_retractions("false")
    assert watch.allow_retractions == 0


@pytest.mark.slow
@pytest.mark.timeout(90)
def test_the_stand_in_under_launch_sees_a_client_leave_and_come_back(tmp_path):
    port = free_port()
    mission = tmp_path / "watch.moos"
    mission.write_text(f"""ServerHost = localhost
ServerPort = {port}
Community  = watchtest

ProcessConfig = ANTLER
{{
  MSBetweenLaunches = 100
  Run = MOOSDB        @ NewConsole = false
  Run = uProcessWatch @ NewConsole = false
  Run = pAlpha        @ NewConsole = false, Path = {tmp_path / 'nowhere'}
}}

ProcessConfig = uProcessWatch
{{
  AppTick   = 4
  CommsTick = 4
  watch_all = antler
  watch     = pAlpha:ALPHA_PRESENT
}}
""")
    # pAlpha is not launched (launch it alone would fail): it is played by a test client
    with run_process([sys.executable, "-m", "auvplume", "db", mission, "--exit-with-parent"]) as db, \
            run_process([sys.executable, "-m", "auvplume.apps.uProcessWatch.app", mission]) as watcher_app:
        with Watcher(port, ["PROC_WATCH_SUMMARY", "PROC_WATCH_EVENT", "ALPHA_PRESENT", "PROC_WATCH_ALL_OK"],
                     name="probe") as probe:
            alpha = Watcher(port, name="pAlpha")
            probe.wait_for("PROC_WATCH_SUMMARY", lambda m: m.text == "All Present", timeout=20)
            alpha.close()
            probe.wait_for("PROC_WATCH_SUMMARY", lambda m: m.text == "AWOL: pAlpha", timeout=30)
            assert probe.latest("PROC_WATCH_ALL_OK").text == "false"
            assert probe.wait_for("ALPHA_PRESENT", lambda m: m.text == "false", timeout=5)
            assert any(m.text == "Process [pAlpha] is missing." for m in probe.messages("PROC_WATCH_EVENT"))
            alpha = Watcher(port, name="pAlpha")
            probe.wait_for("PROC_WATCH_SUMMARY", lambda m: m.text == "All Present" and
                           any(e.text == "Resurrected: [pAlpha]" for e in probe.messages("PROC_WATCH_EVENT")),
                           timeout=20)
            alpha.close()
        assert watcher_app.alive() and db.alive()
        watcher_app.signal(signal.SIGTERM)
        assert watcher_app.wait(10) == 0, watcher_app.output()
    assert "Unhandled config" not in watcher_app.output()
