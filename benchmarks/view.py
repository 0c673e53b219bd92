"""How far behind the DB the operator's page is: publisher -> MOOSDB -> auvplume view -> WebSocket.

A publisher posts ``MODE`` strings and Ping360 pings (``SONAR_PING_DATA``, 1,210 bytes) at a
steady rate; a plain pymoos-API subscriber (the baseline: what any MOOS client sees) and the
view's WebSocket (what the page receives) record, for every message, arrival time minus the
message's time stamp. Printed: median and 95th percentile of each, their ratio, and how many
messages each received. The view batches its events every 0.1 s, so its median is expected
about 50 ms above the baseline.

    python benchmarks/view.py [--seconds 10] [--rate 40]
"""
from __future__ import annotations

import argparse
import asyncio
import json
import re
import statistics
import threading
import time

import aiohttp

from auvplume import moos as pymoos
from auvplume.testing import MoosDB, Watcher, auvplume_command, run_process
from auvplume.view.scripted import ping_frame


def percentiles(values: list[float]) -> tuple[float, float]:
    values = sorted(values)
    return statistics.median(values) * 1e3, values[int(0.95 * (len(values) - 1))] * 1e3


def subscribe_baseline(port: int, latencies: dict[str, list[float]]):
    comms = pymoos.comms()
    comms.set_quiet(True)

    def on_connect():
        comms.register("MODE", 0)
        comms.register("SONAR_PING_DATA", 0)
        return True

    def on_mail():
        now = time.time()
        for msg in comms.fetch():
            latencies[msg.key()].append(now - msg.time())
        return True
    comms.set_on_connect_callback(on_connect)
    comms.set_on_mail_callback(on_mail)
    comms.run("127.0.0.1", port, "uBenchBaseline")
    comms.wait_until_connected(5000)
    return comms


def read_page(url: str, latencies: dict[str, list[float]], stop: threading.Event) -> None:
    async def read():
        async with aiohttp.ClientSession() as session, session.ws_connect(url + "ws") as ws:
            while not stop.is_set():
                try:
                    message = await ws.receive(timeout=0.5)
                except asyncio.TimeoutError:
                    continue
                now = time.time()
                data = json.loads(message.data)
                for event in data.get("events", []):
                    if event["k"] == "ping":
                        latencies["SONAR_PING_DATA"].append(now - event["t"])
                    elif event["k"] == "var" and event["name"] == "MODE" and event["value"].startswith("BENCH"):
                        latencies["MODE"].append(now - event["t"])
    asyncio.run(read())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--rate", type=float, default=40.0, help="messages per second of each kind")
    args = parser.parse_args()
    with MoosDB() as db, run_process(auvplume_command("view", "--port", db.port, "--http-port", 0)) as view:
        url = re.search(r"serving (http://\S+)", view.wait_for_output("serving http://", 30)).group(1)
        probe = Watcher(db.port, subscribe=["APPCAST_REQ"], name="uBenchProbe")
        probe.wait_for("APPCAST_REQ", lambda m: m.source == "uAuvplumeView", timeout=20)
        probe.close()
        baseline = {"MODE": [], "SONAR_PING_DATA": []}
        page = {"MODE": [], "SONAR_PING_DATA": []}
        stop = threading.Event()
        reader = threading.Thread(target=read_page, args=(url, page, stop), daemon=True)
        reader.start()
        comms = subscribe_baseline(db.port, baseline)
        time.sleep(1.0)
        publisher = Watcher(db.port, name="uBenchPublisher")
        frames = [ping_frame(150 + i % 100) for i in range(100)]
        count = int(args.seconds * args.rate)
        start = time.monotonic()
        for i in range(count):
            while time.monotonic() < start + i / args.rate:
                time.sleep(0.0005)
            publisher.notify("MODE", f"BENCH:{i}")
            publisher.notify("SONAR_PING_DATA", frames[i % len(frames)])
        time.sleep(1.5)
        stop.set()
        reader.join(5)
        comms.close(True)
        publisher.close()
    print(f"{count} MODE strings and {count} pings at {args.rate:g}/s each; latency = arrival - time stamp")
    print(f"{'variable':<16} {'client':<22} {'received':>8} {'median ms':>10} {'p95 ms':>8} {'median ratio':>13} "
          f"{'added ms':>9}")
    for name in ("MODE", "SONAR_PING_DATA"):
        base_median, base_p95 = percentiles(baseline[name])
        page_median, page_p95 = percentiles(page[name])
        print(f"{name:<16} {'pymoos subscriber':<22} {len(baseline[name]):>8} {base_median:>10.1f} {base_p95:>8.1f} "
              f"{'1.00':>13} {'':>9}")
        print(f"{name:<16} {'view WebSocket (page)':<22} {len(page[name]):>8} {page_median:>10.1f} {page_p95:>8.1f} "
              f"{page_median / max(base_median, 1e-3):>13.2f} {page_median - base_median:>9.1f}")


if __name__ == "__main__":
    main()
