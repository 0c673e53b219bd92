"""The MOOSDB against the real one: golden client streams replayed, semantics checked with clients."""
from __future__ import annotations

import asyncio
import json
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
    sock.shutdown(socket.SHUT_RDWR)
    sock.close()
    thread.join(2)
    out[label] = {"bytes": bytes(received), "closed_by_db": closed_by_db.is_set(),
                  "closed_at": time.monotonic() - t0}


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
