"""Fault injection over the whole simulated mission (issue 22): does the vehicle always come home?

Each case is a full ``auvplume demo``-style flight of ``missions/sim`` (expanded as the demo
expands it, launched with ``auvplume launch``) with one fault injected once the mission reaches a
chosen phase: ``kill -9`` of each app in turn (without and with ``Restart = true`` on its Run
line), the MOOSDB killed and restarted, the sonar's UDP link cut and restored (a proxy between
iPing360Device and uSimPing360), the fluorometer silent (its simulator stopped) or sending NaN,
a nav fix 20 or 200 m off, pLogger's disk full (its log folder on a small tmpfs, filled at the
fault; needs root) and the wall clock stepped forward and back. The machine's clock is shared
with other people's processes, so it is never touched: every process of the mission reads its
wall clock through ``auvplume.moos.clock``, whose test hook (``AUVPLUME_CLOCK_OFFSET_FILE``,
set for the launch and so for all its children) adds the seconds a file holds; the step
rewrites the file, and every process sees its wall clock jump at once, as an NTP step of the
machine would look to them (the vehicle simulator's kinematics and front seat run on the
monotonic clock, as a vehicle's own computer would not be stepped with the payload's).

For each case it prints how the mission ended, judged from what an independent client (not
the mission's logger) saw:

* ``complete``: the sample was taken and the vehicle came home (``MISSION = complete``);
* ``RETURN (why)``: the vehicle came home without sampling, because a safety net said so
  (``RETURN_REASON``) or pProbMapper found no sample waypoint (``RETURN_REQ`` from it);
* ``abort (why)``: the vehicle's front seat aborted (``VEHICLE_ABORT``: the helm in control went
  silent; it surfaces and stops where it is), as the mission's README documents;
* ``handback (nav_lost)``: the position source (the vehicle simulator) was gone for
  ``NAV_LOST_GRACE`` and the helm handed control back to the vehicle (``MOOS_MANUAL_OVERRIDE =
  true``), as the README documents;
* ``other (what)``: anything else: no safe end in time, an OpRegion breach.

and, per case, the wall and MOOS seconds from the fault to the safe end, the lines the logger
lost from before the fault (what the client received before the fault that no .alog of the
mission holds), the sample waypoint's error when a sample was taken, whether the track stayed in
the OpRegion, and the warnings raised (the launcher's, uProcessWatch's, the safety nets').

    nice -n 5 python benchmarks/faults.py                 # every case, one after the other (~60 min)
    nice -n 5 python benchmarks/faults.py --cases kill-pProbMapper fluorometer-silent

It exits 1 unless every case ends in ``complete``, ``RETURN``, ``abort`` or ``handback`` with the
whole track inside the OpRegion and no line lost. The cases run sequentially on purpose: each flight takes both cores' share for a minute.
"""
from __future__ import annotations

import argparse
import bisect
import math
import os
import re
import select
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from auvplume.demo import expand_mission, op_region
from auvplume.moos.alog import read_alog
from auvplume.moos.clock import OFFSET_FILE_VARIABLE
from auvplume.moos.launcher import free_port
from auvplume.sim.helm import polygon_contains
from auvplume.sim.waypoints import parse_point_list, parse_update_points
from auvplume.testing import Watcher

SEEP = (70.0, 8.0)
APPS = ("pLogger", "pHelmIvP", "uSimAUV", "uSimUviLux", "uSimPing360", "iPing360Device", "pPlumeDetector",
        "pSurveyPlanner", "pProbMapper", "uProcessWatch")
WATCHED = ("MODE", "MISSION", "RETURN_REQ", "RETURN_REASON", "SAMPLE_COMPLETE", "FLUORESCENCE_WAYPOINTS",
           "SONAR_LOST", "FLUOR_LOST", "OPREGION_BREACH", "BHV_ERROR", "PROC_WATCH_EVENT", "IVPHELM_ALLSTOP",
           "VEHICLE_ABORT", "MOOS_MANUAL_OVERRIDE")
