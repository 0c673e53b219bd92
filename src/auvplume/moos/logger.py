"""``auvplume log [mission.moos] [alias]``: pLogger on the pymoos-API client.

It reads ``ProcessConfig = pLogger`` (or the alias' block) with pLogger's keys
(moos-ivp-formats.md §1.7): ``Log = VAR @ PERIOD [NOSYNC] [MONITOR]`` (no ``@`` = 2 s),
``WildCardLogging``, ``WildCardPattern``, ``WildCardOmitPattern``, ``WildcardExclusionLog``,
``AsyncLog``, ``File``, ``Path`` (or global ``GlobalLogPath``), ``FileTimeStamp``,
``UTCLogDirectories``, ``LogAuxSrc``, ``MarkExternalCommunityMessages``, ``MarkDataType``,
``DoublePrecision``, ``LoggingDirectorySummaryFile``, ``SyncLog = true @ P``. It writes
``<Path>/<root>/<root>.alog`` (banner, pLogger's columns), ``.blog`` (binary payloads, always
created), ``.slog`` (with SyncLog: the table of the ``Log =`` doubles every P s), ``.ylog``
(MOOS_DEBUG/MOOS_SYSTEM), ``.xlog`` (with WildcardExclusionLog), ``._moos`` (banner + the mission
file), and copies files posted as ``PLOGGER_CMD = COPY_FILE_REQUEST = path``. ``LOGGER_RESTART``
opens a new session; ``LOGGER_DIRECTORY`` is published on connect and every 10 s.

Nothing received is lost when the process is killed: every batch of mail is written and
flushed to the OS before the next one is read (a binary payload reaches the .blog before its
placeholder reaches the .alog). SIGTERM/SIGINT close the files cleanly.

Differences from pLogger, on purpose:

* wildcard logging uses a wildcard registration with the DB instead of polling VAR_SUMMARY
  every second, so the first value of a new variable is not missed; the explicit ``Log =``
  periods are then applied here (a variable is logged at most once per PERIOD of message time);
* ``NOSYNC``/``MONITOR`` are matched case-insensitively;
* ``CompressAlogs`` and the slog's ``DynamicSyncLogColumns`` are not implemented: a warning says so;
* ``PLOGGER_CMD = COPY_FILE_REQUEST = path`` copies only files under the mission file's directory
  (the working directory without a mission): any client may post it, and pLogger would copy
  ``/etc/passwd`` into the log. Other paths are refused with a message on stderr.
"""

from __future__ import annotations

import argparse
import fnmatch
import shutil
import signal
import sys
import threading
import time as _time
from dataclasses import dataclass
from functools import partial
from pathlib import Path

from auvplume import moos as pymoos
from auvplume.moos import console
from auvplume.moos.alog import ALogWriter, banner, log_root_name
from auvplume.moos.mission import ConfigError, MissionFile, ProcessConfig

PROG = "auvplume log"
DEFAULT_PERIOD = 2.0
DIRECTORY_PERIOD = 10.0
MIN_SYNC_PERIOD = 0.1
SYSTEM_VARS = ("MOOS_DEBUG", "MOOS_SYSTEM")


say = partial(console.say, prog=PROG)


@dataclass
class LogRequest:
    name: str
    period: float
    monitor: bool = False
    sync: bool = True           # a column of the .slog unless NOSYNC


def parse_log_request(value: str) -> LogRequest:
    """``VAR @ PERIOD [NOSYNC] [MONITOR]`` read as pLogger does (blanks removed)."""
    compact = "".join(value.split())
    name, _, rest = compact.partition("@")
    monitor = "MONITOR" in rest.upper()
    sync = "NOSYNC" not in rest.upper()
    period_text = rest.split(",", 1)[0]
    for word in ("NOSYNC", "MONITOR"):
        period_text = period_text.replace(word, "").replace(word.lower(), "")
    period = DEFAULT_PERIOD
    if period_text:
        try:
            period = float(period_text)
        except ValueError:
            raise ConfigError(f"Log = {value!r}: period {period_text!r} is not a number") from None
    if not name:
        raise ConfigError(f"Log = {value!r} names no variable")
    return LogRequest(name, max(0.0, period), monitor, sync)


