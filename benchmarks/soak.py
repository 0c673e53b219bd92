"""Soak benchmark: the simulated mission (``missions/sim``, as ``auvplume demo`` flies it) flown
again and again for hours of MOOS time at high warp, against one long-lived MOOSDB and pLogger.

One ``auvplume db`` and one ``auvplume log`` run for the whole soak; each mission is a fresh
``auvplume launch`` of the mission's other processes (the simulators and the four apps), the same
mission each time, followed by ``DB_CLEAR`` so that the next mission starts from an empty DB, as a
new dive would. The vehicle deploys ``--deploy-wall`` seconds of wall time after it starts (the
mission's 3 MOOS seconds are 0.15 s at warp 20: the vehicle would search before the apps have
connected). An independent client subscribes to everything (``*``) and counts what was
published. It reports:

* every process's resident memory and CPU time per hour of MOOS time, mission by mission, and
  the DB's and logger's CPU time per message published; after the warm-up (the first mission)
  memory and CPU per message must stay flat within 10 %: their trend, the least-squares change
  across the missions, must not grow past +10 % (a leak or a slowdown). CPU per MOOS hour is
  shown but not judged: on a loaded machine the apps run fewer iterations per MOOS second. The
  spread from mission to mission is shown too; the DB and logger are also shown over time with
  the machine's load average;
* ``.alog`` lines written against messages published (by variable, in a time window both saw
  whole), and so how many the logger lost;
* every warning, error, dropped client or dropped mail the processes reported.

    nice python benchmarks/soak.py                       # 2 h of MOOS time at warp 20, ~8 min
    python benchmarks/soak.py --moos-hours 0.5 --warp 40  # a quick look

It exits 1 when memory or CPU per message grew by more than 10 %, a line was lost, or a mission
did not complete.
"""
from __future__ import annotations

import argparse
import bisect
import collections
import contextlib
import math
import os
import re
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import psutil

from auvplume.demo import _points, expand_mission
from auvplume.moos import codec
from auvplume.moos.codec import DataType, Message, MsgType
from auvplume.testing import free_port, wait_for_port

OMITTED = re.compile(r".*_STATUS$|^MISSION_FILE$")     # the sim pLogger's WildCardOmitPattern
WINDOW_MARGIN = 60.0       # MOOS seconds trimmed from each end of the compared window
FLAT_LIMIT = 0.10
WARNING = re.compile(r"warning|error|traceback|dropping|disconnecting|poison|piling up|lost", re.IGNORECASE)


def now_moos(warp: float) -> float:
    return time.time() * warp


class Counter:
    """A raw asynchronous client subscribed to every variable: counts what is published."""

    def __init__(self, port: int, warp: float):
        self.warp = warp
        self.per_second: collections.Counter[tuple[str, int]] = collections.Counter()
        self.latest: dict[str, str] = {}
        self.changed = threading.Condition()
        self.mail_dropped = ""
        self._lock = threading.Lock()
        self._sock = socket.create_connection(("127.0.0.1", port), timeout=10)
        self._sock.sendall(codec.handshake_bytes("uSoakCounter", now_moos(warp)))
        self._decoder = codec.PacketDecoder()
        while not self._decoder.feed(self._sock.recv(65536)):
            pass
        self.post(Message(MsgType.WILDCARD_REGISTER, DataType.STRING, "uSoakCounter", time=now_moos(warp),
                          payload=codec.format_wildcard("*", "*").encode()))
        self._sock.settimeout(0.2)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def post(self, m: Message) -> None:
        m.source = "uSoakCounter"
        with self._lock:
            self._sock.sendall(codec.encode_packet([m]))

    def clear_db(self) -> None:
        self.post(Message(MsgType.SERVER_REQUEST, DataType.STRING, "DB_CLEAR", codec.SERVER_REQUEST_ID,
                          time=now_moos(self.warp)))

    def _run(self) -> None:
        last_beat = 0.0
        while not self._stop.is_set():
            if time.monotonic() - last_beat > 0.5:
                last_beat = time.monotonic()
                self.post(codec.timing_message(now_moos(self.warp)))
            try:
                data = self._sock.recv(1 << 20)
            except socket.timeout:
                continue
            if not data:
                raise ConnectionError("the MOOSDB hung up on the counter")
            for packet in self._decoder.feed(data):
                for m in packet:
                    if m.msg_type == MsgType.NOTIFY:
                        self._count(m)

    def _count(self, m: Message) -> None:
        if OMITTED.match(m.key):
            return
        self.per_second[m.key, math.floor(m.time)] += 1
        if m.key == "DB_MAIL_DROPPED":
            self.mail_dropped = m.text
        if m.key in ("MISSION", "FLUORESCENCE_WAYPOINTS", "RETURN_REQ"):
            with self.changed:
                self.latest[m.key] = m.text
                self.changed.notify_all()

    def wait_for(self, key: str, value: str, timeout: float, alive) -> bool:
        deadline = time.monotonic() + timeout
        with self.changed:
            while self.latest.get(key) != value:
                if time.monotonic() > deadline or not alive():
                    return False
                self.changed.wait(0.5)
        return True

    def published(self, window: tuple[int, int]) -> collections.Counter:
        """Messages per variable whose time is in ``window`` (whole seconds, end excluded)."""
        counts: collections.Counter[str] = collections.Counter()
        for (key, second), n in self.per_second.items():
            if window[0] <= second < window[1]:
                counts[key] += n
        return counts

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        with contextlib.suppress(OSError):
            self._sock.close()