# what the lost-line count compares with the logs: frequent variables from several writers
CHECKED = ("NAV_X", "NAV_Y", "NAV_DEPTH", "UVILUX_PAH_FLUORESCENCE", "SONAR_TRANSMIT_ANGLE_GRADS",
           "PLUME_DETECTOR_NUM_SCANS", "MODE", "PROC_WATCH_SUMMARY")
TMPFS_SIZE = "64m"
CLOCK_FILE = "clock_offset"     # the seconds the mission's wall clock is stepped by
CLOCK_STEP = 5.0           # wall s (50 MOOS s at warp 10): an NTP step, far beyond any slew
VEHICLE_GONE = 30.0        # wall s without a nav fix after the fault: the flight is over


@dataclass
class Case:
    name: str
    phase: str                          # inject when MODE first contains this
    kind: str                           # kill | db | sonar-cut | fluor-silent | fluor-nan | nav-jump | disk-full | clock
    app: str = ""
    restart: bool = False
    delay: float = 3.0                  # wall s after the phase begins
    amount: float = 0.0                 # nav jump, m; sonar cut, wall s; clock step, wall s


def all_cases() -> list[Case]:
    cases = [Case(f"kill-{app}", "SURVEY", "kill", app) for app in APPS]
    cases += [Case(f"kill-{app}-restart", "SURVEY", "kill", app, restart=True) for app in APPS]
    cases += [Case("MOOSDB-killed-restarted", "SURVEY", "db", "MOOSDB", restart=True),
              Case("sonar-link-cut-30s", "SEARCH", "sonar-cut", delay=1.0, amount=30.0),
              Case("fluorometer-silent", "SURVEY", "fluor-silent", "uSimUviLux"),
              Case("fluorometer-nan", "SURVEY", "fluor-nan", "uSimUviLux"),
              Case("nav-jump-20m", "SURVEY", "nav-jump", amount=20.0),
              Case("nav-jump-200m", "SURVEY", "nav-jump", amount=200.0),
              Case("disk-full-pLogger", "SURVEY", "disk-full", "pLogger"),
              Case("wall-clock-step-forward", "SURVEY", "clock", amount=CLOCK_STEP),
              Case("wall-clock-step-back", "SURVEY", "clock", amount=-CLOCK_STEP)]
    return cases


@dataclass
class Result:
    case: Case
    outcome: str = "other (not run)"
    safe: bool = False
    to_safe_wall: float | None = None
    to_safe_moos: float | None = None
    lost: int | None = None
    checked: int = 0
    sample_error: float | None = None
    in_region: bool | None = None
    warnings: list[str] = field(default_factory=list)
    wall: float = 0.0


# -- the mission's files ----------------------------------------------------------------------

def add_run_option(text: str, app: str, option: str) -> str:
    """``Run = APP @ ...`` gets ``, option`` (the launcher's per-app restart)."""
    pattern = re.compile(rf"^(\s*Run\s*=\s*{re.escape(app)}\s*@[^\n~]*?)(\s*(~[^\n]*)?)$", re.MULTILINE)
    new, count = pattern.subn(lambda m: f"{m.group(1)}, {option}{m.group(2)}", text, count=1)
    if count != 1:
        raise ValueError(f"no Run line for {app}")
    return new


def set_in_block(text: str, block: str, key: str, value: str) -> str:
    """Set ``key = value`` inside ``ProcessConfig = block``."""
    start = text.index(f"ProcessConfig = {block}")
    end = text.index("}", start)
    body = re.sub(rf"^(\s*{key}\s*=).*$", rf"\g<1> {value}", text[start:end], count=1, flags=re.MULTILINE)
    return text[:start] + body + text[end:]


# -- the fault injectors ----------------------------------------------------------------------

class UdpLink:
    """A UDP relay between iPing360Device and the simulated sonar that can be cut."""

    def __init__(self, target_port: int):
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.port = self.front.getsockname()[1]
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        self.target = ("127.0.0.1", target_port)
        self.client = None
        self.cut = False
        self.dropped = 0
        self._stop = False
        self.thread = threading.Thread(target=self._relay, daemon=True)
        self.thread.start()

    def _relay(self) -> None:
        while not self._stop:
            ready, _, _ = select.select([self.front, self.back], [], [], 0.2)
            for sock in ready:
                data, address = sock.recvfrom(65536)
                if self.cut:
                    self.dropped += 1
                elif sock is self.front:
                    self.client = address
                    self.back.sendto(data, self.target)
                elif self.client is not None:
                    self.front.sendto(data, self.client)

    def close(self) -> None:
        self._stop = True
        self.thread.join(2)
        self.front.close()
        self.back.close()


