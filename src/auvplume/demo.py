"""``auvplume demo``: the simulated Scott Inlet mission, end to end, on the embedded MOOS.

It expands ``missions/sim`` with nsplug macros into an output folder, launches it with
``auvplume launch`` under time warp, follows the mission's MODE live, stops everything when the
helm posts ``MISSION = complete``, then reads the pLogger .alog back and summarises: sonar
detections, survey waypoints, the sample waypoint and the true seep, ending with
``sample waypoint error: <metres> m``; and it draws the mission (``mission.png``).
"""
from __future__ import annotations

import argparse
import math
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from auvplume.formats import CONFIRMED_FIELDS, parse_cluster_list
from auvplume.missions import MISSIONS_DIR
from auvplume.moos.launcher import free_port
from auvplume.moos.nsplug import preprocess

SIM_DIR = MISSIONS_DIR / "sim"
OPREGION_MARGIN = 50.0          # m around the search waypoints: the surveys and bowties reach ~40 m out
HOME = (0.0, -20.0)             # plume_sim's start and RETURN_POINT
PHASE_VARIABLES = ("MODE", "MISSION", "PLUME_DETECTOR_NUM_CLUSTERS", "SURVEY_UPDATES",
                   "FLUORESCENCE_WAYPOINTS", "RETURN_REQ", "GEN_FLUOR_SURVEY_WAYPOINTS_CMD")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="auvplume demo",
        description="Run the simulated plume mission (Search -> Survey -> Sample) on the embedded "
                    "MOOS, then summarise it and draw it.")
    parser.add_argument("--out", type=Path, default=Path("auvplume_demo"),
                        help="output folder for the expanded mission, logs and picture (default: %(default)s)")
    parser.add_argument("--warp", type=float, default=10.0, help="MOOS time warp (default: %(default)s)")
    parser.add_argument("--seep", default="70,8", help="true seep position x,y in local metres (default: %(default)s)")
    parser.add_argument("--search-points", default="0,0 : 140,0 : 140,70 : 0,70",
                        help="search waypoints (default: %(default)s)")
    parser.add_argument("--no-sonar-target", action="store_true",
                        help="no bubble plume for the sonar: exercises the fluorescence-survey fallback")
    parser.add_argument("--no-fluorescence", action="store_true",
                        help="no PAH signal: the mission ends with RETURN_REQ")
    parser.add_argument("--current", type=float, default=90.0, metavar="DEG",
                        help="direction the simulated current flows to, degrees true: the PAH plume is "
                             "advected along it (default: %(default)s)")
    parser.add_argument("--plume", choices=("puffs", "steady"), default="puffs",
                        help="the simulated sea: 'puffs' (default) a time-varying, intermittent puff plume "
                             "read through a lagging fluorometer (sim/sea.py); 'steady' the estimator's own "
                             "steady plume (sim/fluorometer.py), for comparison")
    parser.add_argument("--fish-school", action="store_true",
                        help="a fish school crossing the search path (60 fish swimming north at 1 m/s "
                             "across x = 22 m): sonar clutter that must not be confirmed or surveyed")
    parser.add_argument("--seed", type=int, default=1, help="simulator seed (default: %(default)s)")
    parser.add_argument("--timeout", type=float, default=300.0,
                        help="give up after this many wall-clock seconds (default: %(default)s)")
    parser.add_argument("--define", action="append", default=[], metavar="MACRO=VALUE",
                        help="extra nsplug macro for the mission files (repeatable)")
    parser.add_argument("--quiet", action="store_true", help="print only the summary")
    parser.add_argument("--helm", choices=("auto", "standin", "real"), default="auto",
                        help="who flies the .bhv: 'real' runs MOOS-IvP's pHelmIvP + uSimMarine + pMarinePID "
                             "in place of uSimAUV (and the demo deploys it, as pBSDOverride would); "
                             "'auto' (default) does so when all three are on PATH")
    parser.add_argument("--view", action="store_true",
                        help="serve the live page (auvplume view) and open it; it stays up after the mission until Ctrl-C")
    parser.add_argument("--view-port", type=int, default=8360, help="the page's port with --view (default: %(default)s)")
    parser.add_argument("--vehicles", type=int, choices=(1, 2, 3), default=None,
                        help="a fleet over pShare (missions/fleet): a shoreside and N vehicles, each its own "
                             "community, splitting the search; the time from DEPLOY to the first sample is "
                             "compared with the one-vehicle fleet's on the same field (auvplume.fleet)")
    parser.add_argument("--no-baseline", action="store_true",
                        help="with --vehicles: do not run the one-vehicle fleet to compare with")
    return parser


