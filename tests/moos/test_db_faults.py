"""The DB as an OS process under bad clients, silence, back-pressure and a crash-restart."""
from __future__ import annotations

import contextlib
import os
import socket
import struct
import threading
import time

import pytest

from auvplume.moos import codec
from auvplume.moos.codec import DataType, Message, MsgType
from auvplume.testing import MoosDB, Watcher

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(bool(os.environ.get("AUVPLUME_MOOSDB")),
                                 reason="checks auvplume db's own fault handling, which the real MOOSDB lacks")]


def closed_by_peer(sock: socket.socket, timeout: float = 5.0) -> tuple[bool, bytes]:
    """(True, bytes received) once the DB closes the connection; (False, ...) on timeout."""
    sock.settimeout(timeout)
    got = b""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            data = sock.recv(65536)
        except socket.timeout:
            break
        except ConnectionResetError:
            return True, got
        if not data:
            return True, got
        got += data
    return False, got


def handshaken(port: int, name: str) -> socket.socket:
    sock = socket.create_connection(("127.0.0.1", port), timeout=5)
    sock.sendall(codec.handshake_bytes(name, time.time()))
    welcome = codec.PacketDecoder().feed(sock.recv(4096))
    assert welcome[0][0].msg_type == MsgType.WELCOME
    return sock


def still_serving(pub: Watcher, sub: Watcher, value: float) -> None:
    pub.notify("FAULT_ALIVE", value)
    assert sub.wait_for("FAULT_ALIVE", lambda m: m.double == value).source == pub.name



@pytest.fixture
def pair(db, request):
    # fresh names: the DB may still be processing the previous test's hang-up
    tag = request.node.name.split("[")[-1].strip("]").replace(" ", "_")[:20]
    with Watcher(db.port, ["FAULT_ALIVE", "DB_EVENT"], name=f"sub_{tag}") as sub, \
            Watcher(db.port, name=f"pub_{tag}") as pub:
        yield pub, sub


GARBAGE = {
    "text instead of the protocol string": b"GET / HTTP/1.1\r\nHost: x\r\n\r\n" + b"\0" * 8,
    "absurd packet length after the handshake": b"hello world, not a MOOS packet at all",
    "packet shorter than its header": struct.pack("<iiB", 5, 0, 0) + b"\0" * 16,
    "string length past the message end": None,    # malformed() edits a valid packet
    "message count larger than the packet": None,
}


def malformed(kind: str) -> bytes:
    good = bytearray(codec.encode_packet([Message(MsgType.NOTIFY, DataType.STRING, "FAULT_X", 0,
                                                  "bad_client", time=time.time(), payload=b"abc")]))
    if kind == "string length past the message end":
        struct.pack_into("<i", good, 9 + 10, 1_000_000)
    else:
        struct.pack_into("<i", good, 4, 3)
    return bytes(good)


@pytest.mark.parametrize("kind", list(GARBAGE))
def test_garbage_drops_that_connection_only(db, pair, kind):
    pub, sub = pair
    if kind == "text instead of the protocol string":
        bad = socket.create_connection(("127.0.0.1", db.port), timeout=5)
        bad.sendall(GARBAGE[kind])
    else:
        bad = handshaken(db.port, "bad_client")
        sub.wait_for("DB_EVENT", lambda m: m.text == "connected=bad_client")
        bad.sendall(GARBAGE[kind] or malformed(kind))
    closed, reply = closed_by_peer(bad)
    bad.close()
    assert closed and reply == b""
    if kind != "text instead of the protocol string":
        sub.wait_for("DB_EVENT", lambda m: m.text == "disconnected=bad_client")
    still_serving(pub, sub, float(len(kind)))
    assert pub.connected and sub.connected


def test_errors_are_reported_on_the_db_console(db, pair):
    bad = handshaken(db.port, "noisy_client")
    bad.sendall(b"\xff" * 64)
    assert closed_by_peer(bad)[0]
    bad.close()
    pub, sub = pair
    still_serving(pub, sub, 99.0)
    text = db.output()
    assert 'malformed data from "noisy_client"' in text
    assert "Incompatible wire protocol" in text


def test_empty_name_packet_is_poisoned(db):
    sock = socket.create_connection(("127.0.0.1", db.port), timeout=5)
    sock.sendall(codec.PROTOCOL_STRING + codec.pack_encoded([]))
    closed, reply = closed_by_peer(sock)
    sock.close()
    (poison,) = codec.PacketDecoder().feed(reply)[0]
    assert closed and poison.msg_type == MsgType.POISON
    assert poison.text == "Failed to read receive client's name"