class Monitor:
    """An independent MOOS client recording what the mission publishes, with the wall time it
    arrived; it reconnects when the DB goes away (the DB restart case)."""

    def __init__(self, port: int, warp: float):
        self.port, self.warp = port, warp
        self.received: list[tuple[float, object]] = []      # (wall time, Message)
        self.last_nav = time.monotonic()                     # when a NAV_X last came
        self.watcher: Watcher | None = None
        self._seen = 0
        self._stop = False
        self.lock = threading.Lock()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self._stop:
            if self.watcher is None or not self.watcher.connected:
                try:
                    self.watcher = Watcher(self.port, WATCHED + CHECKED, name="uFaultWatch", warp=self.warp,
                                           timeout=1.0)
                    self._seen = 0
                except OSError:
                    time.sleep(0.3)
                    continue
            new = self.watcher.mail[self._seen:]      # appended to only: a slice is safe
            now = time.monotonic()
            with self.lock:
                self.received += [(now, m) for m in new]
            if any(m.key == "NAV_X" for m in new):
                self.last_nav = now
            self._seen += len(new)
            time.sleep(0.05)

    def values(self, name: str) -> list[tuple[float, object]]:
        with self.lock:
            return [(t, m) for t, m in self.received if m.key == name]

    def first(self, name: str, predicate) -> tuple[float, object] | None:
        return next(((t, m) for t, m in self.values(name) if predicate(m)), None)

    def notify(self, name: str, value, stamp: float | None = None) -> None:
        if self.watcher is not None and self.watcher.connected:
            self.watcher.notify(name, value, time=stamp)

    def close(self) -> None:
        self._stop = True
        self.thread.join(2)
        if self.watcher is not None:
            self.watcher.close()


def child_pid(launch_log: Path, app: str) -> int | None:
    """The latest pid the launcher printed for APP (it changes with each restart)."""
    found = re.findall(rf"\[(\d+)\] Process: {re.escape(app)} ~ \S+ launched", launch_log.read_text(errors="replace"))
    return int(found[-1]) if found else None


def fill_disk(folder: Path) -> None:
    """Write a filler file until the file system holding ``folder`` is full."""
    fd = os.open(folder / "filler", os.O_WRONLY | os.O_CREAT)
    try:
        for size in (1 << 20, 4096, 1):
            try:
                while os.write(fd, b"\0" * size):
                    pass
            except OSError:
                continue
    finally:
        os.close(fd)


# -- one flight -----------------------------------------------------------------------------