def process_name(proc: psutil.Process) -> str:
    with contextlib.suppress(psutil.Error):
        cmd = proc.cmdline()
        if "auvplume" in cmd and len(cmd) > cmd.index("auvplume") + 1:
            return {"db": "MOOSDB", "log": "pLogger", "launch": "pAntler"}.get(
                cmd[cmd.index("auvplume") + 1], cmd[cmd.index("auvplume") + 1])
        program = Path(cmd[1] if Path(cmd[0]).name.startswith("python") and len(cmd) > 1 else cmd[0]).name
        return program
    return "?"


@dataclass
class Sample:
    mission: int
    moos_elapsed: float
    name: str
    rss: int
    cpu: float                 # user + system seconds so far


@dataclass
class Mission:
    index: int
    seed: int
    wall: float = 0.0
    moos: float = 0.0
    completed: bool = False
    sample_error: float | None = None
    log: Path | None = None


@dataclass
class Soak:
    args: argparse.Namespace
    out: Path
    samples: list[Sample] = field(default_factory=list)
    missions: list[Mission] = field(default_factory=list)
    started_moos: float = 0.0
    current: int = 0
    watched: dict[int, str] = field(default_factory=dict)
    load: list[tuple[float, float]] = field(default_factory=list)   # (MOOS elapsed, 1-min load average)

    def sample(self, roots: list[psutil.Process]) -> None:
        elapsed = now_moos(self.args.warp) - self.started_moos
        self.load.append((elapsed, os.getloadavg()[0]))
        procs = []
        for root in roots:
            with contextlib.suppress(psutil.Error):
                procs.append(root)
                procs += root.children(recursive=True)
        for proc in procs:
            with contextlib.suppress(psutil.Error):
                rss = proc.memory_info().rss
                times = proc.cpu_times()
                name = self.watched.get(proc.pid) or self.watched.setdefault(proc.pid, process_name(proc))
                self.samples.append(Sample(self.current, elapsed, name, rss, times.user + times.system))


def start(cmd: list[str], log: Path, cwd: Path) -> subprocess.Popen:
    return subprocess.Popen(cmd, cwd=cwd, stdout=open(log, "wb"), stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL, start_new_session=True)


def stop(popen: subprocess.Popen, sig: int = signal.SIGINT, grace: float = 20.0) -> None:
    if popen.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(popen.pid, sig)
        try:
            popen.wait(grace)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(popen.pid, signal.SIGKILL)
            popen.wait(5)


def apps_only(mission_text: str) -> str:
    """The mission without its MOOSDB and pLogger lines: those run for the whole soak."""
    return "".join(line for line in mission_text.splitlines(keepends=True)
                   if not re.match(r"\s*Run\s*=\s*(MOOSDB|pLogger)\b", line))


def alog_counts(path: Path, window: tuple[int, int]) -> tuple[int, collections.Counter]:
    """(lines, per-variable lines whose absolute time is in ``window``), streaming the file."""
    logstart = None
    total = 0
    counts: collections.Counter[str] = collections.Counter()
    with open(path, encoding="utf-8", errors="surrogateescape") as f:
        for line in f:
            if line.startswith("%"):
                if "LOGSTART" in line:
                    logstart = float(line.split()[-1])
                continue
            fields = line.split(None, 2)
            if len(fields) < 2:
                continue
            try:
                t = float(fields[0]) + logstart
            except (TypeError, ValueError):
                continue                      # a continuation line of a multi-line string
            total += 1
            if window[0] <= math.floor(t) < window[1]:
                counts[fields[1]] += 1
    return total, counts


