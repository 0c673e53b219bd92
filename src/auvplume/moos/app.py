"""The MOOSApp base class and ``run_app()``: what every auvplume MOOS app is built on.

An app subclasses ``MOOSApp``, describes itself in the ``PARAMETERS``/``SUBSCRIBES``/``PUBLISHES``
tables (which drive ``--help``, ``--example``, ``--interface`` and the README tables), and
overrides the hooks::

    class pEcho(MOOSApp):
        NAME = "pEcho"
        SUMMARY = "echo a variable"
        PARAMETERS = [Param("gain", "double", 1.0, "factor applied to the input")]
        SUBSCRIBES = [Var("ECHO_IN", "double", "value to echo")]
        PUBLISHES = [Var("ECHO_OUT", "double", "gain x ECHO_IN")]

        def on_startup(self, config, mission):
            self.gain = self.param("gain")

        def on_mail(self, msg):
            if msg.name() == "ECHO_IN":
                self.notify("ECHO_OUT", self.gain * msg.double())

    def main(argv=None) -> int:
        return run_app(pEcho, argv)

``pEcho mission.moos [alias]`` then reads ``ProcessConfig = <alias>`` (default ``NAME``), connects
to the MOOSDB named by the mission (``ServerHost``/``ServerPort``, ``--moos_host=``/``--moos_port=``)
and runs until SIGINT/SIGTERM.

Threads: the MOOS client's thread only queues mail; ``on_connect``, ``on_mail`` and ``iterate``
all run on the app's own (main) thread, so app state needs no locks. An exception in a hook is
printed (traceback on stderr), counted as a run warning in the appcast, and the app keeps going.

Iterate modes (``IterateMode`` in the block, ``--moos_iterate_mode=``), as MOOS:
0 (default) mail is handed over just before each ``iterate``, every 1/AppTick MOOS seconds;
1 mail is handed over as it arrives and ``iterate`` follows each delivery (at most MaxAppTick
per MOOS second, at least AppTick); 2 mail as it arrives, ``iterate`` at AppTick.
Periods are MOOS seconds, so a time warp W runs the loop W times faster in real time. As in
MOOS, ``iterate`` is skipped while the DB is unreachable unless ``ITERATE_WITHOUT_COMMS``.

Conventions kept from MOOS/MOOS-IvP: ``<ALIAS>_STATUS`` every 2 MOOS seconds (uProcessWatch
reads it), appcasting (APPCAST_REQ -> APPCAST, moos-ivp-formats.md §5.1), config warnings for
block keys the app never read, a terminal report when stdout is a tty.
"""
from __future__ import annotations

import collections
import math
import signal
import sys
import threading
import time as _time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

from auvplume import __version__
from auvplume import moos as _moos

from .appcast import AppCast, AppCastRequests
from .mission import ConfigError, MissionFile, ProcessConfig

REQUIRED = ...           # Param default of a parameter that must be in the block
VAR_TYPES = ("double", "string", "binary")
STATUS_PERIOD = 2.0      # MOOS seconds between <ALIAS>_STATUS posts (CMOOSApp STATUS_PERIOD)
DEFAULT_TERM_REPORT_INTERVAL = 0.5
MIN_TERM_REPORT_INTERVAL = 0.4
MAX_TRACEBACKS_PER_ERROR = 3
_WAIT_SLICE = 0.1        # s: longest sleep, so a signal is acted on promptly


@dataclass(frozen=True)
class Var:
    """A MOOS variable an app subscribes to or publishes: type is double, string or binary."""
    name: str
    type: str
    description: str


@dataclass(frozen=True)
class Param:
    """A ProcessConfig parameter. ``type``: double, int, bool or string; ``default`` REQUIRED
    (``...``) when the block must give it."""
    name: str
    type: str
    default: object
    description: str


def message_text(msg) -> str:
    """A string message's text; bytes that are not UTF-8 are replaced, not fatal."""
    return msg.binary_data().decode("utf-8", errors="replace")


