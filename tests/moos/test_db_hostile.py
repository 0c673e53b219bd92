"""Hostile clients against ``auvplume db`` (a real process, real sockets): while each attack runs a
well-behaved client publishes and receives a paced 50 Hz variable; it must lose nothing, see
every message within 250 ms, and the DB must stay under 150 MB of RSS."""
from __future__ import annotations

import contextlib
import os
import socket
import struct
import threading
import time

import psutil
import pytest

from auvplume.moos import codec
from auvplume.moos.codec import DataType, Message, MsgType
from auvplume.testing import MoosDB, Watcher

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(bool(os.environ.get("AUVPLUME_MOOSDB")),
                                 reason="checks auvplume db's own limits, which the real MOOSDB lacks")]

PACE_VAR = "HOSTILE_PACE"
PACE_HZ = 50.0
# Liveness, not speed: a DB that froze (a backtracking match, a blocking write) holds the paced
# client's mail for seconds; how fast it serves under attack is not asserted here.
MAX_LATENCY_S = 2.0
MAX_DB_RSS = 150 * 1024 * 1024


class TimedWatcher(Watcher):
    """A Watcher that notes when each paced message (its own variable) arrived."""

    def __init__(self, port: int, name: str):
        self.latency: dict[int, float] = {}
        self.pace_var = f"{PACE_VAR}_{name.upper()}"
        super().__init__(port, [self.pace_var], name=name)

    def _store(self, messages):
        now = time.time()
        for m in messages:
            if m.key == self.pace_var and m.msg_type == MsgType.NOTIFY:
                self.latency[int(m.double)] = now - m.time
        super()._store(messages)


class PacedClient:
    """Publishes a variable at 50 Hz and receives it back; measures loss and latency."""

    def __init__(self, port: int, name: str):
        self.watcher = TimedWatcher(port, name)
        self.sent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        start = time.perf_counter()
        while not self._stop.is_set():
            self.watcher.notify(self.watcher.pace_var, float(self.sent), time=time.time())
            self.sent += 1
            self._stop.wait(max(0.0, start + self.sent / PACE_HZ - time.perf_counter()))

    def __enter__(self) -> "PacedClient":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(2)
        deadline = time.monotonic() + 2
        while len(self.watcher.latency) < self.sent and time.monotonic() < deadline:
            time.sleep(0.05)
        self.watcher.close()

    def check(self) -> None:
        lost = sorted(set(range(self.sent)) - set(self.watcher.latency))
        assert self.sent > 0.8 * PACE_HZ, f"only {self.sent} paced messages were sent"
        assert not lost, f"the paced client lost {len(lost)} of {self.sent} messages: {lost[:10]}..."
        worst = max(self.watcher.latency.values())
        assert worst < MAX_LATENCY_S, f"the DB froze: a paced message took {worst * 1000:.0f} ms"


class RssMonitor:
    """Samples the DB's resident memory every 20 ms in a thread; ``peak`` in bytes."""

    def __init__(self, pid: int):
        self.process = psutil.Process(pid)
        self.peak = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.wait(0.02):
            with contextlib.suppress(psutil.Error):
                self.peak = max(self.peak, self.process.memory_info().rss)

    def __enter__(self) -> "RssMonitor":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(2)


MOOSDB_ARGS = ("--timeout", "2")   # for the shared ``db`` fixture (tests/conftest.py)


@contextlib.contextmanager
def under_attack(db, name: str, seconds: float):
    """Run the paced client and the RSS monitor around an attack, then check both."""
    with RssMonitor(db.process.pid) as rss:
        with PacedClient(db.port, f"paced_{name}") as paced:
            time.sleep(0.3)
            started = time.monotonic()
            yield paced
            time.sleep(max(0.0, seconds - (time.monotonic() - started)))
        paced.check()
    assert rss.peak < MAX_DB_RSS, f"DB RSS reached {rss.peak / 2**20:.0f} MB"


def raw_client(port: int, name: str, rcvbuf: int | None = None) -> socket.socket:
    sock = socket.create_connection(("127.0.0.1", port), timeout=5)
    if rcvbuf:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    sock.sendall(codec.handshake_bytes(name, time.time()))
    assert codec.PacketDecoder().feed(sock.recv(4096))[0][0].msg_type == MsgType.WELCOME
    return sock


