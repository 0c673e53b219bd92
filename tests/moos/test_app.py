"""The MOOSApp base and run_app(), through a tiny example app run as a real process."""
from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time

import pytest

from auvplume import moos as _moos
from auvplume.moos.alog import read_alog
from auvplume.apps.conventions import StateVars
from auvplume.moos.app import REQUIRED, MOOSApp, Param, Var
from auvplume.moos.command_line import parse_command_line as _parse
from auvplume.moos.appcast import AppCast, AppCastRequests
from auvplume.moos.mission import ConfigError, MissionFile
from auvplume.testing import MoosDB, Watcher, run_process

ECHO_APP = textwrap.dedent('''
    """pEcho: the example app of the app-base tests."""
    import sys
    from auvplume.apps.conventions import StateVars
    from auvplume.moos.app import MOOSApp, Param, REQUIRED, Var, run_app

    class pEcho(MOOSApp):
        NAME = "pEcho"
        SUMMARY = "publish ECHO_IN times a gain as ECHO_OUT"
        PARAMETERS = [
            Param("gain", "double", 1.0, "factor applied to ECHO_IN"),
            Param("label", "string", REQUIRED, "text put in the appcast"),
            Param("loud", "bool", False, "print every echo"),
        ]
        SUBSCRIBES = [Var("ECHO_IN", "double", "value to echo"),
                      Var("ECHO_FAIL", "double", "any value makes on_mail raise")]
        PUBLISHES = [Var("ECHO_OUT", "double", "gain x ECHO_IN"),
                     Var("ECHO_ITER", "double", "the iteration number")] + StateVars.variables("ECHO")

        def on_startup(self, config, mission):
            self.gain = self.param("gain")
            self.label = self.param("label")
            self.loud = self.param("loud")
            self.echoed = 0
            self.states = StateVars(self, "ECHO", {"DB_CONNECTED": 1, "ACTIVE": 2},
                                    {"GOOD": 1, "FAILED": -1}, "DB_CONNECTED")

        def on_mail(self, msg):
            if msg.name() == "ECHO_FAIL":
                self.states.set_status("FAILED")
                raise RuntimeError("asked to fail")
            if msg.name() == "ECHO_IN":
                self.echoed += 1
                self.states.set_state("ACTIVE")
                self.report_event(f"echo {self.echoed}")
                self.notify("ECHO_OUT", self.gain * msg.double())

        def iterate(self):
            self.notify("ECHO_ITER", self.iteration)

        def on_quit(self):
            print("pEcho on_quit after", self.echoed, "echoes", flush=True)

        def build_report(self):
            return f"label: {self.label}\\nechoed: {self.echoed}"

    if __name__ == "__main__":
        sys.exit(run_app(pEcho))
''')

MISSION = """\
// app-base test mission
ServerHost = 127.0.0.1
ServerPort = {port}
Community  = alpha
MOOSTimeWarp = {warp}

ProcessConfig = pEcho
{{
  AppTick   = 10
  CommsTick = 10
  gain      = 2.5
  label     = first block
  typo_key  = 3
}}

ProcessConfig = pEcho_2
{{
  AppTick = 5
  gain    = -1
  label   = second block
}}
"""


@pytest.fixture(scope="module")
def app_script(tmp_path_factory):
    path = tmp_path_factory.mktemp("echo_app") / "echo_app.py"
    path.write_text(ECHO_APP)
    return path


def run_cli(app_script, *args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(app_script), *map(str, args)], capture_output=True,
                          text=True, timeout=30)


def write_mission(tmp_path, port: int, warp: float = 1.0, text: str = MISSION):
    path = tmp_path / "echo.moos"
    path.write_text(text.format(port=port, warp=warp))
    return path


# --- what the tables print ---------------------------------------------------------------------

@pytest.mark.slow
def test_help_example_interface_version(app_script):
    out = run_cli(app_script, "--help")
    assert out.returncode == 0 and out.stderr == ""
    assert out.stdout.startswith("Usage: pEcho file.moos [alias] [OPTIONS]")
    assert "publish ECHO_IN times a gain as ECHO_OUT" in out.stdout and "--alias=<name>" in out.stdout

    example = run_cli(app_script, "-e").stdout
    assert "ProcessConfig = pEcho\n{\n  AppTick   = 4\n  CommsTick = 4\n" in example
    assert "  // factor applied to ECHO_IN [double]\n  gain = 1\n" in example
    assert "  // text put in the appcast (required) [string]\n  label =\n" in example
    assert "  loud = false\n}" in example

    interface = run_cli(app_script, "--interface").stdout
    subs, pubs = interface.split("PUBLICATIONS:")
    assert "ECHO_IN  " in subs and "(double)  value to echo" in subs and "ECHO_OUT" not in subs
    for name in ("ECHO_OUT", "ECHO_ITER", "ECHO_STATE_STRING", "ECHO_STATE_NUM", "ECHO_STATUS_STRING",
                 "ECHO_STATUS_NUM"):
        assert f"  {name} " in pubs
    assert "APPCAST_REQ" in interface

    version = run_cli(app_script, "-v")
    assert version.returncode == 0 and "pEcho 0.1.0 - part of auvplume" in version.stdout