def expand_mission(out: Path, defines: dict[str, str]) -> Path:
    """Write the nsplug-expanded mission and behaviours into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "logs").mkdir(exist_ok=True)
    moos = out / "targ_plume_sim.moos"
    moos.write_text(preprocess(SIM_DIR / "plume_sim.moos", defines))
    (out / "targ_plume_sim.bhv").write_text(preprocess(SIM_DIR / "plume_sim.bhv", defines))
    return moos


def op_region(search_points: str, margin: float = OPREGION_MARGIN) -> str:
    """The mission's BHV_OpRegion polygon: the box around the search waypoints and home, grown
    by ``margin`` (raises PointSpecError for bad points).

    >>> op_region("0,0 : 100,0", 10)
    '-10,-30 : 110,-30 : 110,10 : -10,10'
    """
    from auvplume.sim.waypoints import parse_points

    xs, ys = zip(*parse_points(search_points), HOME)
    x0, x1, y0, y1 = min(xs) - margin, max(xs) + margin, min(ys) - margin, max(ys) + margin
    return " : ".join(f"{x:g},{y:g}" for x, y in ((x0, y0), (x1, y0), (x1, y1), (x0, y1)))


@dataclass
class Summary:
    seep: tuple[float, float]
    track: list[tuple[float, float]] = field(default_factory=list)
    detections: list[tuple[float, float, float]] = field(default_factory=list)
    confirmed: list[tuple[float, float, float]] = field(default_factory=list)  # at the end of the search
    survey_waypoints: list[tuple[float, float]] = field(default_factory=list)
    survey_source: str = ""
    sample_waypoint: tuple[float, float] | None = None
    sample_uncertainty_m: float | None = None  # SAMPLE_WAYPOINT_UNCERTAINTY: the 90 % radius
    pah: list[tuple[float, float, float]] = field(default_factory=list)
    modes: list[str] = field(default_factory=list)
    return_requested_by: str = ""
    mission_complete: bool = False

    @property
    def sample_error_m(self) -> float | None:
        if self.sample_waypoint is None:
            return None
        return math.dist(self.sample_waypoint, self.seep)


def _points(polygon: str) -> list[tuple[float, float]]:
    from auvplume.formats import PointSpecError, parse_waypoint_update

    try:
        return parse_waypoint_update(polygon)
    except PointSpecError:
        return []


def summarise(alog_path: Path, seep: tuple[float, float]) -> Summary:
    """Read the mission's .alog into what the demo reports."""
    from auvplume.moos.alog import read_alog

    log = read_alog(alog_path, report=False)
    summary = Summary(seep)
    x = y = None
    search_active = False
    for entry in log.sorted_entries():
        name, value = entry.name, entry.value
        if name == "NAV_X":
            x = value
        elif name == "NAV_Y":
            y = value
            if x is not None:
                summary.track.append((x, y))
        elif name == "SEARCH_ACTIVE":
            search_active = value == "true"
        elif name == "PLUME_DETECTOR_CLUSTER_CENTERS_LIST" and value and search_active:
            detections, _ = parse_cluster_list(str(value))
            summary.detections += [(d.x, d.y, d.radius) for d in detections]
        elif name == "PLUME_DETECTOR_CONFIRMED_LIST" and search_active:
            summary.confirmed = [(d.x, d.y, d.radius) for d in parse_cluster_list(str(value), CONFIRMED_FIELDS)[0]]
        elif name == "SURVEY_UPDATES":
            summary.survey_waypoints = list(dict.fromkeys(_points(str(value))))
            summary.survey_source = entry.src
        elif name == "SAMPLE_WAYPOINT_UNCERTAINTY" and isinstance(value, float):
            summary.sample_uncertainty_m = value
        elif name == "FLUORESCENCE_WAYPOINTS":
            points = _points(str(value))
            summary.sample_waypoint = points[0] if points else None
        elif name == "UVILUX_PAH_FLUORESCENCE" and x is not None and y is not None:
            summary.pah.append((x, y, float(value)))
        elif name == "MODE" and (not summary.modes or summary.modes[-1] != value):
            summary.modes.append(str(value))
        elif name == "RETURN_REQ" and value == "true" and not summary.return_requested_by:
            summary.return_requested_by = entry.src
        elif name == "MISSION" and value == "complete":
            summary.mission_complete = True
    return summary


