"""The embedded pymoos-API client against a real ``auvplume db`` process.

Clients run in this process and in child processes; values, sources and binary payloads must
come through exactly.
"""
from __future__ import annotations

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


class Mailbox:
    """A client plus the mail its callback fetched, with a wait helper."""

    def __init__(self, port: int, name: str, registrations=(), hook=None):
        self.mail: list = []
        self.cond = threading.Condition()
        self.comms = pymoos.comms()
        self.comms.set_quiet(True)
        self.connects = 0
        self.registrations = list(registrations)
        self.comms.set_on_connect_callback(self._on_connect)
        self.hook = hook
        self.comms.set_on_mail_callback(self._on_mail)
        self.sync_var = f"{name.upper()}_SYNC"
        self.registrations.append((self.sync_var, 0))
        self.comms.run("127.0.0.1", port, name)
        assert self.comms.wait_until_connected(5000), f"{name} did not connect"
        # the DB handles a client's packets in order: once our own write comes back, the
        # registrations sent before it are in place
        assert self.comms.notify(self.sync_var, 1.0)
        self.wait(lambda: self.named(self.sync_var), what=self.sync_var)

    def _on_connect(self):
        self.connects += 1
        for args in self.registrations:
            assert self.comms.register(*args)
        return True

    def _on_mail(self):
        for m in self.comms.fetch():
            with self.cond:
                self.mail.append(m)
                self.cond.notify_all()
            if self.hook is not None:
                self.hook(m)                # may raise: that is the callback raising
        return True

    def named(self, name: str) -> list:
        with self.cond:
            return [m for m in self.mail if m.name() == name]

    def wait(self, predicate, timeout: float = 10.0, what: str = "mail"):
        deadline = time.monotonic() + timeout
        with self.cond:
            while not predicate():
                left = deadline - time.monotonic()
                if left <= 0:
                    names = sorted({m.name() for m in self.mail})
                    raise TimeoutError(f"no {what} within {timeout:g} s; got {names}")
                self.cond.wait(left)

    def close(self):
        self.comms.close(True)



PUBLISHER = textwrap.dedent("""
    import sys, time
    from auvplume import moos as pymoos

    port, n_pings = int(sys.argv[1]), int(sys.argv[2])
    echoes = []
    c = pymoos.comms()

    def on_connect():
        return c.register("ECHO", 0)

    def on_mail():
        echoes.extend(m.string() for m in c.fetch() if m.name() == "ECHO")
        return True

    c.set_on_connect_callback(on_connect)
    c.set_on_mail_callback(on_mail)
    c.run("127.0.0.1", port, "pub_proc")
    assert c.wait_until_connected(5000)
    while not echoes:                       # the subscriber says it is ready
        c.notify("PUB_HELLO", 1.0)
        time.sleep(0.1)
    c.notify("X_D", 3.25)
    c.notify("X_D", -1e-300)
    c.notify("X_D", 7)                      # an int is a double
    c.notify("X_S", "hello world")
    c.notify("X_S", "")
    c.notify("X_S", "caf\\u00e9 \\u00b0C", "aux_info", 1234567890.5)
    for i in range(n_pings):                # Ping360-sized binary frames, every byte value
        c.notify_binary("X_B", bytes((i + j) % 256 for j in range(1224)))
    c.notify("PUB_DONE", 1.0)
    deadline = time.time() + 10
    while "done" not in echoes and time.time() < deadline:
        time.sleep(0.02)
    c.close(True)
    print("publisher saw", echoes)
    sys.exit(0 if "done" in echoes else 3)
""")