def test_markdown_tables_follow_the_class_tables():
    class pDoc(MOOSApp):
        NAME = "pDoc"
        PARAMETERS = [Param("rate", "double", 0.5, "how | often"), Param("port", "int", REQUIRED, "UDP port")]
        SUBSCRIBES = [Var("IN", "string", "input")]
        PUBLISHES = StateVars.variables("DOC")

    text = pDoc.markdown_tables()
    assert "### Parameters (`ProcessConfig = pDoc`)" in text
    assert "| `rate` | double | `0.5` | how \\| often |" in text
    assert "| `port` | int | (required) | UDP port |" in text
    assert "| `IN` | string | input |" in text
    assert text.count("| `DOC_") == 4


@pytest.mark.slow
def test_command_line_errors(app_script, tmp_path):
    missing = run_cli(app_script)
    assert missing.returncode == 2 and "no mission file given" in missing.stderr
    unknown = run_cli(app_script, "m.moos", "--frobnicate")
    assert unknown.returncode == 2 and "unknown option --frobnicate" in unknown.stderr
    nofile = run_cli(app_script, tmp_path / "absent.moos")
    assert nofile.returncode == 1 and "absent.moos" in nofile.stderr


def test_parse_follows_moos_ivp_conventions():
    opts = _parse(["m.moos", "pEcho_2", "--moos_port=9101", "--moos_no_colour", "--moos_quiet"])
    assert (opts.mission, opts.alias, opts.port, opts.quiet) == ("m.moos", "pEcho_2", "9101", True)
    opts = _parse(["--alias=pX", "mission.moos++", "--moos_time_warp=4", "--moos_app_tick=20"])
    assert (opts.mission, opts.alias, opts.warp, opts.overrides) == ("mission.moos++", "pX", "4",
                                                                     {"app_tick": "20"})
    assert _parse(["-i", "m.moos"]).action == "interface"


# --- configuration errors name the key and the file ---------------------------------------------

@pytest.mark.slow
def test_bad_value_names_the_key_and_the_file(app_script, tmp_path):
    mission = write_mission(tmp_path, 9000, text=MISSION.replace("gain      = 2.5", "gain      = fast"))
    out = run_cli(app_script, mission)
    assert out.returncode == 1
    assert "configuration error" in out.stderr and "'gain'" in out.stderr and "fast" in out.stderr
    assert str(mission) in out.stderr


@pytest.mark.slow
def test_missing_required_parameter_names_key_and_file(app_script, tmp_path):
    mission = write_mission(tmp_path, 9000, text=MISSION.replace("  label     = first block\n", ""))
    out = run_cli(app_script, mission)
    assert out.returncode == 1 and "'label'" in out.stderr and str(mission) in out.stderr


def test_setup_reads_ticks_and_reports_unused_keys(tmp_path):
    class pUnit(MOOSApp):
        NAME = "pUnit"
        PARAMETERS = [Param("gain", "double", 1.0, "g")]

        def on_startup(self, config, mission):
            self.gain = self.param("gain")

    mission = MissionFile.from_text(MISSION.format(port=9000, warp=1), path=tmp_path / "echo.moos")
    app = pUnit()
    app.setup(mission, "pEcho_2")
    assert (app.alias, app.moos_name, app.app_tick, app.comms_tick, app.gain) == ("pEcho_2", "pEcho_2", 5.0, 4, -1.0)
    assert app.appcast.config_warnings == ["Unhandled config line: label = second block"]
    with pytest.raises(ConfigError, match="AppTick"):
        pUnit().setup(MissionFile.from_text("Community = a\nProcessConfig = pUnit\n{\n AppTick = 0\n}\n"))
    with pytest.raises(KeyError):
        app.param("nope")


def test_state_vars_refuse_unknown_names():
    states = StateVars(MOOSApp(), "X", {"IDLE": 1, "BUSY": 2}, {"GOOD": 1}, "IDLE")
    with pytest.raises(ValueError, match="unknown state 'LOST'"):
        states.set_state("LOST")
    assert states.set_state("BUSY") is True and states.set_state("BUSY") is False


# --- appcasting --------------------------------------------------------------------------------

def test_appcast_string_round_trips_every_real_appcast(shared_dir):
    logs = sorted((shared_dir / "data" / "moos-examples" / "alog").glob("*/*/*.alog"))
    casts = [e.value for log in logs for e in read_alog(log, report=False).entries if e.name == "APPCAST"]
    if not casts:
        pytest.skip("no APPCAST entries in the example logs")
    for text in casts:
        assert AppCast.from_string(text).to_string() == text


