"""MOOSDB relay benchmark: publisher -> DB -> subscriber, each its own OS process.

For 1224-byte binary messages (one Ping360 ping) and for doubles it reports the messages per
second the subscriber received, the median and 95th-percentile latency (receive time minus the
message's time field, set by the publisher at notify) and how many messages were lost:

* ``paced``: the publisher offers ``--rate`` messages/s (default 8,000) for ``--seconds``;
* ``flood``: the publisher sends ``--count`` messages as fast as it can.

Clients: ``raw`` writes and reads packets with ``auvplume.moos.codec`` on plain sockets (the
cheapest client possible); ``pymoos`` uses the pymoos API (``from auvplume import moos as
pymoos``: the embedded client, or the real pymoos with ``AUVPLUME_MOOS=pymoos``). As a baseline
the same raw publisher and subscriber are also run talking to each other directly, without a DB,
and every DB figure is printed with its ratio to that baseline.

    python benchmarks/moosdb.py                  # everything, ~1 minute
    python benchmarks/moosdb.py --client raw --kind binary --mode paced
    python benchmarks/moosdb.py --db "MOOSDB --moos_port={port} --moos_quiet"   # the real DB too
"""
from __future__ import annotations

import argparse
import json
import os
import shlex
import socket
import statistics
import subprocess
import sys
import time

from auvplume.moos import codec
from auvplume.moos.codec import DataType, Message, MsgType
from auvplume.testing import free_port, wait_for_port

KEY = "BENCH_DATA"
TARGET_RATE, TARGET_MEDIAN_MS = 8000.0, 5.0


# --- the roles, run in child processes ---------------------------------------------------------

def raw_connect(port: int, name: str) -> tuple[socket.socket, codec.PacketDecoder]:
    sock = socket.create_connection(("127.0.0.1", port), timeout=10)
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    sock.sendall(codec.handshake_bytes(name, time.time()))
    decoder = codec.PacketDecoder()
    while not decoder.feed(sock.recv(65536)):
        pass
    return sock, decoder


def make_message(kind: str, size: int, i: int, name: str) -> Message:
    if kind == "binary":
        return Message(MsgType.NOTIFY, DataType.BINARY, KEY, i, name, time=time.time(),
                       payload=i.to_bytes(4, "little") + bytes(size - 4))
    return Message(MsgType.NOTIFY, DataType.DOUBLE, KEY, i, name, time=time.time(), double=float(i))


def schedule(args):
    """Yield how many messages are due now, until all are sent (paced) or at once (flood)."""
    total = args.count if args.mode == "flood" else int(args.rate * args.seconds)
    sent, start = 0, time.perf_counter()
    while sent < total:
        if args.mode == "flood":
            due = min(args.batch, total - sent)
        else:
            due = min(int((time.perf_counter() - start) * args.rate) + 1, total) - sent
            if due <= 0:
                time.sleep(0.0005)
                continue
        yield sent, due
        sent += due


def raw_publisher(args) -> dict:
    if args.direct:
        sock = socket.create_connection(("127.0.0.1", args.port), timeout=10)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    else:
        sock, _ = raw_connect(args.port, "bench_pub")
    time.sleep(args.settle)
    last_beat = time.monotonic()
    for first, due in schedule(args):
        messages = [make_message(args.kind, args.size, i, "bench_pub") for i in range(first, first + due)]
        if time.monotonic() - last_beat > 1.0:
            last_beat = time.monotonic()
            messages.insert(0, codec.timing_message(time.time()))
        sock.sendall(codec.encode_packet(messages))
    time.sleep(args.linger)
    sock.close()
    return {}


def raw_subscriber(args, expected: int) -> dict:
    if args.direct:
        listener = socket.create_server(("127.0.0.1", args.port))
        print("ready", flush=True)
        sock, _ = listener.accept()
        listener.close()
        decoder = codec.PacketDecoder()
    else:
        sock, decoder = raw_connect(args.port, "bench_sub")
        sock.sendall(codec.encode_packet([Message(MsgType.REGISTER, DataType.DOUBLE, KEY, 0, "bench_sub",
                                                  time=time.time(), double=0.0)]))
        print("ready", flush=True)
    latencies, ids, first_at, last_at = [], set(), None, None
    sock.settimeout(args.quiet_timeout)
    last_beat = time.monotonic()
    while len(ids) < expected:
        try:
            data = sock.recv(1 << 20)
        except socket.timeout:
            break
        if not data:
            break
        now = time.time()
        for packet in decoder.feed(data):
            for m in packet:
                if m.key == KEY:
                    first_at = first_at or now
                    last_at = now
                    latencies.append(now - m.time)
                    ids.add(m.id)
        if not args.direct and time.monotonic() - last_beat > 1.0:
            last_beat = time.monotonic()
            sock.sendall(codec.encode_packet([codec.timing_message(time.time())]))
    sock.close()
    return summarise(latencies, ids, expected, first_at, last_at)