def fly(case: Case, root: Path, warp: float, search_points: str, timeout: float, quiet: bool) -> Result:
    result = Result(case)
    out = root / case.name
    moos_port, sim_port = free_port(), free_port()
    defines = {"MOOS_PORT": str(moos_port), "PING_PORT": str(sim_port), "WARP": f"{warp:g}",
               "SEEP_X": f"{SEEP[0]:g}", "SEEP_Y": f"{SEEP[1]:g}", "SEED": "1", "LOG_DIR": str(out / "logs"),
               "SEARCH_POINTS": search_points, "OPREGION": op_region(search_points)}
    if (out / "logs").exists():
        subprocess.run(["rm", "-rf", str(out / "logs")], check=True)
    mission = expand_mission(out, defines)
    text = mission.read_text()
    link = mount = None
    if case.restart:
        text = add_run_option(text, case.app, "Restart = true")
    if case.kind == "sonar-cut":
        link = UdpLink(sim_port)
        text = set_in_block(text, "iPing360Device", "udp_port", str(link.port))
    if case.kind == "disk-full":
        mount = out / "tmpfs"
        mount.mkdir(exist_ok=True)
        subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={TMPFS_SIZE}", "tmpfs", str(mount)], check=True)
        text = set_in_block(text, "pLogger", "PATH", str(mount))
    mission.write_text(text)
    polygon = parse_point_list(defines["OPREGION"])
    launch_log = out / "launch.log"
    env = dict(os.environ)
    if case.kind == "clock":
        (out / CLOCK_FILE).write_text("0\n")
        env[OFFSET_FILE_VARIABLE] = str(out / CLOCK_FILE)
    started = time.monotonic()
    with open(launch_log, "wb") as log:
        launch = subprocess.Popen([sys.executable, "-m", "auvplume", "launch", str(mission), "--exit-with-parent"],
                                  cwd=out, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                  start_new_session=True, env=env)
    monitor = Monitor(moos_port, warp)
    stopped: list[int] = []
    fault_wall = fault_moos = None
    nan_until = None
    try:
        deadline = started + timeout
        while time.monotonic() < deadline and launch.poll() is None:
            time.sleep(0.1)
            if fault_wall is not None and safe_end(monitor) is not None:
                time.sleep(2.0)  # the logger writes its last lines
                break
            if fault_wall is None:
                begun = monitor.first("MODE", lambda m: case.phase in m.text)
                if begun and time.monotonic() - begun[0] >= case.delay:
                    fault_wall = time.monotonic()
                    fault_moos = monitor.watcher.moos_time() if monitor.watcher else None
                    nan_until = inject(case, out, launch_log, monitor, link, stopped, quiet)
            elif time.monotonic() - max(fault_wall, monitor.last_nav) > VEHICLE_GONE:
                break  # nothing flies the vehicle any more: no end can come
            elif link is not None and link.cut and time.monotonic() - fault_wall >= case.amount:
                link.cut = False
                say(quiet, f"  {case.name}: sonar link restored ({link.dropped} datagrams dropped)")
            if nan_until is not None and time.monotonic() < nan_until and monitor.watcher is not None:
                monitor.notify("UVILUX_PAH_FLUORESCENCE", float("nan"))
                monitor.notify("UVILUX_PAH_QUALITY_FLAG", 0.0)
    finally:
        for pid in stopped:
            _kill(pid, signal.SIGCONT)
        if launch.poll() is None:
            os.killpg(launch.pid, signal.SIGINT)
            try:
                launch.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(launch.pid, signal.SIGKILL)
                launch.wait()
        monitor.close()
        if link is not None:
            link.close()
    result.wall = time.monotonic() - started
    judge(result, monitor, out, mount, fault_wall, fault_moos, polygon, launch_log)
    if mount is not None:
        subprocess.run(["umount", str(mount)], check=False)
    return result


def inject(case: Case, out: Path, launch_log: Path, monitor: Monitor, link, stopped: list[int], quiet: bool):
    """Inject the fault; returns until when (monotonic) to post NaN readings, if that case."""
    say(quiet, f"  {case.name}: injecting at {case.phase}")
    if case.kind in ("kill", "db"):
        pid = child_pid(launch_log, case.app)
        if pid is not None:
            _kill(pid, signal.SIGKILL)
    elif case.kind == "sonar-cut":
        link.cut = True
    elif case.kind in ("fluor-silent", "fluor-nan"):
        pid = child_pid(launch_log, case.app)
        if pid is not None:
            _kill(pid, signal.SIGSTOP)
            stopped.append(pid)
        if case.kind == "fluor-nan":
            return time.monotonic() + 1e9
    elif case.kind == "nav-jump":
        nav = {name: monitor.values(name)[-1][1].double for name in ("NAV_X", "NAV_Y")}
        stamp = monitor.watcher.moos_time()
        monitor.notify("NAV_X", nav["NAV_X"] + case.amount, stamp)
        monitor.notify("NAV_Y", nav["NAV_Y"], stamp)
    elif case.kind == "disk-full":
        fill_disk(out / "tmpfs")
    elif case.kind == "clock":
        (out / CLOCK_FILE).write_text(f"{case.amount:g}\n")
    return None


def _kill(pid: int, sig: int) -> None:
    try:
        os.kill(pid, sig)
    except ProcessLookupError:
        pass