def fly(soak: Soak, counter: Counter, index: int, sampler_roots: list, ports: dict) -> Mission:
    args = soak.args
    seed = args.seed + index if args.vary_seed else args.seed
    mission = Mission(index, seed)
    defines = {"MOOS_PORT": str(ports["moos"]), "PING_PORT": str(ports["ping"]), "WARP": f"{args.warp:g}",
               "SEED": str(seed), "LOG_DIR": str(soak.out / "logs")}
    moos = expand_mission(soak.out, defines)
    apps = soak.out / "targ_plume_sim_apps.moos"
    apps.write_text(re.sub(r"(?m)^(\s*deploy_delay\s*=).*$", rf"\g<1> {args.deploy_wall * args.warp:g}",
                           apps_only(moos.read_text())))
    with counter.changed:
        counter.latest.clear()
    started_wall, started_moos = time.monotonic(), now_moos(args.warp)
    launch = start([sys.executable, "-m", "auvplume", "launch", str(apps)],
                   soak.out / f"launch_{index}.log", soak.out)
    sampler_roots.append(psutil.Process(launch.pid))
    try:
        mission.completed = counter.wait_for("MISSION", "complete", args.mission_timeout,
                                             lambda: launch.poll() is None)
    finally:
        stop(launch)
        sampler_roots.pop()
    mission.wall = time.monotonic() - started_wall
    mission.moos = now_moos(args.warp) - started_moos
    points = _points(counter.latest.get("FLUORESCENCE_WAYPOINTS", ""))
    if points:
        mission.sample_error = math.dist(points[0], (70.0, 8.0))
    mission.log = soak.out / f"launch_{index}.log"
    counter.clear_db()
    time.sleep(1.0)
    return mission


def run(args) -> int:
    out = Path(args.out or tempfile.mkdtemp(prefix="auvplume_soak_")).resolve()
    (out / "logs").mkdir(parents=True, exist_ok=True)
    soak = Soak(args, out)
    ports = {"moos": free_port(), "ping": free_port()}
    defines = {"MOOS_PORT": str(ports["moos"]), "PING_PORT": str(ports["ping"]), "WARP": f"{args.warp:g}",
               "LOG_DIR": str(out / "logs")}
    mission_file = expand_mission(out, defines)
    print(f"soak: {args.moos_hours:g} h of MOOS time at warp {args.warp:g} in {out}", flush=True)
    db = start([sys.executable, "-m", "auvplume", "db", str(mission_file), "--quiet"], out / "db.log", out)
    wait_for_port(ports["moos"], timeout=20)
    counter = Counter(ports["moos"], args.warp)
    logger = start([sys.executable, "-m", "auvplume", "log", str(mission_file)], out / "logger.log", out)
    roots = [psutil.Process(db.pid), psutil.Process(logger.pid)]
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))      # stop the DB and logger too
    stopping = threading.Event()

    def sampler():
        while not stopping.wait(args.sample):
            soak.sample(list(roots))

    time.sleep(3.0)
    soak.started_moos = now_moos(args.warp)
    window_start = math.floor(soak.started_moos + WINDOW_MARGIN)
    thread = threading.Thread(target=sampler, daemon=True)
    thread.start()
    try:
        index = 0
        while now_moos(args.warp) - soak.started_moos < args.moos_hours * 3600.0:
            soak.current = index
            mission = fly(soak, counter, index, roots, ports)
            soak.missions.append(mission)
            print(f"  mission {index}: {'complete' if mission.completed else 'NOT complete'} in "
                  f"{mission.wall:.0f} s wall, {mission.moos / 60:.1f} min MOOS; "
                  f"MOOS time so far {(now_moos(args.warp) - soak.started_moos) / 3600:.2f} h", flush=True)
            index += 1
            if not mission.completed:
                print(f"soak: mission {mission.index} did not complete; the end of {mission.log}:", flush=True)
                print("\n".join(mission.log.read_text(errors="replace").splitlines()[-15:]), flush=True)
                break
        window_end = math.floor(now_moos(args.warp) - WINDOW_MARGIN)
        time.sleep(3.0)
    finally:
        stopping.set()
        thread.join(5)
        stop(logger, signal.SIGTERM)
        counter.close()
        stop(db, signal.SIGTERM)
    alogs = sorted((out / "logs").rglob("*.alog"))
    lines, logged = alog_counts(alogs[-1], (window_start, window_end))
    totals: collections.Counter[int] = collections.Counter()
    for (_, second), n in counter.per_second.items():
        totals[second] += n
    return report(soak, counter.published((window_start, window_end)), counter.mail_dropped, lines, logged,
                  totals)