@dataclass
class Settings:
    requests: dict[str, LogRequest]
    wildcard: bool
    accept: list[str]
    omit: list[str]
    exclusion_log: bool
    async_log: bool
    stem: str
    path: str
    timestamp: bool
    utc: bool
    aux_src: bool
    mark_external: bool
    mark_datatype: bool
    precision: int
    summary_file: str
    sync_period: float | None    # None: no .slog
    warnings: list[str]

    @classmethod
    def from_config(cls, block: ProcessConfig | None, mission: MissionFile | None,
                    extra_vars: list[str]) -> "Settings":
        warnings: list[str] = []
        requests: dict[str, LogRequest] = {}
        entries = block.entries("Log") if block is not None else []
        for value, line in entries:
            try:
                request = parse_log_request(value)
            except ConfigError as err:
                raise ConfigError(f"{err} ({line.where()})") from None
            if request.name in requests:
                warnings.append(f"ignoring a second request to log {request.name} ({line.where()})")
                continue
            requests[request.name] = request
        for name in extra_vars:
            requests.setdefault(name, LogRequest(name, 0.0))

        def conf(method, key, default):
            return default if block is None else getattr(block, method)(key, default)

        # pLogger logs everything when it has no configuration block (here: and no --vars).
        wildcard = conf("get_bool", "WildCardLogging", not block and not extra_vars)
        accept, omit = [], ["MISSION_FILE"]
        if block is not None:
            for value in block.get_all("WildCardPattern"):
                accept += [p for p in "".join(value.split()).split(",") if p]
            for value in block.get_all("WildCardOmitPattern"):
                omit += [p for p in "".join(value.split()).split(",") if p]
        path = mission.global_value("GlobalLogPath") if mission is not None else None
        if path is None:
            path = conf("get", "Path", "./")
        sync_period = _sync_period(block) if block is not None else None
        if block is not None and conf("get_int", "DynamicSyncLogColumns", 0) > 0:
            warnings.append("DynamicSyncLogColumns is not implemented; the .slog has only the Log = columns")
        if conf("get_bool", "CompressAlogs", False):
            warnings.append("CompressAlogs is not implemented; the .alog is written uncompressed")
        settings = cls(
            requests=requests, wildcard=wildcard, accept=accept, omit=omit,
            exclusion_log=conf("get_bool", "WildcardExclusionLog", False),
            async_log=conf("get_bool", "AsyncLog", True) or wildcard,
            stem=conf("get", "File", "MOOSLog"), path=path,
            timestamp=conf("get_bool", "FileTimeStamp", True),
            utc=conf("get_bool", "UTCLogDirectories", False),
            aux_src=conf("get_bool", "LogAuxSrc", False),
            mark_external=conf("get_bool", "MarkExternalCommunityMessages", False),
            mark_datatype=conf("get_bool", "MarkDataType", False),
            precision=conf("get_int", "DoublePrecision", 5),
            summary_file=conf("get", "LoggingDirectorySummaryFile", "./.LastOpenedMOOSLogDirectory"),
            sync_period=sync_period,
            warnings=warnings,
        )
        return settings

    def accepts(self, name: str) -> bool:
        return not self.accept or any(fnmatch.fnmatchcase(name, p) for p in self.accept)

    def omits(self, name: str) -> bool:
        return any(fnmatch.fnmatchcase(name, p) for p in self.omit)


def _sync_period(block: ProcessConfig) -> float | None:
    """``SyncLog = true [@ P]``: P seconds (default 1, at least 0.1), or None when off."""
    entries = block.entries("SyncLog")
    if not entries:
        return None
    value, line = entries[0]
    flag, _, period = "".join(value.split()).partition("@")
    if flag.lower() != "true":
        return None
    if not period:
        return 1.0
    try:
        return max(MIN_SYNC_PERIOD, float(period))
    except ValueError:
        raise ConfigError(f"SyncLog = {value!r}: period {period!r} is not a number ({line.where()})") from None


