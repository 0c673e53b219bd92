"""The MOOSDB against the real one: golden client streams replayed, semantics checked with clients."""
from __future__ import annotations

import asyncio
import json
import os
import shutil
import socket
import threading
import time

import pytest

from auvplume.moos import codec, server
from auvplume.moos.codec import DataType, Message, MsgType
from auvplume.testing import MoosDB, Watcher, free_port

SCENARIOS = ["handshake", "register", "notify", "two_clients", "wildcard", "poison", "timewarp",
             "response_throttle", "sync_client", "cxx_unregister", "bad_protocol", "silent_timeout"]
VOLATILE_KEYS = {"DB_VARSUMMARY", "DB_QOS", "DB_TIME", "DB_UPTIME"}


class LoopThread:
    """In-process MOOSDB servers on one asyncio loop in a background thread (real sockets)."""

    def __init__(self):
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self.thread.start()
        self.servers = []

    def start_db(self, **kwargs) -> server.Server:
        db = server.MOOSDB(**kwargs, quiet=True)
        srv = server.Server(db, "127.0.0.1", 0)
        asyncio.run_coroutine_threadsafe(srv.start(), self.loop).result(5)
        self.servers.append(srv)
        return srv

    def close(self):
        for srv in self.servers:
            asyncio.run_coroutine_threadsafe(srv.close(), self.loop).result(5)
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(5)


def db_options(command: str) -> dict:
    options = {"community": "golden"}
    for arg in command.split():
        if arg.startswith("--moos_time_warp="):
            options["warp"] = float(arg.split("=", 1)[1])
        elif arg.startswith("--response="):
            options["response"] = arg.split("=", 1)[1]
    return options


def replay_connection(port: int, c2s: bytes, events: list[dict], t0: float, out: dict, label: str):
    """Send the recorded client bytes at their recorded times; record what comes back."""
    accept = next(e["t"] for e in events if e.get("event") == "accept")
    chunks = [e for e in events if e.get("dir") == "c2s" and "event" not in e]
    client_eof = next((e["t"] for e in events if e.get("dir") == "c2s" and e.get("event") == "eof"), None)
    server_eof_at = next((e["t"] for e in events if e.get("dir") == "s2c" and e.get("event") == "eof"), None)
    server_eof = server_eof_at is not None and (client_eof is None or server_eof_at < client_eof)
    time.sleep(max(0.0, t0 + accept - time.monotonic()))
    sock = socket.create_connection(("127.0.0.1", port))
    received = bytearray()
    closed_by_db = threading.Event()

    def reader():
        while True:
            try:
                data = sock.recv(65536)
            except OSError:
                return
            if not data:
                closed_by_db.set()
                return
            received.extend(data)

    thread = threading.Thread(target=reader, daemon=True)
    thread.start()
    for e in chunks:
        time.sleep(max(0.0, t0 + e["t"] - time.monotonic()))
        try:
            sock.sendall(c2s[e["offset"]:e["offset"] + e["len"]])
        except OSError:
            break
    if server_eof:
        closed_by_db.wait(10)      # the DB ends this one: wait for it
    elif client_eof is not None:
        time.sleep(max(0.0, t0 + client_eof - time.monotonic()) + 0.05)
    by_db, closed_at = closed_by_db.is_set(), time.monotonic() - t0
    sock.shutdown(socket.SHUT_RDWR)
    sock.close()
    thread.join(2)
    out[label] = {"bytes": bytes(received), "closed_by_db": by_db, "closed_at": closed_at}


def structure(message: dict | Message) -> tuple:
    """What must match between the real DB and ours: everything but clocks and host names."""
    if isinstance(message, Message):
        get = lambda f: getattr(message, f)  # noqa: E731
        payload = message.payload
    else:
        get = message.__getitem__
        value = message["string"]
        payload = bytes.fromhex(value["hex"]) if isinstance(value, dict) else value.encode()
    kind, key, source = get("msg_type"), get("key"), get("source")
    from_client = kind == MsgType.NOTIFY and get("id") != -2 and not source.startswith("MOOSDB")
    aux = get("source_aux")
    return (kind, get("data_type"), key, get("id"), source, get("community"),
            "hostname" if aux.startswith("hostname=") else aux,
            None if key in VOLATILE_KEYS else payload,
            get("double_aux") if kind == MsgType.TIMING or from_client else None,
            (get("time"), get("double")) if from_client else None)


