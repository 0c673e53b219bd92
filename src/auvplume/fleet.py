"""A fleet: a shoreside and N vehicles, each its own MOOS community, over pShare (missions/fleet).

``auvplume fleet [WARP] [--vehicles N] [--just_make]`` expands ``missions/fleet`` the way
MOOS-IvP's ``launch.sh`` does (a bare number is the time warp; ``-j``/``--just_make`` only writes
the ``targ_*`` files) and launches the shoreside and every vehicle, each under its own
``auvplume launch`` (pAntler), in MOOS-IvP's layout: shoreside MOOSDB 9000 and pShare 9200,
vehicle k MOOSDB 9000+k and pShare 9200+k. ``auvplume demo --vehicles N`` runs the same fleet on
free ports over the simulated field, deploys it from the shoreside (``DEPLOY_ALL``), prints per
vehicle what it does, and compares the time from DEPLOY to the first water sample with the
one-vehicle run's on the same field.

The search area is split into one box per vehicle along x (``search_boxes``); each vehicle starts
below its box's south-west corner (one vehicle: the simulated mission's 0,-20) and flies the
simulated mission's box-perimeter search over its own box: its map holds no readings from the
other boxes (a transit through a neighbour's box, downstream of the neighbour's seep, gave a
patchy-PAH fit 9.4 m off the vehicle's own seep in a two-seep field). A vehicle's confirmed plumes
reach the others' pSurveyPlanner as PEER_CONFIRMED_LIST: a plume a peer confirmed first is left
to it, and with more than one vehicle the first plume a vehicle confirms ends its search, so it
surveys and samples while the others finish their boxes (``auvplume.survey.PeerClaims``).
"""
from __future__ import annotations

import argparse
import math
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from auvplume.formats import PointSpecError, parse_node_report, parse_point_list, parse_waypoint_update
from auvplume.missions import MISSIONS_DIR
from auvplume.moos.launcher import free_port
from auvplume.moos.nsplug import preprocess

FLEET_DIR = MISSIONS_DIR / "fleet"
VEHICLE_NAMES = ("alpha", "bravo", "charlie", "delta", "echo", "foxtrot", "golf", "hotel")
COLORS = ("yellow", "dodger_blue", "orange", "green", "magenta", "white", "red", "cyan")
SHORE_PORT, SHORE_PSHARE = 9000, 9200          # MOOS-IvP's launch.sh: --mport=9000 --pshare=9200
SHORE_SLOTS = 3                                # per-vehicle route slots in shoreside.moos
DEFAULT_AREA = (0.0, 0.0, 140.0, 70.0)         # the simulated mission's search box (missions/sim)
START_Y = -20.0                                # the ship puts each vehicle in the water 20 m south of its box
SHORE_VARIABLES = ("NODE_REPORT", "MODE", "MISSION", "PLUME_DETECTOR_CONFIRMED_LIST", "SURVEY_UPDATES",
                   "FLUORESCENCE_WAYPOINTS", "SAMPLE_WAYPOINT_UNCERTAINTY", "WATER_SAMPLER_TRIGGER",
                   "PROC_WATCH_ALL_OK", "UVILUX_PAH_FLUORESCENCE", "PLUME_DETECTOR_NUM_SCANS")


@dataclass
class VehiclePlan:
    """One vehicle of the fleet: its community, ports, search box and start."""

    name: str
    moos_port: int
    pshare_port: int
    ping_port: int
    search_points: list[tuple[float, float]]
    start: tuple[float, float]
    color: str
    host: str = "localhost"     # where its pShare listens (its address on the fleet's network)

    @property
    def route(self) -> str:
        return f"{self.host}:{self.pshare_port}"