class SyncLog:
    """pLogger's .slog: a row every period, one 18-wide column per ``Log =`` variable; a value
    only if it is a double that changed since the previous row, else NaN (§1.5)."""

    WIDTH = 18

    def __init__(self, path: Path, shown: str, logstart: float, names: list[str], rel_time: float):
        self.names = names
        self.values: dict[str, float | None] = {}
        self.fresh: set[str] = set()
        self.rows = 0
        self.file = open(path, "w", encoding="utf-8", errors="surrogateescape")
        self.file.write(banner(shown, logstart))
        self.file.write("%%   (1) TIME \n")
        for k, name in enumerate(names, start=2):
            self.file.write(f"%%   ({k}) {name}\n")
        self.file.write("%" * 56 + "\n")
        self._labels(rel_time)
        self.file.flush()

    def update(self, name: str, value) -> None:
        if name in self.names:
            self.values[name] = value if isinstance(value, float) else None
            self.fresh.add(name)

    def _labels(self, rel_time: float) -> None:
        w = self.WIDTH
        self.file.write(f"{'%% TIME':<{w}} " + "".join(f"{n:<{w}} " for n in self.names) + "\n")
        stamp = f"[{rel_time:7.2f}]"
        self.file.write(f"{'%% TIME':<{w}} " + f"{stamp:<{w}} " * len(self.names) + "\n")

    def row(self, rel_time: float) -> None:
        w = self.WIDTH
        cells = []
        for name in self.names:
            value = self.values.get(name)
            cells.append(f"{value:<{w}.6g} " if name in self.fresh and value is not None else f"{'NaN':<{w}} ")
        self.file.write(f"{rel_time:<{w}.7g} " + "".join(cells) + "\n")
        self.fresh.clear()
        self.rows += 1
        if self.rows % 30 == 1:  # pLogger labels again after rows 1, 31, 61...
            self._labels(rel_time)

    def flush(self) -> None:
        self.file.flush()

    def close(self) -> None:
        self.file.close()


class Session:
    """The files of one logging session (one directory)."""

    def __init__(self, settings: Settings, logstart: float, mission_path: Path | None):
        self.settings = settings
        root = log_root_name(settings.stem, settings.timestamp, utc=settings.utc)
        parent = settings.path[:-1] if settings.path.endswith("/") and len(settings.path) > 1 else settings.path
        directory = f"{parent}/{root}"
        try:
            Path(directory).expanduser().mkdir(parents=True, exist_ok=True)
        except OSError as err:
            say(f"cannot create {directory} ({err.strerror}); logging to ./{root}")
            directory = f"./{root}"
            Path(directory).mkdir(parents=True, exist_ok=True)
        self.directory = directory
        self.root = root
        base = Path(directory).expanduser()
        name = f"{directory}/{root}"
        self.alog = ALogWriter(base / f"{root}.alog", logstart, banner_name=f"{name}.alog",
                               double_precision=settings.precision, mark_datatype=settings.mark_datatype)
        self.xlog = None
        if settings.exclusion_log:
            self.xlog = ALogWriter(base / f"{root}.xlog", logstart, with_banner=False,
                                   double_precision=settings.precision, mark_datatype=settings.mark_datatype,
                                   blog_path=base / f"{root}.blog")
        self.slog = None
        if settings.sync_period is not None:
            columns = [r.name for r in settings.requests.values() if r.sync]
            self.slog = SyncLog(base / f"{root}.slog", f"{name}.slog", logstart, columns,
                                pymoos.time() - logstart)
        self.ylog = open(base / f"{root}.ylog", "w", encoding="utf-8", errors="surrogateescape")
        self.ylog.write(banner(f"{name}.ylog", logstart))
        self.ylog.flush()
        self.logstart = logstart
        if mission_path is not None:
            self._copy_mission(mission_path, base / f"{root}._moos", f"{name}._moos")
        try:
            Path(settings.summary_file).expanduser().write_text(f"LastOpenedLoggingDirectory={directory}\n")
        except OSError as err:
            say(f"cannot write {settings.summary_file}: {err.strerror}")

    def _copy_mission(self, source: Path, target: Path, shown: str) -> None:
        try:
            text = source.read_text(encoding="utf-8", errors="surrogateescape")
        except OSError as err:
            say(f"cannot back up the mission file {source}: {err.strerror}")
            return
        with open(target, "w", encoding="utf-8", errors="surrogateescape") as out:
            out.write(banner(shown, self.logstart))
            out.write(text if text.endswith("\n") or not text else text + "\n")

    def write_system(self, rel_time: float, name: str, source: str, value) -> None:
        """A .ylog line: general-format time (7 digits, width 10), key/source/value width 20."""
        text = f"{value:.7g}" if isinstance(value, float) else str(value).replace("\n", "")
        self.ylog.write(f"{rel_time:<10.7g} {name:<20} {source:<20} {text:<20} \n")

    def copy_file(self, path: str, allowed: Path) -> str | None:
        """PLOGGER_CMD = COPY_FILE_REQUEST: ``dir/alpha.bhv`` -> ``<logdir>/alpha._bhv``, for a
        file under ``allowed`` only."""
        source = Path(path).expanduser()
        if not source.resolve().is_relative_to(allowed.resolve()):
            say(f"COPY_FILE_REQUEST {path}: refused, only files under {allowed} are copied")
            return None
        stem, dot, ext = source.name.rpartition(".")
        target_name = f"{stem}._{ext}" if dot and stem else f"{source.name}._bak"
        target = Path(self.directory).expanduser() / target_name
        try:
            shutil.copyfile(source, target)
        except OSError as err:
            say(f"COPY_FILE_REQUEST {path}: {err.strerror}")
            return None
        return str(target)

    def flush(self) -> None:
        self.alog.flush()
        for extra in (self.xlog, self.slog):
            if extra is not None:
                extra.flush()
        self.ylog.flush()

    def close(self) -> None:
        self.alog.close()
        for extra in (self.xlog, self.slog):
            if extra is not None:
                extra.close()
        self.ylog.close()