@pytest.fixture(scope="module")
def loop_thread():
    lt = LoopThread()
    yield lt
    lt.close()


@pytest.mark.slow
def test_golden_client_streams_get_the_real_replies(shared_dir, loop_thread):
    root = shared_dir / "moos-golden"
    index = json.loads((root / "index.json").read_text())["scenarios"]
    jobs, results, servers = [], {}, {}
    t0 = time.monotonic() + 0.3
    for name in SCENARIOS:
        srv = loop_thread.start_db(**db_options(index[name]["moosdb_command"]))
        servers[name] = srv
        for label in index[name]["connections"]:
            events = [json.loads(line) for line in (root / name / f"{label}.events.jsonl").read_text().splitlines()]
            c2s = (root / name / f"{label}.c2s.bin").read_bytes()
            jobs.append(threading.Thread(target=replay_connection, daemon=True, args=(
                srv.port, c2s, events, t0, results.setdefault(name, {}), label)))
    for job in jobs:
        job.start()
    for job in jobs:
        job.join(30)

    problems = []
    for name in SCENARIOS:
        for label in index[name]["connections"]:
            got = results[name][label]
            want = json.loads((root / name / f"{label}.decoded.json").read_text())["s2c"]["packets"]
            packets = codec.PacketDecoder().feed(got["bytes"])
            want_s = [[structure(m) for m in p["msgs"]] for p in want]
            got_s = [[structure(m) for m in p] for p in packets]
            if want_s != got_s:
                problems.append(f"{name}/{label}:\n  want {want_s}\n  got  {got_s}")
            if name in ("bad_protocol", "silent_timeout", "poison") and label != "a":
                if not got["closed_by_db"]:
                    problems.append(f"{name}/{label}: the DB did not close the connection")
    assert not problems, "\n".join(problems)
    # the silent client is dropped after the 5 s timeout, not before
    assert results["silent_timeout"]["raw"]["closed_at"] > 5.0
    # under warp 10 the DB clock in the TIMING echoes is unix time x 10
    warped = codec.PacketDecoder().feed(results["timewarp"]["a"]["bytes"])[1][0]
    assert abs(warped.double / 10 - time.time()) < 60


# --- semantics, against `auvplume db` running as a process -------------------------------------

class RawClient:
    """A hand-driven client: explicit packets in, packets out (for sync and server requests)."""

    def __init__(self, port: int, name: str, asynchronous: bool = True):
        self.name = name
        self._ready: list[list[Message]] = []
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=5)
        self.decoder = codec.PacketDecoder()
        self.sock.sendall(codec.handshake_bytes(name, time.time(), asynchronous))
        self.welcome = self.read()[0]

    def read(self, timeout: float = 5.0) -> list[Message]:
        self.sock.settimeout(timeout)
        while True:
            if self._ready:
                return self._ready.pop(0)
            data = self.sock.recv(1 << 20)
            if not data:
                raise ConnectionError("closed by the DB")
            self._ready.extend(self.decoder.feed(data))

    def nothing_within(self, seconds: float) -> bool:
        try:
            self.read(seconds)
        except socket.timeout:
            return True
        return False

    def send(self, *messages: Message) -> None:
        for m in messages:
            if m.msg_type not in (MsgType.TIMING,):
                m.source = m.source or self.name
        self.sock.sendall(codec.encode_packet(list(messages)))

    def request(self, key: str) -> list[Message]:
        self.send(Message(MsgType.SERVER_REQUEST, DataType.STRING, key, id=-2, time=time.time()))
        return [m for m in self.read() if m.id == -2]

    def close(self):
        self.sock.close()


def notify(key, value, source="", **kw) -> Message:
    if isinstance(value, bytes):
        return Message(MsgType.NOTIFY, DataType.BINARY, key, source=source, time=time.time(), payload=value, **kw)
    if isinstance(value, str):
        return Message(MsgType.NOTIFY, DataType.STRING, key, source=source, time=time.time(),
                       payload=value.encode(), **kw)
    return Message(MsgType.NOTIFY, DataType.DOUBLE, key, source=source, time=time.time(), double=value, **kw)


MOOSDB_ARGS = ("--community", "semantics")   # for the shared ``db`` fixture (tests/conftest.py)