def pymoos_publisher(args) -> dict:
    from auvplume import moos as pymoos

    comms = pymoos.comms()
    comms.set_on_connect_callback(lambda: True)
    comms.run("127.0.0.1", args.port, "bench_pub")
    if not comms.wait_until_connected(10000):
        raise SystemExit("publisher could not connect")
    time.sleep(args.settle)
    payload_tail = bytes(args.size - 4)
    for first, due in schedule(args):
        for i in range(first, first + due):
            if args.kind == "binary":
                comms.notify_binary(KEY, i.to_bytes(4, "little") + payload_tail, pymoos.time())
            else:
                comms.notify(KEY, float(i), pymoos.time())
        if args.mode == "flood":
            while comms.get_number_of_unsent_messages() > 1024:
                time.sleep(0.0005)
    time.sleep(args.linger)
    comms.close(True)
    return {}


def pymoos_subscriber(args, expected: int) -> dict:
    from auvplume import moos as pymoos

    latencies, ids = [], set()
    marks = {"first": None, "last": None}
    comms = pymoos.comms()

    def on_mail():
        now = time.time()
        for m in comms.fetch():
            if m.key() == KEY:
                marks["first"] = marks["first"] or now
                marks["last"] = now
                latencies.append(now - m.time())
                ids.add(int.from_bytes(m.binary_data()[:4], "little") if m.is_binary() else int(m.double()))
        return True

    comms.set_on_connect_callback(lambda: comms.register(KEY, 0))
    comms.set_on_mail_callback(on_mail)
    comms.run("127.0.0.1", args.port, "bench_sub")
    if not comms.wait_until_connected(10000):
        raise SystemExit("subscriber could not connect")
    time.sleep(0.3)
    print("ready", flush=True)
    idle_since = time.monotonic()
    seen = 0
    while len(ids) < expected and time.monotonic() - idle_since < args.quiet_timeout:
        time.sleep(0.05)
        if len(latencies) != seen:
            seen, idle_since = len(latencies), time.monotonic()
    comms.close(True)
    return summarise(latencies, ids, expected, marks["first"], marks["last"])


def summarise(latencies, ids, expected, first_at, last_at) -> dict:
    span = (last_at - first_at) if first_at and last_at and last_at > first_at else float("nan")
    ordered = sorted(latencies)
    return {
        "received": len(ids), "expected": expected, "lost": expected - len(ids),
        "rate": (len(ids) - 1) / span if span == span and span > 0 else float("nan"),
        "median_ms": 1000 * statistics.median(ordered) if ordered else float("nan"),
        "p95_ms": 1000 * ordered[int(0.95 * (len(ordered) - 1))] if ordered else float("nan"),
    }


# --- the driver ---------------------------------------------------------------------------------

class _Collector:
    """Stands in for a client connection: counts what the DB would write to it."""

    def __init__(self, name: str):
        self.name, self.synchronous, self.consolidation, self.bytes = name, False, 0.0, 0
        self.write_paused = False

    def send(self, packet: bytes) -> None:
        self.bytes += len(packet)


def db_core_cost(size: int, packets: int = 400, per_packet: int = 64) -> float:
    """Microseconds per relayed binary message in the DB itself: decode, route, encode, no I/O."""
    from auvplume.moos import server

    db = server.MOOSDB(quiet=True)
    pub, sub = _Collector("pub"), _Collector("sub")
    db.on_connect(pub)
    db.on_connect(sub)
    db.register("sub", KEY, 0.0)
    packet = codec.encode_packet([make_message("binary", size, i, "pub") for i in range(per_packet)])
    decoder = codec.PacketDecoder()
    start = time.perf_counter()
    for _ in range(packets):
        for messages in decoder.feed(packet):
            db.on_packet(pub, messages)
    return (time.perf_counter() - start) / (packets * per_packet) * 1e6


def child_command(args, role: str, port: int, client: str, kind: str, mode: str, direct: bool) -> list[str]:
    return [sys.executable, __file__, "--role", role, "--port", str(port), "--client", client,
            "--kind", kind, "--mode", mode, "--rate", str(args.rate), "--seconds", str(args.seconds),
            "--count", str(args.count), "--size", str(args.size), "--batch", str(args.batch)] + \
        (["--direct"] if direct else [])


