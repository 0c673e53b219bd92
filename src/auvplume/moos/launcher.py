"""``auvplume launch mission.moos``: pAntler for the embedded MOOS.

Reads ``ProcessConfig = ANTLER`` the way pAntler does (moos-ivp-formats.md §3.3, moos-protocol.md
§13.5): blanks are removed from each ``Run = PROGRAM @ opt=value, ... ~ MOOSNAME`` line; options
``NewConsole``, ``InhibitMOOSParams``, ``Path``, ``ExtraProcessParams``, ``XConfig``; block keys
``MSBetweenLaunches`` (default 1000 ms), ``ExecutablePath`` (default ``SYSTEMPATH``). Each child
gets ``PROGRAM mission ALIAS [extra...]`` in its own process group. ``Run = MOOSDB`` starts
``python -m auvplume db mission ALIAS`` unless a real ``MOOSDB`` is found where the program would
be looked up; likewise ``Run = pLogger`` falls back to ``python -m auvplume log`` and ``Run = pShare``
to ``python -m auvplume share``, and any of
auvplume's own programs (iPing360Device, pPlumeDetector, ..., the uSim* simulators) that is not on
PATH runs from this Python installation.
``NAME=value`` arguments make the mission an nsplug template expanded into ``./targ_<mission>``
first (what moos-ivp launch scripts do with nsplug before pAntler). ``--NAME=value`` arguments overload mission lines as pAntler does (the children get
``mission.moos++``).

Differences from pAntler, on purpose:

* after starting the DB the launcher waits until it accepts connections instead of only
  sleeping, so apps do not start against a DB that is not listening yet;
* ``Run = X ~ ALIAS`` without ``@`` is accepted (pAntler would run a program named ``X~ALIAS``);
* ``Run = MOOSDB`` falls back to ``auvplume db``, ``Run = pLogger`` to ``auvplume log``,
  ``Run = pShare`` to ``auvplume share``, and ``Run = uProcessWatch`` and ``Run = pNodeReporter``
  to auvplume's stand-ins (``apps/uProcessWatch``, ``apps/pNodeReporter``) when the real program
  is not found;
* a child that quits is reported as pAntler reports it (``[pid] Process: NAME ~ ALIAS has quit``,
  with how it died) and posted to the DB as pAntler's headless process-quit notice
  (``ANTLER_STATUS = Action=Quit,Process=ALIAS,AntlerID=LAUNCHER``); the others keep running, and
  the launcher exits 1 at the end if any child died. ``Restart = true`` (or ``Restart = N``, at
  most N times) among a Run line's options starts a child that died again after
  ``RESTART_DELAY`` seconds, posting ``Action=Launched``; pAntler ignores an option it does not
  know, so the line still runs there, without restarts. ``--stop-on-death`` gives the old
  behaviour: the first child that dies stops the others;
* ``NewConsole = true`` opens an xterm only when one is available and $DISPLAY is set.
"""

from __future__ import annotations

import argparse
import os
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

from auvplume.moos import console
from auvplume.moos.mission import ConfigError, MissionFile, ProcessConfig
from auvplume.moos.nsplug import preprocess

PROG = "auvplume launch"
RESTART_DELAY = 1.0        # s between a child's death and its restart (Restart = true)
STATUS_VAR = "ANTLER_STATUS"   # pAntler's process launch/quit notices


say = partial(console.say, prog=PROG)


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port on ``host`` that nobody listens on at the time of the call (for a mission's
    MOOSDB and its simulated sonar)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


@dataclass
class RunSpec:
    """One ``Run =`` line, parsed."""

    program: str
    alias: str
    options: dict[str, str] = field(default_factory=dict)
    line: str = ""

    def option(self, name: str, default: str | None = None) -> str | None:
        return self.options.get(name.lower(), default)

    def flag(self, name: str) -> bool:
        value = (self.option(name) or "").lower()
        return value == "true" or (value.replace(".", "", 1).isdigit() and float(value) > 0)

    def restart_limit(self) -> float:
        """How many times a child that dies is started again: ``Restart = true`` (no limit),
        ``Restart = N`` or, by default as in pAntler, never."""
        value = (self.option("Restart") or "false").lower()
        if value == "true":
            return float("inf")
        if value == "false":
            return 0
        if not value.isdigit():
            raise ConfigError(f"Restart = {value!r} in 'Run = {self.line}': use true, false or a count")
        return int(value)