def test_appcast_string_format():
    cast = AppCast("pEcho", "alpha")
    cast.iteration = 7
    cast.messages = "label: x\n\nechoed: 3\n"
    cast.config_warning("Unhandled config line: a = 1")
    cast.config_warning("second")
    cast.event("started", 1.234)
    cast.run_warning("b warning")
    cast.run_warning("a warning")
    cast.run_warning("b warning")
    assert cast.to_string() == (
        "proc=pEcho!@#iter=7!@#node=alpha!@#iter=7!@#messages=label: x!@!@echoed: 3!@!@#"
        "config_warnings=Unhandled config line: a = 1!@second!@#events_total=1!@#events=[1.23]: started!@#"
        "run_warning_total=3!@#run_warnings=1:a warning!@2:b warning")
    assert AppCast("p").to_string() == (
        "proc=p!@#iter=0!@#iter=0!@#messages=!@#!@#events_total=0!@#!@#run_warning_total=0!@#")


def test_appcast_requests_match_node_app_and_expire():
    requests = AppCastRequests("pEcho", "alpha")
    assert requests.handle("node=all,app=all,duration=3.0,key=pMarineViewer:alpha,thresh=any", 100.0)
    assert requests.wanted(102.9, False, False) and not requests.wanted(103.1, False, False)
    assert not requests.handle("node=bravo,app=all,duration=3,key=k", 100.0)
    assert not requests.handle("node=alpha,app=pOther,duration=3,key=k", 100.0)
    assert not requests.handle("node=alpha,app=pEcho,duration=3", 100.0)          # no key
    assert requests.handle("node=alpha,app=pEcho,duration=99,key=k2,thresh=run_warning", 200.0)
    assert not requests.wanted(229.0, False, False) and requests.wanted(229.0, True, False)
    assert not requests.wanted(230.5, True, False)                               # clamped to 30 s
    assert requests.wanted(1e9, False, True)                                     # a new config warning


# --- the app running against a real DB ------------------------------------------------------------


@pytest.mark.slow
def test_app_runs_echoes_appcasts_and_exits_on_sigterm(app_script, db, tmp_path):
    mission = write_mission(tmp_path, db.port)
    watch = ["ECHO_OUT", "ECHO_ITER", "APPCAST", "ECHO_STATE_STRING", "ECHO_STATE_NUM",
             "ECHO_STATUS_STRING", "PECHO_STATUS"]
    with run_process([sys.executable, app_script, mission], log_path=tmp_path / "app.log") as app:
        with Watcher(db.port, watch, name="echo_watch") as w:
            w.wait_for("ECHO_ITER", lambda m: m.double >= 2, timeout=15)
            assert w.wait_for("ECHO_STATE_STRING").text == "DB_CONNECTED"
            w.notify("ECHO_IN", 4.0)
            out = w.wait_for("ECHO_OUT", timeout=10)
            assert out.double == 10.0 and out.source == "pEcho"
            assert w.wait_for("ECHO_STATE_STRING", lambda m: m.text == "ACTIVE").source == "pEcho"
            assert w.wait_for("ECHO_STATE_NUM", lambda m: m.double == 2.0)

            # an exception in on_mail is reported and the app keeps running
            w.notify("ECHO_FAIL", 1.0)
            assert w.wait_for("ECHO_STATUS_STRING", lambda m: m.text == "FAILED")
            since = len(w.mail)
            w.notify("ECHO_IN", -2.0)
            assert w.wait_for("ECHO_OUT", lambda m: m.double == -5.0, since=since)

            # APPCAST_REQ -> APPCAST with the appcast string format
            since = len(w.mail)
            w.notify("APPCAST_REQ", "node=all,app=all,duration=3.0,key=test_app,thresh=any")
            reply = w.wait_for("APPCAST", lambda m: "echoed: 2" in m.text, since=since, timeout=10)
            cast = AppCast.from_string(reply.text)
            assert (cast.proc, cast.node) == ("pEcho", "alpha")
            assert reply.text.startswith(f"proc=pEcho!@#iter={cast.iteration}!@#node=alpha!@#iter={cast.iteration}!@#")
            # the base ends the report with the last error (report_exception -> report_error)
            assert cast.messages == ("label: first block\nechoed: 2\n\n"
                                     "Last error: on_mail(ECHO_FAIL) raised RuntimeError: asked to fail\n")
            assert cast.config_warnings == ["Unhandled config line: typo_key = 3"]
            assert cast.run_warnings == {"on_mail(ECHO_FAIL) raised RuntimeError: asked to fail": 1}
            assert [e.split(": ", 1)[1] for e in cast.events] == ["echo 1", "echo 2"]

            status = w.wait_for("PECHO_STATUS", timeout=10).text
            assert status.startswith("AppErrorFlag=false,Uptime=") and ",MOOSName=pEcho," in status
            assert 'Subscribing="APPCAST_REQ,ECHO_FAIL,ECHO_IN,TERM_REPORT_INTERVAL,"' in status
        app.signal(signal.SIGTERM)
        assert app.wait(10) == 0
        log = app.output()
    assert "pEcho on_quit after 2 echoes" in log
    assert "exception in on_mail(ECHO_FAIL)" in log and "RuntimeError: asked to fail" in log
    assert "config warning: Unhandled config line: typo_key = 3" in log


