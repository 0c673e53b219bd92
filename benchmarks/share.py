"""pShare benchmark: messages from one community to another, against the same traffic inside one.

A publisher posts ``--count`` messages (``--kind`` double, a 100-byte string, or a 1224-byte
binary ping) at ``--rate`` messages/s to community A; a subscriber on community B receives them
through ``auvplume share`` (A's output to B's input, one UDP datagram per message on 127.0.0.1).
The baseline, run first in the same process, is the same publisher and subscriber on one DB.
It prints for each: messages received of sent, messages/s, the median and 95th-percentile
latency (receive time minus the message's time, set when posted) and the ratio to the baseline.
``--pshare PATH`` runs a real pShare (both ends) instead of ours.

    python benchmarks/share.py                      # ~30 s
    python benchmarks/share.py --kind binary --rate 200
    python benchmarks/share.py --pshare /tmp/mi/bin/pShare
"""
from __future__ import annotations

import argparse
import socket
import statistics
import tempfile
import time
from pathlib import Path

from auvplume.testing import MoosDB, Watcher, auvplume_command, run_process

KEY = "BENCH_SHARE"
PAYLOADS = {"double": 1.5, "string": "x" * 100, "binary": bytes(1224)}


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def relay(publisher: Watcher, subscriber: Watcher, count: int, rate: float, value) -> dict:
    """Post ``count`` messages at ``rate``; what the subscriber got, and how late."""
    since = len(subscriber.mail)
    start = time.monotonic()
    for i in range(count):
        publisher.notify(KEY, value, time=time.time())
        pause = start + (i + 1) / rate - time.monotonic()
        if pause > 0:
            time.sleep(pause)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and len([m for m in subscriber.mail[since:] if m.key == KEY]) < count:
        subscriber.poke()
        time.sleep(0.1)
    got = [m for m in subscriber.mail[since:] if m.key == KEY]
    elapsed = time.monotonic() - start
    latencies = sorted(subscriber.received_at[id(m)] - m.time for m in got) if got else [float("nan")]
    return {"received": len(got), "sent": count, "rate": len(got) / elapsed,
            "median_ms": 1000 * statistics.median(latencies),
            "p95_ms": 1000 * latencies[min(len(latencies) - 1, int(0.95 * len(latencies)))]}


class StampingWatcher(Watcher):
    """A Watcher that notes the wall time each message arrived."""

    def __init__(self, *args, **kwargs):
        self.received_at: dict[int, float] = {}
        super().__init__(*args, **kwargs)

    def _store(self, messages):
        now = time.time()
        for m in messages:
            self.received_at[id(m)] = now
        super()._store(messages)


def mission(folder: Path, name: str, port: int, line: str) -> Path:
    path = folder / f"{name}.moos"
    path.write_text(f"ServerPort = {port}\nCommunity = {name}\nProcessConfig = pShare\n{{\n  {line}\n}}\n")
    return path


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--count", type=int, default=2000)
    p.add_argument("--rate", type=float, default=500.0, help="messages/s offered")
    p.add_argument("--kind", choices=sorted(PAYLOADS), default="string")
    p.add_argument("--pshare", help="a real pShare to run instead of auvplume share")
    args = p.parse_args()
    value = PAYLOADS[args.kind]
    folder = Path(tempfile.mkdtemp(prefix="share-bench-"))
    with MoosDB(None, "--community", "a") as a_db, MoosDB(None, "--community", "b") as b_db:
        with Watcher(a_db.port, [], "publisher") as pub, StampingWatcher(a_db.port, [KEY], "subscriber") as sub:
            time.sleep(0.5)
            baseline = relay(pub, sub, args.count, args.rate, value)
        inbox = free_udp_port()
        program = [args.pshare] if args.pshare else auvplume_command("share")
        sender = mission(folder, "a", a_db.port, f"output = src_name = {KEY}, route = localhost:{inbox}")
        receiver = mission(folder, "b", b_db.port, f"input = route = localhost:{inbox}")
        with run_process([*program, receiver, "pShare"]), run_process([*program, sender, "pShare"]), \
                Watcher(a_db.port, ["PSHARE_OUTPUT_SUMMARY"], "publisher") as pub, \
                StampingWatcher(b_db.port, [KEY, "PSHARE_INPUT_SUMMARY"], "subscriber") as sub:
            pub.wait_for("PSHARE_OUTPUT_SUMMARY", timeout=30)
            sub.wait_for("PSHARE_INPUT_SUMMARY", timeout=30)
            shared = relay(pub, sub, args.count, args.rate, value)
    who = args.pshare or "auvplume share"
    print(f"{args.count} {args.kind} messages offered at {args.rate:g}/s")
    print(f"{'path':<34} {'received':>12} {'msg/s':>8} {'median ms':>10} {'p95 ms':>8}")
    for label, r in (("one DB (baseline)", baseline), (f"A -> {who} -> B", shared)):
        print(f"{label:<34} {r['received']:>5} of {r['sent']:<5} {r['rate']:>8.0f} {r['median_ms']:>10.2f} {r['p95_ms']:>8.2f}")
    print(f"ratio to the baseline: rate {shared['rate'] / baseline['rate']:.2f}, median latency "
          f"{shared['median_ms'] / baseline['median_ms']:.2f}x")


if __name__ == "__main__":
    main()