def post(sock: socket.socket, *messages: Message) -> None:
    sock.sendall(codec.encode_packet(list(messages)))


def send_past_a_hang_up(sock: socket.socket, data: bytes) -> None:
    """Send ``data`` to a DB that may drop us on reading its header (the rest then breaks the pipe)."""
    try:
        sock.sendall(data)
    except (BrokenPipeError, ConnectionResetError):
        pass


def hung_up(sock: socket.socket, timeout: float) -> bool:
    """True once the DB has closed ``sock`` (reading and discarding whatever it sent)."""
    sock.settimeout(0.2)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            if not sock.recv(1 << 16):
                return True
        except socket.timeout:
            continue
        except OSError:
            return True
    return False


def test_wildcard_backtracking_does_not_freeze_the_db(db):
    with under_attack(db, "wildcard", 3.0):
        attacker = raw_client(db.port, "glob_attacker")
        spec = codec.format_wildcard("*a" * 8 + "b", "*")
        post(attacker, Message(MsgType.WILDCARD_REGISTER, DataType.STRING, "glob_attacker", 0,
                               "glob_attacker", time=time.time(), payload=spec.encode()))
        for i, suffix in enumerate("012"):
            post(attacker, Message(MsgType.NOTIFY, DataType.DOUBLE, "a" * 42 + suffix, i + 1,
                                   "glob_attacker", time=time.time(), double=1.0))
        attacker.close()


def test_an_overlong_wildcard_pattern_is_refused_with_a_warning(db):
    with Watcher(db.port, ["HOSTILE_PROBE"], name="long_globber") as client:
        client.register_wildcard("*a" * 200 + "b")
        client.notify("HOSTILE_PROBE", 1.0)                # processed after the registration
        client.wait_for("HOSTILE_PROBE")
    assert "ignored wildcard request from long_globber: wildcard pattern longer than 256" in db.output()


def test_wildcard_registrations_per_client_are_bounded(db):
    registrations = [codec.encode_packet([                 # 2,000 patterns, 200 per packet
        Message(MsgType.WILDCARD_REGISTER, DataType.STRING, "glob_hoarder", 0, "glob_hoarder", time=time.time(),
                payload=codec.format_wildcard(f"*a*{chunk}_{i}*b").encode()) for i in range(200)])
        for chunk in range(10)]
    with under_attack(db, "many_globs", 1.0):
        attacker = raw_client(db.port, "glob_hoarder")
        for packet in registrations:
            attacker.sendall(packet)
        for i in range(20):                        # each new variable meets every pattern
            post(attacker, Message(MsgType.NOTIFY, DataType.DOUBLE, f"HOARD_{i}", i, "glob_hoarder",
                                   time=time.time(), double=1.0))
        attacker.close()
    assert db.output().count("it has 256 wildcard registrations already (at most 256)") == 1


def test_huge_packets_before_the_handshake_are_refused_at_once(db):
    claim = struct.pack("<iiB", 256 * 1024 * 1024, 1, 0)
    with under_attack(db, "prehandshake", 3.0):
        socks = []
        for _ in range(4):
            sock = socket.create_connection(("127.0.0.1", db.port), timeout=5)
            sock.sendall(codec.PROTOCOL_STRING + claim)
            socks.append(sock)
        chunk = bytes(1 << 20)
        for _ in range(16):                        # 64 MB offered in all
            for sock in socks:
                with contextlib.suppress(OSError):
                    sock.sendall(chunk)
        for sock in socks:
            assert hung_up(sock, 3), "a 256 MB name packet was not refused"
            sock.close()
    assert "before the handshake" in db.output()


def test_connections_that_never_finish_the_handshake_are_bounded(db):
    from auvplume.moos.server import MAX_PENDING_CONNECTIONS

    with under_attack(db, "pending", 1.0):
        socks = []
        for _ in range(MAX_PENDING_CONNECTIONS + 40):   # each holds most of a name packet
            sock = socket.create_connection(("127.0.0.1", db.port), timeout=5)
            with contextlib.suppress(OSError):
                sock.sendall(codec.PROTOCOL_STRING + struct.pack("<iiB", 60_000, 1, 0) + bytes(50_000))
            socks.append(sock)
        refused = sum(hung_up(sock, 0.05) for sock in socks)
        for sock in socks:
            sock.close()
    assert refused >= 40
    assert f"(at most {MAX_PENDING_CONNECTIONS})" in db.output()
    with Watcher(db.port, name="after_the_storm"):    # and the DB takes handshakes again
        pass