def run_case(args, client: str, kind: str, mode: str, db_command: str | None = None,
             direct: bool = False) -> dict:
    port = free_port()
    db = None
    if not direct:
        if db_command:
            cmd = shlex.split(db_command.format(port=port))
        else:
            cmd = [sys.executable, "-m", "auvplume", "db", "--port", str(port), "--quiet", "--lifetime", "600"]
        db = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        wait_for_port(port, alive=lambda: db.poll() is None)
    try:
        sub = subprocess.Popen(child_command(args, "sub", port, client, kind, mode, direct),
                               stdout=subprocess.PIPE, text=True)
        sub.stdout.readline()            # "ready": registered with the DB, or listening (direct)
        pub = subprocess.Popen(child_command(args, "pub", port, client, kind, mode, direct))
        out, _ = sub.communicate(timeout=args.seconds + 120)
        pub.wait(30)
        return json.loads(out.strip().splitlines()[-1])
    finally:
        if db is not None:
            db.terminate()
            db.wait(10)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--client", choices=["raw", "pymoos", "all"], default="all")
    p.add_argument("--kind", choices=["binary", "double", "all"], default="all")
    p.add_argument("--mode", choices=["paced", "flood", "all"], default="all")
    p.add_argument("--rate", type=float, default=TARGET_RATE, help="paced: offered messages/s")
    p.add_argument("--seconds", type=float, default=4.0, help="paced: duration")
    p.add_argument("--count", type=int, default=40000, help="flood: messages to send")
    p.add_argument("--size", type=int, default=1224, help="binary message size in bytes")
    p.add_argument("--batch", type=int, default=64, help="flood, raw client: messages per packet")
    p.add_argument("--db", action="append", default=[],
                   help="also benchmark this DB command, with {port} (for example the real MOOSDB); repeatable")
    p.add_argument("--role", choices=["pub", "sub"], help=argparse.SUPPRESS)
    p.add_argument("--port", type=int, help=argparse.SUPPRESS)
    p.add_argument("--direct", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    args.settle, args.linger, args.quiet_timeout = 0.3, 1.0, 3.0

    if args.role:
        expected = args.count if args.mode == "flood" else int(args.rate * args.seconds)
        if args.role == "pub":
            (raw_publisher if args.client == "raw" else pymoos_publisher)(args)
        else:
            result = (raw_subscriber if args.client == "raw" else pymoos_subscriber)(args, expected)
            print(json.dumps(result), flush=True)
        return 0

    clients = ["raw", "pymoos"] if args.client == "all" else [args.client]
    kinds = ["binary", "double"] if args.kind == "all" else [args.kind]
    modes = ["paced", "flood"] if args.mode == "all" else [args.mode]
    print(f"MOOSDB relay benchmark ({os.cpu_count()} CPUs); binary messages are {args.size} bytes; "
          f"paced = {args.rate:g} msg/s offered for {args.seconds:g} s, flood = {args.count} messages\n")
    print(f"DB core alone (decode, route, encode; no sockets): {db_core_cost(args.size):.2f} µs per "
          f"{args.size}-byte message\n")
    print(f"{'case':<40}{'msg/s':>10}{'x direct':>10}{'median ms':>11}{'p95 ms':>9}{'lost':>7}")
    failures = []
    for kind in kinds:
        for mode in modes:
            base = run_case(args, "raw", kind, mode, direct=True)
            print(f"{f'{kind} {mode} direct (no DB)':<40}{base['rate']:>10.0f}{1.0:>10.2f}"
                  f"{base['median_ms']:>11.2f}{base['p95_ms']:>9.2f}{base['lost']:>7}")
            for client in clients:
                for db_command in [None, *args.db]:
                    label = "auvplume db" if db_command is None else os.path.basename(shlex.split(db_command)[0])
                    r = run_case(args, client, kind, mode, db_command)
                    print(f"{f'{kind} {mode} {client} via {label}':<40}{r['rate']:>10.0f}"
                          f"{r['rate'] / base['rate']:>10.2f}{r['median_ms']:>11.2f}{r['p95_ms']:>9.2f}"
                          f"{r['lost']:>7}", flush=True)
                    if db_command is None and kind == "binary" and mode == "paced" and (
                            r["lost"] or r["rate"] < 0.95 * args.rate or r["median_ms"] > TARGET_MEDIAN_MS):
                        failures.append(f"{client}: {r}")
    if args.rate >= TARGET_RATE and "binary" in kinds and "paced" in modes:
        verdict = "MISSED: " + "; ".join(failures) if failures else "met"
        print(f"\ntarget (>= {TARGET_RATE:g} binary msg/s, median <= {TARGET_MEDIAN_MS:g} ms, none lost): {verdict}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