def test_two_processes_exchange_doubles_strings_and_binary(db, tmp_path):
    script = tmp_path / "publisher.py"
    script.write_text(PUBLISHER)
    n_pings = 50
    sub = Mailbox(db.port, "sub_here", [("X_D", 0), ("X_S", 0), ("X_B", 0), ("PUB_HELLO", 0), ("PUB_DONE", 0)])
    try:
        with run_process([sys.executable, script, db.port, n_pings], log_path=tmp_path / "pub.log") as pub:
            sub.wait(lambda: sub.named("PUB_HELLO"), what="PUB_HELLO")
            assert sub.comms.notify("ECHO", "ready")
            sub.wait(lambda: sub.named("PUB_DONE"), what="PUB_DONE")
            assert sub.comms.notify("ECHO", "done")
            assert pub.wait(15) == 0, pub.output()
    finally:
        sub.close()
    doubles = sub.named("X_D")
    assert [m.double() for m in doubles] == [3.25, -1e-300, 7.0]
    assert all(m.is_double() and m.source() == "pub_proc" and m.community() == "#1" for m in doubles)
    strings = sub.named("X_S")
    assert [m.string() for m in strings] == ["hello world", "", "café °C"]
    assert strings[2].source_aux() == "aux_info" and strings[2].time() == 1234567890.5
    assert all(m.is_string() and not m.is_binary() for m in strings)
    pings = sub.named("X_B")
    assert [m.binary_data() for m in pings] == [bytes((i + j) % 256 for j in range(1224)) for i in range(n_pings)]
    assert all(m.is_binary() and m.binary_data_size() == 1224 for m in pings)
    ids = [m.message.id for m in pings]
    assert ids == sorted(ids)                       # the writer's ids, in order
    assert sub.comms.get_number_message_read() >= len(sub.mail)
    assert sub.comms.get_number_bytes_read() > n_pings * 1224


def test_wildcard_registration_takes_new_variables_by_pattern(db):
    sub = Mailbox(db.port, "wc_sub", [("WILD_*", "*", 0)])
    pub = Mailbox(db.port, "wc_pub")
    try:
        pub.comms.notify("WILD_1", 1.0)
        pub.comms.notify("WILD_2", "two")
        pub.comms.notify("TAME_1", 3.0)
        pub.comms.notify("WILD_END", 0.0)
        sub.wait(lambda: sub.named("WILD_END"), what="WILD_END")
        assert [m.name() for m in sub.mail if m.name() != sub.sync_var] == ["WILD_1", "WILD_2", "WILD_END"]
        assert sub.comms.get_registered() == {sub.sync_var}   # wildcards are not plain registrations
        assert not sub.comms.is_registered_for("WILD_1")
    finally:
        sub.close()
        pub.close()


def test_interval_registration_drops_writes_in_between(db):
    every = Mailbox(db.port, "every_sub", [("TICKS", 0)])
    slow = Mailbox(db.port, "slow_sub", [("TICKS", 0.5), ("TICKS_END", 0)])
    pub = Mailbox(db.port, "ticks_pub")
    try:
        assert slow.comms.is_registered_for("TICKS") and "TICKS" in slow.comms.get_registered()
        for i in range(30):
            pub.comms.notify("TICKS", float(i))
            time.sleep(0.02)
        pub.comms.notify("TICKS_END", 1.0)
        every.wait(lambda: len(every.named("TICKS")) == 30, what="30 TICKS")
        slow.wait(lambda: slow.named("TICKS_END"), what="TICKS_END")
        got = [m.double() for m in slow.named("TICKS")]
        assert 1 <= len(got) < 30 and got[0] == 0.0 and got == sorted(got)
        assert [m.double() for m in every.named("TICKS")] == [float(i) for i in range(30)]
    finally:
        for c in (every, slow, pub):
            c.close()


WARPED = textwrap.dedent("""
    import sys, time
    from auvplume import moos as pymoos
    assert pymoos.set_moos_timewarp(10.0)
    c = pymoos.comms()
    c.set_on_connect_callback(lambda: True)
    c.run("127.0.0.1", int(sys.argv[1]), "golden_warp")
    assert c.wait_until_connected(5000)
    print("warped time", pymoos.time(), "epoch", time.time(), flush=True)
    c.notify("GOLDEN_D", 3.25)
    time.sleep(1.5)
    c.close(True)
""")


