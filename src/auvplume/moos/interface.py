"""An app's interface tables (parameters, subscriptions, publications) and the text made from them.

The tables are the single source of truth: ``MOOSApp.setup`` reads and checks every ``Param``
of the block with :func:`read_params` before ``on_startup``; ``--help``, ``--example``,
``--interface`` and the Markdown tables of each app's README are generated from them by
:class:`InterfaceText`, so documentation and code cannot drift apart.

A parameter that a library dataclass declares (``auvplume.tunable``) is not typed again: the
app's table takes it with :func:`params_from`, and ``auvplume detect`` its options with
:func:`add_options`.

>>> p = Param("min_fill", "double", 30.0, "fill threshold, percent", lo=0, hi=100)
>>> bounds_text(p), format_value(p.default)
('0..100', '30')
>>> from auvplume.ping360.settings import SonarSettings
>>> (gain,) = params_from(SonarSettings, {"gain": "gain"})
>>> gain.type, gain.default, bounds_text(gain), gain.origin
('int', 1, '0..2', 'auvplume.ping360.settings:SonarSettings.gain')
"""
from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field
from typing import Mapping

from auvplume import __version__
from auvplume import tunable as _tunable

from .mission import VALUE_KINDS, ConfigError, ProcessConfig, check_bounds, parse_value

REQUIRED = ...           # Param default of a parameter that must be in the block
VAR_TYPES = ("double", "string", "binary")
PARAM_TYPES = ("double", "int", "bool", "string")
EXAMPLE_APP_TICK = 4.0
RULE = "=" * 63


@dataclass(frozen=True)
class Var:
    """A MOOS variable an app subscribes to or publishes: type is double, string or binary."""
    name: str
    type: str
    description: str


@dataclass(frozen=True)
class Param:
    """A ProcessConfig parameter: ``type`` double, int, bool or string; ``default`` REQUIRED when
    the block must give it, None when "not given" has a meaning the description explains.
    ``lo``/``hi`` (inclusive) bound numbers; ``choices`` lists the values a string may take
    (matched case-insensitively, returned as spelled here). An int may be written in 0x hex.
    ``example`` is the value ``--example`` prints for a REQUIRED one (a block valid as printed)."""
    name: str
    type: str
    default: object
    description: str
    lo: float | None = field(default=None, kw_only=True)
    hi: float | None = field(default=None, kw_only=True)
    choices: tuple[str, ...] = field(default=(), kw_only=True)
    origin: str = field(default="", kw_only=True)     # "module:Class.field" when made by params_from
    example: str = field(default="", kw_only=True)

    def __post_init__(self):
        if self.type not in PARAM_TYPES:
            raise ValueError(f"Param {self.name!r}: type {self.type!r} is not one of {', '.join(PARAM_TYPES)}")


def format_value(value) -> str:
    """A value as it is written in a .moos file (``1`` for 1.0, ``true`` for True)."""
    if value is REQUIRED or value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float) and math.isfinite(value) and value == int(value) and abs(value) < 1e15:
        return str(int(value))
    return str(value)


def bounds_text(p: Param) -> str:
    """The allowed values of a parameter in words ('' when any value of its type goes)."""
    return _tunable.bounds_text(p.lo, p.hi, p.choices)


def params_from(cls, keys: Mapping[str, str]) -> list[Param]:
    """The table entries of a library dataclass's tunable fields: ``keys`` maps each
    ProcessConfig key to its field; type, default, bounds and description are the field's."""
    specs = _tunable.tunables(cls)
    params = []
    for key, name in keys.items():
        spec = specs[name]
        params.append(Param(key, spec.type, spec.default, spec.doc, lo=spec.lo, hi=spec.hi,
                            choices=spec.choices, origin=f"{cls.__module__}:{cls.__qualname__}.{name}"))
    return params