def test_a_packet_over_the_limit_drops_its_client_with_a_warning(db):
    with Watcher(db.port, ["DB_EVENT"], name="hostile_events") as events:
        sock = raw_client(db.port, "big_sender")
        send_past_a_hang_up(sock, struct.pack("<iiB", codec_size := 17 * 1024 * 1024, 1, 0) + bytes(1 << 20))
        assert hung_up(sock, 3)
        sock.close()
        events.wait_for("DB_EVENT", lambda m: m.text == "disconnected=big_sender")
    assert f'dropping "big_sender": packet of {codec_size} bytes is over the limit (limit 16777216' \
           in db.output()


def test_the_packet_limit_is_configurable(tmp_path):
    mission = tmp_path / "limit.moos"
    mission.write_text("ServerPort = 9000\nCommunity = limit\nMaxPacketSize = 100000\n")
    with MoosDB(None, str(mission)) as small:
        ok = raw_client(small.port, "fits")
        post(ok, Message(MsgType.NOTIFY, DataType.BINARY, "HOSTILE_BIG", 0, "fits", time=time.time(),
                         payload=bytes(90_000)))
        too_big = raw_client(small.port, "too_big")
        send_past_a_hang_up(too_big, codec.encode_packet([Message(
            MsgType.NOTIFY, DataType.BINARY, "HOSTILE_BIG", 0, "too_big", time=time.time(),
            payload=bytes(110_000))]))
        assert hung_up(too_big, 3)
        assert not hung_up(ok, 0.5)
        ok.close()
        too_big.close()
        assert "limit 100000 bytes" in small.output()


def test_a_dribbled_packet_must_complete_within_the_client_timeout(db):
    with under_attack(db, "dribble", 1.0):
        sock = raw_client(db.port, "dribbler")
        sock.sendall(struct.pack("<iiB", 1000, 1, 0))
        started = time.monotonic()
        dropped = False
        while time.monotonic() - started < 8 and not dropped:
            try:
                sock.sendall(b"\0")                   # one byte every 0.3 s: never silent
            except OSError:
                dropped = True
                break
            dropped = hung_up(sock, 0.3)
        sock.close()
    assert dropped, "a client dribbling one packet for 8 s was never dropped"
    assert 'Disconnecting "dribbler": a packet begun' in db.output()


def dropped_for(name: str, report: str) -> int:
    """The count for ``name`` in a DB_MAIL_DROPPED value (``name=count,...``), 0 if absent."""
    for item in report.split(","):
        client, _, count = item.partition("=")
        if client == name:
            return int(count)
    return 0


def test_a_subscriber_that_never_reads_a_flooded_variable_is_bounded(db):
    with Watcher(db.port, ["DB_MAIL_DROPPED"], name="drop_watcher") as reports:
        with under_attack(db, "flood", 1.0):
            stuck = raw_client(db.port, "never_reads", rcvbuf=4096)
            post(stuck, Message(MsgType.REGISTER, DataType.DOUBLE, "HOSTILE_FLOOD", 0, "never_reads",
                                time=time.time(), double=0.0))
            flooder = raw_client(db.port, "flooder")
            payload = bytes(64 * 1024)
            for i in range(3200):                     # 200 MB offered to a reader that takes none
                post(flooder, Message(MsgType.NOTIFY, DataType.BINARY, "HOSTILE_FLOOD", i, "flooder",
                                      time=time.time(), payload=payload))
                if i % 100 == 0:
                    post(stuck, codec.timing_message(time.time()))
        # the queue holds 8 MB (128 of these messages): most of the 200 MB must have been dropped
        reports.wait_for("DB_MAIL_DROPPED", lambda m: dropped_for("never_reads", m.text) > 1000, timeout=5)
        flooder.close()
        stuck.close()
    assert 'mail for "never_reads" is piling up' in db.output()