def message_number(msg) -> float:
    """A double, or a string holding a number; NaN when the string holds none."""
    if msg.is_double():
        return msg.double()
    try:
        return float(message_text(msg))
    except ValueError:
        return math.nan


def is_true(msg) -> bool:
    """MOOS flags are the strings 'true'/'false' (any case); a double flag is true when 1."""
    if msg.is_double():
        return msg.double() == 1.0
    return message_text(msg).strip().lower() == "true"


def default_log_dir() -> Path:
    """/log on a vehicle (where the thesis' apps write), else the working directory."""
    log = Path("/log")
    return log if log.is_dir() else Path.cwd()


def _format_default(value) -> str:
    if value is REQUIRED:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return ""
    if isinstance(value, float) and math.isfinite(value) and value == int(value) and abs(value) < 1e15:
        return str(int(value))
    return str(value)


class StateVars:
    """The STATE/STATUS variables the thesis' apps publish, as a pair of pairs:

    ``<PREFIX>_STATE_STRING`` / ``<PREFIX>_STATE_NUM`` (what the app is doing) and
    ``<PREFIX>_STATUS_STRING`` / ``<PREFIX>_STATUS_NUM`` (GOOD or the last error). ``states``
    and ``statuses`` map each name to its number. A change is published at once; after every
    (re)connect the current values are published again. Build it with ``MOOSApp.state_vars``.
    """

    def __init__(self, app: "MOOSApp", prefix: str, states: Mapping[str, int], statuses: Mapping[str, int],
                 state: str, status: str):
        self.app = app
        self.prefix = prefix
        self.states = dict(states)
        self.statuses = dict(statuses)
        self._check(state, self.states, "state")
        self._check(status, self.statuses, "status")
        self.state = state
        self.status = status

    @staticmethod
    def variables(prefix: str) -> list[Var]:
        """The four entries for an app's PUBLISHES table."""
        return [
            Var(f"{prefix}_STATE_STRING", "string", "what the app is doing"),
            Var(f"{prefix}_STATE_NUM", "double", "the state as a number"),
            Var(f"{prefix}_STATUS_STRING", "string", "GOOD, or the last error"),
            Var(f"{prefix}_STATUS_NUM", "double", "the status as a number"),
        ]

    @staticmethod
    def _check(name: str, table: Mapping[str, int], what: str) -> None:
        if name not in table:
            raise ValueError(f"unknown {what} {name!r}; known: {', '.join(table)}")

    def set_state(self, state: str) -> bool:
        """Change the state (published when it changes); True if it changed."""
        self._check(state, self.states, "state")
        if state == self.state:
            return False
        self.state = state
        self._publish_state()
        return True

    def set_status(self, status: str) -> bool:
        """Change the status (published when it changes); True if it changed."""
        self._check(status, self.statuses, "status")
        if status == self.status:
            return False
        self.status = status
        self._publish_status()
        return True

    def publish(self) -> None:
        self._publish_state()
        self._publish_status()

    # the number goes first: whoever sees the new string (what people wait for) has the number

    def _publish_state(self) -> None:
        self.app.notify(f"{self.prefix}_STATE_NUM", float(self.states[self.state]))
        self.app.notify(f"{self.prefix}_STATE_STRING", self.state)

    def _publish_status(self) -> None:
        self.app.notify(f"{self.prefix}_STATUS_NUM", float(self.statuses[self.status]))
        self.app.notify(f"{self.prefix}_STATUS_STRING", self.status)