@pytest.mark.slow
def test_current_value_on_register_and_relay_keeps_the_writer_fields(db):
    with Watcher(db.port, name="early_pub") as pub:
        pub.notify("SEM_EARLY", 42.0, time=1234.5)
        with Watcher(db.port, ["SEM_EARLY", "SEM_LATE"], name="late_sub") as sub:
            early = sub.wait_for("SEM_EARLY")
            assert (early.id, early.double, early.source, early.time, early.community) == \
                (-1, 42.0, "early_pub", 1234.5, "semantics")
            pub.notify("SEM_LATE", "text")
            late = sub.wait_for("SEM_LATE")
            assert late.id == pub._next_id - 1 and late.text == "text" and late.source == "early_pub"
            assert sub.welcome.community == "semantics"


@pytest.mark.slow
def test_interval_drops_writes_in_between_and_reregistering_changes_it(db):
    with Watcher(db.port, name="thr_pub") as pub, Watcher(db.port, name="thr_sub") as sub:
        sub.register("SEM_THR", interval=60.0)
        sub.register("SEM_MARK")
        time.sleep(0.2)
        for i in range(10):
            pub.notify("SEM_THR", float(i))
        pub.notify("SEM_MARK", 1.0)
        sub.wait_for("SEM_MARK")
        assert [m.double for m in sub.messages("SEM_THR")] == [0.0]
        sub.register("SEM_THR", interval=0.0)     # replaces the interval; replays the current value
        sub.wait_for("SEM_THR", lambda m: m.double == 9.0 and m.id == -1)
        for i in range(10, 15):
            pub.notify("SEM_THR", float(i))
        sub.wait_for("SEM_THR", lambda m: m.double == 14.0)
        assert [m.double for m in sub.messages("SEM_THR")] == [0.0, 9.0, 10.0, 11.0, 12.0, 13.0, 14.0]


@pytest.mark.slow
def test_type_is_fixed_at_first_write_and_string_binary_do_not_mix(db):
    with Watcher(db.port, ["SEM_Y*"], name="type_sub") as sub, Watcher(db.port, name="type_pub") as pub:
        time.sleep(0.2)
        pub.notify("SEM_YD", 1.0)
        pub.notify("SEM_YD", "no")
        pub.notify("SEM_YS", "yes")
        pub.notify("SEM_YS", b"no")
        pub.notify("SEM_YB", b"\x00yes")
        pub.notify("SEM_YB", "no")
        pub.notify("SEM_YEND", 0.0)
        sub.wait_for("SEM_YEND")
        got = [(m.key, m.data_type) for m in sub.messages() if m.key.startswith("SEM_Y")]
        assert got == [("SEM_YD", "D"), ("SEM_YS", "S"), ("SEM_YB", "B"), ("SEM_YEND", "D")]
    assert 'Attempting to update var "SEM_YB" which is type B with data type S' in db.output()


@pytest.mark.slow
def test_wildcards_match_writer_and_name_and_unregister_keeps_the_filter(db):
    with Watcher(db.port, name="wc_pub_1") as pub, Watcher(db.port, name="other") as other, \
            Watcher(db.port, name="wc_sub") as sub:
        pub.notify("SEM_W_OLD", 1.0)
        time.sleep(0.2)
        sub.register_wildcard("SEM_W_*", app_pattern="wc_pub_?")
        sub.wait_for("SEM_W_OLD")                         # existing variable, matched at once
        other.notify("SEM_W_OTHER", 1.0)                  # writer does not match the app pattern
        spec = codec.format_wildcard("SEM_W_*", "wc_pub_?", 0)
        sub.send(Message(MsgType.WILDCARD_UNREGISTER, DataType.STRING, "wc_sub", 99, "wc_sub",
                         payload=spec.encode()))
        time.sleep(0.2)
        pub.notify("SEM_W_OLD", 2.0)                      # unsubscribed
        pub.notify("SEM_W_NEW", 3.0)                      # new variable: the filter still applies
        sub.wait_for("SEM_W_NEW")
        assert [m.double for m in sub.messages("SEM_W_OLD")] == [1.0]
        assert sub.messages("SEM_W_OTHER") == []


@pytest.mark.slow
def test_duplicate_name_is_poisoned_and_the_first_keeps_working(db):
    with Watcher(db.port, ["SEM_DUP"], name="dup") as first:
        with pytest.raises(ConnectionError, match='A client of this name \\("dup"\\) already exists'):
            Watcher(db.port, name="dup")
        with Watcher(db.port, name="dup_pub") as pub:
            pub.notify("SEM_DUP", 5.0)
            assert first.wait_for("SEM_DUP").double == 5.0


