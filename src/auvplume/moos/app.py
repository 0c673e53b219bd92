"""The MOOSApp base class: the app loop, the mail table and appcasting of every auvplume app.

Every app reads the same way ("learn one app, know them all")::

    class pEcho(MOOSApp):
        NAME = "pEcho"
        SUMMARY = "echo a variable"
        PARAMETERS = [Param("gain", "double", 1.0, "factor applied to the input", lo=0)]   # what it reads
        SUBSCRIBES = [Var("ECHO_IN", "double", "value to echo")]                      # its mail
        PUBLISHES = [Var("ECHO_OUT", "double", "gain x ECHO_IN")]                     # what it posts

        def on_startup(self, config, mission):          # parameters are already read and checked
            self.gain = self.param("gain")

        def mail_table(self):                           # {variable: handler}, typed by moos.mail
            return {"ECHO_IN": on_number(self._echo)}

        def _echo(self, value):
            self.notify("ECHO_OUT", self.gain * value)

    def main(argv=None) -> int:
        return run_app(pEcho, argv)

The three jobs live in three modules: this one (the loop, mail, appcast, status), ``interface``
(the tables, their checking and the text generated from them: ``--help``, ``--example``,
``--interface``, the README tables) and ``command_line`` (``run_app``, options, signals). This
module re-exports what an app needs (``MOOSApp``, ``Param``, ``Var``, ``REQUIRED``, ``run_app``
and the mail entries), so an app has one import line.

``pEcho mission.moos [alias]`` then reads ``ProcessConfig = <alias>`` (default ``NAME``): every
``Param`` is read and checked before ``on_startup`` (a bad value stops the app with exit status
1, naming the key, the value and the file); a key of the block that no parameter names is a
config warning (appcast and stderr, as MOOS-IvP's ``reportUnhandledConfigWarning``), never an
error. Then it connects to the MOOSDB named by the mission (``ServerHost``/``ServerPort``,
``--moos_host=``/``--moos_port=``), registers for ``subscriptions()`` (the mail table's
variables) and runs until SIGINT/SIGTERM.

Mail: each message goes to its entry of ``mail_table()``; a value that does not fit the entry's
type (see ``auvplume.moos.mail``) goes to ``on_bad_mail(name, text)`` instead (default: a run
warning), so the handler only ever sees good values and the last good one stays in force. An app
that must see every message overrides ``on_mail``.

Threads: the MOOS client's thread only queues mail; ``on_connect``, ``on_mail`` and ``iterate``
all run on the app's own (main) thread, so app state needs no locks.

Errors, one policy for every app: ``report_error(text)`` remembers the text as ``last_error``
(the appcast report ends with it), makes it a run warning (appcast and stderr), sets the status of
the app's state object ``self.states`` when it has one (the thesis apps' STATE/STATUS
variables, ``auvplume.apps.conventions.StateVars``) and posts it to ``last_error_variable()``
when the app has one (iPing360Device's ``LAST_ERROR``). An exception in a hook is
``report_exception``: its traceback on stderr (the first few times), then ``report_error``;
the app keeps going.

Iterate modes (``IterateMode`` in the block, ``--moos_iterate_mode=``), as MOOS:
0 (default) mail is handed over just before each ``iterate``, every 1/AppTick MOOS seconds;
1 mail is handed over as it arrives and ``iterate`` follows each delivery (at most MaxAppTick
per MOOS second, at least AppTick); 2 mail as it arrives, ``iterate`` at AppTick.
Periods are MOOS seconds, so a time warp W runs the loop W times faster in real time. As in
MOOS, ``iterate`` is skipped while the DB is unreachable unless ``ITERATE_WITHOUT_COMMS``, and
also until the app has subscribed after connecting: a client that sees the app's first post (its
status, an appcast) may start posting to it then, and none of that mail is lost.

Conventions kept from MOOS/MOOS-IvP: ``<ALIAS>_STATUS`` every 2 MOOS seconds (uProcessWatch
reads it), appcasting (APPCAST_REQ -> APPCAST, moos-ivp-formats.md §5.1), a terminal report
when stdout is a tty.
"""
from __future__ import annotations

import collections
import math
import sys
import threading
import time as _time
import traceback
from pathlib import Path
from typing import Callable, Mapping

from auvplume import moos as _moos

from .appcast import AppCast, AppCastRequests
from .command_line import run_app
from .interface import REQUIRED, InterfaceText, Param, Var, read_params
from .mail import MailError, as_mail, nav_into, on_flag, on_message, on_nav, on_number, on_text
from .mission import ConfigError, MissionFile, ProcessConfig