def test_time_warp_multiplies_every_wire_time(tmp_path):
    """As moos-golden/timewarp: DB and client at warp 10, every time is unix time x 10."""
    script = tmp_path / "warped.py"
    script.write_text(WARPED)
    with MoosDB(None, "--warp", "10") as warped_db:
        watcher = Watcher(warped_db.port, ["GOLDEN_D"], warp=10.0)
        try:
            with run_process([sys.executable, script, warped_db.port], log_path=tmp_path / "w.log") as proc:
                m = watcher.wait_for("GOLDEN_D", timeout=10)
                assert proc.wait(10) == 0, proc.output()
                words = proc.output().split()
            assert m.double == 3.25 and m.source == "golden_warp"
            assert abs(m.time - time.time() * 10) < 10 * 5
            warped, epoch = float(words[words.index("time") + 1]), float(words[words.index("epoch") + 1])
            assert abs(warped - 10 * epoch) < 10 * 1.0
        finally:
            watcher.close()


def test_exception_in_a_callback_is_printed_and_the_client_keeps_going(db, capfd):
    def explode(msg):
        if msg.name() == "BOOM":
            raise RuntimeError("callback blew up on purpose")

    box = Mailbox(db.port, "boom_sub", [("BOOM", 0), ("AFTER", 0)], hook=explode)
    pub = Mailbox(db.port, "boom_pub")
    try:
        pub.comms.notify("BOOM", 1.0)
        box.wait(lambda: box.named("BOOM"), what="BOOM")
        for i in range(3):
            pub.comms.notify("AFTER", float(i))
        box.wait(lambda: len(box.named("AFTER")) == 3, what="3 x AFTER")
        assert box.comms.is_connected()
    finally:
        box.close()
        pub.close()
    err = capfd.readouterr().err
    assert "exception in the on-mail callback" in err
    assert "RuntimeError: callback blew up on purpose" in err and "Traceback" in err


def test_active_queue_gets_its_messages_on_its_own_thread(db):
    got, threads = [], set()
    done = threading.Event()

    def handler(msg):
        got.append(msg.double())
        threads.add(threading.current_thread().name)
        if len(got) == 5:
            done.set()
        return True

    sub = Mailbox(db.port, "aq_sub", [("AQ_VAR", 0), ("AQ_OTHER", 0)])
    pub = Mailbox(db.port, "aq_pub")
    try:
        assert sub.comms.add_message_route_to_active_queue("nope", "AQ_VAR") is False
        assert sub.comms.add_active_queue("aq", handler)
        assert sub.comms.has_active_queue("aq")
        assert sub.comms.add_message_route_to_active_queue("aq", "AQ_VAR")
        for i in range(5):
            pub.comms.notify("AQ_VAR", float(i))
        pub.comms.notify("AQ_OTHER", 9.0)
        assert done.wait(5)
        sub.wait(lambda: sub.named("AQ_OTHER"), what="AQ_OTHER")
        assert got == [0.0, 1.0, 2.0, 3.0, 4.0]
        assert threads == {"active queue aq"}
        assert not sub.named("AQ_VAR")                   # routed mail skips the inbox
        assert sub.comms.remove_active_queue("aq") and not sub.comms.has_active_queue("aq")
    finally:
        sub.close()
        pub.close()


def test_extensions_unregister_and_server_request(db):
    sub = Mailbox(db.port, "ext_sub", [("EXT_A", 0), ("EXT_B", 0)])
    pub = Mailbox(db.port, "ext_pub")
    try:
        pub.comms.notify("EXT_A", 1.0)
        sub.wait(lambda: sub.named("EXT_A"), what="EXT_A")
        assert sub.comms.unregister("EXT_A")
        assert not sub.comms.is_registered_for("EXT_A")
        summary = sub.comms.server_request("VAR_SUMMARY", timeout=5)
        assert len(summary) == 1 and summary[0].name() == "VAR_SUMMARY"
        assert {"EXT_A", "EXT_B"} <= set(summary[0].string().split(","))
        pub.comms.notify("EXT_A", 2.0)                   # no longer delivered ...
        pub.comms.notify("EXT_B", 3.0)                   # ... while EXT_B still is
        sub.wait(lambda: sub.named("EXT_B"), what="EXT_B")
        assert [m.double() for m in sub.named("EXT_A")] == [1.0]
        everything = sub.comms.server_request("ALL", timeout=5)
        assert {"EXT_A", "EXT_B"} <= {m.name() for m in everything}
        assert all(m.message.id == -2 for m in everything)
    finally:
        sub.close()
        pub.close()


