"""The MOOSDB killed and restarted mid-run: clients and apps reconnect, re-register, mail flows."""
from __future__ import annotations

import signal
import sys
import textwrap
import threading
import time

import pytest

from auvplume import moos as pymoos
from auvplume.testing import MoosDB, Watcher, run_process

pytestmark = pytest.mark.slow

if pymoos.backend != "embedded":
    pytest.skip("these tests are about the embedded client", allow_module_level=True)

RELAY_APP = textwrap.dedent('''
    import sys
    from auvplume.apps.conventions import StateVars
    from auvplume.moos.app import MOOSApp, Var, run_app

    class pRelay(MOOSApp):
        NAME = "pRelay"
        SUMMARY = "copy RELAY_IN to RELAY_OUT"
        SUBSCRIBES = [Var("RELAY_IN", "string", "input")]
        PUBLISHES = [Var("RELAY_OUT", "string", "copy of RELAY_IN")]

        def on_startup(self, config, mission):
            self.states = StateVars(self, "RELAY", {"DB_CONNECTED": 1}, {"GOOD": 1}, "DB_CONNECTED")
            self.connects = 0

        def on_connect(self):
            super().on_connect()
            self.connects += 1
            self.notify("RELAY_CONNECTS", self.connects)

        def on_disconnect(self):
            print("pRelay on_disconnect after", self.connects, "connects", flush=True)

        def on_mail(self, msg):
            self.notify("RELAY_OUT", msg.string())

    sys.exit(run_app(pRelay))
''')


def wait_until(predicate, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError(f"{what} within {timeout:g} s")
        time.sleep(0.02)


class Subscriber:
    def __init__(self, port: int):
        self.comms = pymoos.comms()
        self.comms.set_quiet(True)
        self.connects = 0
        self.values: list[float] = []
        self.lock = threading.Lock()
        self.comms.set_on_connect_callback(self.on_connect)
        self.comms.set_on_mail_callback(self.on_mail)
        self.comms.run("127.0.0.1", port, "rc_sub")

    def on_connect(self):
        self.connects += 1
        return self.comms.register("RC_VAR", 0)

    def on_mail(self):
        with self.lock:
            self.values.extend(m.double() for m in self.comms.fetch() if m.name() == "RC_VAR")
        return True


def test_db_killed_and_restarted(tmp_path):
    script = tmp_path / "relay.py"
    script.write_text(RELAY_APP)
    db = MoosDB(log_path=tmp_path / "db.log")
    db.start()
    mission = tmp_path / "relay.moos"
    mission.write_text(f"ServerHost = 127.0.0.1\nServerPort = {db.port}\nCommunity = rc\n"
                       "ProcessConfig = pRelay\n{\n  AppTick = 10\n}\n")
    sub = Subscriber(db.port)
    pub = pymoos.comms()
    pub.set_quiet(True)
    pub.set_on_connect_callback(lambda: True)
    pub.run("127.0.0.1", db.port, "rc_pub")
    try:
        with run_process([sys.executable, script, mission], log_path=tmp_path / "relay.log") as relay:
            assert sub.comms.wait_until_connected(5000) and pub.wait_until_connected(5000)
            with Watcher(db.port, ["RELAY_OUT", "RELAY_CONNECTS"], name="rc_watch_1") as w:
                w.wait_for("RELAY_CONNECTS", timeout=15)
                w.notify("RELAY_IN", "before")
                assert w.wait_for("RELAY_OUT", lambda m: m.text == "before", timeout=10)
            assert pub.notify("RC_VAR", 1.0)
            wait_until(lambda: sub.values == [1.0], 10, "RC_VAR before the crash")

            db.kill()
            wait_until(lambda: not sub.comms.is_connected() and not pub.is_connected(), 10,
                       "clients noticing the DB is gone")
            assert pub.notify("RC_VAR", 2.0) is False          # nothing is queued while down
            assert sub.comms.get_registered() == set()         # registrations are forgotten

            db.start()                                          # same port
            assert sub.comms.wait_until_connected(10000) and pub.wait_until_connected(10000)
            assert sub.connects == 2 and sub.comms.is_registered_for("RC_VAR")
            assert pub.notify("RC_VAR", 3.0)
            wait_until(lambda: sub.values == [1.0, 3.0], 10, "RC_VAR after the restart")

            with Watcher(db.port, ["RELAY_OUT", "RELAY_CONNECTS", "RELAY_STATE_STRING"], name="rc_watch_2") as w:
                assert w.wait_for("RELAY_CONNECTS", lambda m: m.double == 2.0, timeout=15)
                assert w.wait_for("RELAY_STATE_STRING").text == "DB_CONNECTED"   # republished
                w.notify("RELAY_IN", "after")
                assert w.wait_for("RELAY_OUT", lambda m: m.text == "after", timeout=10)
            relay.signal(signal.SIGTERM)
            assert relay.wait(10) == 0
            log = relay.output()
            assert "lost the connection to the MOOSDB; reconnecting" in log
            assert log.count("pRelay on_disconnect after 1 connects") == 1
    finally:
        sub.comms.close(True)
        pub.close(True)
        db.stop()
