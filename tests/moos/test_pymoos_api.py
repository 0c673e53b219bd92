"""The pymoos API surface of auvplume.moos, and the client's wire bytes against real pymoos'.

The wire tests put a recording TCP proxy between the client and a real ``auvplume db`` process
(the way moos-golden was captured) and compare what the client wrote with the golden pymoos
captures field by field; only the time doubles may differ.
"""
from __future__ import annotations

import json
import socket
import threading
import time

import pytest

from auvplume import moos as pymoos
from auvplume.moos import client
from auvplume.moos.codec import PROTOCOL_STRING, DataType, Message, MsgType, PacketDecoder
from auvplume.testing import MoosDB

if pymoos.backend != "embedded":
    pytest.skip("these tests are about the embedded client", allow_module_level=True)


# --- the module API ---------------------------------------------------------------------------

def test_module_has_pymoos_names():
    for name in ("comms", "moos_msg", "moos_msg_list", "base_async_comms", "base_sync_comms",
                 "base_comms_object", "time", "local_time", "set_moos_timewarp", "get_moos_timewarp",
                 "is_little_end_in"):
        assert hasattr(pymoos, name), name
    assert issubclass(pymoos.comms, pymoos.base_async_comms)
    assert issubclass(pymoos.base_async_comms, pymoos.base_sync_comms)
    assert issubclass(pymoos.base_sync_comms, pymoos.base_comms_object)
    assert pymoos.is_little_end_in() is True


def test_subclassing_comms_like_pymoos_users_do():
    class Ship(pymoos.comms):
        def __init__(self):
            super().__init__()
            self.set_on_connect_callback(self.on_connect)

        def on_connect(self):
            return True

    ship = Ship()
    assert not ship.is_connected() and not ship.is_running()
    assert ship.get_community_name() == ""


@pytest.fixture
def restore_warp():
    yield
    pymoos.set_moos_timewarp(1.0)


def test_time_warp_multiplies_epoch_time(restore_warp):
    assert pymoos.get_moos_timewarp() == 1.0
    assert pymoos.set_moos_timewarp(10.0) is True
    before = time.time()
    warped = pymoos.local_time()
    after = time.time()
    assert before * 10 <= warped <= after * 10
    assert before <= pymoos.local_time(False) <= time.time()
    assert abs(pymoos.time() - pymoos.local_time() - client.get_moos_skew()) < 1e-3


@pytest.mark.parametrize("bad", [0.0, -1.0, 400.5])
def test_time_warp_out_of_range_is_refused(restore_warp, bad):
    pymoos.set_moos_timewarp(2.0)
    assert pymoos.set_moos_timewarp(bad) is False
    assert pymoos.get_moos_timewarp() == 2.0


def test_moos_msg_accessors():
    d = pymoos.make_message("NAV_X", 3.25, source="pSim", time=12.5)
    assert (d.name(), d.key(), d.double(), d.time(), d.source()) == ("NAV_X", "NAV_X", 3.25, 12.5, "pSim")
    assert d.is_double() and not d.is_string() and not d.is_binary()
    assert d.is_name("nav_x") and not d.is_name("NAV_Y")
    assert d.double_aux() == -1.0 and d.string() == "" and d.binary_data_size() == 0

    s = pymoos.make_message("MODE", "café °C", community="alpha")
    assert s.is_string() and not s.is_binary() and not s.is_double()
    assert s.string() == "café °C" and s.community() == "alpha"
    assert s.binary_data() == "café °C".encode() and s.binary_data_size() == 0   # 0 unless binary
    assert s.double() == -1.0

    b = pymoos.make_message("PING_DATA", b"\x00\x01\xfe\xff")
    assert b.is_binary() and b.is_string()          # as pymoos: binary is also a string
    assert b.binary_data() == b"\x00\x01\xfe\xff" and b.binary_data_size() == 4
    with pytest.raises(UnicodeDecodeError):         # as pymoos, for binary that is not UTF-8
        b.string()

    s.mark_as_binary()
    assert s.is_binary() and s.binary_data_size() == len("café °C".encode())


def test_notify_rejects_bytes_and_non_numbers():
    c = pymoos.comms()
    with pytest.raises(TypeError, match="notify_binary"):
        c.notify("X", b"ab\x00cd")
    with pytest.raises(TypeError, match="str or a number"):
        c.notify("X", object())
    with pytest.raises(TypeError):
        c.notify("X", 1.0, "aux", 2.0, 3.0)