def test_a_poisoned_client_gives_up_for_good(db, capfd):
    first = Mailbox(db.port, "dup_name")
    second = pymoos.comms()
    second.set_quiet(True)
    second.set_on_connect_callback(lambda: True)
    try:
        second.run("127.0.0.1", db.port, "dup_name")
        deadline = time.monotonic() + 10
        while second.is_running() and time.monotonic() < deadline:
            time.sleep(0.02)
        assert not second.is_running() and not second.is_connected()
        assert first.comms.is_connected()
    finally:
        second.close(True)
        first.close()
    assert 'A client of this name ("dup_name") already exists' in capfd.readouterr().err


def test_post_with_fake_source_publishes_under_another_name(db):
    sub = Mailbox(db.port, "fake_sub", [("FAKED_D", 0), ("FAKED_B", 0)])
    player = Mailbox(db.port, "fake_player")
    try:
        logged = pymoos.make_message("FAKED_D", 4.5, source="pLogged", source_aux="aux", time=1000.0)
        assert player.comms.post(logged)                   # without fake_source: our own name
        assert player.comms.fake_source(True)
        assert player.comms.post(pymoos.make_message("FAKED_B", b"\x00\xff", source="pLogged", time=1001.0))
        sub.wait(lambda: sub.named("FAKED_D") and sub.named("FAKED_B"), what="FAKED_D and FAKED_B")
        (first,), (second,) = sub.named("FAKED_D"), sub.named("FAKED_B")
        assert (first.source(), first.source_aux(), first.double(), first.time()) == ("fake_player", "aux", 4.5, 1000.0)
        assert (second.source(), second.binary_data(), second.time()) == ("pLogged", b"\x00\xff", 1001.0)
        assert player.comms.get_published() == {"FAKED_D", player.sync_var}   # binary is not listed
    finally:
        sub.close()
        player.close()


def test_exception_in_on_connect_is_printed_and_the_connection_stays(db, capfd):
    c = pymoos.comms()
    c.set_quiet(True)

    def on_connect():
        c.register("OC_VAR", 0)
        raise ValueError("on_connect blew up on purpose")

    c.set_on_connect_callback(on_connect)
    c.run("127.0.0.1", db.port, "oc_client")
    try:
        assert c.wait_until_connected(5000)
        assert c.is_registered_for("OC_VAR") and c.notify("OC_OTHER", 1.0)
    finally:
        c.close(True)
    err = capfd.readouterr().err
    assert "exception in the on-connect callback" in err and "ValueError: on_connect blew up on purpose" in err


def test_nice_close_delivers_everything_sent_just_before_it():
    """close(True) right after a burst: the DB still gets all of it (no reset on close)."""
    from auvplume import moos as pymoos
    from auvplume.testing import MoosDB, Watcher

    with MoosDB() as db, Watcher(db.port, subscribe=["BURST"]) as watcher:
        for _round in range(5):
            comms = pymoos.comms()
            comms.set_quiet(True)
            comms.run("127.0.0.1", db.port, "burster")
            assert comms.wait_until_connected(5000)
            comms.register("BURST", 0)  # mail for us arrives while we close
            for i in range(200):
                comms.notify("BURST", float(i))
            comms.close(True)
        watcher.wait_for("BURST", lambda m: len(watcher.messages("BURST")) >= 1000, timeout=10)
        assert len(watcher.messages("BURST")) == 1000
