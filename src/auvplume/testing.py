"""Helpers for tests that run real processes talking MOOS over real sockets on 127.0.0.1.

* ``free_port()`` - a TCP port nobody listens on right now.
* ``MoosDB()`` - ``auvplume db`` in a subprocess; ``with MoosDB() as db: db.port``. It stops by
  itself if the test process dies (``--exit-with-parent``, ``--lifetime``).
* ``write_mission(path, port, process, params)`` - a one-block mission file for an app.
* ``run_process(cmd)`` - any subprocess with its output in a log file, killed (with its process
  group) on exit.
* ``run_cli(*argv)`` - ``auvplume ARGV`` in this process: a ``CompletedProcess`` with its output.
* ``moos_ivp_program(name)`` - a real MOOS-IvP program (nsplug, pHelmIvP, ...) from
  ``AUVPLUME_MOOS_BIN`` or PATH, or None: tests comparing with the real thing skip without it.
* ``Watcher(port, subscribe=[...])`` - a small embedded MOOS client that records every mail and
  can ``wait_for(name, predicate, timeout)``. It speaks the codec directly, so it is an oracle
  independent of ``auvplume.moos.client``.

Everything here raises ``TimeoutError``/``RuntimeError`` with the process log or the mail seen
so far, so that a failing test says why.
"""
from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Callable, Iterable

from auvplume.moos import codec
from auvplume.moos.launcher import free_port  # noqa: F401  (re-exported for tests)
from auvplume.moos.codec import DataType, Message, MsgType

LOCALHOST = "127.0.0.1"
HEARTBEAT_PERIOD = 0.5   # Watcher's TIMING period: well inside any client timeout >= 1 s


def moos_ivp_program(name: str) -> str | None:
    """The path of a real MOOS-IvP program: AUVPLUME_MOOS_BIN first, then PATH."""
    bin_dir = os.environ.get("AUVPLUME_MOOS_BIN")
    return (bin_dir and shutil.which(name, path=bin_dir)) or shutil.which(name)