def test_calls_before_connecting_return_false_like_libmoos():
    c = pymoos.comms()
    assert c.notify("X", 1.0) is False
    assert c.notify_binary("B", b"\x00") is False
    assert c.register("X", 0) is False
    assert c.get_published() == {"X"}              # recorded even though not sent (libMOOS Notify)
    assert c.get_registered() == set()
    assert c.fetch() == [] and isinstance(c.fetch(), pymoos.moos_msg_list)
    assert c.wait_until_connected(0) is False
    assert c.get_description() == ":0"


@pytest.mark.slow
def test_run_twice_is_refused_and_close_stops_the_threads():
    c = pymoos.comms()
    c.set_quiet(True)
    port = _closed_port()
    assert c.run("127.0.0.1", port, "nobody_home") is True
    assert c.is_running()
    assert c.run("127.0.0.1", port, "nobody_home") is False
    assert c.wait_until_connected(200) is False
    assert c.close(True) is True
    assert not c.is_running() and not c.is_connected()
    assert c.get_description() == f"127.0.0.1:{port}"


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# --- recording proxy --------------------------------------------------------------------------

class CaptureProxy:
    """Listens on 127.0.0.1:<port>, forwards each connection to the DB, records both directions."""

    def __init__(self, target_port: int):
        self.target_port = target_port
        self.listener = socket.socket()
        self.listener.bind(("127.0.0.1", 0))
        self.listener.listen(8)
        self.listener.settimeout(0.2)
        self.port = self.listener.getsockname()[1]
        self.c2s: list[bytearray] = []
        self.s2c: list[bytearray] = []
        self._closing = False
        self._threads = [threading.Thread(target=self._accept, daemon=True)]
        self._threads[0].start()

    def _accept(self):
        while not self._closing:
            try:
                down, _ = self.listener.accept()
            except socket.timeout:
                continue
            except OSError:
                return
            up = socket.create_connection(("127.0.0.1", self.target_port))
            c2s, s2c = bytearray(), bytearray()
            self.c2s.append(c2s)
            self.s2c.append(s2c)
            for src, dst, buf in ((down, up, c2s), (up, down, s2c)):
                t = threading.Thread(target=self._pump, args=(src, dst, buf), daemon=True)
                t.start()
                self._threads.append(t)

    @staticmethod
    def _pump(src, dst, buf):
        try:
            while True:
                data = src.recv(65536)
                if not data:
                    break
                buf += data
                dst.sendall(data)
        except OSError:
            pass
        for s in (src, dst):
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass

    def close(self):
        self._closing = True
        self.listener.close()
        for t in self._threads[1:]:
            t.join(2)


def split_stream(data: bytes) -> tuple[bytes, list[list[Message]]]:
    decoder = PacketDecoder()
    packets = decoder.feed(bytes(data[32:]))
    assert decoder.buffered == 0
    return bytes(data[:32]), packets


def golden_packets(path) -> tuple[bytes, list[list[Message]]]:
    return split_stream(path.read_bytes())


def without_times(m: Message) -> tuple:
    return (m.msg_type, m.data_type, m.key, m.id, m.source, m.source_aux, m.community,
            m.double, m.double_aux, m.payload)



def run_pymoos_scenario(db, name: str, on_connect=None, body=None, seconds: float = 2.6):
    """Connect a client named ``name`` through a proxy; returns the recorded c2s bytes."""
    proxy = CaptureProxy(db.port)
    c = pymoos.comms()
    c.set_quiet(True)
    if on_connect is not None:
        c.set_on_connect_callback(lambda: on_connect(c))
    c.run("127.0.0.1", proxy.port, name)
    try:
        assert c.wait_until_connected(5000)
        if body is not None:
            body(c)
        time.sleep(seconds)
    finally:
        c.close(True)
        proxy.close()
    assert len(proxy.c2s) == 1
    return bytes(proxy.c2s[0])


@pytest.mark.slow
def test_handshake_bytes_match_pymoos(db, shared_file):
    golden_protocol, golden = golden_packets(shared_file("moos-golden/handshake/a.c2s.bin"))
    data = run_pymoos_scenario(db, "golden_a", seconds=2.5)
    protocol, packets = split_stream(data)
    assert protocol == golden_protocol == PROTOCOL_STRING
    # the handshake packet: byte for byte apart from the 8 time bytes
    assert data[32:32 + 83][:9] == shared_file("moos-golden/handshake/a.c2s.bin").read_bytes()[32:41]
    assert [without_times(m) for m in packets[0]] == [without_times(m) for m in golden[0]]
    # then only heartbeats: one TIMING per packet, empty source, key _async_timing, 76 bytes
    heartbeats = packets[1:]
    assert len(heartbeats) >= 2
    for packet in heartbeats:
        assert [without_times(m) for m in packet] == [without_times(golden[1][0])]
    times = [p[0].time for p in heartbeats]
    assert all(later - earlier >= 1.0 for earlier, later in zip(times, times[1:]))
    assert abs(times[0] - time.time()) < 30      # local (unwarped here) epoch time


