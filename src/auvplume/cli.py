"""The ``auvplume`` command: one entry point, one module per subcommand.

Each subcommand module exposes ``main(argv) -> int`` with its own argparse parser, so
``auvplume db --help`` is answered by the MOOSDB module itself. Modules are imported lazily so
that ``auvplume replay`` does not pay for OpenCV and scikit-learn.
"""
from __future__ import annotations

import importlib
import sys

SUBCOMMANDS = {
    "db": ("auvplume.moos.moosdb", "run the MOOSDB (embedded, wire-compatible with MOOS V10)"),
    "launch": ("auvplume.moos.launcher", "launch a mission's Antler block (pAntler)"),
    "nsplug": ("auvplume.moos.nsplug", "expand a mission template: nsplug in.moos out.moos -f KEY=VAL ..."),
    "log": ("auvplume.moos.logger", "log a community to .alog/.blog (pLogger)"),
    "share": ("auvplume.moos.share", "share variables between MOOS communities over UDP (pShare)"),
    "replay": ("auvplume.moos.player", "publish an .alog back into a MOOSDB (uPlayback, headless)"),
    "detect": ("auvplume.detection.offline", "run the plume detector over a Ping360 log or a mission .alog"),
    "ping360": ("auvplume.ping360.cli", "Ping360 tools: read a log, simulate a device"),
    "view": ("auvplume.view.cli", "serve the operator's web page: sonar, map, modes, apps (live or --alog)"),
    "report": ("auvplume.report", "write a finished dive's report: one self-contained HTML file"),
    "export": ("auvplume.export", "write a finished dive's GIS layers (GeoJSON, KML) in WGS84"),
    "fleet": ("auvplume.fleet", "launch a shoreside and N vehicles over pShare (missions/fleet, launch.sh's conventions)"),
    "demo": ("auvplume.demo", "run the simulated plume mission end to end and summarise it"),
}


def usage() -> str:
    width = max(map(len, SUBCOMMANDS))
    lines = ["usage: auvplume <command> [options]", "", "commands:"]
    lines += [f"  {name:<{width}}  {text}" for name, (_, text) in SUBCOMMANDS.items()]
    lines += ["", "Run 'auvplume <command> --help' for a command's options."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(usage())
        return 0
    if argv[0] in ("-V", "--version"):
        from auvplume import __version__

        print(f"auvplume {__version__}")
        return 0
    name, rest = argv[0], argv[1:]
    if name not in SUBCOMMANDS:
        print(f"auvplume: unknown command '{name}'\n\n{usage()}", file=sys.stderr)
        return 2
    module = importlib.import_module(SUBCOMMANDS[name][0])
    try:
        return int(module.main(rest) or 0)
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