def report(summary: Summary, preamble: list[str] = ()) -> str:
    """The demo's summary; its last line is ``sample waypoint error: <metres> m``."""
    lines = ["", "auvplume demo: simulated Scott Inlet mission", "=" * 46, *preamble]
    phases = [m.split(":")[-1] for m in summary.modes if m.startswith("ACTIVE")]
    compact = [p for i, p in enumerate(phases) if i == 0 or p != phases[i - 1]]
    lines.append(f"modes flown:         {' -> '.join(compact) or 'none'}")
    lines.append(f"mission complete:    {'yes' if summary.mission_complete else 'NO'}")
    lines.append(f"track:               {len(summary.track)} nav fixes")
    if summary.detections:
        mx = sum(d[0] for d in summary.detections) / len(summary.detections)
        my = sum(d[1] for d in summary.detections) / len(summary.detections)
        lines.append(f"sonar detections:    {len(summary.detections)} clusters during search, "
                     f"mean at ({mx:.1f}, {my:.1f}) m")
    else:
        lines.append("sonar detections:    none during search")
    lines.append("confirmed plumes:    " + (" : ".join(f"{cx:.1f},{cy:.1f}" for cx, cy, _ in summary.confirmed)
                                          or "none") + " (during search)")
    if summary.survey_waypoints:
        points = " : ".join(f"{px:.1f},{py:.1f}" for px, py in summary.survey_waypoints)
        lines.append(f"survey waypoints:    {points}  (from {summary.survey_source})")
    else:
        lines.append("survey waypoints:    none")
    lines.append(f"PAH readings:        {len(summary.pah)}")
    if summary.return_requested_by and summary.sample_waypoint is None:
        lines.append(f"return requested by: {summary.return_requested_by}")
    lines.append(f"true seep:           {summary.seep[0]:.1f}, {summary.seep[1]:.1f}")
    if summary.sample_waypoint is not None:
        sx, sy = summary.sample_waypoint
        radius = summary.sample_uncertainty_m
        lines.append(f"sample waypoint:     {sx:.1f}, {sy:.1f}"
                     + (f"  (90 % within {radius:.2f} m)" if radius is not None else ""))
        lines.append(f"sample waypoint error: {summary.sample_error_m:.2f} m")
    else:
        lines.append("sample waypoint:     none")
        lines.append("sample waypoint error: n/a m")
    return "\n".join(lines)