def add_options(parser, cls, options: Mapping[str, tuple[str, str]]) -> None:
    """argparse options for tunable fields of ``cls`` (``options`` maps each flag to its field,
    the option's ``dest``, and its metavar): typed and checked against the field's bounds, its
    default and description in the help."""
    specs = _tunable.tunables(cls)
    for flag, (name, metavar) in options.items():
        spec = specs[name]
        bounds = spec.bounds_text()
        kwargs = dict(dest=name, default=spec.default, metavar=metavar,
                      help=f"{spec.doc}".replace("%", "%%") + f" ({bounds + '; ' if bounds else ''}"
                      "default: %(default)s)")
        if spec.choices:
            kwargs.update(choices=spec.choices, metavar=None)
        else:
            kwargs["type"] = _option_type(spec)
        parser.add_argument(flag, **kwargs)


def _option_type(spec: _tunable.Tunable):
    def parse(text: str):
        value = parse_value(spec.type, text)
        problem = _tunable.NOT_OF_TYPE[spec.type] if value is None else spec.problem(value)
        if problem:
            raise argparse.ArgumentTypeError(f"{text!r} {problem}")
        return value
    parse.__name__ = spec.type        # argparse names the type in its message
    return parse




def read_param(config: ProcessConfig, p: Param):
    """The value of ``p`` in the block, typed, checked and defaulted (an empty value is "not
    given"). A ConfigError names the key, the value and the file and line."""
    found = config.entries(p.name)
    if not found:
        if p.default is REQUIRED:
            raise ConfigError(f"missing parameter {p.name!r} in ProcessConfig = {config.name} of {config.source}")
        return p.default
    text, line = found[0]
    where = line.where()
    if p.choices:
        for choice in p.choices:
            if text.lower() == choice.lower():
                return choice
        raise ConfigError(f"parameter {p.name!r} = {text!r} is not one of {', '.join(p.choices)} ({where})")
    value = parse_value(p.type, text)
    if value is None:
        raise ConfigError(f"parameter {p.name!r} = {text!r} is not {VALUE_KINDS[p.type]} ({where})")
    check_bounds(p.name, text, value, p.lo, p.hi, where)
    return value


def read_params(config: ProcessConfig, params: list[Param]) -> dict[str, object]:
    """Every parameter of the table, keyed by its lower-case name."""
    return {p.name.lower(): read_param(config, p) for p in params}