def test_silent_clients_are_dropped_after_the_timeout_talking_ones_are_not():
    with MoosDB(None, "--timeout", "2") as db, Watcher(db.port, ["DB_EVENT"], name="chatty") as chatty:
        quiet = handshaken(db.port, "quiet_one")
        half = socket.create_connection(("127.0.0.1", db.port), timeout=5)
        half.sendall(codec.PROTOCOL_STRING[:10])           # never finishes the handshake
        started = time.monotonic()
        assert closed_by_peer(quiet, 10)[0]
        assert time.monotonic() - started > 1.9
        chatty.wait_for("DB_EVENT", lambda m: m.text == "disconnected=quiet_one")
        assert closed_by_peer(half, 10)[0]                 # the 5 s handshake limit
        assert chatty.connected                            # its 1 s heartbeats keep it alive
        assert 'Disconnecting "quiet_one" after 2 seconds of silence' in db.output()
        quiet.close()
        half.close()


def test_a_client_that_never_reads_does_not_stall_the_others(db, pair):
    pub, sub = pair
    stuck = handshaken(db.port, "stuck_reader")
    stuck.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    stuck.sendall(codec.encode_packet([Message(MsgType.REGISTER, DataType.DOUBLE, "FAULT_FLOOD", 0,
                                               "stuck_reader", time=time.time(), double=0.0)]))
    talking = threading.Event()

    def heartbeats():                                      # it talks, so silence is not the reason
        while not talking.wait(0.5):
            with contextlib.suppress(OSError):
                stuck.sendall(codec.encode_packet([codec.timing_message(time.time())]))

    threading.Thread(target=heartbeats, daemon=True).start()
    ping = bytes(1224)
    for _ in range(4000):                                  # ~5 MB the stuck client never reads
        pub.notify("FAULT_FLOOD", ping)
    still_serving(pub, sub, 1224.0)
    # after 6 s of not reading it is hung up on; the others carry on
    sub.wait_for("DB_EVENT", lambda m: m.text == "disconnected=stuck_reader", timeout=20)
    still_serving(pub, sub, 1225.0)
    assert 'Disconnecting "stuck_reader": it has read nothing for 6 s' in db.output()
    talking.set()
    stuck.close()


def test_killed_db_restarts_cleanly_on_the_same_port():
    with MoosDB() as db:
        with Watcher(db.port, ["FAULT_R"], name="before") as w:
            w.notify("FAULT_R", 1.0)
            w.wait_for("FAULT_R")
            db.kill()                                     # SIGKILL with live connections
            with pytest.raises(ConnectionError):
                w.wait_for("FAULT_R", lambda m: m.double == 2.0, timeout=5)
        db.start()                                        # same port, TIME_WAIT sockets or not
        with Watcher(db.port, ["FAULT_R"], name="before") as again:
            again.notify("FAULT_R", 2.0)
            assert again.wait_for("FAULT_R").double == 2.0
        assert db.output().count("listening on") == 2


def port_closes(port: int, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
        except OSError:
            return True
        time.sleep(0.1)
    return False


def test_the_db_stops_by_itself_on_sigterm_lifetime_and_parent_death(tmp_path):
    import signal
    import subprocess

    from auvplume.testing import auvplume_command, free_port, run_process, wait_for_port

    port = free_port()
    with run_process(auvplume_command("db", "--port", port), log_path=tmp_path / "term.log") as proc:
        wait_for_port(port, alive=proc.alive)
        proc.popen.send_signal(signal.SIGTERM)
        assert proc.wait(10) == 0 and "SIGTERM" in proc.output()

    port = free_port()
    with run_process(auvplume_command("db", "--port", port, "--lifetime", "1"),
                     log_path=tmp_path / "life.log") as proc:
        assert proc.wait(20) == 0 and "lifetime of 1 s is over" in proc.output()

    port = free_port()
    db = " ".join(auvplume_command("db", "--port", port, "--exit-with-parent", "--lifetime", "60"))
    log = tmp_path / "orphan.log"
    # the shell starts the DB in the background and exits once it listens: the DB is orphaned
    subprocess.run(["sh", "-c", f"{db} > {log} 2>&1 & "
                                f"until grep -q listening {log}; do sleep 0.1; done"], check=True, timeout=30)
    deadline = time.monotonic() + 15
    while "its parent process has gone" not in log.read_text() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert "its parent process has gone" in log.read_text()
    assert port_closes(port, 10), "the orphaned DB kept listening"
