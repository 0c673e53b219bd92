"""``auvplume db``: the MOOSDB program's command line (mission globals, options, limits in --help)."""
from __future__ import annotations

import argparse
import asyncio
import os
import sys

from auvplume.moos import codec
from auvplume.moos.database import (DEFAULT_MAX_PACKET, DEFAULT_PORT, HANDSHAKE_MAX_PACKET, MAX_FILTERS_PER_CLIENT,
                                    MAX_PENDING_CONNECTIONS, MAX_QUEUE_BYTES, MAX_QUEUE_MESSAGES, MOOSDB,
                                    SEND_STALL_TIMEOUT)
from auvplume.moos.server import Server


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="auvplume db", description=(
        "Run a MOOSDB that speaks MOOS V10 on the wire. Options given on the command line beat "
        "the mission file's ServerPort, Community, MOOSTimeWarp, ClientTimeout and MaxPacketSize."),
        epilog=(f"No client can stall or exhaust the DB: a name packet is at most {HANDSHAKE_MAX_PACKET} bytes "
                f"and at most {MAX_PENDING_CONNECTIONS} sockets may be in their handshake; mail waiting for a "
                f"client that does not read is capped at {MAX_QUEUE_BYTES} bytes or {MAX_QUEUE_MESSAGES} "
                f"messages (the oldest is dropped, reported on stderr and in DB_MAIL_DROPPED), and a client "
                f"that reads nothing for {SEND_STALL_TIMEOUT:g} s is disconnected; wildcard patterns are at "
                f"most {codec.MAX_PATTERN_LENGTH} characters, {MAX_FILTERS_PER_CLIENT} per client."))
    p.add_argument("mission", nargs="?", help="mission file (.moos) to read the globals from")
    p.add_argument("alias", nargs="?", help="MOOS name passed by a launcher (ignored)")
    p.add_argument("--port", "--moos_port", type=int, help=f"TCP port (default {DEFAULT_PORT}; 0 = any free port)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to bind (default 127.0.0.1; 0.0.0.0 for every interface, like MOOS)")
    p.add_argument("--community", "--moos_community", help="community name (default #1)")
    p.add_argument("--warp", "--moos_time_warp", type=float, help="MOOS time warp, 0 < W <= 400")
    p.add_argument("--timeout", "--moos_timeout", type=float,
                   help="drop a client after this many seconds of silence, or when a packet it began "
                        "has not arrived whole by then (default 5)")
    p.add_argument("--max-packet", type=int,
                   help=f"largest packet a client may send, bytes (default {DEFAULT_MAX_PACKET}, "
                        f"mission global MaxPacketSize); a client over it is dropped")
    p.add_argument("--response", default="",
                   help="consolidation periods, [client_glob:]milliseconds,... as for MOOSDB")
    p.add_argument("--lifetime", type=float, help="stop by itself after this many seconds")
    p.add_argument("--exit-with-parent", action="store_true",
                   help="stop by itself when the process that started it dies")
    p.add_argument("--quiet", action="store_true", help="do not print connects and disconnects")
    return p


def settings_from(args) -> dict:
    """Command line over mission file over defaults."""
    port, community, warp, timeout, max_packet = DEFAULT_PORT, "#1", 1.0, 5.0, DEFAULT_MAX_PACKET
    if args.mission:
        from auvplume.moos.mission import MissionFile

        mission = MissionFile.load(args.mission)
        port, community, warp = mission.server_port, mission.community, mission.time_warp

        def number(key, kind, default):
            text = mission.global_value(key)
            if text is None:
                return default
            try:
                return kind(text)
            except ValueError:
                raise ValueError(f"{key} = {text!r} is not a number ({args.mission})") from None

        timeout = number("ClientTimeout", float, timeout)
        max_packet = number("MaxPacketSize", int, max_packet)
    return {
        "port": port if args.port is None else args.port,
        "community": community if args.community is None else args.community,
        "warp": warp if args.warp is None else args.warp,
        "timeout": timeout if args.timeout is None else args.timeout,
        "max_packet": max_packet if args.max_packet is None else args.max_packet,
    }


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        settings = settings_from(args)
        if settings["timeout"] <= 0:
            raise ValueError(f"client timeout {settings['timeout']} must be > 0")
        db = MOOSDB(settings["community"], settings["warp"], settings["timeout"], args.response, args.quiet,
                    settings["max_packet"])
    except (ValueError, OSError) as err:
        print(f"auvplume db: {err}", file=sys.stderr)
        return 2
    server = Server(db, args.host, settings["port"])
    parent = os.getppid() if args.exit_with_parent else None
    try:
        asyncio.run(server.serve(args.lifetime, parent))
    except OSError as err:
        print(f"auvplume db: cannot listen on {args.host}:{settings['port']}: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