@pytest.mark.slow
def test_alias_selects_the_block_and_the_db_name(app_script, db, tmp_path):
    mission = write_mission(tmp_path, db.port)
    with run_process([sys.executable, app_script, mission, "pEcho_2"], log_path=tmp_path / "app2.log") as app:
        with Watcher(db.port, ["ECHO_OUT", "PECHO_2_STATUS", "DB_CLIENTS"], name="alias_watch") as w:
            w.wait_for("PECHO_2_STATUS", timeout=15)
            w.notify("ECHO_IN", 3.0)
            # (it may first echo the ECHO_IN value the DB still holds from an earlier test)
            assert w.wait_for("ECHO_OUT", lambda m: m.source == "pEcho_2" and m.double == -3.0, timeout=10)
        app.signal(signal.SIGINT)
        assert app.wait(10) == 0


@pytest.mark.slow
def test_app_clock_follows_the_time_warp(app_script, tmp_path):
    with MoosDB(None, "--warp", "4") as warped:
        mission = write_mission(tmp_path, warped.port, warp=4)
        with run_process([sys.executable, app_script, mission], log_path=tmp_path / "warp.log") as app:
            with Watcher(warped.port, ["ECHO_ITER"], name="warp_watch", warp=4.0) as w:
                m = w.wait_for("ECHO_ITER", timeout=15)
                assert abs(m.time - 4 * time.time()) < 4 * 5
            app.signal(signal.SIGTERM)
            assert app.wait(10) == 0


@pytest.mark.skipif(_moos.backend != "embedded", reason="libMOOS keeps its reader thread running after a "
                    "POISON, so an app on the real pymoos cannot tell and keeps waiting, like a C++ MOOSApp")
@pytest.mark.slow
def test_app_exits_when_the_db_refuses_its_name(app_script, db, tmp_path):
    mission = write_mission(tmp_path, db.port)
    with Watcher(db.port, [], name="pEcho_taken"):
        out = subprocess.run([sys.executable, str(app_script), str(mission), "--moos_name=pEcho_taken"],
                             capture_output=True, text=True, timeout=30)
    assert out.returncode == 1
    assert 'A client of this name ("pEcho_taken") already exists' in out.stderr
    assert "the MOOS client stopped" in out.stderr


@pytest.mark.parametrize("mode", ["1", "2"])
@pytest.mark.slow
def test_comms_driven_iterate_modes_deliver_mail(app_script, db, tmp_path, mode):
    mission = write_mission(tmp_path, db.port)
    name = f"pEcho_mode{mode}"
    cmd = [sys.executable, app_script, mission, f"--moos_iterate_mode={mode}", f"--moos_name={name}",
           "--moos_app_tick=1"]
    with run_process(cmd, log_path=tmp_path / f"mode{mode}.log") as app:
        with Watcher(db.port, ["ECHO_OUT", "ECHO_ITER"], name=f"mode{mode}_watch") as w:
            w.wait_for("ECHO_ITER", lambda m: m.source == name, timeout=15)
            w.notify("ECHO_IN", 100.0 + int(mode))
            assert w.wait_for("ECHO_OUT", lambda m: m.source == name and m.double == 2.5 * (100 + int(mode)))
        app.signal(signal.SIGTERM)
        assert app.wait(10) == 0, app.output()


@pytest.mark.slow
def test_term_reporting_true_prints_the_report_even_without_a_tty(app_script, db, tmp_path):
    mission = write_mission(tmp_path, db.port, text="TERM_REPORTING = true\n" + MISSION)
    cmd = [sys.executable, app_script, mission, "--moos_name=pEcho_term"]
    with run_process(cmd, log_path=tmp_path / "term.log") as app:
        text = app.wait_for_output("label: first block\nechoed: ", timeout=20)
        app.signal(signal.SIGTERM)
        assert app.wait(10) == 0
    rule = "=" * 62
    header = text[text.index(rule):].splitlines()
    assert header[0] == rule and header[2] == rule
    assert header[1].startswith("pEcho alpha") and header[1].endswith(")") and len(header[1]) >= 62
    assert " [1 of 1]: Unhandled config line: typo_key = 3" in text