def search_boxes(area: tuple[float, float, float, float], n: int) -> list[list[tuple[float, float]]]:
    """The search area (x0, y0, x1, y1) cut into ``n`` boxes side by side along x, each as the
    simulated mission's search: its perimeter counter-clockwise from the south-west corner.

    >>> search_boxes((0, 0, 140, 70), 2)
    [[(0.0, 0.0), (70.0, 0.0), (70.0, 70.0), (0.0, 70.0)], [(70.0, 0.0), (140.0, 0.0), (140.0, 70.0), (70.0, 70.0)]]
    """
    x0, y0, x1, y1 = map(float, area)
    if n < 1 or not (x1 > x0 and y1 > y0):
        raise ValueError(f"need at least one vehicle and x1 > x0, y1 > y0 (got {n}, {area})")
    edges = [x0 + (x1 - x0) * k / n for k in range(n + 1)]
    return [[(a, y0), (b, y0), (b, y1), (a, y1)] for a, b in zip(edges, edges[1:])]


def points_text(points) -> str:
    return " : ".join(f"{x:g},{y:g}" for x, y in points)


def plan_fleet(n: int, area=DEFAULT_AREA, ports: str = "layout") -> list[VehiclePlan]:
    """The vehicles, on MOOS-IvP's ports (``layout``) or on free ones (``free``, for demos)."""
    if n > len(VEHICLE_NAMES):
        raise ValueError(f"at most {len(VEHICLE_NAMES)} vehicles")
    plans = []
    for k, box in enumerate(search_boxes(area, n), start=1):
        if ports == "layout":
            moos, pshare, ping = SHORE_PORT + k, SHORE_PSHARE + k, 12300 + k
        else:
            moos, pshare, ping = free_port(), free_udp_port(), free_udp_port()
        start = (box[0][0], START_Y)   # below its box's first corner: no transit through the others' boxes
        plans.append(VehiclePlan(VEHICLE_NAMES[k - 1], moos, pshare, ping, box, start, COLORS[k - 1]))
    return plans


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def vehicle_macros(plan: VehiclePlan, plans: list[VehiclePlan], shore_pshare: int, field_macros: dict,
                   shore_host: str = "localhost") -> dict:
    peers = [p.route for p in plans if p is not plan]
    macros = {**field_macros, "VNAME": plan.name, "MOOS_PORT": str(plan.moos_port),
              "PSHARE_PORT": str(plan.pshare_port), "PSHARE_HOST": plan.host, "PING_PORT": str(plan.ping_port),
              "SHORE_PSHARE": str(shore_pshare), "SHORE_HOST": shore_host, "SEARCH_POINTS": points_text(plan.search_points),
              "START_POS": f"{plan.start[0]:g},{plan.start[1]:g}", "COLOR": plan.color,
              "SURVEY_ON_CONFIRMATION": "true" if peers else "false", "SAMPLE_FROM": "survey" if peers else "all"}
    if peers:
        macros["PEER_ROUTES"] = "&".join(peers)
    return macros


def shore_macros(plans: list[VehiclePlan], shore_port: int, shore_pshare: int, field_macros: dict,
                 shore_host: str = "localhost") -> dict:
    if len(plans) > SHORE_SLOTS:
        print(f"auvplume fleet: shoreside.moos has per-vehicle routes for {SHORE_SLOTS} vehicles; "
              f"the others get the _ALL routes only", file=sys.stderr)
    macros = {**field_macros, "SHORE_PORT": str(shore_port), "SHORE_PSHARE": str(shore_pshare),
              "SHORE_LISTEN": shore_host, "VEHICLE_ROUTES": "&".join(p.route for p in plans)}
    for k, plan in enumerate(plans[:SHORE_SLOTS], start=1):
        macros |= {f"VNAME{k}": plan.name, f"UVNAME{k}": plan.name.upper(), f"ROUTE{k}": plan.route}
    return macros