@pytest.mark.slow
def test_own_writes_echo_back_and_unregister_stops_them(db):
    raw = RawClient(db.port, "self_echo")
    raw.send(Message(MsgType.REGISTER, DataType.DOUBLE, "SEM_SELF", 0, time=time.time(), double=0.0))
    assert raw.nothing_within(0.3)                    # an async client gets no empty replies
    raw.send(notify("SEM_SELF", 7.0, id=1))
    reply = raw.read()
    assert [(m.key, m.double, m.id) for m in reply] == [("SEM_SELF", 7.0, 1)]
    raw.send(Message(MsgType.UNREGISTER, DataType.DOUBLE, "SEM_SELF", 2, time=time.time(), double=0.0),
             notify("SEM_SELF", 8.0, id=3))
    assert raw.nothing_within(0.5)
    raw.close()


@pytest.mark.slow
def test_server_requests_all_var_summary_proc_summary(db):
    raw = RawClient(db.port, "asker")
    raw.send(notify("SEM_Q_B", "b", id=0), notify("SEM_Q_A", 1.0, id=1),
             Message(MsgType.REGISTER, DataType.DOUBLE, "SEM_Q_A", 2, time=time.time(), double=0.0))
    raw.read()                                            # the echo of SEM_Q_A
    everything = raw.request("ALL")
    names = [m.key for m in everything]
    assert names == sorted(names, reverse=True) and {"SEM_Q_A", "SEM_Q_B", "DB_EVENT"} <= set(names)
    a = next(m for m in everything if m.key == "SEM_Q_A")
    assert (a.data_type, a.double, a.source, a.id) == ("D", 1.0, "asker", -2)
    (summary,) = raw.request("VAR_SUMMARY")
    assert summary.text.split(",") == sorted(names) and summary.source == "MOOSDB_semantics"
    procs = {m.text.split(":", 1)[0]: m.text for m in raw.request("PROC_SUMMARY")}
    assert procs["asker"] == "asker:SUBSCRIBED=,SEM_Q_A,PUBLISHED=,SEM_Q_A,SEM_Q_B"
    raw.close()


@pytest.mark.slow
def test_sync_client_gets_null_first_replies_and_no_pushes(db):
    sync = RawClient(db.port, "old_sync", asynchronous=False)
    sync.send(codec.null_message(source="old_sync"))
    head, *rest = sync.read()
    assert head.msg_type == MsgType.NULL and abs(head.double - time.time()) < 60 and rest == []
    sync.send(Message(MsgType.REGISTER, DataType.DOUBLE, "SEM_SYNC", 0, time=time.time(), double=0.0))
    assert [m.msg_type for m in sync.read()] == [MsgType.NULL]
    with Watcher(db.port, name="sync_pub") as pub:
        pub.notify("SEM_SYNC", 3.0)
        assert sync.nothing_within(0.5)                  # sync clients are never pushed to
    sync.send(codec.null_message(source="old_sync"))
    reply = sync.read()
    assert [(m.msg_type, m.key) for m in reply] == [(MsgType.NULL, ""), (MsgType.NOTIFY, "SEM_SYNC")]
    sync.close()


@pytest.mark.slow
def test_timing_is_echoed_only_when_first(db):
    raw = RawClient(db.port, "timer")
    raw.send(codec.timing_message(time.time() - 0.25))
    (echo,) = raw.read()
    assert echo.key == codec.TIMING_KEY and abs(echo.double - time.time()) < 60 and echo.double_aux == 0.0
    raw.send(codec.null_message(source="timer"), codec.timing_message(time.time()))
    assert raw.nothing_within(0.5)                       # a TIMING anywhere else is ignored
    raw.close()


@pytest.mark.slow
def test_db_variables_and_events(db):
    with Watcher(db.port, ["DB_CLIENTS", "DB_RWSUMMARY", "DB_TIME", "DB_UPTIME", "DB_QOS", "DB_EVENT",
                           "DB_VARSUMMARY"], name="dbvars") as w:
        w.register("SEM_DBV")
        with Watcher(db.port, name="passing"):
            w.wait_for("DB_EVENT", lambda m: m.text == "connected=passing")
        w.wait_for("DB_EVENT", lambda m: m.text == "disconnected=passing")
        clients = w.wait_for("DB_CLIENTS", lambda m: "dbvars," in m.text, timeout=6)
        assert clients.source == "MOOSDB_semantics" and clients.text.endswith(",")
        now = w.wait_for("DB_TIME", timeout=6)
        assert abs(now.double - time.time()) < 60
        assert w.wait_for("DB_UPTIME").double > 0
        w.wait_for("DB_RWSUMMARY", lambda m: "dbvars=" in m.text and "SEM_DBV" in m.text, timeout=6)
        w.wait_for("DB_VARSUMMARY", lambda m: "SEM_DBV" in m.text, timeout=6)
        w.wait_for("DB_QOS", lambda m: "dbvars=" in m.text, timeout=8)