def series(soak: Soak) -> dict[str, dict[int, list[Sample]]]:
    by_name: dict[str, dict[int, list[Sample]]] = collections.defaultdict(lambda: collections.defaultdict(list))
    for s in soak.samples:
        by_name[s.name][s.mission].append(s)
    return by_name


def warnings_in(paths: list[Path]) -> collections.Counter:
    found: collections.Counter[str] = collections.Counter()
    for path in paths:
        with contextlib.suppress(OSError):
            for line in path.read_text(errors="replace").splitlines():
                if WARNING.search(line):
                    found[re.sub(r"\d+(\.\d+)?", "N", line.strip())[:160]] += 1
    return found


LONG_LIVED = ("MOOSDB", "pLogger")


def cpu_per_moos_hour(samples: list[Sample]) -> float:
    span = samples[-1].moos_elapsed - samples[0].moos_elapsed
    return (samples[-1].cpu - samples[0].cpu) / (span / 3600.0) if span > 0 else 0.0


def cpu_per_message(samples: list[Sample], per_second: collections.Counter, started_moos: float) -> float:
    """CPU milliseconds per 1000 messages published while ``samples`` were taken."""
    first, last = samples[0], samples[-1]
    messages = sum(per_second.get(t, 0) for t in range(math.floor(started_moos + first.moos_elapsed),
                                                      math.floor(started_moos + last.moos_elapsed)))
    return 1e6 * (last.cpu - first.cpu) / messages if messages else 0.0


def after_warmup(per_mission: dict[int, float]) -> list[float]:
    return [per_mission[i] for i in sorted(per_mission) if i >= 1]


def spread(per_mission: dict[int, float]) -> float | None:
    """Largest relative distance of a mission's figure from the median after the warm-up."""
    after = after_warmup(per_mission)
    if len(after) < 2:
        return None
    middle = statistics.median(after)
    return max(abs(v - middle) for v in after) / middle if middle else 0.0


def trend(per_mission: dict[int, float]) -> float | None:
    """Growth over the soak after the warm-up: the least-squares slope across the missions
    times their number, relative to their mean (a leak or a slowdown shows here; load does not)."""
    after = after_warmup(per_mission)
    if len(after) < 2:
        return None
    slope = statistics.linear_regression(range(len(after)), after).slope
    mean = statistics.fmean(after)
    return slope * (len(after) - 1) / mean if mean else 0.0


def over_time(soak: Soak, names, step: float = 900.0) -> list[str]:
    """A row every ``step`` MOOS seconds: each process's RSS and CPU use since the previous row."""
    rows, previous = [], {}
    mark = step
    by_time = sorted(soak.samples, key=lambda s: s.moos_elapsed)
    latest: dict[str, Sample] = {}
    for sample in by_time + [None]:
        if sample is None or sample.moos_elapsed >= mark:
            cells = []
            for name in names:
                now = latest.get(name)
                before = previous.get(name)
                if now is None:
                    cells.append(f"{'-':>18}")
                    continue
                percent = 0.0
                if before is not None and now.moos_elapsed > before.moos_elapsed:
                    percent = 100.0 * (now.cpu - before.cpu) / ((now.moos_elapsed - before.moos_elapsed) / soak.args.warp)
                cells.append(f"{now.rss / 2**20:>11.1f} /{percent:>3.0f}%")
                previous[name] = now
            if latest:
                load = soak.load[bisect.bisect_left(soak.load, (latest[names[0]].moos_elapsed,)) - 1][1]
                rows.append(f"{latest[names[0]].moos_elapsed / 60:>7.0f} min " + "".join(cells) + f"{load:>8.1f}")
            if sample is None:
                break
            while sample.moos_elapsed >= mark:
                mark += step
        if sample.name in names:
            latest[sample.name] = sample
            previous.setdefault(sample.name, sample)
    return rows