def expand_fleet(out: Path, plans: list[VehiclePlan], field_macros: dict, shore_port: int = SHORE_PORT,
                 shore_pshare: int = SHORE_PSHARE, shore_host: str = "localhost") -> list[Path]:
    """Write targ_shoreside.moos and each vehicle's targ_<name>.moos/.bhv into ``out``; returns
    the .moos files, shoreside first. ``shore_host`` and each plan's ``host`` are where the
    pShares listen (localhost when every community runs on this computer)."""
    out.mkdir(parents=True, exist_ok=True)
    shore = out / "targ_shoreside.moos"
    shore.write_text(preprocess(FLEET_DIR / "shoreside.moos", shore_macros(plans, shore_port, shore_pshare,
                                                                           field_macros, shore_host)))
    missions = [shore]
    for plan in plans:
        macros = vehicle_macros(plan, plans, shore_pshare, field_macros, shore_host)
        moos = out / f"targ_{plan.name}.moos"
        moos.write_text(preprocess(FLEET_DIR / "vehicle.moos", macros))
        (out / f"targ_{plan.name}.bhv").write_text(preprocess(FLEET_DIR / "vehicle.bhv", macros))
        missions.append(moos)
    return missions


def launch(missions: list[Path], out: Path) -> list[subprocess.Popen]:
    """One ``auvplume launch`` per community (as launch.sh runs one pAntler each), logs in ``out``."""
    procs = []
    for mission in missions:
        log = open(out / f"launch_{mission.stem.removeprefix('targ_')}.log", "wb")
        procs.append(subprocess.Popen([sys.executable, "-m", "auvplume", "launch", str(mission), "--exit-with-parent"],
                                      cwd=out, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                      start_new_session=True))
        log.close()
    return procs


def tree_cpu_seconds(root: int) -> float:
    """CPU seconds (user + system) used so far by ``root`` and its descendants, from /proc: each
    live process's own time plus what its reaped children used."""
    parents: dict[int, int] = {}
    used: dict[int, float] = {}
    tick = os.sysconf("SC_CLK_TCK")
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rpartition(")")[2].split()
        except OSError:
            continue
        parents[int(entry.name)] = int(fields[1])
        used[int(entry.name)] = sum(int(v) for v in fields[11:15]) / tick
    tree, frontier = {root}, [root]
    while frontier:
        parent = frontier.pop()
        children = [pid for pid, ppid in parents.items() if ppid == parent and pid not in tree]
        tree.update(children)
        frontier += children
    return sum(used.get(pid, 0.0) for pid in tree)


def stop(procs: list[subprocess.Popen]) -> None:
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    for proc in procs:
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()


# --- following the fleet from the shoreside -----------------------------------------------------

@dataclass
class VehicleLog:
    """What the shoreside heard from one vehicle."""

    name: str
    modes: list[str] = field(default_factory=list)
    position: tuple[float, float] | None = None
    confirmed: str = ""
    survey: list[tuple[float, float]] = field(default_factory=list)
    sample: tuple[float, float] | None = None
    sample_radius: float | None = None
    first_sample_time: float | None = None
    complete: bool = False
    all_present: bool = False       # uProcessWatch: every process of its ANTLER block connected
    sensing: set = field(default_factory=set)   # which of the sonar and the fluorometer are heard

    @property
    def ready(self) -> bool:
        """Deployable: its processes up, its position known, both sensors flowing (the helm's
        watchdogs send home a vehicle deployed before they are)."""
        return self.all_present and self.position is not None and self.sensing == {"sonar", "fluorometer"}

    def phase(self) -> str:
        phases = [m.split(":")[1] if m.startswith("ACTIVE:") else m for m in self.modes]
        compact = [p for i, p in enumerate(phases) if i == 0 or p != phases[i - 1]]
        return " -> ".join(compact) or "none"