def parse_run_line(value: str) -> RunSpec:
    """``PROGRAM @ opt=v, opt=v ~ ALIAS`` with pAntler's blank removal."""
    compact = "".join(value.split())
    alias = None
    if "@" in compact:
        program, rest = compact.split("@", 1)
    else:
        program, rest = compact, ""
        if "~" in program:
            program, alias_part = program.split("~", 1)
            alias = alias_part.split(",", 1)[0]
    options_text = rest
    if "~" in rest:
        options_text, alias_part = rest.split("~", 1)
        alias = alias_part.split(",", 1)[0]
    if not program:
        raise ConfigError(f"Run = {value!r} names no program")
    options: dict[str, str] = {}
    for item in filter(None, options_text.split(",")):
        key, _, val = item.partition("=")
        options[key.lower()] = val
    return RunSpec(program, alias or Path(program).name, options, value)


@dataclass
class Child:
    spec: RunSpec
    argv: list[str]
    popen: subprocess.Popen | None = None
    is_db: bool = False
    reported: bool = False
    restarts: int = 0
    restart_at: float | None = None    # monotonic time of a pending restart

    @property
    def label(self) -> str:
        return f"{self.spec.program} ~ {self.spec.alias}"


# MOOS programs run from auvplume when the real one is not found (MOOSDB, with its host
# arguments, is the launch's own case). None is a console script: on a machine with MOOS-IvP, a
# pip install must not shadow the real program on PATH.
STAND_INS = {
    "pLogger": ("-m", "auvplume", "log"),
    "pShare": ("-m", "auvplume", "share"),
    "pNodeReporter": ("-m", "auvplume.apps.pNodeReporter.app"),
    "uProcessWatch": ("-m", "auvplume.apps.uProcessWatch.app"),
    "pHelmIvP": ("-m", "auvplume.apps.pHelmIvP.app"),
}


def _find_program(program: str, spec: RunSpec, block: ProcessConfig) -> str | None:
    where = spec.option("Path")
    if where is None or where.upper() == "SYSTEM":
        exe_path = block.get("ExecutablePath", "SYSTEMPATH")
        where = None if exe_path.upper() == "SYSTEMPATH" else "".join(exe_path.split())
    if "/" in program:
        return program if os.access(program, os.X_OK) else None
    if where is not None:
        candidate = Path(where).expanduser() / program
        return str(candidate) if candidate.is_file() and os.access(candidate, os.X_OK) else None
    return shutil.which(program)


def build_children(mission: MissionFile, mission_arg: str, only: set[str] | None = None,
                   xterm_ok: bool | None = None) -> tuple[list[Child], list[str]]:
    """The children to start and any warnings; raises ConfigError for what cannot run."""
    block = mission.process_config("ANTLER")
    if not block:
        raise ConfigError(f"no ProcessConfig = ANTLER block in {mission.path}")
    warnings: list[str] = []
    children: list[Child] = []
    if xterm_ok is None:
        xterm_ok = bool(os.environ.get("DISPLAY")) and shutil.which("xterm") is not None
    for value, line in block.entries("Run"):
        try:
            spec = parse_run_line(value)
            spec.restart_limit()
        except ConfigError as err:
            raise ConfigError(f"{err} ({line.where()})") from None
        if "@" not in value and "~" in value:
            warnings.append(f"{line.where()}: 'Run = {value}' has '~' but no '@'; pAntler would run "
                            f"a program named {''.join(value.split())!r}")
        if only is not None and spec.alias not in only and spec.program not in only:
            continue
        extra: list[str] = []
        extra_name = spec.option("ExtraProcessParams")
        if extra_name:
            extra_value = block.get(extra_name)
            if extra_value is None:
                raise ConfigError(f"ExtraProcessParams = {extra_name} but the ANTLER block has no "
                                  f"{extra_name} parameter ({line.where()})")
            extra = [item for item in "".join(extra_value.split()).split(",") if item]
        moos_params = [] if spec.flag("InhibitMOOSParams") else [mission_arg, spec.alias]
        found = _find_program(spec.program, spec, block)
        is_db = False
        if spec.program == "MOOSDB" and found is None:
            # Apps connect to ServerHost: unless it is this machine's loopback, listen on every
            # interface, as MOOSDB does.
            local = mission.server_host.lower() in ("localhost", "127.0.0.1")
            host_args = [] if local else ["--host", "0.0.0.0"]
            argv = [sys.executable, "-m", "auvplume", "db", *moos_params, "--exit-with-parent", *host_args, *extra]
            is_db = True
        elif found is None and spec.program in STAND_INS:
            argv = [sys.executable, *STAND_INS[spec.program], *moos_params, *extra]
        elif found is None and spec.program in _own_programs():
            argv = [sys.executable, "-c", _own_programs()[spec.program], *moos_params, *extra]
        elif found is None:
            raise ConfigError(f"program {spec.program!r} not found "
                              f"(Run line at {line.where()}; searched {_search_text(spec, block)})")
        else:
            argv = [found, *moos_params, *extra]
            is_db = spec.program == "MOOSDB"
            if spec.program == "pLogger":
                make_log_folder(mission, spec.alias)
        if spec.flag("NewConsole"):
            if xterm_ok:
                xconfig = spec.option("XConfig")
                xargs = []
                if xconfig and block.get(xconfig):
                    xargs = [a for a in "".join(block.get(xconfig).split()).split(",") if a]
                argv = ["xterm", *(xargs or ["-T", spec.alias]), "-e", *argv]
            else:
                warnings.append(f"{spec.alias}: NewConsole = true but no xterm/DISPLAY; running in this console")
        children.append(Child(spec, argv, is_db=is_db))
    return children, warnings