@pytest.mark.slow
def test_registrations_go_in_one_packet_behind_timing(db, shared_file):
    _, golden = golden_packets(shared_file("moos-golden/register/a.c2s.bin"))

    def on_connect(c):
        assert c.register("GOLDEN_D", 0.0)
        assert c.register("GOLDEN_S", 0.5)
        assert c.register("GOLDEN_*", "*", 0.0)
        return True

    _, packets = split_stream(run_pymoos_scenario(db, "golden_a", on_connect, seconds=0.8))
    assert [without_times(m) for m in packets[1]] == [without_times(m) for m in golden[1]]


@pytest.mark.slow
def test_skew_off_on_the_db_host_but_quiet_clients_keep_it(db):
    """libMOOS turns skew estimation off when the WELCOME names its own host, but only in the
    non-quiet branch: a quiet client adopts the WELCOME skew (moos-protocol.md §6)."""
    loud = pymoos.comms()
    loud.run("127.0.0.1", db.port, "skew_loud")
    try:
        assert loud.wait_until_connected(5000)
        assert client.get_moos_skew() == 0.0
    finally:
        loud.close(True)
    quiet = pymoos.comms()
    quiet.set_quiet(True)
    proxy = CaptureProxy(db.port)
    quiet.run("127.0.0.1", proxy.port, "skew_quiet")
    try:
        assert quiet.wait_until_connected(5000)
        welcome = PacketDecoder().feed(bytes(proxy.s2c[0]))[0][0]
        assert welcome.msg_type == MsgType.WELCOME and welcome.source_aux == f"hostname={socket.gethostname()}"
        assert client.get_moos_skew() == welcome.double != 0.0
    finally:
        quiet.close(True)
        proxy.close()
        client._set_skew(0.0)


@pytest.mark.slow
def test_notify_bytes_match_pymoos(db, shared_file):
    _, golden = golden_packets(shared_file("moos-golden/notify/a.c2s.bin"))
    calls = json.loads(shared_file("moos-golden/notify/calls.json").read_text())
    assert any("GOLDEN_PYBYTES" in call["call"] for call in calls["calls"])

    def body(c):
        assert c.notify("GOLDEN_D", 3.25, -1)
        assert c.notify("GOLDEN_S", "hello world", -1)
        assert c.notify_binary("GOLDEN_B", b"\x00\x01\x02\xfe\xff", -1)
        time.sleep(0.3)
        assert c.notify("GOLDEN_D", -1.5, "aux_info", 1234567890.5)
        assert c.notify("GOLDEN_S", "", -1)
        assert c.notify("GOLDEN_U", "caf\u00e9 \u00b0C", -1)
        with pytest.raises(TypeError):            # pymoos would send b'ab' as a string ...
            c.notify("GOLDEN_PYBYTES", b"ab\x00cd\xff", -1)
        assert c.notify("GOLDEN_PYBYTES", "ab", -1)   # ... which is what this sends explicitly
        assert c.notify("GOLDEN_D", "a string to a double var", -1)

    _, packets = split_stream(run_pymoos_scenario(db, "golden_a", body=body, seconds=0.5))
    # how queued messages are grouped into packets depends on thread timing: compare the stream
    mine = [m for p in packets[1:] for m in p if m.msg_type != MsgType.TIMING]
    theirs = [m for p in golden[1:] for m in p if m.msg_type != MsgType.TIMING]
    assert [without_times(m) for m in mine] == [without_times(m) for m in theirs]
    explicit = [m for m in mine if m.source_aux == "aux_info"]
    assert [m.time for m in explicit] == [1234567890.5]
    assert all(abs(m.time - time.time()) < 30 for m in mine if m.source_aux != "aux_info")
    assert all(m.data_type == DataType.BINARY for m in mine if m.key == "GOLDEN_B")


SWITCH_CHECK = (
    "import auvplume.moos as m, sys; "
    "print(m.backend, m.comms.__module__, m.time.__module__, sorted(set(m.__all__) - {'backend'})[:3])"
)