class ShoreWatch:
    """The demo's client on the shoreside MOOSDB: every vehicle's mail, told apart by the
    community pShare keeps, and the deploy."""

    def __init__(self, port: int, names: list[str], warp: float, quiet: bool):
        from auvplume import moos as pymoos

        self.pymoos = pymoos
        self.vehicles = {name: VehicleLog(name) for name in names}
        self.quiet = quiet
        self.deploy_time: float | None = None
        self.started = time.monotonic()
        pymoos.set_moos_timewarp(warp)
        self.comms = pymoos.comms()
        self.comms.set_quiet(True)
        self.comms.set_on_connect_callback(self._on_connect)
        self.comms.set_on_mail_callback(self._on_mail)
        self.comms.run("127.0.0.1", port, "uFleetWatch")

    def _on_connect(self) -> bool:
        for name in SHORE_VARIABLES:
            self.comms.register(name, 0)
        return True

    def say(self, vehicle: str, text: str) -> None:
        if not self.quiet:
            stamp = "" if self.deploy_time is None else f"t+{self.pymoos.time() - self.deploy_time:6.0f} s "
            print(f"  [{stamp}{vehicle:>7}] {text}", flush=True)

    def _on_mail(self) -> bool:
        for msg in self.comms.fetch():
            name = msg.name()
            vehicle = self.vehicles.get(msg.community())
            if name == "NODE_REPORT":
                try:
                    report = parse_node_report(msg.string())
                except PointSpecError:
                    continue
                vehicle = self.vehicles.get(report.name, vehicle)
                if vehicle is not None and report.x is not None:
                    vehicle.position = (report.x, report.y)
                continue
            if vehicle is None:
                continue
            value = f"{msg.double():g}" if msg.is_double() else msg.string()
            if name == "PROC_WATCH_ALL_OK":
                vehicle.all_present = value == "true"
            elif name == "UVILUX_PAH_FLUORESCENCE":
                vehicle.sensing.add("fluorometer")
            elif name == "PLUME_DETECTOR_NUM_SCANS":
                vehicle.sensing.add("sonar")
            elif name == "MODE" and (not vehicle.modes or vehicle.modes[-1] != value):
                vehicle.modes.append(value)
                self.say(vehicle.name, f"MODE = {value}")
            elif name == "PLUME_DETECTOR_CONFIRMED_LIST" and value and value != vehicle.confirmed:
                vehicle.confirmed = value
                self.say(vehicle.name, f"confirmed plumes: {value}")
            elif name == "SURVEY_UPDATES":
                vehicle.survey = _points(value)
                self.say(vehicle.name, f"survey waypoints: {value}")
            elif name == "FLUORESCENCE_WAYPOINTS":
                points = _points(value)
                vehicle.sample = points[0] if points else None
                self.say(vehicle.name, f"sample waypoint: {value}")
            elif name == "SAMPLE_WAYPOINT_UNCERTAINTY" and msg.is_double():
                vehicle.sample_radius = msg.double()
            elif name == "WATER_SAMPLER_TRIGGER" and msg.is_double() and msg.double() >= 1:
                if vehicle.first_sample_time is None:
                    vehicle.first_sample_time = msg.time()
                    self.say(vehicle.name, "water sampler triggered")
            elif name == "MISSION" and value == "complete" and not vehicle.complete:
                vehicle.complete = True
                self.say(vehicle.name, "MISSION = complete")
        return True

    def deploy(self) -> None:
        self.deploy_time = self.pymoos.time()
        self.comms.notify("MOOS_MANUAL_OVERRIDE_ALL", "false")
        self.comms.notify("DEPLOY_ALL", "true")
        self.say("shore", "DEPLOY_ALL = true, MOOS_MANUAL_OVERRIDE_ALL = false")

    def close(self) -> None:
        self.comms.close(True)


def _points(text: str) -> list[tuple[float, float]]:
    try:
        return parse_waypoint_update(text)
    except PointSpecError:
        return []


@dataclass
class FleetRun:
    vehicles: list[VehicleLog]
    deploy_time: float | None
    completed: bool
    wall_s: float
    out: Path
    cpu_s: dict[str, float] = field(default_factory=dict)   # community -> CPU seconds, whole run

    @property
    def first_sample_s(self) -> float | None:
        times = [v.first_sample_time for v in self.vehicles if v.first_sample_time is not None]
        return min(times) - self.deploy_time if times and self.deploy_time is not None else None

    def sample_errors(self, seeps: list[tuple[float, float]]) -> dict[int, float]:
        """Seep index -> the smallest distance to it of a sample waypoint it is the nearest seep of
        (the seeps sampled; a seep no waypoint is nearest to is missing)."""
        errors: dict[int, float] = {}
        for v in self.vehicles:
            if v.sample is not None:
                k = min(range(len(seeps)), key=lambda i: math.dist(v.sample, seeps[i]))
                errors[k] = min(errors.get(k, math.inf), math.dist(v.sample, seeps[k]))
        return errors