def safe_end(monitor: Monitor) -> tuple[str, tuple[float, object]] | None:
    """The first deliberate end the mission documents: (kind, (wall time, message)), or None."""
    ends = []
    done = monitor.first("MISSION", lambda m: m.text == "complete")
    if done:
        ends.append(("done", done))
    abort = monitor.first("VEHICLE_ABORT", lambda m: bool(m.text))
    if abort:
        ends.append(("abort", abort))
    nav_lost = monitor.first("RETURN_REASON", lambda m: m.text == "nav_lost")
    if nav_lost:
        handback = monitor.first("MOOS_MANUAL_OVERRIDE", lambda m: m.text == "true" and m.time >= nav_lost[1].time)
        if handback:
            ends.append(("handback", handback))
    return min(ends, key=lambda end: end[1][0]) if ends else None


def judge(result: Result, monitor: Monitor, out: Path, mount: Path | None, fault_wall, fault_moos, polygon,
          launch_log: Path) -> None:
    case = result.case
    end = safe_end(monitor)
    kind, done = end if end else (None, None)
    sampled = monitor.first("SAMPLE_COMPLETE", lambda m: m.text == "true")
    reasons = [m.text for _, m in monitor.values("RETURN_REASON")]
    return_req = monitor.first("RETURN_REQ", lambda m: m.text == "true")
    breach = monitor.values("OPREGION_BREACH")
    halted = monitor.first("IVPHELM_ALLSTOP", lambda m: m.text == "BehaviorError")
    if fault_wall is None:
        result.outcome = "other (the phase was never reached)"
    elif breach:
        result.outcome = f"other (OpRegion breach: {breach[0][1].text})"
    elif halted:
        result.outcome = "other (the helm halted: BehaviorError)"
    elif done is None:
        result.outcome = "other (no safe end in time)"
    elif kind == "abort":
        result.outcome = f"abort ({done[1].text})"
    elif kind == "handback":
        result.outcome = "handback (nav_lost)"
    elif sampled is not None and not reasons:
        result.outcome = "complete"
    else:
        why = reasons[-1] if reasons else (f"RETURN_REQ from {return_req[1].source}" if return_req else "?")
        result.outcome = f"RETURN ({why})"
    if done is not None and fault_wall is not None:
        result.to_safe_wall = done[0] - fault_wall
        if fault_moos is not None:
            result.to_safe_moos = done[1].time - fault_moos
    if sampled is not None:
        waypoints = monitor.values("FLUORESCENCE_WAYPOINTS")
        if waypoints:
            points = parse_update_points(waypoints[-1][1].text)
            result.sample_error = math.dist(points[0], SEEP) if points else None
    xs = [m.double for _, m in monitor.values("NAV_X") if m.source != "uFaultWatch"]
    ys = [m.double for _, m in monitor.values("NAV_Y") if m.source != "uFaultWatch"]
    result.in_region = all(polygon_contains(polygon, x, y)[0] for x, y in zip(xs, ys)) if xs else None
    if fault_wall is not None:
        result.lost, result.checked = lost_lines(monitor, out, mount, fault_wall)
    result.warnings = warnings(monitor, launch_log)
    result.safe = kind is not None and not result.outcome.startswith("other") and \
        result.in_region is not False and result.lost == 0


def lost_lines(monitor: Monitor, out: Path, mount: Path | None, fault_wall: float) -> tuple[int, int]:
    """Messages the monitor got before the fault (from the mission, on CHECKED variables) that no
    .alog of the mission holds (same name, stamp within 2 ms)."""
    logged: dict[str, list[float]] = {}
    for folder in filter(None, (out / "logs", mount)):
        for alog in folder.rglob("*.alog"):
            log = read_alog(alog, report=False)
            start = log.logstart or 0.0
            for entry in log.entries:
                if entry.name in CHECKED:
                    logged.setdefault(entry.name, []).append(start + entry.time)
    for times in logged.values():
        times.sort()
    lost = checked = 0
    for wall, m in list(monitor.received):
        if wall >= fault_wall or m.key not in CHECKED or m.source == "uFaultWatch":
            continue
        checked += 1
        times = logged.get(m.key, [])
        i = bisect.bisect_left(times, m.time - 0.002)
        if not (i < len(times) and times[i] <= m.time + 0.002):
            lost += 1
    return lost, checked


