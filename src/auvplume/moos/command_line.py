"""The command line of every app: ``App file.moos [alias] [options]``, ``run_app()`` and signals.

MOOS-IvP's conventions (moos-ivp-formats.md §5.2): the mission file and an alias as positional
arguments, ``--alias=``, ``--moos_host=``/``--moos_port=``/``--moos_name=``/``--moos_time_warp=``/
``--moos_app_tick=``/``--moos_comms_tick=``/``--moos_iterate_mode=``, other ``--moos_*`` options
ignored, and ``-h``/``-e``/``-i``/``-v`` printing a table generated from the app's class.

>>> parse_command_line(["m.moos", "pX_2", "--moos_port=9101"]).alias
'pX_2'
"""
from __future__ import annotations

import signal
import sys
import threading

from auvplume import moos as _moos

from .mission import ConfigError, MissionFile


class _Options:
    def __init__(self):
        self.mission: str | None = None
        self.alias: str | None = None
        self.action: str | None = None
        self.host: str | None = None
        self.port: str | None = None
        self.moos_name: str | None = None
        self.warp: str | None = None
        self.quiet = False
        self.overrides: dict[str, str] = {}


_ACTIONS = {
    "-h": "help", "--help": "help", "--moos_help": "help",
    "-e": "example", "--example": "example", "--moos_print_example": "example",
    "-i": "interface", "--interface": "interface", "--moos_print_interface": "interface",
    "-v": "version", "--version": "version", "--moos_print_version": "version",
}


# --NAME=value options: the _Options attribute each sets, and the block settings each overrides
_VALUE_OPTIONS = {
    "--alias": "alias", "--moos_app_name": "alias", "--moos_file": "mission", "--file": "mission",
    "--moos_host": "host", "--moos_port": "port", "--moos_name": "moos_name", "--moos_time_warp": "warp",
}
_OVERRIDE_OPTIONS = {
    "--moos_app_tick": "app_tick", "--moos_comms_tick": "comms_tick", "--moos_iterate_mode": "iterate_mode",
}


def parse_command_line(argv: list[str]) -> _Options:
    """MOOS-IvP command-line conventions (moos-ivp-formats.md §5.2); raises ValueError."""
    opts = _Options()
    positional = []
    for arg in argv:
        if arg in _ACTIONS:
            opts.action = opts.action or _ACTIONS[arg]
            continue
        name, sep, value = arg.partition("=")
        if arg.startswith("--") and sep:
            if name in _VALUE_OPTIONS:
                setattr(opts, _VALUE_OPTIONS[name], value)
            elif name in _OVERRIDE_OPTIONS:
                opts.overrides[_OVERRIDE_OPTIONS[name]] = value
            elif not name.startswith("--moos_"):
                raise ValueError(f"unknown option {arg}")
        elif arg == "--moos_quiet":
            opts.quiet = True
        elif arg.startswith("--moos_"):
            continue                      # --moos_no_colour, --moos_suicide_disable, ...
        elif arg.startswith("-") and arg != "-":
            raise ValueError(f"unknown option {arg}")
        elif arg.endswith((".moos", ".moos++")) and opts.mission is None:
            opts.mission = arg
        else:
            positional.append(arg)
    if positional:
        if opts.mission is None:
            opts.mission = positional.pop(0)
        if positional and opts.alias is None:
            opts.alias = positional.pop(0)
        if positional:
            raise ValueError(f"unexpected argument {positional[0]}")
    return opts


def run_app(app_cls, argv: list[str] | None = None) -> int:
    """``App file.moos [alias] [options]``: print a table, or configure, connect and run.

    Exit status: 0 after a signal or a printed table, 1 for a configuration error (its message
    names the key and the file) or when the MOOSDB refused the app's name, 2 for a bad command line.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    name = app_cls.NAME
    try:
        opts = parse_command_line(argv)
    except ValueError as e:
        print(f"{name}: {e}\n\n{app_cls.help_text()}", file=sys.stderr)
        return 2
    if opts.action:
        text = {"help": app_cls.help_text, "example": app_cls.example_text,
                "interface": app_cls.interface_text, "version": app_cls.version_text}[opts.action]()
        print(text, end="")
        return 0
    if opts.mission is None:
        print(f"{name}: no mission file given\n\n{app_cls.help_text()}", file=sys.stderr)
        return 2
    try:
        mission = MissionFile.load(opts.mission)
        mission.report_warnings()
        warp = float(opts.warp) if opts.warp is not None else mission.time_warp
        if not _moos.set_moos_timewarp(warp):
            raise ConfigError(f"time warp {warp:g} must be in (0, 400] ({opts.mission})")
        host = opts.host or mission.server_host
        port = int(opts.port) if opts.port is not None else mission.server_port
        app = app_cls()
        if opts.quiet:
            app.comms.set_quiet(True)
        app.setup(mission, opts.alias, opts.moos_name, opts.overrides)
    except ConfigError as e:
        print(f"{name}: configuration error: {e}", file=sys.stderr)
        return 1
    except (OSError, ValueError) as e:
        print(f"{name}: {e}", file=sys.stderr)
        return 1
    previous = _install_signal_handlers(app)
    try:
        return app.run(host, port)
    finally:
        _restore_signal_handlers(previous)


def _install_signal_handlers(app) -> dict:
    if threading.current_thread() is not threading.main_thread():
        return {}
    previous = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        previous[sig] = signal.signal(sig, lambda signum, frame: app.stop())
    return previous


def _restore_signal_handlers(previous: dict) -> None:
    for sig, handler in previous.items():
        signal.signal(sig, handler)