def run_fleet(n: int, out: Path, warp: float, field_macros: dict, timeout: float, quiet: bool,
              area=DEFAULT_AREA) -> FleetRun:
    """Expand, launch and deploy a fleet of ``n`` on free ports; follow it until every vehicle's
    MISSION = complete (or ``timeout`` wall seconds); stop it."""
    plans = plan_fleet(n, area, ports="free")
    shore_port, shore_pshare = free_port(), free_udp_port()
    out.mkdir(parents=True, exist_ok=True)
    (out / "logs").mkdir(exist_ok=True)
    macros = {**field_macros, "WARP": f"{warp:g}", "LOG_DIR": str(out / "logs")}
    missions = expand_fleet(out, plans, macros, shore_port, shore_pshare)
    if not quiet:
        print(f"auvplume demo: {n} vehicle(s) in {out}; shoreside MOOSDB 127.0.0.1:{shore_port}, "
              f"warp {warp:g}")
        for plan in plans:
            print(f"  {plan.name}: MOOSDB {plan.moos_port}, pShare {plan.pshare_port}, "
                  f"search box {points_text(plan.search_points)}")
    started = time.monotonic()
    procs = launch(missions, out)
    watch = ShoreWatch(shore_port, [p.name for p in plans], warp, quiet)
    completed = False
    cpu: dict[str, float] = {}
    try:
        deadline = started + timeout
        while time.monotonic() < deadline and all(p.poll() is None for p in procs):
            if watch.deploy_time is None and all(v.ready for v in watch.vehicles.values()):
                watch.deploy()
            if all(v.complete for v in watch.vehicles.values()):
                completed = True
                break
            time.sleep(0.2)
    finally:
        wall = time.monotonic() - started
        cpu = {name: tree_cpu_seconds(proc.pid) for name, proc in zip(["shoreside", *(p.name for p in plans)], procs)}
        watch.close()
        stop(procs)
    return FleetRun(list(watch.vehicles.values()), watch.deploy_time, completed, wall, out, cpu)


def describe(run: FleetRun, seeps: list[tuple[float, float]]) -> list[str]:
    lines = []
    for v in run.vehicles:
        lines.append(f"{v.name}: modes {v.phase()}; {'returned' if v.complete else 'NOT complete'}")
        if v.survey:
            lines.append(f"  survey waypoints: {points_text(v.survey)}")
        if v.sample is not None:
            error = min(math.dist(v.sample, s) for s in seeps)
            radius = f", 90 % within {v.sample_radius:.2f} m" if v.sample_radius is not None else ""
            lines.append(f"  sample waypoint {v.sample[0]:.1f},{v.sample[1]:.1f}: {error:.2f} m from the "
                         f"nearest seep{radius}")
        if v.first_sample_time is not None and run.deploy_time is not None:
            lines.append(f"  first sample {v.first_sample_time - run.deploy_time:.0f} s after DEPLOY")
    return lines