def warnings(monitor: Monitor, launch_log: Path) -> list[str]:
    found = []
    text = launch_log.read_text(errors="replace")
    found += [f"launch: {m}" for m in re.findall(r"Process: (\S+ ~ \S+ has quit[^\n]*)", text)]
    found += [f"launch: restarted {m}" for m in re.findall(r"restarting (\S+) ~", text)]
    found += [f"uProcessWatch: {m.text}" for _, m in monitor.values("PROC_WATCH_EVENT")
              if "missing" in m.text or "Resurrected" in m.text]
    for name in ("SONAR_LOST", "FLUOR_LOST"):
        if monitor.first(name, lambda m: m.text == "true"):
            found.append(f"{name} = true")
    found += [f"BHV_ERROR = {m.text}" for _, m in monitor.values("BHV_ERROR")][:3]
    return found


# -- the table --------------------------------------------------------------------------------

def say(quiet: bool, text: str) -> None:
    if not quiet:
        print(text, flush=True)


def fmt(value, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def table(results: list[Result]) -> str:
    head = (f"{'case':28} {'outcome':38} {'safe end s (wall/MOOS)':>22} {'lost/checked':>13} "
            f"{'sample err m':>12} {'in OpRegion':>11}  warnings")
    lines = [head, "-" * len(head)]
    for r in results:
        safe_end = f"{fmt(r.to_safe_wall, '.0f')}/{fmt(r.to_safe_moos, '.0f')}"
        lost = f"{fmt(r.lost, 'd')}/{r.checked}"
        region = "-" if r.in_region is None else ("yes" if r.in_region else "NO")
        lines.append(f"{r.case.name:28} {r.outcome:38} {safe_end:>22} {lost:>13} {fmt(r.sample_error, '.2f'):>12} "
                     f"{region:>11}  {'; '.join(r.warnings) or '-'}")
    return "\n".join(lines)


def main(argv=None) -> int:
    cases = all_cases()
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cases", nargs="*", help=f"which cases (default all): {' '.join(c.name for c in cases)}")
    p.add_argument("--warp", type=float, default=10.0)
    p.add_argument("--search-points", default="0,0 : 140,0 : 140,70 : 0,70",
                   help="the search waypoints (the demo's by default)")
    p.add_argument("--timeout", type=float, default=400.0, help="wall s per flight before it counts as 'other'")
    p.add_argument("--out", type=Path, default=Path(tempfile.gettempdir()) / "auvplume_faults")
    p.add_argument("--budget", type=float, default=math.inf,
                   help="wall s after which no further case is started (they are listed as not run)")
    p.add_argument("--quiet", action="store_true")
    args = p.parse_args(argv)
    if args.cases:
        unknown = set(args.cases) - {c.name for c in cases}
        if unknown:
            p.error(f"unknown cases: {', '.join(sorted(unknown))}")
        by_name = {c.name: c for c in cases}
        cases = [by_name[name] for name in dict.fromkeys(args.cases)]      # in the order given
    if os.nice(0) < 5:
        os.nice(5 - os.nice(0))      # the CPU is shared: never above nice 5
    results = []
    begun = time.monotonic()
    for case in cases:
        if case.kind == "disk-full" and os.geteuid() != 0:
            results.append(Result(case, outcome="skipped (needs root for the tmpfs)", safe=True))
            continue
        if time.monotonic() - begun > args.budget:
            results.append(Result(case, outcome="not run (over --budget)"))
            continue
        say(args.quiet, f"{case.name} ...")
        try:
            result = fly(case, args.out, args.warp, args.search_points, args.timeout, args.quiet)
        except Exception as error:  # a harness failure is that case's result, not the run's end
            result = Result(case, outcome=f"other (harness error: {type(error).__name__}: {error})")
        results.append(result)
        say(args.quiet, table([result]).splitlines()[-1])
    print(table(results))
    unsafe = [r.case.name for r in results if not r.safe]
    print(f"\n{len(results) - len(unsafe)} of {len(results)} cases ended safely"
          + (f"; not: {', '.join(unsafe)}" if unsafe else ""))
    return 1 if unsafe else 0


if __name__ == "__main__":
    sys.exit(main())