def wait_for_port(port: int, host: str = LOCALHOST, timeout: float = 10.0,
                  alive: Callable[[], bool] = lambda: True) -> None:
    """Block until something accepts TCP connections on host:port."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            with socket.create_connection((host, port), timeout=0.5):
                return
        except OSError:
            if not alive():
                raise RuntimeError(f"the process meant to listen on {host}:{port} has exited")
            if time.monotonic() > deadline:
                raise TimeoutError(f"nothing accepted connections on {host}:{port} within {timeout:g} s")
            time.sleep(0.05)


def _tail(path: Path, lines: int = 40) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except OSError:
        return "(no log)"


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _temporary_log(prefix: str) -> Path:
    """A new empty log file in the temporary directory (remove it with :func:`_remove_log`)."""
    fd, path = tempfile.mkstemp(prefix=prefix, suffix=".log")
    os.close(fd)
    return Path(path)


def _remove_log(path: Path) -> str:
    """Remove a temporary log; what it held."""
    try:
        text = path.read_text(errors="replace")
    except OSError:
        text = ""
    with contextlib.suppress(OSError):
        path.unlink()
    return text


class Process:
    """A subprocess started by ``run_process``: its Popen, log file and output so far.

    A ``temporary`` log is removed when the process is stopped; its output stays readable."""

    def __init__(self, cmd, log_path: Path, env=None, cwd=None, temporary: bool = False):
        self.cmd = [str(c) for c in cmd]
        self.log_path = Path(log_path)
        self.temporary = temporary
        self._final_output: str | None = None
        self._log = open(self.log_path, "ab")
        # SIGINT as a terminal gives it: a test run from a background job would otherwise pass
        # on that job's ignored SIGINT, and a child's Ctrl-C handling could not be tested
        self.popen = subprocess.Popen(self.cmd, stdout=self._log, stderr=subprocess.STDOUT,
                                      stdin=subprocess.DEVNULL, env=env, cwd=cwd, start_new_session=True,
                                      preexec_fn=_default_sigint)

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def output(self) -> str:
        if self._final_output is not None:
            return self._final_output
        self._log.flush()
        return self.log_path.read_text(errors="replace")

    def wait_for_output(self, text: str, timeout: float = 10.0) -> str:
        """Wait until the log contains ``text``; returns the whole log."""
        deadline = time.monotonic() + timeout
        while True:
            out = self.output()
            if text in out:
                return out
            if not self.alive():
                raise RuntimeError(f"{self.cmd[0]} exited ({self.popen.returncode}) before printing "
                                   f"{text!r}:\n{_tail(self.log_path)}")
            if time.monotonic() > deadline:
                raise TimeoutError(f"{text!r} not in the output of {' '.join(self.cmd)} after "
                                   f"{timeout:g} s:\n{_tail(self.log_path)}")
            time.sleep(0.05)

    def wait(self, timeout: float = 10.0) -> int:
        return self.popen.wait(timeout)

    def signal(self, sig: int) -> None:
        """Send a signal to the whole process group the child leads."""
        if self.alive():
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.popen.pid, sig)

    def stop(self, grace: float = 3.0) -> int:
        """SIGTERM the process group, SIGKILL after ``grace`` seconds; returns the exit code."""
        if self.alive():
            self.signal(signal.SIGTERM)
            try:
                self.popen.wait(grace)
            except subprocess.TimeoutExpired:
                self.signal(signal.SIGKILL)
                self.popen.wait(grace)
        # children left behind in the group (launchers) go too
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.popen.pid, signal.SIGKILL)
        self._log.close()
        if self.temporary and self._final_output is None:
            self._final_output = _remove_log(self.log_path)
        return self.popen.returncode

    def kill(self) -> None:
        """SIGKILL at once, as a crash would."""
        self.signal(signal.SIGKILL)
        self.popen.wait(5)


@contextlib.contextmanager
def run_process(cmd: Iterable, *, log_path=None, env=None, cwd=None, grace: float = 3.0):
    """Run ``cmd`` for the duration of the ``with`` block; output goes to ``log_path``."""
    temporary = log_path is None
    if temporary:
        log_path = _temporary_log("auvplume-")
    proc = Process(list(cmd), Path(log_path), env=env, cwd=cwd, temporary=temporary)
    try:
        yield proc
    finally:
        proc.stop(grace)



def write_mission(path: Path, port: int, process: str, params=(), *, community: str = "test",
                  host: str = LOCALHOST, **globals_) -> Path:
    """A one-block mission file: the DB's host and port, the community, any other globals
    (``LatOrigin=...``), and ``process``'s ProcessConfig with ``params`` (a mapping; AppTick and
    CommsTick are 10 unless it says otherwise)."""
    params = {"AppTick": 10, "CommsTick": 10, **dict(params)}
    block = "".join(f"  {key} = {value}\n" for key, value in params.items())
    head = [f"ServerHost = {host}", f"ServerPort = {port}", f"Community = {community}"]
    head += [f"{key} = {value}" for key, value in globals_.items()]
    path = Path(path)
    path.write_text("\n".join(head) + f"\n\nProcessConfig = {process}\n{{\n{block}}}\n")
    return path


def auvplume_command(*args) -> list[str]:
    """``auvplume ARGS`` run with this interpreter (no reliance on PATH)."""
    return [sys.executable, "-m", "auvplume", *map(str, args)]


class MoosDB:
    """``auvplume db`` in a subprocess on 127.0.0.1; a context manager.

    ``MoosDB()`` picks a free port; extra arguments go to ``auvplume db`` (for example
    ``"--warp", "10"`` or a mission file). ``kill()`` and ``start()`` let a test crash and restart
    the DB on the same port.

    With ``AUVPLUME_MOOSDB=/path/to/MOOSDB`` in the environment the real MOOSDB runs instead
    (``--community/--warp/--timeout/--response`` are translated to its options), so that the same
    tests can check the real DB. It listens on every interface and does not stop by itself if
    the test process is killed.
    """

    REAL_OPTIONS = {"--community": "--moos_community", "--warp": "--moos_time_warp",
                    "--timeout": "--moos_timeout", "--response": "--response"}

    def __init__(self, port: int | None = None, *args, log_path=None, lifetime: float = 900.0,
                 startup_timeout: float = 15.0):
        self.port = free_port() if port is None else port
        self.host = LOCALHOST
        self.args = [str(a) for a in args]
        self.lifetime = lifetime
        self.startup_timeout = startup_timeout
        self._temporary_log = log_path is None  # removed on leaving the ``with`` block
        self.log_path = _temporary_log(f"moosdb-{self.port}-") if self._temporary_log else Path(log_path)
        self.process: Process | None = None
        self._final_output: str | None = None

    def command(self) -> list[str]:
        real = os.environ.get("AUVPLUME_MOOSDB")
        if real:
            return [real, *self._real_args(), f"--moos_port={self.port}", "--moos_suicide_disable",
                    "--moos_no_colour", f"--audit_port={free_port()}"]
        return auvplume_command("db", *self.args, "--port", self.port, "--host", self.host,
                                "--exit-with-parent", "--lifetime", f"{self.lifetime:g}")

    def _real_args(self) -> list[str]:
        out, args = [], iter(self.args)
        for arg in args:
            name, sep, value = arg.partition("=")
            if name in self.REAL_OPTIONS:
                out.append(f"{self.REAL_OPTIONS[name]}={value if sep else next(args)}")
            elif arg.startswith("-"):
                raise ValueError(f"{arg} has no equivalent for the real MOOSDB")
            else:
                out.append(arg)
        return out

    def start(self) -> "MoosDB":
        self.process = Process(self.command(), self.log_path)
        try:
            wait_for_port(self.port, self.host, self.startup_timeout, self.process.alive)
        except (RuntimeError, TimeoutError) as err:
            self.process.stop()
            raise RuntimeError(f"{err}\n{_tail(self.log_path)}") from None
        return self

    def kill(self) -> None:
        """SIGKILL the DB, as a crash would."""
        if self.process is not None:
            self.process.kill()

    def stop(self) -> None:
        if self.process is not None:
            self.process.stop()

    def output(self) -> str:
        if self._final_output is not None:
            return self._final_output
        return self.process.output() if self.process else ""

    def __enter__(self) -> "MoosDB":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
        if self._temporary_log:
            self._final_output = _remove_log(self.log_path)


class Watcher:
    """A minimal asynchronous MOOS client for tests: records mail, waits for variables.

    ``subscribe`` takes variable names, or glob patterns (``*``/``?``) sent as wildcard
    registrations. Messages are ``auvplume.moos.codec.Message`` objects (``.double``,
    ``.text``, ``.payload``, ``.source``, ...). While ``wait_for`` waits it sends a NULL message
    every ``poll`` seconds so that the DB also hands over mail it does not push by itself
    (DB_EVENT, DB_TIME, ...); the real MOOSDB ignores NULL messages from async clients too.
    """

    def __init__(self, port: int, subscribe: Iterable[str] = (), name: str = "test_watcher",
                 host: str = LOCALHOST, timeout: float = 10.0, warp: float = 1.0):
        self.name = name
        self.warp = warp
        self.mail: list[Message] = []
        self.welcome: Message | None = None
        self._cond = threading.Condition()
        self._send_lock = threading.Lock()
        self._next_id = 0
        self._closed = False
        self._closing = False
        self._error: BaseException | None = None
        self._decoder = codec.PacketDecoder()
        self._sock = self._connect(host, port, timeout)
        self._last_beat = 0.0
        self._thread = threading.Thread(target=self._read_loop, name=f"Watcher-{name}", daemon=True)
        self._thread.start()
        for pattern in subscribe:
            if any(c in pattern for c in "*?"):
                self.register_wildcard(pattern)
            else:
                self.register(pattern)

    def moos_time(self) -> float:
        return time.time() * self.warp

    def _connect(self, host: str, port: int, timeout: float) -> socket.socket:
        deadline = time.monotonic() + timeout
        while True:
            try:
                sock = socket.create_connection((host, port), timeout=timeout)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.05)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.sendall(codec.handshake_bytes(self.name, self.moos_time()))
        while True:
            data = sock.recv(65536)
            if not data:
                sock.close()
                raise ConnectionError(f"the DB at {host}:{port} closed the connection during the handshake")
            packets = self._decoder.feed(data)
            if packets:
                break
        first = packets[0][0]
        if first.msg_type == MsgType.POISON:
            sock.close()
            raise ConnectionError(f"poisoned by the DB: {first.text}")
        if first.msg_type != MsgType.WELCOME:
            sock.close()
            raise ConnectionError(f"expected WELCOME, got {first}")
        self.welcome = first
        self._store([m for p in packets[1:] for m in p])
        sock.settimeout(0.25)
        return sock

    # --- sending ------------------------------------------------------------------------------

    def send(self, *messages: Message) -> None:
        with self._send_lock:
            self._sock.sendall(codec.encode_packet(list(messages)))

    def _post(self, m: Message) -> None:
        """Stamp source and the next id, as libMOOS' Post does, and send."""
        m.source = self.name
        with self._send_lock:
            m.id = self._next_id
            self._next_id += 1
            self._sock.sendall(codec.encode_packet([m]))

    def register(self, name: str, interval: float = 0.0) -> None:
        self._post(Message(MsgType.REGISTER, DataType.DOUBLE, name, double=interval, time=self.moos_time()))

    def register_wildcard(self, var_pattern: str, app_pattern: str = "*", interval: float = 0.0) -> None:
        spec = codec.format_wildcard(var_pattern, app_pattern, interval)
        self._post(Message(MsgType.WILDCARD_REGISTER, DataType.STRING, self.name, time=self.moos_time(),
                           payload=spec.encode()))

    def notify(self, name: str, value, time: float | None = None) -> None:
        """float/int -> double, str -> string, bytes -> binary."""
        t = self.moos_time() if time is None else time
        if isinstance(value, (bytes, bytearray, memoryview)):
            m = Message(MsgType.NOTIFY, DataType.BINARY, name, time=t, payload=bytes(value))
        elif isinstance(value, str):
            m = Message(MsgType.NOTIFY, DataType.STRING, name, time=t, payload=value.encode())
        else:
            m = Message(MsgType.NOTIFY, DataType.DOUBLE, name, time=t, double=float(value))
        self._post(m)

    def poke(self) -> None:
        """A NULL message: the DB answers it with any mail it holds for us."""
        self.send(codec.null_message(source=self.name))

    # --- receiving ----------------------------------------------------------------------------

    def _store(self, messages: list[Message]) -> None:
        mail = [m for m in messages if m.msg_type not in (MsgType.TIMING, MsgType.NULL)]
        if mail:
            with self._cond:
                self.mail.extend(mail)
                self._cond.notify_all()

    def _read_loop(self) -> None:
        try:
            while not self._closed:
                now = time.monotonic()
                if not self._closing and now - self._last_beat >= HEARTBEAT_PERIOD:
                    self._last_beat = now
                    self.send(codec.timing_message(self.moos_time()))
                try:
                    data = self._sock.recv(1 << 20)
                except socket.timeout:
                    continue
                if not data:
                    raise ConnectionError("the DB closed the connection")
                for packet in self._decoder.feed(data):
                    self._store(packet)
        except BaseException as err:  # recorded and re-raised by wait_for
            if not self._closed:
                self._error = err
            with self._cond:
                self._cond.notify_all()

    @property
    def connected(self) -> bool:
        return not self._closed and self._error is None

    def messages(self, name: str | None = None) -> list[Message]:
        with self._cond:
            return [m for m in self.mail if name is None or m.key == name]

    def latest(self, name: str) -> Message | None:
        found = self.messages(name)
        return found[-1] if found else None

    def wait_for(self, name: str, predicate: Callable[[Message], bool] | None = None,
                 timeout: float = 10.0, since: int = 0, poll: float = 0.2) -> Message:
        """The first mail of ``name`` (at index >= ``since`` in ``mail``) that satisfies
        ``predicate``; raises TimeoutError listing what did arrive."""
        deadline = time.monotonic() + timeout
        next_poke = time.monotonic() + poll
        scanned = since
        with self._cond:
            while True:
                for m in self.mail[scanned:]:
                    if m.key == name and (predicate is None or predicate(m)):
                        return m
                scanned = max(scanned, len(self.mail))
                if self._error is not None:
                    raise ConnectionError(f"watcher {self.name} lost the DB: {self._error}")
                now = time.monotonic()
                if now >= deadline:
                    seen = sorted({m.key for m in self.mail})
                    last = self._latest_locked(name)
                    raise TimeoutError(f"no matching {name} within {timeout:g} s; last {name}: {last}; "
                                       f"variables seen: {seen}")
                if poll and now >= next_poke:
                    next_poke = now + poll
                    self._cond.release()
                    try:
                        self.poke()
                    finally:
                        self._cond.acquire()
                self._cond.wait(min(deadline, next_poke) - now if poll else deadline - now)

    def _latest_locked(self, name: str) -> Message | None:
        for m in reversed(self.mail):
            if m.key == name:
                return m
        return None

    def close(self) -> None:
        """Half-close, wait for the DB's EOF, then close: a socket closed with unread mail
        in it is reset by the kernel, and the DB would drop what we sent last."""
        self._closing = True
        with contextlib.suppress(OSError):
            self._sock.shutdown(socket.SHUT_WR)
        self._thread.join(2)
        self._closed = True
        with contextlib.suppress(OSError):
            self._sock.close()
        self._thread.join(2)

    def __enter__(self) -> "Watcher":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def run_cli(*argv) -> subprocess.CompletedProcess:
    """``auvplume ARGV`` in this process: (returncode, stdout, stderr), argparse's exits included."""
    import io

    from auvplume import cli

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = cli.main([str(arg) for arg in argv])
        except SystemExit as exit:
            code = exit.code
    return subprocess.CompletedProcess(argv, code, out.getvalue(), err.getvalue())