@pytest.mark.slow
def test_db_clear_resets_values(loop_thread):
    raw = RawClient(loop_thread.start_db().port, "clearer")
    raw.send(notify("SEM_CLR", 1.0, id=0))
    raw.send(Message(MsgType.SERVER_REQUEST, DataType.STRING, "DB_CLEAR", id=-2, time=time.time()))
    raw.send(Message(MsgType.REGISTER, DataType.DOUBLE, "SEM_CLR", 1, time=time.time(), double=0.0))
    assert raw.nothing_within(0.5)                       # no current value after the clear
    raw.close()


@pytest.mark.slow
def test_response_option_sets_the_consolidation_period_and_warp_scales_the_clock():
    with MoosDB(None, "--response", "slow*:250,other:50", "--warp", "10") as warped:
        slow = RawClient(warped.port, "slow_one")
        slow.send(codec.timing_message(time.time() * 10))
        (echo,) = slow.read()
        assert echo.double_aux == 0.25 and abs(echo.double / 10 - time.time()) < 60
        fast = RawClient(warped.port, "fast")
        fast.send(codec.timing_message(time.time() * 10))
        assert fast.read()[0].double_aux == 0.0
        assert abs(fast.welcome.time / 10 - time.time()) < 60
        slow.close()
        fast.close()


@pytest.mark.slow
def test_mission_file_supplies_port_and_community(tmp_path):
    from auvplume.testing import auvplume_command, run_process, wait_for_port

    port = free_port()
    mission = tmp_path / "db.moos"
    mission.write_text(f"// test mission\nServerPort = {port}\nCommunity = from_file\nMOOSTimeWarp = 1\n")
    # as a launcher runs it: mission file, then the MOOS name
    with run_process(auvplume_command("db", mission, "MOOSDB", "--lifetime", "60", "--exit-with-parent"),
                     log_path=tmp_path / "db.log") as proc:
        wait_for_port(port, alive=proc.alive)
        with Watcher(port, name="mission_reader") as w:
            assert w.welcome.community == "from_file"
    with run_process(auvplume_command("db", mission, "--warp", "-1"), log_path=tmp_path / "bad.log") as proc:
        assert proc.wait(20) == 2
        assert "time warp" in proc.output()


def moos_tool(name: str) -> str:
    """A real libMOOS program from $AUVPLUME_MOOS_BIN or PATH, or skip."""
    found = shutil.which(name, path=os.environ.get("AUVPLUME_MOOS_BIN") or None)
    if not found:
        pytest.skip(f"{name} (real MOOS) not found; set AUVPLUME_MOOS_BIN to a core-moos bin directory")
    return found


@pytest.mark.slow
def test_real_libmoos_clients_work_through_our_db(db, tmp_path):
    from auvplume.testing import run_process

    umm = moos_tool("umm")
    common = [f"--moos_port={db.port}", "--moos_suicide_disable", "--moos_no_colour"]
    with run_process([umm, *common, "--moos_name=umm_pub", "-p=UMM_X@20,UMM_B:1224@10"],
                     log_path=tmp_path / "pub.log"), \
            run_process([umm, *common, "--moos_name=umm_sub", "-s=FROM_WATCHER", "--verbose"],
                        log_path=tmp_path / "sub.log") as sub, \
            Watcher(db.port, ["UMM_X", "UMM_B", "DB_EVENT"], name="interop") as w:
        assert w.wait_for("UMM_X").source == "umm_pub"
        binary = w.wait_for("UMM_B")
        assert binary.data_type == DataType.BINARY and len(binary.payload) == 1224
        w.wait_for("DB_EVENT", lambda m: m.text == "connected=umm_sub")
        for i in range(3):
            w.notify("FROM_WATCHER", f"hello libMOOS {i}")
            time.sleep(0.2)
        sub.wait_for_output("hello libMOOS 2")