def draw(summary: Summary, path: Path, survey_width: float, survey_height: float) -> None:
    """Track, detections, survey areas, PAH readings, sample point and truth, as a PNG."""
    import cv2
    import numpy as np

    xs = [p[0] for p in summary.track] + [summary.seep[0]]
    ys = [p[1] for p in summary.track] + [summary.seep[1]]
    for wx, wy in summary.survey_waypoints:
        xs += [wx - survey_width / 2, wx + survey_width / 2]
        ys += [wy - survey_height / 2, wy + survey_height / 2]
    x0, x1, y0, y1 = min(xs) - 15, max(xs) + 15, min(ys) - 15, max(ys) + 15
    scale = 900.0 / max(x1 - x0, y1 - y0)
    width, height = int((x1 - x0) * scale) + 1, int((y1 - y0) * scale) + 1 + 120
    image = np.full((height, width, 3), 255, np.uint8)

    def px(x, y):
        return int(round((x - x0) * scale)), int(round((y1 - y) * scale))

    if summary.pah:
        values = np.array([v for _, _, v in summary.pah])
        lo, hi = np.percentile(values, 5), max(np.percentile(values, 99.5), np.percentile(values, 5) + 1e-6)
        colours = cv2.applyColorMap(np.clip((values - lo) / (hi - lo) * 255, 0, 255).astype(np.uint8)[:, None],
                                    cv2.COLORMAP_VIRIDIS)[:, 0]
        for (x, y, _), colour in zip(summary.pah, colours):
            cv2.circle(image, px(x, y), 3, tuple(int(c) for c in colour), -1)
    if len(summary.track) > 1:
        cv2.polylines(image, [np.array([px(x, y) for x, y in summary.track], np.int32)], False, (90, 90, 90), 1,
                      cv2.LINE_AA)
    for wx, wy in summary.survey_waypoints:
        cv2.rectangle(image, px(wx - survey_width / 2, wy + survey_height / 2),
                      px(wx + survey_width / 2, wy - survey_height / 2), (200, 120, 0), 2)
    for cx, cy, r in summary.detections:
        cv2.circle(image, px(cx, cy), max(2, int(r * scale)), (0, 0, 220), 1, cv2.LINE_AA)
    cv2.drawMarker(image, px(*summary.seep), (0, 170, 255), cv2.MARKER_STAR, 22, 2)
    if summary.sample_waypoint is not None:
        cv2.drawMarker(image, px(*summary.sample_waypoint), (0, 160, 0), cv2.MARKER_TILTED_CROSS, 22, 3)
        if summary.sample_uncertainty_m is not None:  # the 90 % circle
            cv2.circle(image, px(*summary.sample_waypoint), max(3, int(summary.sample_uncertainty_m * scale)),
                       (0, 160, 0), 1, cv2.LINE_AA)
    legend = [("track", (90, 90, 90)), ("sonar detections", (0, 0, 220)), ("survey areas", (200, 120, 0)),
              ("PAH readings (low..high)", (84, 140, 33)), ("sample waypoint", (0, 160, 0)),
              ("true seep", (0, 170, 255))]
    top = height - 115
    for i, (text, colour) in enumerate(legend):
        y = top + 18 * i
        cv2.rectangle(image, (12, y - 10), (28, y + 2), colour, -1)
        cv2.putText(image, text, (36, y), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    if summary.sample_error_m is not None:
        cv2.putText(image, f"sample waypoint error: {summary.sample_error_m:.2f} m", (width // 2, top),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(image, "simulated Scott Inlet mission, local frame (north up)", (12, 22),
                cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    bar_m = 20.0
    x_end, y_bar = width - 20, top + 40
    cv2.line(image, (x_end - int(bar_m * scale), y_bar), (x_end, y_bar), (0, 0, 0), 2)
    cv2.putText(image, f"{bar_m:g} m", (x_end - int(bar_m * scale), y_bar - 8), cv2.FONT_HERSHEY_SIMPLEX,
                0.5, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.imwrite(str(path), image)


REAL_HELM = ("pHelmIvP", "uSimMarine", "pMarinePID")


def real_helm_available() -> bool:
    return all(shutil.which(program) for program in REAL_HELM)


def _watch(port: int, launch: subprocess.Popen, timeout: float, quiet: bool, deploy: bool = False,
           warp: float = 1.0) -> bool:
    """Follow MODE and the planners' outputs until MISSION = complete; True if it completed.
    With ``deploy``, post DEPLOY = true and MOOS_MANUAL_OVERRIDE = false once the helm has
    initialized DEPLOY = false (an ``initialize_`` line: posted once the helm is up and has its nav)."""
    from auvplume import moos as pymoos

    seen: dict[str, str] = {}
    done = False
    pymoos.set_moos_timewarp(warp)   # stamps in the community's warped time, as its apps post them
    comms = pymoos.comms()
    comms.set_quiet(quiet)

    def on_connect():
        for name in PHASE_VARIABLES + (("DEPLOY",) if deploy else ()):
            comms.register(name, 0)
        return True

    def on_mail():
        nonlocal done, deploy
        for msg in comms.fetch():
            value = f"{msg.double():g}" if msg.is_double() else msg.string()
            if seen.get(msg.key()) == value:
                continue
            seen[msg.key()] = value
            if not quiet:
                print(f"  [{time.strftime('%H:%M:%S')}] {msg.key()} = {value}", flush=True)
            if msg.key() == "MISSION" and value == "complete":
                done = True
            if deploy and msg.key() == "DEPLOY" and value == "false":  # the helm's initialize_ line
                # DEPLOY first: a helm that drives before it knows DEPLOY = true has no ACTIVE
                # mode for an iteration, and all-stops with NothingToDo
                comms.notify("DEPLOY", "true")
                comms.notify("MOOS_MANUAL_OVERRIDE", "false")
                deploy = False
        return True

    comms.set_on_connect_callback(on_connect)
    comms.set_on_mail_callback(on_mail)
    comms.run("127.0.0.1", port, "uDemoWatch")
    deadline = time.monotonic() + timeout
    try:
        while not done and time.monotonic() < deadline and launch.poll() is None:
            time.sleep(0.2)
    finally:
        comms.close(True)
    return done


class _UsageError(Exception):
    """A command line the demo cannot run (exit status 2, the message on stderr)."""


def _mission_defines(args, out: Path, moos_port: int, ping_port: int):
    """The nsplug macros of the simulated mission, the seep and whether the real helm flies."""
    try:
        seep = tuple(float(v) for v in args.seep.split(","))
        assert len(seep) == 2
    except (ValueError, AssertionError):
        raise _UsageError(f"--seep must be x,y, got {args.seep!r}") from None
    defines = {"MOOS_PORT": str(moos_port), "PING_PORT": str(ping_port), "WARP": f"{args.warp:g}",
               "SEEP_X": f"{seep[0]:g}", "SEEP_Y": f"{seep[1]:g}", "SEED": str(args.seed),
               "LOG_DIR": str(out / "logs"), "SEARCH_POINTS": args.search_points,
               "CURRENT": f"{args.current % 360:g}", "PLUME": args.plume}
    if args.no_sonar_target:
        defines["PLUME_DENSITY"] = "0"
    if args.no_fluorescence:
        defines["PAH_PEAK"] = "0"
    if args.fish_school:
        defines["FISH_SCHOOL_COUNT"] = "60"
    for item in args.define:
        name, eq, value = item.partition("=")
        if not eq:
            raise _UsageError(f"--define needs MACRO=VALUE, got {item!r}")
        defines[name] = value
    if "OPREGION" not in defines:
        from auvplume.sim.waypoints import PointSpecError

        try:
            defines["OPREGION"] = op_region(defines["SEARCH_POINTS"])
        except PointSpecError as error:
            raise _UsageError(f"--search-points: {error}") from None
    real_helm = args.helm == "real" or (args.helm == "auto" and real_helm_available())
    if real_helm:
        missing = [program for program in REAL_HELM if not shutil.which(program)]
        if missing:
            raise _UsageError(f"--helm real needs {', '.join(missing)} on PATH")
        defines["HELM"] = "real"
    return defines, seep, real_helm


def _fly(mission: Path, out: Path, args, moos_port: int, real_helm: bool):
    """Launch the mission and watch it to its end: (completed, wall seconds, the page's process)."""
    launch_log = open(out / "launch.log", "wb")
    started = time.monotonic()
    launch = subprocess.Popen([sys.executable, "-m", "auvplume", "launch", str(mission), "--exit-with-parent"], cwd=out,
                              stdout=launch_log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                              start_new_session=True)
    view = None
    if args.view:
        from auvplume.view import cli as view_cli

        view = view_cli.spawn(mission, args.view_port)
    try:
        completed = _watch(moos_port, launch, args.timeout, args.quiet, deploy=real_helm, warp=args.warp)
    finally:
        if launch.poll() is None:
            launch.send_signal(signal.SIGINT)
            try:
                launch.wait(20)
            except subprocess.TimeoutExpired:
                launch.kill()
        launch_log.close()
    return completed, time.monotonic() - started, view


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.vehicles is not None:
        from auvplume import fleet

        return fleet.demo(args)
    out = args.out.resolve()
    moos_port, ping_port = free_port(), free_port()
    try:
        defines, seep, real_helm = _mission_defines(args, out, moos_port, ping_port)
    except _UsageError as error:
        print(f"auvplume demo: {error}", file=sys.stderr)
        return 2
    if (out / "logs").exists():
        shutil.rmtree(out / "logs")
    mission = expand_mission(out, defines)
    if not args.quiet:
        print(f"auvplume demo: mission in {out}, MOOSDB on 127.0.0.1:{moos_port}, warp {args.warp:g}")
    completed, wall, view = _fly(mission, out, args, moos_port, real_helm)
    alogs = sorted((out / "logs").rglob("*.alog"))
    if not alogs:
        print(f"auvplume demo: no .alog was written; see {out / 'launch.log'}", file=sys.stderr)
        if view is not None:
            view.terminate()
        return 1
    summary = summarise(alogs[-1], seep)
    survey_width = float(defines.get("SURVEY_WIDTH", 40))
    draw(summary, out / "mission.png", survey_width, survey_width)
    helm = "pHelmIvP + uSimMarine + pMarinePID (MOOS-IvP)" if real_helm else "pHelmIvP (auvplume's stand-in) + uSimAUV"
    print(report(summary, [f"helm:                {helm}",
                           f"wall time:           {wall:.0f} s at warp {args.warp:g}",
                           f"log:                 {alogs[-1]}",
                           f"picture:             {out / 'mission.png'}"]))
    if view is not None:
        from auvplume.view import cli as view_cli

        view_cli.serve_until_interrupted(view)
    if not completed:
        print(f"auvplume demo: the mission did not complete within {args.timeout:g} s; "
              f"see {out / 'launch.log'}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