@pytest.mark.slow
def test_auvplume_moos_pymoos_selects_an_importable_pymoos(tmp_path):
    """With AUVPLUME_MOOS=pymoos the package re-exports whatever module ``import pymoos`` finds
    (a stand-in module here: the real one needs libMOOS); without one it warns and falls back."""
    import os
    import subprocess
    import sys

    (tmp_path / "pymoos.py").write_text(
        "class comms: pass\nclass moos_msg: pass\nclass moos_msg_list(list): pass\n"
        "class base_comms_object: pass\nclass base_sync_comms(base_comms_object): pass\n"
        "class base_async_comms(base_sync_comms): pass\n"
        "def time(apply_timewartping=True): return 0.0\nlocal_time = time\n"
        "def set_moos_timewarp(warp): return True\ndef get_moos_timewarp(): return 1.0\n"
        "def is_little_end_in(): return True\n")
    env = dict(os.environ, AUVPLUME_MOOS="pymoos", PYTHONPATH=str(tmp_path))
    out = subprocess.run([sys.executable, "-c", SWITCH_CHECK], env=env, capture_output=True, text=True, timeout=30)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[:3] == ["pymoos", "pymoos", "pymoos"]

    env = dict(os.environ, AUVPLUME_MOOS="pymoos", PYTHONPATH=str(tmp_path / "empty"))
    out = subprocess.run([sys.executable, "-c", SWITCH_CHECK], env=env, capture_output=True, text=True, timeout=30)
    assert out.returncode == 0 and out.stdout.split()[:2] == ["embedded", "auvplume.moos.client"]
    assert "pymoos cannot be imported" in out.stderr

    env = {k: v for k, v in os.environ.items() if k != "AUVPLUME_MOOS"}
    env["PYTHONPATH"] = str(tmp_path)
    out = subprocess.run([sys.executable, "-c", SWITCH_CHECK], env=env, capture_output=True, text=True, timeout=30)
    assert out.stdout.split()[0] == "embedded" and out.stderr == ""


@pytest.mark.slow
def test_extensions_write_what_libmoos_writes(db, shared_file):
    """unregister (both forms) and server_request against moos-golden/cxx_unregister (libMOOS)."""
    _, golden = golden_packets(shared_file("moos-golden/cxx_unregister/unreg.c2s.bin"))
    replies = []

    def body(c):
        assert c.register("GOLDEN_D", 0)
        assert c.register("GOLDEN_W*", "*", 0)
        assert c.notify("GOLDEN_D", 1.5)
        assert c.notify("GOLDEN_W1", "w")
        time.sleep(0.2)
        assert c.unregister("GOLDEN_W*", "*")
        assert c.unregister("GOLDEN_D")
        assert c.notify("GOLDEN_D", 2.5)
        assert c.notify("GOLDEN_W1", "w2")
        time.sleep(0.2)
        replies.extend(c.server_request("ALL", timeout=5))

    _, packets = split_stream(run_pymoos_scenario(db, "golden_unreg", body=body, seconds=0.3))
    mine = [m for p in packets[1:] for m in p if m.msg_type != MsgType.TIMING]
    theirs = [m for p in golden[1:] for m in p if m.msg_type != MsgType.TIMING]
    assert [without_times(m) for m in mine] == [without_times(m) for m in theirs]
    assert {"GOLDEN_D", "GOLDEN_W1"} <= {m.name() for m in replies}


@pytest.mark.slow
def test_db_requested_write_delay_batches_notifies(shared_file):
    """As moos-golden/response_throttle: the DB's TIMING echo asks for 200 ms between writes
    (double aux 0.2), and the client sleeps that long after each packet, so notifies bunch up."""
    golden = PacketDecoder().feed(shared_file("moos-golden/response_throttle/a.s2c.bin").read_bytes())
    assert {p[0].double_aux for p in golden if p[0].msg_type == MsgType.TIMING} == {0.2}

    def body(c):
        deadline = time.monotonic() + 5
        while c._outgoing_delay != 0.2 and time.monotonic() < deadline:   # the first echo
            time.sleep(0.02)
        assert c._outgoing_delay == 0.2
        for i in range(10):
            assert c.notify("THROTTLED", float(i))
            time.sleep(0.02)

    with MoosDB(None, "--response", "golden_a:200") as throttled:
        _, packets = split_stream(run_pymoos_scenario(throttled, "golden_a", body=body, seconds=0.5))
    carrying = [p for p in packets[1:] if any(m.key == "THROTTLED" for m in p)]
    assert [m.double for p in carrying for m in p if m.key == "THROTTLED"] == [float(i) for i in range(10)]
    assert len(carrying) < 10