class MOOSApp:
    """Base class of auvplume's MOOS apps (see the module docstring)."""

    NAME: str = "pApp"
    SUMMARY: str = "a MOOS app"
    DESCRIPTION: str = ""                 # optional longer text for --help
    VERSION: str = __version__
    PARAMETERS: list[Param] = []
    SUBSCRIBES: list[Var] = []
    PUBLISHES: list[Var] = []
    ITERATE_WITHOUT_COMMS: bool = False
    DEFAULT_APP_TICK: float = 4.0
    DEFAULT_COMMS_TICK: int = 4

    def __init__(self):
        self.alias: str = self.NAME
        self.moos_name: str = self.NAME
        self.mission: MissionFile | None = None
        self.config: ProcessConfig = ProcessConfig(self.NAME, Path("<none>"))
        self.community = ""
        self.app_tick = float(self.DEFAULT_APP_TICK)
        self.comms_tick = int(self.DEFAULT_COMMS_TICK)
        self.max_app_tick = 0.0
        self.iterate_mode = 0
        self.comms = _moos.comms()
        self.iteration = 0
        self.start_time = _moos.time()
        self.curr_time = self.start_time
        self.appcast = AppCast(self.NAME)
        self._requests = AppCastRequests(self.NAME, "")
        self._term_report_interval = DEFAULT_TERM_REPORT_INTERVAL
        self._term_reporting = False
        self._new_run_warning = False
        self._new_config_warning = False
        self._last_term_report = 0.0
        self._last_appcast = 0.0
        self._last_status = 0.0
        self._mail: collections.deque = collections.deque()
        self._wake = threading.Event()
        self._wake_on_mail = False
        self._connect_pending = False
        self._stopping = False
        self._wanted: dict[str, float] = {}
        self._sent_registrations: dict[str, float] = {}
        self._state_vars: list[StateVars] = []
        self._error_counts: collections.Counter = collections.Counter()
        self._printed_warnings: set[str] = set()

    # -- hooks for subclasses --------------------------------------------------------------

    def on_startup(self, config: ProcessConfig, mission: MissionFile) -> None:
        """Read the app's parameters (``self.param(name)`` or the typed getters of ``config``).
        A ConfigError stops the app with its message (it names the key and the file)."""

    def on_connect(self) -> None:
        """After every (re)connect, on the app thread. The base registers ``subscriptions()``."""
        for name in self.subscriptions():
            self.register(name)

    def on_disconnect(self) -> None:
        """After the connection to the DB is lost (noticed within ~0.1 s), on the app thread.
        Nothing can be published until the next ``on_connect``."""

    def subscriptions(self) -> list[str]:
        """Variables to register for on connect: by default the names in SUBSCRIBES."""
        return [var.name for var in self.SUBSCRIBES]

    def on_mail(self, msg) -> None:
        """One message (a pymoos ``moos_msg``) at a time, on the app thread."""

    def iterate(self) -> None:
        """Every 1/app_tick MOOS seconds (see the iterate modes)."""

    def on_quit(self) -> None:
        """Once, when the app stops (signal or ``stop()``), before the client closes."""

    def build_report(self) -> str:
        """The free-text body of the appcast (lines separated by newlines)."""
        return ""

    # -- helpers ---------------------------------------------------------------------------

    def notify(self, name: str, value, time: float | None = None) -> bool:
        """Publish: float/int -> double, str -> string, bytes -> binary. ``time`` defaults to now."""
        stamp = -1.0 if time is None else float(time)
        if isinstance(value, str):
            return self.comms.notify(name, value, stamp)
        if isinstance(value, (bytes, bytearray, memoryview)):
            return self.comms.notify_binary(name, bytes(value), stamp)
        return self.comms.notify(name, float(value), stamp)

    def register(self, name: str, interval: float = 0.0) -> bool:
        """Subscribe; remembered, so it is made again after a reconnect."""
        interval = float(interval)
        self._wanted[name] = interval
        if self._sent_registrations.get(name) == interval:
            return True
        ok = bool(self.comms.register(name, interval))
        if ok:
            self._sent_registrations[name] = interval
        return ok

    def param(self, name: str):
        """The value of a PARAMETERS entry from the block, typed and defaulted by the table.

        Raises ConfigError (naming key and file) for a bad or missing required value."""
        for p in self.PARAMETERS:
            if p.name.lower() == name.lower():
                break
        else:
            raise KeyError(f"{name!r} is not in {type(self).__name__}.PARAMETERS")
        kind = p.type.lower()
        if kind in ("double", "float", "number"):
            return self.config.get_float(p.name, p.default)
        if kind in ("int", "integer"):
            return self.config.get_int(p.name, p.default)
        if kind in ("bool", "boolean"):
            return self.config.get_bool(p.name, p.default)
        value = self.config.get(p.name)
        if value is None:
            if p.default is REQUIRED:
                raise ConfigError(f"missing parameter {p.name!r} in ProcessConfig = {self.config.name} "
                                  f"of {self.config.source}")
            return p.default
        return value

    def state_vars(self, prefix: str, states: Mapping[str, int], statuses: Mapping[str, int],
                   state: str, status: str = "GOOD") -> StateVars:
        """A StateVars for ``prefix``, published again after every reconnect."""
        state_vars = StateVars(self, prefix, states, statuses, state, status)
        self._state_vars.append(state_vars)
        return state_vars

    def report_run_warning(self, text: str) -> None:
        if not text:
            return
        self._new_run_warning = True
        self.appcast.run_warning(text)
        self._print_once(f"{self.alias}: run warning: {text}")

    def retract_run_warning(self, text: str) -> None:
        if self.appcast.retract_run_warning(text):
            self._new_run_warning = True

    def report_event(self, text: str) -> None:
        self.appcast.event(text, self.curr_time - self.start_time)

    def report_config_warning(self, text: str) -> None:
        if not text:
            return
        self._new_config_warning = True
        self.appcast.config_warning(text)
        self._print_once(f"{self.alias}: config warning: {text}")

    def stop(self) -> None:
        """Ask the loop to finish (thread- and signal-safe)."""
        self._stopping = True

    def _print_once(self, line: str) -> None:
        if line not in self._printed_warnings and not self._term_reporting:
            self._printed_warnings.add(line)
            print(line, file=sys.stderr, flush=True)

    # -- set-up -------------------------------------------------------------------------

    def setup(self, mission: MissionFile, alias: str | None = None, moos_name: str | None = None,
              overrides: Mapping[str, str] | None = None) -> None:
        """Read the standard block keys and call ``on_startup`` (run_app does this).

        ``overrides`` are command-line values (``app_tick``, ``comms_tick``, ``iterate_mode``)."""
        overrides = dict(overrides or {})
        self.mission = mission
        self.alias = alias or self.NAME
        self.moos_name = moos_name or self.alias
        self.config = mission.process_config(self.alias)
        self.community = mission.global_value("Community") or ""
        config = self.config
        if "app_tick" in overrides:
            self.app_tick = _positive(overrides["app_tick"], "--moos_app_tick")
        else:
            self.app_tick = config.get_float("AppTick", self.DEFAULT_APP_TICK)
            if self.app_tick <= 0:
                raise ConfigError(f"AppTick = {self.app_tick:g} must be > 0 "
                                  f"({config.source}, ProcessConfig = {self.alias})")
        if "comms_tick" in overrides:
            self.comms_tick = int(_positive(overrides["comms_tick"], "--moos_comms_tick"))
        else:
            self.comms_tick = config.get_int("CommsTick", self.DEFAULT_COMMS_TICK, lo=1)
        self.max_app_tick = config.get_float("MaxAppTick", 0.0, lo=0.0)
        if "iterate_mode" in overrides:
            try:
                self.iterate_mode = int(overrides["iterate_mode"])
            except ValueError:
                raise ConfigError(f"--moos_iterate_mode={overrides['iterate_mode']} is not 0, 1 or 2") from None
            if self.iterate_mode not in (0, 1, 2):
                raise ConfigError(f"--moos_iterate_mode={self.iterate_mode} is not 0, 1 or 2")
        else:
            self.iterate_mode = config.get_int("IterateMode", 0, lo=0, hi=2)
        self._term_report_interval = config.get_float("term_report_interval", DEFAULT_TERM_REPORT_INTERVAL,
                                                      lo=0.0, hi=10.0)
        max_events = config.get_int("max_appcast_events", 8, lo=0, hi=50)
        self.appcast = AppCast(self.alias, self.community, max_events=max_events)
        self._requests = AppCastRequests(self.alias, self.community)
        term = (mission.global_value("TERM_REPORTING") or "").lower()
        self._term_reporting = term == "true" or (term != "false" and sys.stdout.isatty())
        if not self.community:
            self.report_config_warning("Community/Vehicle name not found in mission file")
        self.start_time = self.curr_time = _moos.time()
        self.on_startup(config, mission)
        for key in config.unused_keys():
            value = config.get(key)
            self.report_config_warning(f"Unhandled config line: {key} = {value}")

    # -- the loop ---------------------------------------------------------------------------

    def run(self, host: str, port: int) -> int:
        """Connect and loop until ``stop()``. Returns the exit status: 0, or 1 when the MOOS
        client gave up (name refused) or ``on_quit`` raised."""
        self._wake_on_mail = self.iterate_mode != 0
        self.comms.set_on_connect_callback(self._comms_on_connect)
        self.comms.set_on_mail_callback(self._comms_on_mail)
        self.comms.run(host, int(port), self.moos_name)
        status = 0
        try:
            if not self._loop():
                status = 1
        finally:
            try:
                self.on_quit()
            except Exception:
                self._report_exception("on_quit")
                status = 1
            self.comms.close(True)
        return status

    def _comms_on_connect(self) -> bool:
        # the client's thread: only hand over to the app thread (with the real pymoos an
        # exception here would abort the process)
        self._connect_pending = True
        self._wake.set()
        return True

    def _comms_on_mail(self) -> bool:
        self._mail.extend(self.comms.fetch())
        if self._wake_on_mail:
            self._wake.set()
        return True

    def _loop(self) -> bool:
        """Run until stop(); False if the MOOS client gave up for good (the DB refused the name)."""
        warp = _moos.get_moos_timewarp()
        period = 1.0 / (self.app_tick * warp)
        min_gap = 1.0 / (self.max_app_tick * warp) if self.max_app_tick > 0 else 0.0
        mode = self.iterate_mode
        next_iterate = _time.monotonic()
        last_iterate = -math.inf
        mail_since_iterate = False
        was_connected = False
        while not self._stopping:
            if not self.comms.is_running():
                print(f"{self.alias}: the MOOS client stopped (is another process called "
                      f"{self.moos_name!r} connected?); exiting", file=sys.stderr, flush=True)
                return False
            if self._connect_pending:
                self._connect_pending = False
                self._handle_connect()
                was_connected = True
            elif was_connected and not self.comms.is_connected():
                was_connected = False
                try:
                    self.on_disconnect()
                except Exception:
                    self._report_exception("on_disconnect")
            if mode != 0 and self._mail:
                self._deliver_mail()
                mail_since_iterate = True
            now = _time.monotonic()
            due = now >= next_iterate or (mode == 1 and mail_since_iterate and now - last_iterate >= min_gap)
            if due and not self._stopping:
                if mode == 0:
                    self._deliver_mail()
                if self.comms.is_connected() or self.ITERATE_WITHOUT_COMMS:
                    self._do_iterate()
                last_iterate = now
                next_iterate = now + period
                mail_since_iterate = False
            wake_at = next_iterate
            if mode == 1 and mail_since_iterate:
                wake_at = min(wake_at, last_iterate + min_gap)
            timeout = min(_WAIT_SLICE, max(0.0, wake_at - _time.monotonic()))
            if timeout > 0 and self._wake.wait(timeout):
                self._wake.clear()
        return True

    def _handle_connect(self) -> None:
        self._sent_registrations.clear()
        for name in ("APPCAST_REQ", "TERM_REPORT_INTERVAL"):
            self.register(name)
        for name, interval in list(self._wanted.items()):
            self.register(name, interval)
        for state_vars in self._state_vars:
            state_vars.publish()
        try:
            self.on_connect()
        except Exception:
            self._report_exception("on_connect")

    def _deliver_mail(self) -> None:
        mail = self._mail
        while mail and not self._stopping:
            msg = mail.popleft()
            name = msg.name()
            self.curr_time = _moos.time()
            if name == "APPCAST_REQ":
                self._requests.handle(msg.binary_data().decode("utf-8", "replace"), self.curr_time)
                continue
            if name == "TERM_REPORT_INTERVAL":
                if msg.is_double():
                    self._term_report_interval = max(MIN_TERM_REPORT_INTERVAL, msg.double())
                continue
            try:
                self.on_mail(msg)
            except Exception:
                self._report_exception(f"on_mail({name})")

    def _do_iterate(self) -> None:
        self.iteration += 1
        self.curr_time = _moos.time()
        try:
            self.iterate()
        except Exception:
            self._report_exception("iterate")
        self._post_status()
        self._post_report()

    def _report_exception(self, where: str) -> None:
        error = sys.exc_info()[1]
        text = f"{where} raised {type(error).__name__}: {error}"
        self._error_counts[text] += 1
        count = self._error_counts[text]
        if count <= MAX_TRACEBACKS_PER_ERROR:
            print(f"{self.alias}: exception in {where} (the app keeps running):", file=sys.stderr)
            traceback.print_exc()
            if count == MAX_TRACEBACKS_PER_ERROR:
                print(f"{self.alias}: further identical errors are only counted in the appcast",
                      file=sys.stderr)
            sys.stderr.flush()
        self._new_run_warning = True
        self.appcast.run_warning(text)

    def status_string(self) -> str:
        """The ``<ALIAS>_STATUS`` value, in CMOOSApp::MakeStatusString's form."""
        published = "".join(f"{name}," for name in sorted(self.comms.get_published()))
        subscribed = "".join(f"{name}," for name in sorted(self.comms.get_registered()))
        return (f"AppErrorFlag=false,Uptime={self.curr_time - self.start_time:g},MOOSName={self.alias},"
                f"Publishing=\"{published}\",Subscribing=\"{subscribed}\"")

    def _post_status(self) -> None:
        if abs(self._last_status - self.curr_time) > STATUS_PERIOD:
            self._last_status = self.curr_time
            self.notify(f"{self.alias.upper()}_STATUS", self.status_string())

    def _post_report(self) -> None:
        """AppCastingMOOSApp::PostReport: the terminal report and APPCAST, when due."""
        self.appcast.iteration = self.iteration
        warp = _moos.get_moos_timewarp()
        now = self.curr_time
        interval = self._term_report_interval
        since_term = (now - self._last_term_report) / warp
        since_appcast = (now - self._last_appcast) / warp
        if since_term < interval and since_appcast < interval:
            return
        pending = self._requests.wanted(now, self._new_run_warning, self._new_config_warning) \
            or self.iteration < 2
        if not self._term_reporting and not pending:
            return
        if not pending and since_term < interval:
            return
        if not self._term_reporting and since_appcast < interval:
            return
        try:
            self.appcast.messages = self.build_report() or ""
        except Exception:
            self._report_exception("build_report")
            return
        if self._term_reporting:
            self._last_term_report = now
            print("\n" * 9 + self.appcast.formatted(), end="", flush=True)
        if pending:
            self._new_run_warning = self._new_config_warning = False
            self._last_appcast = now
            self.comms.notify("APPCAST", self.appcast.to_string(), -1.0)

    # -- documentation from the tables ------------------------------------------------------

    @classmethod
    def help_text(cls) -> str:
        name = cls.NAME
        lines = [
            f"Usage: {name} file.moos [alias] [OPTIONS]",
            "",
            f"{name}: {cls.SUMMARY}",
        ]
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
        return "\n".join(lines)

    @classmethod
    def example_text(cls) -> str:
        rule = "=" * 63
        lines = [rule, f"{cls.NAME} Example MOOS Configuration", rule, "",
                 f"ProcessConfig = {cls.NAME}", "{",
                 f"  AppTick   = {_format_default(float(cls.DEFAULT_APP_TICK))}",
                 f"  CommsTick = {cls.DEFAULT_COMMS_TICK}"]
        for p in cls.PARAMETERS:
            lines.append("")
            note = " (required)" if p.default is REQUIRED else ""
            lines.append(f"  // {p.description}{note} [{p.type}]")
            lines.append(f"  {p.name} = {_format_default(p.default)}".rstrip())
        lines += ["}", ""]
        return "\n".join(lines)

    @classmethod
    def interface_text(cls) -> str:
        rule = "=" * 63
        lines = [rule, f"{cls.NAME} INTERFACE", rule, ""]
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
        rule = "*" * 68
        return "\n".join([rule, f"* {cls.NAME} {cls.VERSION} - part of auvplume {__version__}",
                          f"* MOOS client: {_moos.backend}", rule, ""])

    @classmethod
    def markdown_tables(cls) -> str:
        """The interface as Markdown tables, for the app's README (kept equal to the code)."""
        def cell(text) -> str:
            return str(text).replace("|", "\\|").replace("\n", " ")

        out = [f"### Parameters (`ProcessConfig = {cls.NAME}`)", "",
               "| Parameter | Type | Default | Description |", "| --- | --- | --- | --- |"]
        for p in cls.PARAMETERS:
            default = "(required)" if p.default is REQUIRED else f"`{_format_default(p.default)}`"
            out.append(f"| `{cell(p.name)}` | {cell(p.type)} | {cell(default)} | {cell(p.description)} |")
        for title, table in (("Subscriptions", cls.SUBSCRIBES), ("Publications", cls.PUBLISHES)):
            out += ["", f"### {title}", "", "| Variable | Type | Description |", "| --- | --- | --- |"]
            out += [f"| `{cell(v.name)}` | {cell(v.type)} | {cell(v.description)} |" for v in table]
        return "\n".join(out) + "\n"


