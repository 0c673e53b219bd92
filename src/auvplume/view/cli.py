"""``auvplume view``: the operator's page, live from a MOOSDB or over a finished ``.alog``.

Live, it is an ordinary MOOS client (pymoos' API, ``uAuvplumeView``): it registers for every
variable, asks every app for its appcast (``APPCAST_REQ``) and hands the mail to the web server.
"""
from __future__ import annotations

import argparse
import asyncio
import subprocess
import sys
import threading
import time
import webbrowser
from pathlib import Path

from auvplume.moos.interface import read_param
from auvplume.moos.mission import ConfigError, MissionFile
from auvplume.view.server import ViewServer, bind, serve
from auvplume.ping360.units import SonarMount
from auvplume.view.state import MissionState, Timeline

PROG = "auvplume view"
CLIENT_NAME = "uAuvplumeView"
DEFAULT_HTTP_PORT = 8360
APPCAST_PERIOD = 2.0      # MOOS seconds between APPCAST_REQ posts (uMAC's cadence)
CONNECTION_POLL = 0.25    # seconds between looks at the connection (the page shows it)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description=(
        "Serve a web page showing the mission live: the sonar fan, the map (track, detections, "
        "survey and sample waypoints, PAH, pProbMapper's map), MODE and the mission flags, the "
        "apps' states and appcasts. With --alog, the same page over a finished log."))
    p.add_argument("mission", nargs="?", help="mission file (.moos): ServerHost/ServerPort, MOOSTimeWarp and "
                                              "pPlumeDetector's sonar mount")
    p.add_argument("--port", "--moos_port", type=int, help="MOOSDB port (default: ServerPort, else 9000)")
    p.add_argument("--moos-host", "--moos_host", help="MOOSDB host (default: ServerHost, else localhost)")
    p.add_argument("--http-port", type=int, default=DEFAULT_HTTP_PORT,
                   help="port of the page (default: %(default)s; 0 for any free port)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address the page is served on (default: %(default)s, this machine only; "
                        "0.0.0.0 shares it with the network)")
    p.add_argument("--alog", type=Path, help="show this finished log (with a time slider) instead of a MOOSDB")
    p.add_argument("--open", action="store_true", help="open the page in the default web browser")
    p.add_argument("--lifetime", type=float, help="stop after this many seconds")
    return p


def run_moos_client(server: ViewServer, host: str, port: int):
    """Connect as ``uAuvplumeView``; mail and connection changes go to ``server``. Only pymoos'
    own API is used, so this runs on the real pymoos too (``AUVPLUME_MOOS=pymoos``)."""
    from auvplume import moos as pymoos

    comms = pymoos.comms()
    comms.set_quiet(True)
    stop = threading.Event()
    request = f"node=all,app=all,duration={2 * APPCAST_PERIOD:g},key={CLIENT_NAME},thresh=any"

    def on_connect():
        comms.register("*", "*", 0.0)
        comms.notify("APPCAST_REQ", request)
        report(True)
        return True

    def on_mail():
        mail = []
        for msg in comms.fetch():
            if msg.is_binary():
                value = msg.binary_data()
            elif msg.is_double():
                value = msg.double()
            else:
                value = msg.string()
            # another community's mail (a vehicle's, on the shoreside) says whose, as pLogger's
            # MarkExternalCommunityMessages writes it: pSurveyPlanner@alpha
            community = msg.community()
            external = community and community != comms.get_community_name()
            mail.append((msg.key(), value, msg.time(), f"{msg.source()}@{community}" if external else msg.source()))
        server.post_mail(mail)
        return True

    reported = [False]
    lock = threading.Lock()

    def report(connected: bool) -> None:
        """Tell the page (and stderr) when the connection comes and goes."""
        with lock:
            if connected == reported[0]:
                return
            reported[0] = connected
        server.post_connected(connected)
        print(f"{PROG}: {'connected to' if connected else 'lost'} the MOOSDB at {host}:{port}",
              file=sys.stderr, flush=True)

    def watch():
        """Notice a lost connection (pymoos has no disconnect callback); keep the appcasts coming."""
        last_request = 0.0
        while not stop.wait(CONNECTION_POLL):
            connected = comms.is_connected()
            report(connected)
            if connected and time.monotonic() - last_request >= APPCAST_PERIOD / pymoos.get_moos_timewarp():
                last_request = time.monotonic()
                comms.notify("APPCAST_REQ", request)

    comms.set_on_connect_callback(on_connect)
    comms.set_on_mail_callback(on_mail)
    comms.run(host, port, CLIENT_NAME)
    threading.Thread(target=watch, name="connection and appcasts", daemon=True).start()

    def close():
        stop.set()
        comms.close(True)
    return close