def report(soak: Soak, published: collections.Counter, mail_dropped: str, lines: int,
           logged: collections.Counter, per_second: collections.Counter) -> int:
    missions = soak.missions
    failures = []
    print("\nsoak summary")
    print("=" * 78)
    total_moos = sum(m.moos for m in missions)
    print(f"missions flown:      {len(missions)} ({sum(m.completed for m in missions)} complete), "
          f"{total_moos / 3600:.2f} h of MOOS time in {sum(m.wall for m in missions) / 60:.1f} min wall "
          f"at warp {soak.args.warp:g}")
    errors = [f"{m.sample_error:.1f}" if m.sample_error is not None else "none" for m in missions]
    print(f"sample waypoint error per mission (m): {' '.join(errors)}")
    if not all(m.completed for m in missions):
        failures.append("a mission did not complete")
    by_name = series(soak)
    order = sorted(by_name, key=lambda n: (n not in LONG_LIVED, n))
    rss = {name: {i: statistics.median(s.rss for s in samples) / 2**20 for i, samples in by_name[name].items()}
           for name in order}
    cpu = {name: {i: cpu_per_moos_hour(samples) for i, samples in by_name[name].items() if len(samples) > 2}
           for name in order}
    per_message = {name: {i: cpu_per_message(samples, per_second, soak.started_moos)
                          for i, samples in by_name[name].items() if len(samples) > 2} for name in LONG_LIVED}
    for title, table in (("resident memory, MB (median over each mission)", rss),
                         ("CPU seconds per hour of MOOS time, each mission (shown, not judged)", cpu),
                         ("CPU ms per 1000 messages published, the DB and logger that live through the soak",
                          per_message)):
        print(f"\n{title}")
        print(f"{'process':<16}" + "".join(f"{'m' + str(m.index):>8}" for m in missions)
              + f"{'trend':>9}{'spread':>9}")
        for name in order:
            if name not in table:
                continue
            values = table[name]
            cells = "".join(f"{values[m.index]:>8.1f}" if m.index in values else f"{'-':>8}" for m in missions)
            growth, scatter = trend(values), spread(values)
            shown = "" if growth is None else f"{growth * 100:>+8.1f}%{scatter * 100:>8.1f}%"
            if growth is not None and table is not cpu and growth > FLAT_LIMIT:
                failures.append(f"{name}: {title.split(',')[0]} grew by {growth * 100:+.1f} % after the warm-up")
            print(f"{name:<16}{cells}{shown}")
    print(f"  (mission 0 is the warm-up. trend: growth from mission 1 to {len(missions) - 1} on the least-squares "
          f"line, limit +{FLAT_LIMIT * 100:g} %;\n   spread: the largest distance of a mission from their median. "
          f"CPU per MOOS hour follows the machine's load (shown below):\n   a loaded machine runs fewer app "
          f"iterations per MOOS second; CPU per message published is the work-normalised figure)")
    print("\nthe long-lived processes over time (RSS MB / CPU % of one core), and the machine's load average")
    print(f"{'MOOS time':<12}" + "".join(f"{name:>18}" for name in LONG_LIVED) + f"{'load':>8}")
    for row in over_time(soak, LONG_LIVED):
        print(row)
    lost = {k: published[k] - logged.get(k, 0) for k in published if published[k] > logged.get(k, 0)}
    extra = {k: logged[k] - published.get(k, 0) for k in logged if logged[k] > published.get(k, 0)}
    print(f"\nalog lines: {lines} written in all; in the compared window ({WINDOW_MARGIN:g} s MOOS trimmed "
          f"at each end) {sum(logged.values())} logged of {sum(published.values())} published "
          f"({len(published)} variables)")
    print(f"lost: {sum(lost.values())}" + (f" {dict(sorted(lost.items())[:10])}" if lost else ""))
    print(f"logged but not seen by the counter: {sum(extra.values())}"
          + (f" {dict(sorted(extra.items())[:10])}" if extra else ""))
    if lost:
        failures.append(f"{sum(lost.values())} published messages are not in the alog")
    if mail_dropped:
        print(f"DB_MAIL_DROPPED: {mail_dropped}")
    logs = [soak.out / "db.log", soak.out / "logger.log"] + [m.log for m in missions if m.log]
    found = warnings_in(logs)
    print(f"\nwarnings and errors reported by the processes: {sum(found.values())}")
    for text, n in found.most_common(15):
        print(f"  {n:>5} x {text}")
    print("\nresult: " + ("OK" if not failures else "FAILED: " + "; ".join(failures)))
    return 1 if failures else 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--moos-hours", type=float, default=2.0, help="MOOS time to fly (default 2 h)")
    p.add_argument("--warp", type=float, default=20.0, help="MOOS time warp (default 20)")
    p.add_argument("--seed", type=int, default=1, help="simulator seed (default 1)")
    p.add_argument("--vary-seed", action="store_true", help="the next seed for each mission")
    p.add_argument("--deploy-wall", type=float, default=15.0,
                   help="wall seconds from the vehicle's start to its deployment (default 15)")
    p.add_argument("--sample", type=float, default=2.0, help="wall seconds between RSS/CPU samples")
    p.add_argument("--mission-timeout", type=float, default=600.0, help="wall seconds a mission may take")
    p.add_argument("--out", help="working folder (default: a new temporary folder)")
    return run(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