def _positive(value, flag: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{flag}={value} is not a number") from None
    if number <= 0:
        raise ConfigError(f"{flag}={value} must be > 0")
    return number


# --- the command line ---------------------------------------------------------------------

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


def _parse(argv: list[str]) -> _Options:
    """MOOS-IvP command-line conventions (moos-ivp-formats.md §5.2); raises ValueError."""
    opts = _Options()
    positional = []
    for arg in argv:
        if arg in _ACTIONS:
            opts.action = opts.action or _ACTIONS[arg]
            continue
        name, sep, value = arg.partition("=")
        if arg.startswith("--") and sep:
            if name == "--alias":
                opts.alias = value
            elif name in ("--moos_file", "--file"):
                opts.mission = value
            elif name == "--moos_host":
                opts.host = value
            elif name == "--moos_port":
                opts.port = value
            elif name == "--moos_name":
                opts.moos_name = value
            elif name == "--moos_app_name":
                opts.alias = value
            elif name == "--moos_time_warp":
                opts.warp = value
            elif name == "--moos_app_tick":
                opts.overrides["app_tick"] = value
            elif name == "--moos_comms_tick":
                opts.overrides["comms_tick"] = value
            elif name == "--moos_iterate_mode":
                opts.overrides["iterate_mode"] = value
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


def run_app(app_cls: type[MOOSApp], argv: list[str] | None = None) -> int:
    """``App file.moos [alias] [options]``: print a table, or configure, connect and run.

    Exit status: 0 after a signal or a printed table, 1 for a configuration error (its message
    names the key and the file) or when the MOOSDB refused the app's name, 2 for a bad command line.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    name = app_cls.NAME
    try:
        opts = _parse(argv)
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


def _install_signal_handlers(app: MOOSApp) -> dict:
    if threading.current_thread() is not threading.main_thread():
        return {}
    previous = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        previous[sig] = signal.signal(sig, lambda signum, frame: app.stop())
    return previous


def _restore_signal_handlers(previous: dict) -> None:
    for sig, handler in previous.items():
        signal.signal(sig, handler)