class Logger:
    def __init__(self, settings: Settings, name: str, host: str, port: int,
                 mission_path: Path | None, community: str | None):
        self.settings = settings
        self.name = name
        self.host, self.port = host, port
        self.mission_path = mission_path
        self.community = community
        self.lock = threading.Lock()
        self.logstart = pymoos.time()
        self.session = Session(settings, self.logstart, mission_path)
        self.last_logged: dict[str, float] = {}
        self.restart_requested = False
        self.lines = 0
        self.comms = pymoos.comms()
        self.comms.set_on_connect_callback(self.on_connect)
        self.comms.set_on_mail_callback(self.on_mail)

    # -- MOOS ---------------------------------------------------------------------------
    def on_connect(self) -> bool:
        for name in (*SYSTEM_VARS, "LOGGER_RESTART", "PLOGGER_CMD"):
            self.comms.register(name, 0.0)
        for request in self.settings.requests.values():
            self.comms.register(request.name, request.period)
        if self.settings.wildcard:
            for pattern in self.settings.accept or ["*"]:
                self.comms.register(pattern, "*", 0.0)
        self.comms.notify("LOGGER_DIRECTORY", self.session.directory)
        return True

    def on_mail(self) -> bool:
        mail = sorted(self.comms.fetch(), key=lambda m: m.time())
        with self.lock:
            for msg in mail:
                try:
                    self.handle(msg)
                except Exception as err:  # a bad message is reported, the logger keeps going
                    say(f"could not log {msg.name()}: {err}")
            self.session.flush()
        return True

    def handle(self, msg) -> None:
        name = msg.name()
        if name == "PLOGGER_CMD" and msg.is_string() and not msg.is_binary():
            self.command(msg.binary_data().decode("utf-8", "surrogateescape"))
        elif name == "LOGGER_RESTART":
            self.restart_requested = True
        destination = self.destination(name, msg.time())
        if destination is None:
            return
        source = msg.source()
        if self.settings.aux_src and msg.source_aux():
            source += ":" + msg.source_aux()
        if self.settings.mark_external and self.community and msg.community() and msg.community() != self.community:
            source += "@" + msg.community()
        if msg.is_binary():
            value = msg.binary_data()
        elif msg.is_string():
            value = msg.binary_data().decode("utf-8", "surrogateescape")
        else:
            value = float(msg.double())
        if self.settings.async_log or destination is self.session.xlog:
            destination.write(msg.time(), name, source, value)
            self.lines += 1
        if self.session.slog is not None:
            self.session.slog.update(name, value)
        if name in SYSTEM_VARS:
            self.session.write_system(msg.time() - self.logstart, name, msg.source(), value)

    def destination(self, name: str, stamp: float) -> ALogWriter | None:
        session = self.session
        request = self.settings.requests.get(name)
        if request is not None or name in SYSTEM_VARS:
            period = request.period if request is not None else 0.0
            last = self.last_logged.get(name)
            if period > 0 and last is not None and stamp - last < period:
                return None
            self.last_logged[name] = stamp
            return session.alog
        if not self.settings.wildcard:
            return None
        if self.settings.accepts(name) and not self.settings.omits(name):
            return session.alog
        return session.xlog  # None (dropped) unless WildcardExclusionLog

    def command(self, text: str) -> None:
        task, _, param = text.partition("=")
        task = "".join(task.split()).upper()
        param = param.strip()
        if task == "LOG_REQUEST":
            request = parse_log_request(param)
            if request.name not in self.settings.requests:
                self.settings.requests[request.name] = request
                self.comms.register(request.name, request.period)
        elif task == "COPY_FILE_REQUEST":
            allowed = self.mission_path.parent if self.mission_path is not None else Path.cwd()
            copied = self.session.copy_file(param, allowed)
            if copied:
                say(f"copied {param} to {copied}")
        else:
            say(f"PLOGGER_CMD {task or text!r} is not supported")

    def restart(self) -> None:
        with self.lock:
            self.session.close()
            self.session = Session(self.settings, self.logstart, self.mission_path)
        say(f"logging to {self.session.directory}")
        self.comms.notify("LOGGER_DIRECTORY", self.session.directory)

    # -- main loop ----------------------------------------------------------------------
    def run(self, lifetime: float | None = None) -> int:
        stop = threading.Event()

        def on_signal(signum, _frame):
            stop.set()

        previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
        say(f"logging to {self.session.directory}")
        print(self.session.directory, flush=True)
        self.comms.run(self.host, self.port, self.name)
        started = _time.monotonic()
        next_directory = started + DIRECTORY_PERIOD
        next_row = pymoos.time()
        try:
            while not stop.wait(0.05):
                if self.settings.sync_period is not None and pymoos.time() >= next_row:
                    next_row = pymoos.time() + self.settings.sync_period
                    with self.lock:
                        self.session.slog.row(pymoos.time() - self.logstart)
                        self.session.slog.flush()
                if self.restart_requested:
                    self.restart_requested = False
                    self.restart()
                now = _time.monotonic()
                if now >= next_directory:
                    next_directory = now + DIRECTORY_PERIOD
                    self.comms.notify("LOGGER_DIRECTORY", self.session.directory)
                if lifetime is not None and now - started > lifetime:
                    break
        finally:
            self.comms.close()
            with self.lock:
                self.session.close()
            for s, handler in previous.items():
                signal.signal(s, handler)
        say(f"closed {self.session.directory} after {self.lines} entries")
        return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description=(
        "Log a MOOS community to pLogger-format files (.alog/.blog/.ylog/._moos). Reads "
        "ProcessConfig = ALIAS (default pLogger) of the mission file; without a mission file "
        "every variable is logged."))
    p.add_argument("mission", nargs="?", help="mission file (.moos)")
    p.add_argument("alias", nargs="?", default="pLogger", help="MOOS name and block name (default pLogger)")
    p.add_argument("--host", "--moos_host", help="MOOSDB host (default: ServerHost, else localhost)")
    p.add_argument("--port", "--moos_port", type=int, help="MOOSDB port (default: ServerPort, else 9000)")
    p.add_argument("--path", help="parent directory of the log directory (overrides Path)")
    p.add_argument("--file", help="stem of the log names (overrides File)")
    p.add_argument("--no-timestamp", action="store_true", help="do not append the date to the stem")
    p.add_argument("--vars", nargs="+", default=[], metavar="VAR",
                   help="also log these variables at every change (without a mission: only these)")
    p.add_argument("--wildcard", action="store_true", help="log every variable (WildCardLogging = true)")
    p.add_argument("--lifetime", type=float, help="stop after this many seconds")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    mission = None
    try:
        if args.mission:
            mission = MissionFile.load(args.mission)
            block = mission.process_config(args.alias)
            if not block:
                say(f"warning: no ProcessConfig = {args.alias} in {args.mission}")
            pymoos.set_moos_timewarp(mission.time_warp)
        else:
            block = None
        settings = Settings.from_config(block, mission, args.vars)
        if args.path:
            settings.path = args.path
        if args.file:
            settings.stem = args.file
        if args.no_timestamp:
            settings.timestamp = False
        if args.wildcard:
            settings.wildcard = settings.async_log = True
        host = args.host or (mission.server_host if mission else "localhost")
        port = args.port or (mission.server_port if mission else 9000)
        community = mission.community if mission else None
        if block is not None and mission is not None:
            for key in block.unused_keys():
                if key.lower() not in ("compressalogs", "dynamicsynclogcolumns"):
                    say(f"warning: unknown parameter {key!r} in ProcessConfig = {block.name}")
        for warning in settings.warnings:
            say(f"warning: {warning}")
        logger = Logger(settings, args.alias, host, port, Path(args.mission) if args.mission else None, community)
    except (ConfigError, OSError) as err:
        print(f"{PROG}: {err}", file=sys.stderr)
        return 2
    return logger.run(args.lifetime)


if __name__ == "__main__":
    sys.exit(main())