def make_log_folder(mission: MissionFile, alias: str = "pLogger") -> Path | None:
    """Create the folder the real pLogger logs into (GLOBALLOGPATH, else its PATH): it makes only
    the session's own folder inside it, and without it logs into the current directory."""
    folder = mission.global_value("GLOBALLOGPATH") or mission.process_config(alias).get("PATH")
    if not folder:
        return None
    path = Path(folder).expanduser()
    path.mkdir(parents=True, exist_ok=True)
    return path


def _own_programs() -> dict[str, str]:
    """auvplume's console scripts -> Python code running each, for when PATH lacks them
    (an install whose scripts directory is not on PATH, or a pyenv not yet rehashed)."""
    from importlib.metadata import entry_points

    programs = {}
    for ep in entry_points(group="console_scripts"):
        if ep.value.startswith("auvplume.") and ep.name != "auvplume":
            module, _, function = ep.value.partition(":")
            programs[ep.name] = (f"import sys; from {module} import {function}; "
                                 f"sys.argv[0] = {ep.name!r}; sys.exit({function}())")
    return programs


def _search_text(spec: RunSpec, block: ProcessConfig) -> str:
    where = spec.option("Path") or block.get("ExecutablePath", "SYSTEMPATH")
    return "$PATH" if where.upper() in ("SYSTEM", "SYSTEMPATH") else where


def overload_mission(path: Path, overloads: list[tuple[str, str]]) -> Path:
    """pAntler's ``--NAME=value``: write ``mission.moos++`` with NAME's lines replaced."""
    lines = path.read_text(encoding="utf-8", errors="surrogateescape").splitlines()
    out: list[str] = []
    done: set[str] = set()
    for line in lines:
        name = "".join(line.split()).partition("=")[0]
        match = next((ov for ov in overloads if ov[0] == name), None)
        if match is None:
            out.append(line)
            continue
        out.append(f"// overloaded by {PROG}: {line}")
        out.append(f"{match[0]} = {match[1]}")
        done.add(match[0])
    missing = [f"{name} = {value}" for name, value in overloads if name not in done]
    target = path.with_name(path.name + "++")
    target.write_text("\n".join(missing + out) + "\n", encoding="utf-8", errors="surrogateescape")
    return target


def expand_template(path: Path, macros: dict[str, str]) -> Path:
    """nsplug step of a launch script: ``targ_<name>`` in the current directory."""
    target = Path.cwd() / f"targ_{path.name}"
    target.write_text(preprocess(path, macros), encoding="utf-8", errors="surrogateescape")
    return target


def wait_for_db(host: str, port: int, child: Child, timeout: float = 15.0) -> bool:
    host = "127.0.0.1" if host.lower() == "localhost" else host
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if child.popen.poll() is not None:
            return False
        try:
            with socket.create_connection((host, port), timeout=0.5):
                return True
        except OSError:
            time.sleep(0.05)
    return False


class StatusPoster:
    """The launcher's own MOOS client, posting pAntler's ``ANTLER_STATUS`` notices. It connects
    once the DB is up and reconnects by itself (a restarted DB); a notice for a DB that is not
    there is dropped, never waited for."""

    NAME = "pAntler"

    def __init__(self, db_address: tuple[str, int]):
        self.db_address = db_address
        self.comms = None

    def start(self) -> None:
        from auvplume import moos

        self.comms = moos.comms()
        self.comms.set_quiet(True)
        host = "127.0.0.1" if self.db_address[0].lower() == "localhost" else self.db_address[0]
        self.comms.run(host, self.db_address[1], self.NAME)
        deadline = time.monotonic() + 3.0  # so that the apps' launch notices reach the DB
        while not self.comms.is_connected() and time.monotonic() < deadline:
            time.sleep(0.02)

    def post(self, action: str, alias: str) -> None:
        if self.comms is not None and self.comms.is_connected():
            self.comms.notify(STATUS_VAR, f"Action={action},Process={alias},AntlerID={self.NAME}")

    def close(self) -> None:
        if self.comms is not None:
            self.comms.close(True)
            self.comms = None