def demo(args) -> int:
    """``auvplume demo --vehicles N``: the one-vehicle fleet, then N, on the same field
    (``--define EXTRA_SEEPS="x,y : x,y"``: more seeps than ``--seep``'s)."""
    seep = tuple(float(v) for v in args.seep.split(","))
    field_macros = {"SEEP_X": f"{seep[0]:g}", "SEEP_Y": f"{seep[1]:g}", "SEED": str(args.seed),
                    "CURRENT": f"{args.current % 360:g}"}
    for item in args.define:
        name, _, value = item.partition("=")
        field_macros[name] = value
    try:
        seeps = [seep, *(parse_point_list(field_macros["EXTRA_SEEPS"]) if field_macros.get("EXTRA_SEEPS") else [])]
    except PointSpecError as err:
        print(f"auvplume demo: EXTRA_SEEPS: {err}", file=sys.stderr)
        return 2
    out = args.out.resolve()
    runs = {}
    counts = [args.vehicles] if args.vehicles == 1 or args.no_baseline else [1, args.vehicles]
    for n in counts:
        if not args.quiet:
            print(f"\n=== {n} vehicle(s) ===")
        runs[n] = run_fleet(n, out / f"fleet_{n}", args.warp, field_macros, args.timeout, args.quiet)
    print("\nauvplume demo: a fleet over pShare, simulated Scott Inlet field")
    print("=" * 62)
    print("true seeps:          " + " : ".join(f"{x:g},{y:g}" for x, y in seeps))
    for n, run in runs.items():
        print(f"\n{n} vehicle(s), wall time {run.wall_s:.0f} s at warp {args.warp:g} ({run.out}):")
        for line in describe(run, seeps):
            print("  " + line)
        print("  CPU over the run (cores): " + ", ".join(f"{name} {seconds / run.wall_s:.2f}"
                                                        for name, seconds in run.cpu_s.items()))
    first = {n: run.first_sample_s for n, run in runs.items()}
    print()
    for n, t in first.items():
        print(f"DEPLOY to first sample, {n} vehicle(s): " + (f"{t:.0f} s" if t is not None else "no sample"))
    if len(runs) == 2 and None not in first.values():
        print(f"ratio {args.vehicles} vehicles / 1 vehicle: {first[args.vehicles] / first[1]:.2f}")
    if len(seeps) > 1:
        for n, run in runs.items():
            print(f"seeps sampled, {n} vehicle(s): {len(run.sample_errors(seeps))} of {len(seeps)}")
    ok = all(run.completed for run in runs.values())
    if not ok:
        print("auvplume demo: not every vehicle completed its mission; see the launch_*.log files",
              file=sys.stderr)
    return 0 if ok else 1


# --- auvplume fleet (launch.sh) ----------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="auvplume fleet", description=(
        "Expand missions/fleet for a shoreside and N vehicles and launch each community (launch.sh's "
        "conventions: a bare number is the time warp; --just_make only writes the targ_ files)."))
    p.add_argument("warp", nargs="?", type=float, default=10.0, help="MOOS time warp (default 10)")
    p.add_argument("--vehicles", "-n", type=int, default=2, help="number of vehicles (default 2)")
    p.add_argument("--just_make", "-j", action="store_true", help="only write the targ_ files")
    p.add_argument("--out", type=Path, default=Path("."), help="folder for the targ_ files and logs")
    p.add_argument("--mport", type=int, default=SHORE_PORT, help="shoreside MOOSDB port (vehicle k: +k)")
    p.add_argument("--pshare", type=int, default=SHORE_PSHARE, help="shoreside pShare port (vehicle k: +k)")
    p.add_argument("--seep", default="70,8", help="simulated seep x,y (default 70,8)")
    p.add_argument("--area", default=",".join(f"{v:g}" for v in DEFAULT_AREA),
                   help="search area x0,y0,x1,y1, split between the vehicles along x")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        area = tuple(float(v) for v in args.area.split(","))
        seep = tuple(float(v) for v in args.seep.split(","))
        plans = plan_fleet(args.vehicles, area)
    except ValueError as err:
        print(f"auvplume fleet: {err}", file=sys.stderr)
        return 2
    offset = (args.mport - SHORE_PORT, args.pshare - SHORE_PSHARE)
    for plan in plans:
        plan.moos_port += offset[0]
        plan.pshare_port += offset[1]
    out = args.out.resolve()
    (out / "logs").mkdir(parents=True, exist_ok=True)
    macros = {"WARP": f"{args.warp:g}", "SEEP_X": f"{seep[0]:g}", "SEEP_Y": f"{seep[1]:g}",
              "LOG_DIR": str(out / "logs")}
    missions = expand_fleet(out, plans, macros, args.mport, args.pshare)
    for mission in missions:
        print(mission)
    if args.just_make:
        return 0
    procs = launch(missions, out)
    print(f"auvplume fleet: launched; deploy with DEPLOY_ALL = true and MOOS_MANUAL_OVERRIDE_ALL = false on "
          f"the shoreside (port {args.mport}); Ctrl-C stops every community")
    try:
        while all(p.poll() is None for p in procs):
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        stop(procs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