class InterfaceText:
    """The tables of an app class, and ``--help``/``--example``/``--interface``/``--version``
    and the README tables generated from them (MOOSApp inherits this)."""

    NAME: str = "pApp"
    SUMMARY: str = "a MOOS app"
    DESCRIPTION: str = ""                 # optional longer text for --help
    VERSION: str = __version__
    PARAMETERS: list[Param] = []
    SUBSCRIBES: list[Var] = []
    PUBLISHES: list[Var] = []
    DEFAULT_APP_TICK: float = EXAMPLE_APP_TICK
    DEFAULT_COMMS_TICK: int = 4

    @classmethod
    def help_text(cls) -> str:
        name = cls.NAME
        lines = [f"Usage: {name} file.moos [alias] [OPTIONS]", "", f"{name}: {cls.SUMMARY}"]
        if cls.DESCRIPTION:
            lines += ["", cls.DESCRIPTION.strip()]
        options = [
            ("--alias=<name>", f"run as <name> (reads ProcessConfig = <name>) instead of {name}"),
            ("-e, --example", "print an example ProcessConfig block and exit"),
            ("-h, --help", "print this help and exit"),
            ("-i, --interface", "print the MOOS subscriptions and publications and exit"),
            ("-v, --version", "print the version and exit"),
            ("--moos_host=<host>", "MOOSDB host (overrides ServerHost)"),
            ("--moos_port=<port>", "MOOSDB port (overrides ServerPort)"),
            ("--moos_name=<name>", "name to register with the MOOSDB (default: the alias)"),
            ("--moos_app_tick=<hz>", "iterate rate (overrides AppTick)"),
            ("--moos_comms_tick=<hz>", "overrides CommsTick (unused by the asynchronous client)"),
            ("--moos_time_warp=<w>", "time warp (overrides MOOSTimeWarp)"),
            ("--moos_iterate_mode=<m>", "0 regular, 1 comms-driven, 2 regular + comms-driven mail"),
            ("--moos_quiet", "less chatter from the MOOS client"),
        ]
        width = max(len(flag) for flag, _ in options)
        lines += ["", "Options:"] + [f"  {flag:<{width}}  {text}" for flag, text in options]
        lines += ["  Other --moos_* options of MOOS apps are accepted and ignored.", ""]
        if cls.PARAMETERS:
            lines += ["Parameters (ProcessConfig block; --example shows one):"]
            width = max(len(p.name) for p in cls.PARAMETERS)
            for p in cls.PARAMETERS:
                lines.append(f"  {p.name:<{width}}  {_type_note(p)}  {p.description}")
            lines.append("")
        return "\n".join(lines)

    @classmethod
    def example_text(cls) -> str:
        """A block that runs as it is: every value printed is valid (empty means the default)."""
        lines = [RULE, f"{cls.NAME} Example MOOS Configuration", RULE, "",
                 f"ProcessConfig = {cls.NAME}", "{",
                 f"  AppTick   = {format_value(float(cls.DEFAULT_APP_TICK))}",
                 f"  CommsTick = {cls.DEFAULT_COMMS_TICK}"]
        for p in cls.PARAMETERS:
            note = " (required)" if p.default is REQUIRED else ""
            lines += ["", f"  // {p.description}{note} [{_type_note(p)}]",
                      f"  {p.name} = {p.example or format_value(p.default)}".rstrip()]
        lines += ["}", ""]
        return "\n".join(lines)

    @classmethod
    def interface_text(cls) -> str:
        lines = [RULE, f"{cls.NAME} INTERFACE", RULE, ""]
        for title, table in (("SUBSCRIPTIONS", cls.SUBSCRIBES), ("PUBLICATIONS", cls.PUBLISHES)):
            lines += [f"{title}:", "-" * 36]
            if table:
                width = max(len(v.name) for v in table)
                lines += [f"  {v.name:<{width}}  ({v.type})  {v.description}" for v in table]
            else:
                lines.append("  (none)")
            lines.append("")
        lines += ["Also, as every appcasting MOOS app: subscribes to APPCAST_REQ and TERM_REPORT_INTERVAL;",
                  f"publishes APPCAST and {cls.NAME.upper()}_STATUS (<ALIAS>_STATUS when run under an alias).", ""]
        return "\n".join(lines)

    @classmethod
    def version_text(cls) -> str:
        from auvplume import moos
        rule = "*" * 68
        return "\n".join([rule, f"* {cls.NAME} {cls.VERSION} - part of auvplume {__version__}",
                          f"* MOOS client: {moos.backend}", rule, ""])

    @classmethod
    def markdown_tables(cls) -> str:
        """The interface as Markdown tables, for the app's README (kept equal to the code)."""
        def cell(text) -> str:
            return str(text).replace("|", "\\|").replace("\n", " ")

        out = [f"### Parameters (`ProcessConfig = {cls.NAME}`)", "",
               "| Parameter | Type | Default | Description |", "| --- | --- | --- | --- |"]
        for p in cls.PARAMETERS:
            if p.default is REQUIRED:
                default = "(required)"
            elif p.default is None:
                default = ""
            else:
                default = f"`{format_value(p.default)}`"
            out.append(f"| `{cell(p.name)}` | {cell(_type_note(p))} | {cell(default)} | {cell(p.description)} |")
        for title, table in (("Subscriptions", cls.SUBSCRIBES), ("Publications", cls.PUBLISHES)):
            out += ["", f"### {title}", "", "| Variable | Type | Description |", "| --- | --- | --- |"]
            out += [f"| `{cell(v.name)}` | {cell(v.type)} | {cell(v.description)} |" for v in table]
        return "\n".join(out) + "\n"


def _type_note(p: Param) -> str:
    bounds = bounds_text(p)
    return f"{p.type}, {bounds}" if bounds else p.type