class Launcher:
    def __init__(self, children: list[Child], between_launches: float, db_address: tuple[str, int],
                 stop_on_death: bool = False, grace: float = 5.0, parent: int | None = None):
        self.children = children
        self.parent = parent      # stop when this process is no longer our parent (it died)
        self.between = between_launches
        self.db_address = db_address
        self.stop_on_death = stop_on_death
        self.grace = grace
        self.stop_requested: int | None = None
        self.failed: list[str] = []
        self.status = StatusPoster(db_address)

    def _on_signal(self, signum, _frame) -> None:
        self.stop_requested = signum

    def _check_parent(self) -> None:
        """An orphaned launch (its starter killed) stops its mission rather than run on unseen."""
        if self.parent is not None and os.getppid() != self.parent and self.stop_requested is None:
            say("the process that started this launch has gone")
            self.stop_requested = signal.SIGHUP

    def run(self) -> int:
        previous = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
        try:
            return self._run()
        finally:
            self.stop_all()
            self.status.close()
            for s, handler in previous.items():
                signal.signal(s, handler)

    def _run(self) -> int:
        for index, child in enumerate(self.children):
            if self.stop_requested is not None:
                break
            if index and self.between > 0:
                self._sleep(self.between)
            if not self._start(child):
                return 1
            if child.is_db and self.status.comms is None:
                self.status.start()
            if self._check_children():
                return 1
        while self.stop_requested is None:
            self._check_parent()
            if self._check_children():
                return 1
            self._restart_due()
            if all(c.popen is None or (c.popen.poll() is not None and c.restart_at is None)
                   for c in self.children):
                if self.failed:
                    say(f"finished; these died: {', '.join(self.failed)}")
                    return 1
                say("every process has quit")
                return 0
            time.sleep(0.1)
        say(f"stopping every process ({signal.Signals(self.stop_requested).name})")
        return 1 if self.failed else 0

    def _start(self, child: Child) -> bool:
        """Start (or restart) one child; False when it cannot run (the launch stops)."""
        try:
            child.popen = subprocess.Popen(child.argv, start_new_session=True)
        except OSError as err:
            say(f"cannot start {child.label}: {err}")
            self.failed.append(child.spec.alias)
            return False
        child.reported = False
        say(f"[{child.popen.pid}] Process: {child.label} launched")
        if child.is_db and not wait_for_db(*self.db_address, child):
            code = child.popen.poll()
            say(f"MOOSDB ~ {child.spec.alias} is not accepting connections on "
                f"{self.db_address[0]}:{self.db_address[1]}" + (f" (exited with {code})" if code is not None else ""))
            self.failed.append(child.spec.alias)
            return False
        self.status.post("Launched", child.spec.alias)
        return True

    def _restart_due(self) -> None:
        for child in self.children:
            if child.restart_at is not None and time.monotonic() >= child.restart_at:
                child.restart_at = None
                child.restarts += 1
                say(f"restarting {child.label} (restart {child.restarts})")
                self._start(child)

    def _sleep(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while self.stop_requested is None and time.monotonic() < deadline:
            self._check_parent()
            time.sleep(min(0.05, seconds))

    def _check_children(self) -> bool:
        """Report children that quit and schedule their restarts; True when the launch must stop
        (a child died and ``stop_on_death``)."""
        for child in self.children:
            if child.popen is None or child.reported:
                continue
            code = child.popen.poll()
            if code is None:
                continue
            child.reported = True
            self.status.post("Quit", child.spec.alias)
            if code == 0:
                say(f"[{child.popen.pid}] Process: {child.label} has quit")
                continue
            how = f"was killed by {signal.Signals(-code).name}" if code < 0 else f"exited with code {code}"
            say(f"[{child.popen.pid}] Process: {child.label} has quit: it died, it {how}")
            self.failed.append(child.spec.alias)
            if self.stop_on_death:
                say(f"stopping the others because {child.spec.alias} died")
                return True
            if child.restarts < child.spec.restart_limit():
                child.restart_at = time.monotonic() + RESTART_DELAY
            else:
                say(f"the others keep running without {child.spec.alias}")
        return False

    def stop_all(self) -> None:
        """SIGTERM every running child's process group (the DB last), SIGKILL after the grace."""
        for child in self.children:
            child.restart_at = None
        apps = [c for c in self.children if not c.is_db]
        dbs = [c for c in self.children if c.is_db]
        for group in (apps, dbs):
            running = [c for c in reversed(group) if c.popen is not None and c.popen.poll() is None]
            for child in running:
                _signal_group(child.popen, signal.SIGTERM)
            deadline = time.monotonic() + self.grace
            for child in running:
                try:
                    child.popen.wait(max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    say(f"{child.label} ignored SIGTERM; killing it")
                    _signal_group(child.popen, signal.SIGKILL)
                    child.popen.wait()
        for child in self.children:  # anything left in the children's groups
            if child.popen is not None:
                _signal_group(child.popen, signal.SIGKILL)


def _signal_group(popen: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(popen.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description=(
        "Launch the processes of a mission's ProcessConfig = ANTLER block, as pAntler does. "
        "Run = MOOSDB starts the embedded DB unless a real MOOSDB is found. A process that dies is "
        "reported and posted (ANTLER_STATUS) and the others keep running; 'Restart = true' (or a count) "
        "among a Run line's options starts it again. Ctrl-C or SIGTERM "
        "stops every child. Arguments --NAME=value overload mission lines (children get mission.moos++); "
        "arguments NAME=value expand the mission as an nsplug template first (children get "
        "./targ_<mission>)."))
    p.add_argument("mission", help="mission file (.moos)")
    p.add_argument("only", nargs="?", help="launch only these MOOS names (blank or comma separated)")
    p.add_argument("--dry-run", action="store_true", help="print the commands and exit")
    p.add_argument("--keep-going", action="store_true",
                   help="keep the other processes running when one dies (the default, as pAntler; "
                        "still exit 1 at the end)")
    p.add_argument("--stop-on-death", action="store_true",
                   help="stop every process when one dies (no restarts)")
    p.add_argument("--grace", type=float, default=5.0, help="seconds between SIGTERM and SIGKILL (default 5)")
    p.add_argument("--quiet", "--terse", action="store_true", help="(accepted for pAntler compatibility)")
    p.add_argument("--exit-with-parent", action="store_true",
                   help="stop the mission when the process that started the launch dies (for scripts and tests)")
    return p


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    overloads: list[tuple[str, str]] = []
    macros: dict[str, str] = {}
    rest: list[str] = []
    known = {"--dry-run", "--keep-going", "--stop-on-death", "--quiet", "--terse", "--exit-with-parent", "--help", "-h"}
    for arg in argv:
        if arg.startswith("--") and "=" in arg and not arg.startswith("--grace="):
            name, _, value = arg[2:].partition("=")
            overloads.append((name, value))
        elif arg.startswith("--") and arg not in known and arg != "--grace":
            print(f"{PROG}: incomplete overloading of parameter {arg!r} (use --NAME=value)", file=sys.stderr)
            return 2
        elif not arg.startswith("-") and "=" in arg:
            name, _, value = arg.partition("=")
            macros[name] = value
        else:
            rest.append(arg)
    args = build_parser().parse_intermixed_args(rest)
    mission_path = Path(args.mission)
    try:
        mission_arg = args.mission
        if macros:
            mission_path = expand_template(mission_path, macros)
            mission_arg = str(mission_path)
            say(f"expanded {args.mission} into {mission_path}")
        if overloads:
            mission_path = overload_mission(mission_path, overloads)
            mission_arg = str(mission_path)
        mission = MissionFile.load(mission_path)
        only = set(args.only.replace(",", " ").split()) if args.only else None
        children, warnings = build_children(mission, mission_arg, only)
        between = mission.process_config("ANTLER").get_float("MSBetweenLaunches", 1000.0, lo=0) / 1000.0
        db_address = (mission.server_host, mission.server_port)
    except (ConfigError, OSError) as err:
        print(f"{PROG}: {err}", file=sys.stderr)
        return 2
    for warning in mission.warnings + warnings:
        say(f"warning: {warning}")
    if not children:
        print(f"{PROG}: nothing to launch in {mission_path}", file=sys.stderr)
        return 2
    if args.dry_run:
        for child in children:
            print(shlex.join(child.argv))
        return 0
    parent = os.getppid() if args.exit_with_parent else None
    return Launcher(children, between, db_address, args.stop_on_death, args.grace, parent).run()


if __name__ == "__main__":
    sys.exit(main())