def app_parameter(mission, app, name: str):
    """An app's parameter as the mission's ProcessConfig block sets it, else the app's default."""
    param = next(p for p in app.PARAMETERS if p.name == name)
    block = mission.process_config(app.NAME) if mission else None
    return read_param(block, param) if block else param.default


def sonar_setup(mission) -> SonarMount:
    from auvplume.apps.pPlumeDetector.app import PlumeDetector

    bow, clockwise, x, y = (app_parameter(mission, PlumeDetector, name) for name in (
        "sonar_bow_angle", "sonar_clockwise", "instrument_offset_x", "instrument_offset_y"))
    return SonarMount(bow, clockwise, x, y)


def survey_width(mission) -> float:
    """The side of the survey squares drawn on the map: pSurveyPlanner's survey_area_width."""
    from auvplume.apps.pSurveyPlanner.app import SurveyPlanner

    return app_parameter(mission, SurveyPlanner, "survey_area_width")


def load_timeline(alog: Path, sonar: SonarMount) -> Timeline:
    from auvplume.moos.alog import read_alog

    try:
        log = read_alog(alog)
    except OSError as err:  # one line naming the file, as replay and detect --alog say it
        raise ConfigError(f"cannot read {alog}: {err.strerror or err}") from None
    state = MissionState(sonar, map_dirs=(alog.parent, alog.parent.parent))
    return Timeline.from_entries(log.sorted_entries(), state)


def spawn(mission: Path, http_port: int = DEFAULT_HTTP_PORT, open_page: bool = True) -> subprocess.Popen:
    """``auvplume view mission --open`` beside another command (``auvplume demo --view``); it
    prints its URL on our output."""
    cmd = [sys.executable, "-m", "auvplume", "view", str(mission), "--http-port", str(http_port)]
    return subprocess.Popen(cmd + (["--open"] if open_page else []), stdin=subprocess.DEVNULL)


def serve_until_interrupted(view: subprocess.Popen) -> None:
    """Keep a spawned view up (the page keeps the mission's last state) until Ctrl-C, which
    reaches the view too (it is in our process group)."""
    if view.poll() is not None:
        return
    print(f"{PROG}: the page stays up; Ctrl-C to stop it", flush=True)
    try:
        view.wait()
    except KeyboardInterrupt:
        try:
            view.wait(10)
        except subprocess.TimeoutExpired:
            view.kill()


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    mission = None
    try:
        if args.mission:
            mission = MissionFile.load(args.mission)
        sonar = sonar_setup(mission)
        if args.alog:
            timeline = load_timeline(args.alog, sonar)
            server = ViewServer(timeline.state, f"log {args.alog}", timeline, survey_width(mission))
            moos_host = moos_port = None
        else:
            from auvplume import moos as pymoos

            if mission:
                pymoos.set_moos_timewarp(mission.time_warp)
            moos_host = args.moos_host or (mission.server_host if mission else "localhost")
            moos_port = args.port or (mission.server_port if mission else 9000)
            server = ViewServer(MissionState(sonar), f"MOOSDB {moos_host}:{moos_port}",
                                survey_width=survey_width(mission))
        sock = bind(args.host, args.http_port)
    except (ConfigError, OSError) as err:
        print(f"{PROG}: {err}", file=sys.stderr)
        return 2
    host, port = sock.getsockname()[:2]
    url = f"http://{'[' + host + ']' if ':' in host else host}:{port}/"
    close_client = None

    def started():
        nonlocal close_client
        where = "this machine only" if host in ("127.0.0.1", "::1") else f"every interface of {host}"
        print(f"{PROG}: serving {url} (bound to {host}: {where}); showing {server.source}", flush=True)
        if moos_port is not None:
            close_client = run_moos_client(server, moos_host, moos_port)
        if args.open:
            webbrowser.open(url)

    try:
        asyncio.run(serve(server, sock, args.lifetime, started))
    except KeyboardInterrupt:
        pass
    finally:
        if close_client is not None:
            close_client()
    return 0


if __name__ == "__main__":
    sys.exit(main())