__all__ = ["MOOSApp", "Param", "Var", "REQUIRED", "run_app", "ConfigError", "MailError",
           "nav_into", "on_flag", "on_message", "on_nav", "on_number", "on_text"]

STATUS_PERIOD = 2.0      # MOOS seconds between <ALIAS>_STATUS posts (CMOOSApp STATUS_PERIOD)
DEFAULT_TERM_REPORT_INTERVAL = 0.5
MIN_TERM_REPORT_INTERVAL = 0.4
MAX_TRACEBACKS_PER_ERROR = 3
_WAIT_SLICE = 0.1        # s: longest sleep, so a signal is acted on promptly


class MOOSApp(InterfaceText):
    """Base class of auvplume's MOOS apps (see the module docstring). The class tables
    (NAME, SUMMARY, PARAMETERS, SUBSCRIBES, PUBLISHES, DEFAULT_APP_TICK...) are InterfaceText's."""

    ITERATE_WITHOUT_COMMS: bool = False

    def __init__(self):
        self.alias: str = self.NAME
        self.moos_name: str = self.NAME
        self.mission: MissionFile | None = None
        self.config: ProcessConfig = ProcessConfig(self.NAME, Path("<none>"))
        self.params: dict[str, object] = {}
        self.community = ""
        self.app_tick = float(self.DEFAULT_APP_TICK)
        self.comms_tick = int(self.DEFAULT_COMMS_TICK)
        self.max_app_tick = 0.0
        self.iterate_mode = 0
        self.comms = _moos.comms()
        self.iteration = 0
        self.start_time = _moos.time()
        self.curr_time = self.start_time
        self.registered = True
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
        self._mail_table: dict = {}
        self._wake = threading.Event()
        self._wake_on_mail = False
        self._connect_pending = False
        self._stopping = False
        self._wanted: dict[str, float] = {}
        self._sent_registrations: dict[str, float] = {}
        self._on_connect_posts: list[Callable[[], None]] = []
        self._error_counts: collections.Counter = collections.Counter()
        self._printed_warnings: set[str] = set()
        self.last_error = ""
        self.states = None          # the app's STATE/STATUS object, if it has one (StateVars)

    # -- hooks for subclasses --------------------------------------------------------------

    def on_startup(self, config: ProcessConfig, mission: MissionFile) -> None:
        """Set the app up from its parameters (``self.param(name)``, already read and checked).
        A ConfigError stops the app with its message (it names the key and the file)."""

    def mail_table(self) -> Mapping[str, object]:
        """``{variable: entry}`` (entries from ``auvplume.moos.mail``; a plain callable gets the
        message). Asked once, after ``on_startup``."""
        return {}

    def subscriptions(self) -> list[str]:
        """Variables registered for on every connect: the mail table's, else SUBSCRIBES' names."""
        return list(self._mail_table) or [var.name for var in self.SUBSCRIBES]

    def on_connect(self) -> None:
        """After every (re)connect, on the app thread, once ``subscriptions()`` are registered
        (``self.registered`` says whether the DB took every registration)."""

    def on_disconnect(self) -> None:
        """After the connection to the DB is lost (noticed within ~0.1 s), on the app thread.
        Nothing can be published until the next ``on_connect``."""

    def on_mail(self, msg) -> None:
        """One message (a pymoos ``moos_msg``) at a time, on the app thread: by default handed
        to its mail-table entry."""
        entry = self._mail_table.get(msg.key())
        if entry is None:
            return
        try:
            entry.deliver(msg)
        except MailError as error:
            self.on_bad_mail(msg.key(), str(error))

    def on_bad_mail(self, name: str, text: str) -> None:
        """A message whose value its entry refused (``text`` names the variable); the handler
        was not called. By default a run warning."""
        self.report_run_warning(f"{text} (skipped)")

    def iterate(self) -> None:
        """Every 1/app_tick MOOS seconds (see the iterate modes)."""

    def on_quit(self) -> None:
        """Once, when the app stops (signal or ``stop()``), before the client closes."""

    def build_report(self) -> str:
        """The free-text body of the appcast (lines separated by newlines); the base adds the
        last error."""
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
        """The value of a PARAMETERS entry, as read and checked from the block by ``setup``."""
        try:
            return self.params[name.lower()]
        except KeyError:
            raise KeyError(f"{name!r} is not in {type(self).__name__}.PARAMETERS") from None

    def post_on_connect(self, publish: Callable[[], None]) -> None:
        """Call ``publish`` after every (re)connect, before ``on_connect`` (state variables that
        a late subscriber must see)."""
        self._on_connect_posts.append(publish)

    def report_run_warning(self, text: str) -> None:
        if not text:
            return
        self._new_run_warning = True
        self.appcast.run_warning(text)
        self._print_once(f"{self.alias}: run warning: {text}")

    def report_error(self, text: str, status: str = "PROCESSING_ERROR") -> None:
        """The one error policy (module docstring): last_error, a run warning, the state
        object's ``status`` and the last-error variable."""
        self.last_error = text
        self.report_run_warning(text)
        if self.states is not None:
            self.states.error_status(status)
        variable = self.last_error_variable()
        if variable:
            self.notify(variable, text)

    def last_error_variable(self) -> str | None:
        """The variable each error is posted to (None: the app has none)."""
        return None

    def print_exception(self, where: str) -> str:
        """The exception being handled as ``<where> raised <Type>: <message>``, printed with its
        traceback on stderr the first few times the same text comes (safe from any thread)."""
        error = sys.exc_info()[1]
        text = f"{where} raised {type(error).__name__}: {error}"
        self._error_counts[text] += 1
        count = self._error_counts[text]
        if count <= MAX_TRACEBACKS_PER_ERROR:
            lines = traceback.format_exc()
            more = ("" if count < MAX_TRACEBACKS_PER_ERROR else
                    f"{self.alias}: further identical errors are only counted in the appcast\n")
            sys.stderr.write(f"{self.alias}: exception in {where} (the app keeps running):\n{lines}{more}")
            sys.stderr.flush()
        return text

    def report_exception(self, where: str, status: str = "PROCESSING_ERROR") -> None:
        """The exception being handled: printed (``print_exception``), then ``report_error``."""
        self.report_error(self.print_exception(where), status)

    def retract_run_warning(self, text: str) -> None:
        if self.appcast.retract_run_warning(text):
            self._new_run_warning = True

    def report_event(self, text: str) -> None:
        self.appcast.event(text, self.curr_time - self.start_time)

    def report_config_warning(self, text: str, where: str = "") -> None:
        """A config warning in the appcast; on stderr too, with ``where`` (file:line) if given."""
        if not text:
            return
        self._new_config_warning = True
        self.appcast.config_warning(text)
        self._print_once(f"{self.alias}: config warning: {text}" + (f" ({where})" if where else ""))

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
        self.params = read_params(config, self.PARAMETERS)
        self.on_startup(config, mission)
        self._mail_table = {name: as_mail(entry) for name, entry in self.mail_table().items()}
        for key in config.unused_keys():
            value, line = config.entries(key)[0]
            self.report_config_warning(f"Unhandled config line: {key} = {value}", where=line.where())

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
                self.report_exception("on_quit")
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
                    self.report_exception("on_disconnect")
            if mode != 0 and self._mail:
                self._deliver_mail()
                mail_since_iterate = True
            now = _time.monotonic()
            due = now >= next_iterate or (mode == 1 and mail_since_iterate and now - last_iterate >= min_gap)
            if due and not self._stopping:
                if mode == 0:
                    self._deliver_mail()
                # connected and subscribed (on_connect handled here, not just the client's
                # connection): whoever saw the app's first post may count on its mail arriving
                if (was_connected and self.comms.is_connected()) or self.ITERATE_WITHOUT_COMMS:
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
        self.registered = all([self.register(name) for name in self.subscriptions()])
        for publish in self._on_connect_posts:
            publish()
        try:
            self.on_connect()
        except Exception:
            self.report_exception("on_connect")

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
                self.report_exception(f"on_mail({name})")

    def _do_iterate(self) -> None:
        self.iteration += 1
        self.curr_time = _moos.time()
        try:
            self.iterate()
        except Exception:
            self.report_exception("iterate")
        self._post_status()
        self._post_report()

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
            report = self.build_report() or ""
            if self.last_error:
                report += ("\n\n" if report else "") + f"Last error: {self.last_error}"
            self.appcast.messages = report
        except Exception:
            self.report_exception("build_report")
            return
        if self._term_reporting:
            self._last_term_report = now
            print("\n" * 9 + self.appcast.formatted(), end="", flush=True)
        if pending:
            self._new_run_warning = self._new_config_warning = False
            self._last_appcast = now
            self.comms.notify("APPCAST", self.appcast.to_string(), -1.0)


def _positive(value, flag: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{flag}={value} is not a number") from None
    if number <= 0:
        raise ConfigError(f"{flag}={value} must be > 0")
    return number


