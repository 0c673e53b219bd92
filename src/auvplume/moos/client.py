"""The asynchronous MOOS client with pymoos 2021.1's API (``pymoos.comms``), in pure Python.

It behaves on the wire like libMOOS' ``MOOSAsyncCommClient`` (moos-protocol.md §6, §7.1, §10):

* one writer thread connects (retrying every second, forever), hand-shakes, calls the
  on-connect callback, then sends everything queued as one packet each time it wakes: when
  something is queued, or every 333 ms when idle. A TIMING heartbeat goes at the front of the
  first packet written after more than 1 s of real time since the last one;
* one reader thread per connection decodes packets, uses a leading TIMING echo for clock skew
  and the DB's write throttle, queues the rest in the inbox and calls the on-mail callback;
* ``notify``/``register`` only queue a message and return False when not connected; closing
  sends nothing; a lost connection forgets the registrations and the queues (as libMOOS'
  ``ClearResources``), so subscriptions belong in the on-connect callback;
* the time warp and the clock skew are process-global, as in libMOOS: ``time()`` is
  ``gettimeofday() × warp + skew``.

Differences from pymoos, on purpose:

* an exception raised in a callback is printed (traceback on stderr) and the client keeps
  running; pymoos aborts the whole process;
* ``notify(name, bytes)`` raises TypeError pointing at ``notify_binary`` instead of silently
  cutting the bytes at the first NUL;
* a handshake that fails other than by POISON (the DB closed the socket, timed out) is retried
  like a refused connection; only POISON (duplicate name) stops the client for good;
* extensions that pymoos does not expose (libMOOS has them): ``unregister`` (plain and
  wildcard; both always send), ``server_request`` (``ALL``, ``VAR_SUMMARY``, ``PROC_SUMMARY``,
  ``DB_CLEAR``), ``set_on_disconnect_callback``, ``post`` with ``fake_source`` (publish a
  ready-made message under another source), and ``moos_msg`` objects can be built from values
  with ``make_message`` (for tests and replays).

The clock (``time()``, the warp and the skew) is ``auvplume.moos.clock``, the message objects
``auvplume.moos.message``; both are re-exported here.

Why this file is longer than 600 lines: it is one class, ``comms``, whose API, writer thread and
reader threads share one connection's state (queues, registrations, the handshake, the close);
split, each part would reach into the others' private state.

Not provided: the comms-status monitoring calls (``enable_comms_status_monitoring``,
``get_client_comms_status(es)``), which need libMOOS' DB_QOS bookkeeping.
"""
from __future__ import annotations

import collections
import contextlib
import itertools
import queue
import socket
import sys
import threading
import time as _time
import traceback

from .codec import (
    PROTOCOL_STRING,
    SERVER_REQUEST_ID,
    DataType,
    Message,
    MsgType,
    PacketDecoder,
    ProtocolError,
    encode_message,
    format_wildcard,
    handshake_message,
    pack_encoded,
    timing_message,
    welcome_hostname,
)

TIMING_MESSAGE_PERIOD = 1.0         # s of real time between heartbeats
IDLE_WAKE = 0.333                   # s: the writer's idle wake-up
RECONNECT_PAUSE = 1.0               # s between connection attempts
HANDSHAKE_TIMEOUT = 5.0             # s to connect and to get the WELCOME
CLOSE_FLUSH_TIMEOUT = 1.0           # s close(nice=True) waits for the outbox and the DB's EOF
OUTBOX_PENDING_LIMIT = 2048         # past this the oldest half of the outbox is dropped
INBOX_PENDING_LIMIT = 2048          # past this the unread inbox is purged
SOCKET_BUFFER_BYTES = 128 * 1024    # libMOOS asks for 128 KB each way
RECV_CHUNK = 256 * 1024
DEFAULT_WARP_SCALE_FACTOR = 0.2     # TIME_WARP_AGGLOMERATION_CONSTANT
MAX_WARP_SCALE_FACTOR = 10.0

from .clock import (  # noqa: F401  (re-exported: pymoos' clock functions)
    MAX_TIME_WARP,
    _moos_time,
    _set_skew,
    _update_skew,
    get_moos_skew,
    get_moos_timewarp,
    local_time,
    set_moos_timewarp,
    time,
)
from .message import (  # noqa: F401  (re-exported: pymoos' message classes)
    is_little_end_in,
    make_message,
    moos_msg,
    moos_msg_list,
    pyMOOSException,
)


# --- the client ----------------------------------------------------------------------------

def _report_callback_error(what: str) -> None:
    print(f"auvplume.moos: exception in the {what} callback (the client keeps running):",
          file=sys.stderr)
    traceback.print_exc()


class _ActiveQueue:
    """A named queue with its own thread calling ``func(msg)`` for every message routed to it."""

    def __init__(self, name: str, func):
        self.name = name
        self.func = func
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name=f"active queue {name}", daemon=True)
        self._thread.start()

    def push(self, msg: moos_msg) -> None:
        self._queue.put(msg)

    def stop(self) -> None:
        self._queue.put(None)
        if self._thread is not threading.current_thread():
            self._thread.join(2.0)

    def _run(self) -> None:
        while True:
            msg = self._queue.get()
            if msg is None:
                return
            try:
                self.func(msg)
            except Exception:
                _report_callback_error(f"active queue '{self.name}'")


class _Connection:
    """One TCP connection to the DB and what was read during its handshake."""

    def __init__(self, sock: socket.socket, decoder: PacketDecoder, pending: list[list[Message]]):
        self.sock = sock
        self.decoder = decoder
        self.pending = pending
        self.alive = True
        self.reader: threading.Thread | None = None


class _Poisoned(Exception):
    pass


class base_comms_object:
    """pymoos' class hierarchy: comms -> base_async_comms -> base_sync_comms -> base_comms_object."""


class base_sync_comms(base_comms_object):
    pass


class base_async_comms(base_sync_comms):
    pass


class comms(base_async_comms):
    """``pymoos.comms``: an asynchronous MOOS client (see the module docstring)."""

    def __init__(self):
        self._name = ""
        self._host = ""
        self._port = 0
        self._state_lock = threading.RLock()     # connection state, callbacks, close
        self._out_lock = threading.Lock()        # outbox and message ids
        self._outbox: collections.deque[Message] = collections.deque()
        self._writing = False
        self._wake = threading.Event()
        self._in_lock = threading.Lock()
        self._inbox: collections.deque[Message] = collections.deque()
        self._quit = threading.Event()
        self._connected_event = threading.Event()
        self._connection: _Connection | None = None
        self._connected = False
        self._writer: threading.Thread | None = None
        self._next_id = itertools.count()
        self._registered: set[str] = set()
        self._published: set[str] = set()
        self._on_connect = None
        self._on_disconnect = None
        self._on_mail = None
        self._quiet = False
        self._verbose = False
        self._fake_source = False
        self._do_time_correction = True
        self._db_async = False
        self._db_host = ""
        self._community = ""
        self._outgoing_delay = 0.0
        self._warp_scale = DEFAULT_WARP_SCALE_FACTOR
        self._last_timing = 0.0
        self._outbox_warned = False
        self._bytes_sent = 0
        self._bytes_read = 0
        self._msgs_sent = 0
        self._msgs_read = 0
        self._pkts_read = 0
        self._active_queues: dict[str, _ActiveQueue] = {}
        self._routes: dict[str, set[str]] = {}
        self._server_reply: tuple[threading.Event, list] | None = None

    # -- lifecycle ----------------------------------------------------------------------

    def run(self, server: str, port: int, name: str) -> bool:
        """Start the I/O threads and return at once; connecting happens in the background."""
        if self.is_running():
            print("auvplume.moos: comms.run: the client is already running", file=sys.stderr)
            return False
        self._host, self._port, self._name = str(server), int(port), str(name)
        if self._on_connect is None and not self._quiet:
            print("auvplume.moos: warning: no connect callback has been specified", file=sys.stderr)
        self._quit.clear()
        self._writer = threading.Thread(target=self._writing_loop, name=f"{self._name} writing thread",
                                        daemon=True)
        self._writer.start()
        return True

    def close(self, nice: bool = True) -> bool:
        """Stop the threads and close the socket. No goodbye message: the DB just sees the FIN.

        ``nice``: first send what is queued (for up to CLOSE_FLUSH_TIMEOUT s), then half-close
        and let the DB finish reading before the socket goes: closing a socket with unread
        mail in it makes the kernel send a reset, and the DB would lose the last messages.
        """
        me = threading.current_thread()
        with self._state_lock:
            connection = self._connection
        in_io_thread = connection is not None and me in (self._writer, connection.reader)
        if nice and connection is not None and not in_io_thread:
            deadline = _time.monotonic() + CLOSE_FLUSH_TIMEOUT
            while (self._outbox or self._writing) and self._connected and _time.monotonic() < deadline:
                self._wake.set()
                _time.sleep(0.005)
        self._quit.set()
        self._wake.set()
        if connection is not None:
            if nice and not in_io_thread and connection.reader is not None and connection.reader.is_alive():
                with contextlib.suppress(OSError):
                    connection.sock.shutdown(socket.SHUT_WR)
                connection.reader.join(CLOSE_FLUSH_TIMEOUT)  # ends at the DB's EOF
            self._shutdown(connection.sock)
        # close() may be called from a callback, i.e. from the writer or the reader thread itself
        reader = connection.reader if connection is not None else None
        if me is not self._writer and me is not reader:
            if self._writer is not None:
                self._writer.join(5.0)
            if reader is not None:
                reader.join(5.0)
        for active in list(self._active_queues.values()):
            active.stop()
        self._active_queues.clear()
        self._routes.clear()
        return True

    def is_running(self) -> bool:
        return self._writer is not None and self._writer.is_alive()

    def is_connected(self) -> bool:
        return self._connected

    def is_asynchronous(self) -> bool:
        return True

    def wait_until_connected(self, n_ms: int) -> bool:
        """True as soon as the client is connected; False if it is not after ``n_ms`` ms."""
        return self._connected_event.wait(max(0.0, n_ms) / 1000.0) and self._connected

    # -- callbacks ----------------------------------------------------------------------

    def set_on_connect_callback(self, func) -> bool:
        """``func()`` runs on the writer thread after every handshake, before anything is sent."""
        self._on_connect = func
        return True

    def set_on_mail_callback(self, func) -> bool:
        """``func()`` runs on the reader thread after every packet that left mail; call fetch()."""
        self._on_mail = func
        return True

    def set_on_disconnect_callback(self, func) -> bool:
        """Extension (libMOOS SetOnDisconnectCallBack): ``func()`` after a connection is lost."""
        self._on_disconnect = func
        return True

    # -- mail -----------------------------------------------------------------------------

    def fetch(self) -> moos_msg_list:
        """Drain the inbox."""
        with self._in_lock:
            mail, self._inbox = self._inbox, collections.deque()
        return moos_msg_list(moos_msg(m) for m in mail if m.msg_type != MsgType.NULL)

    def register(self, *args, **kwargs) -> bool:
        """``register(name, interval=0)`` or the wildcard ``register(var_pattern, app_pattern, interval)``."""
        if len(args) + len(kwargs) >= 3 or "var_pattern" in kwargs or "app_pattern" in kwargs:
            return self._register_wildcard(*args, **kwargs)
        return self._register(*args, **kwargs)

    def _register(self, name: str, interval: float = 0) -> bool:
        if not self._connected:
            return False
        if not name:
            print("auvplume.moos: warning: cannot register for \"\" (empty string)", file=sys.stderr)
            return False
        ok = self._post(Message(MsgType.REGISTER, DataType.DOUBLE, name, time=time(), double=float(interval)))
        if ok:
            self._registered.add(name)
        return ok

    def _register_wildcard(self, var_pattern: str, app_pattern: str, interval: float) -> bool:
        if not var_pattern or not app_pattern:
            print("auvplume.moos: warning: empty pattern in a wildcard registration", file=sys.stderr)
            return False
        spec = format_wildcard(var_pattern, app_pattern, float(interval))
        return self._post(Message(MsgType.WILDCARD_REGISTER, DataType.STRING, self._name, time=time(),
                                  payload=spec.encode("utf-8", "surrogateescape")))

    def unregister(self, *args, **kwargs) -> bool:
        """Extension: ``unregister(name)`` sends U; ``unregister(var_pattern, app_pattern)`` sends /.

        Unlike libMOOS, both always send (libMOOS skips them when no plain registration is held).
        A wildcard unregister stops existing matching variables only: the DB keeps the filter
        for variables created later (moos-protocol.md §9).
        """
        if len(args) + len(kwargs) >= 2:
            return self._unregister_wildcard(*args, **kwargs)
        return self._unregister(*args, **kwargs)

    def _unregister(self, name: str) -> bool:
        if not self._connected:
            return False
        ok = self._post(Message(MsgType.UNREGISTER, DataType.DOUBLE, name, time=time(), double=0.0))
        if ok:
            self._registered.discard(name)
        return ok

    def _unregister_wildcard(self, var_pattern: str, app_pattern: str) -> bool:
        spec = format_wildcard(var_pattern, app_pattern, 0.0)
        return self._post(Message(MsgType.WILDCARD_UNREGISTER, DataType.STRING, self._name, time=time(),
                                  payload=spec.encode("utf-8", "surrogateescape")))

    def notify(self, name: str, value, *args, **kwargs) -> bool:
        """``notify(name, str|float, time=-1)`` or ``notify(name, str|float, aux_src, time=-1)``.

        Numbers (int, float, numpy scalars) are sent as doubles, ``str`` as a string. ``bytes``
        raise TypeError: use ``notify_binary`` (pymoos would cut them at the first NUL).
        """
        aux_src, stamp = _notify_extras(args, kwargs)
        if isinstance(value, str):
            message = Message(MsgType.NOTIFY, DataType.STRING, name, source_aux=aux_src,
                              payload=value.encode("utf-8", "surrogateescape"))
        elif isinstance(value, (bytes, bytearray, memoryview)):
            raise TypeError(f"notify({name!r}, bytes): use notify_binary() for binary data "
                            "(pymoos would silently cut it at the first NUL byte)")
        else:
            try:
                number = float(value)
            except (TypeError, ValueError):
                raise TypeError(f"notify({name!r}, ...): value must be a str or a number, "
                                f"not {type(value).__name__}") from None
            message = Message(MsgType.NOTIFY, DataType.DOUBLE, name, source_aux=aux_src, double=number)
        message.time = time() if stamp == -1 else stamp
        self._published.add(name)
        return self._post(message)

    def notify_binary(self, name: str, binary_data, time: float = -1) -> bool:
        """Publish bytes exactly (data type B). Like pymoos, not recorded in get_published()."""
        if isinstance(binary_data, str):
            binary_data = binary_data.encode("utf-8", "surrogateescape")
        stamp = float(time)
        message = Message(MsgType.NOTIFY, DataType.BINARY, name, payload=bytes(binary_data),
                          time=_moos_time() if stamp == -1 else stamp)
        return self._post(message)

    def server_request(self, what: str, timeout: float = 2.0) -> moos_msg_list:
        """Extension: ask the DB for ``ALL``, ``VAR_SUMMARY``, ``PROC_SUMMARY`` (or ``DB_CLEAR``).

        Returns the reply messages (id -2) in the order the DB sent them; they do not go to the
        inbox. Empty on timeout, when not connected, and for ``DB_CLEAR`` (which has no reply).
        """
        if not self._connected:
            return moos_msg_list()
        expect_reply = "DB_CLEAR" not in what
        waiter = (threading.Event(), [])
        if expect_reply:
            with self._in_lock:
                self._server_reply = waiter
        try:
            if not self._post(Message(MsgType.SERVER_REQUEST, DataType.STRING, what, time=time())):
                return moos_msg_list()
            if expect_reply:
                waiter[0].wait(timeout)
        finally:
            with self._in_lock:
                if self._server_reply is waiter:
                    self._server_reply = None
        return moos_msg_list(moos_msg(m) for m in waiter[1])

    def post(self, msg: "moos_msg | Message") -> bool:
        """Extension (libMOOS ``Post``): queue a ready-made message (``make_message``...).

        Its id is assigned here and its source becomes this client's name, except for a
        NOTIFY with a source when ``fake_source(True)`` is on (how a log player publishes
        under the logged names). Returns False when not connected.
        """
        message = msg.message if isinstance(msg, moos_msg) else msg
        if message.msg_type == MsgType.NOTIFY and message.data_type != DataType.BINARY:
            self._published.add(message.key)
        return self._post(message)

    def _post(self, message: Message) -> bool:
        """Queue a message for the writer (libMOOS ``Post``): stamps source and id."""
        if not self._connected:
            return False
        with self._out_lock:
            if not (self._fake_source and message.msg_type == MsgType.NOTIFY and message.source):
                message.source = self._name
            message.id = SERVER_REQUEST_ID if message.msg_type == MsgType.SERVER_REQUEST else next(self._next_id)
            outbox = self._outbox
            outbox.append(message)
            if len(outbox) > OUTBOX_PENDING_LIMIT:
                if not self._outbox_warned:
                    print("auvplume.moos: warning: the outbox is very full - ditching the oldest half "
                          "of the unsent mail", file=sys.stderr)
                    self._outbox_warned = True
                while len(outbox) > OUTBOX_PENDING_LIMIT // 2:
                    outbox.popleft()
        if not self._wake.is_set():
            self._wake.set()
        return True

    # -- information ------------------------------------------------------------------

    def is_registered_for(self, name: str) -> bool:
        return name in self._registered

    def get_registered(self) -> set[str]:
        """Plain registrations held on the current connection (wildcards are not listed)."""
        return set(self._registered)

    def get_published(self) -> set[str]:
        return set(self._published)

    def get_community_name(self) -> str:
        return self._community if self._connected else ""

    get_community = get_community_name

    def get_moos_name(self) -> str:
        return self._name

    def get_description(self) -> str:
        return f"{self._host}:{self._port}"

    def get_number_of_unread_messages(self) -> int:
        return len(self._inbox)

    def get_number_of_unsent_messages(self) -> int:
        return len(self._outbox)

    def get_number_bytes_sent(self) -> int:
        return self._bytes_sent

    def get_number_bytes_read(self) -> int:
        return self._bytes_read

    def get_number_messages_sent(self) -> int:
        return self._msgs_sent

    def get_number_message_read(self) -> int:
        return self._msgs_read

    # -- settings -----------------------------------------------------------------------

    def set_quiet(self, quiet: bool) -> None:
        """Less chatter on stderr. As in libMOOS, a quiet client keeps skew estimation on even
        when it shares a host with the DB (moos-protocol.md §6, the quiet quirk)."""
        self._quiet = bool(quiet)

    def set_verbose_debug(self, verbose: bool) -> None:
        """Print every packet sent and received on stderr."""
        self._verbose = bool(verbose)

    def set_comms_tick(self, comms_tick: int) -> bool:
        """Ignored: the asynchronous client has no comms tick."""
        return True

    def set_comms_control_timewarp_scale_factor(self, scale_factor: float) -> bool:
        if not 0.0 <= scale_factor <= MAX_WARP_SCALE_FACTOR:
            print("auvplume.moos: warning: comms scale factor out of range (0:10.0)", file=sys.stderr)
            return False
        self._warp_scale = float(scale_factor)
        return True

    def get_comms_control_timewarp_scale_factor(self) -> float:
        return self._warp_scale

    def do_local_time_correction(self, enable: bool) -> None:
        """Force clock-skew estimation on or off (normally decided at each handshake)."""
        self._do_time_correction = bool(enable)

    def fake_source(self, fake: bool) -> bool:
        """Extension (libMOOS FakeSource): ``post()`` keeps the source of NOTIFY messages."""
        self._fake_source = bool(fake)
        return True

    # -- active queues --------------------------------------------------------------------

    def add_active_queue(self, queue_name: str, func) -> bool:
        """A queue with its own thread: ``func(msg)`` for each message routed to it."""
        with self._in_lock:
            old = self._active_queues.pop(queue_name, None)
            self._active_queues[queue_name] = _ActiveQueue(queue_name, func)
        if old is not None:
            old.stop()
        return True

    def add_message_route_to_active_queue(self, queue_name: str, msg_name: str) -> bool:
        with self._in_lock:
            if queue_name not in self._active_queues:
                return False
            self._routes.setdefault(msg_name, set()).add(queue_name)
        return True

    def remove_message_route_to_active_queue(self, queue_name: str, msg_name: str) -> bool:
        with self._in_lock:
            queues = self._routes.get(msg_name)
            if not queues or queue_name not in queues:
                return False
            queues.discard(queue_name)
            if not queues:
                del self._routes[msg_name]
        return True

    def remove_active_queue(self, queue_name: str) -> bool:
        with self._in_lock:
            active = self._active_queues.pop(queue_name, None)
            for name in list(self._routes):
                self._routes[name].discard(queue_name)
                if not self._routes[name]:
                    del self._routes[name]
        if active is None:
            return False
        active.stop()
        return True

    def has_active_queue(self, queue_name: str) -> bool:
        return queue_name in self._active_queues

    def print_message_to_active_queue_routing(self) -> None:
        for name, queues in sorted(self._routes.items()):
            print(f"{name} -> {', '.join(sorted(queues))}")

    # -- the writer thread: connect, hand-shake, write ---------------------------------

    def _say(self, text: str) -> None:
        if not self._quiet:
            print(f"auvplume.moos: {self._name}: {text}", file=sys.stderr, flush=True)

    def _writing_loop(self) -> None:
        attempts = 0
        while not self._quit.is_set():
            connection = self._connect()
            if connection is None:
                if not self._quit.is_set():
                    if attempts == 0:
                        self._say(f"waiting for a MOOSDB at {self.get_description()} "
                                  f"(retrying every {RECONNECT_PAUSE:g} s)")
                    attempts += 1
                    self._quit.wait(RECONNECT_PAUSE)
                continue
            try:
                self._handshake(connection)
            except _Poisoned:
                self._shutdown(connection.sock, close=True)
                break
            except (OSError, ProtocolError) as e:
                self._shutdown(connection.sock, close=True)
                if not self._quit.is_set():
                    if attempts == 0:
                        self._say(f"handshake with {self.get_description()} failed ({e}); retrying")
                    attempts += 1
                    self._quit.wait(RECONNECT_PAUSE)
                continue
            attempts = 0
            self._serve(connection)
        self._connected = False
        self._connected_event.clear()

    def _connect(self) -> _Connection | None:
        sock = None
        try:
            sock = socket.socket(socket.AF_INET6 if ":" in self._host else socket.AF_INET, socket.SOCK_STREAM)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SOCKET_BUFFER_BYTES)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, SOCKET_BUFFER_BYTES)
            sock.settimeout(HANDSHAKE_TIMEOUT)
            sock.connect((self._host, self._port))
        except OSError:
            if sock is not None:
                sock.close()
            return None
        connection = _Connection(sock, PacketDecoder(), [])
        with self._state_lock:
            self._connection = connection
        if self._quit.is_set():          # close() ran while we were connecting
            self._shutdown(sock, close=True)
            return None
        return connection

    def _handshake(self, connection: _Connection) -> None:
        sock = connection.sock
        self._bytes_sent = self._bytes_read = 0
        if self._do_time_correction:
            _set_skew(0.0)
        packet = pack_encoded([encode_message(handshake_message(self._name, time()))])
        sock.sendall(PROTOCOL_STRING + packet)
        packets: list[list[Message]] = []
        while not packets:
            data = sock.recv(RECV_CHUNK)
            if not data:
                raise ConnectionResetError("the MOOSDB closed the connection during the handshake")
            self._bytes_read += len(data)
            packets = connection.decoder.feed(data)
        first = packets[0]
        if not first:
            raise ProtocolError("empty packet instead of WELCOME")
        welcome = first[0]
        if welcome.msg_type == MsgType.POISON:
            print(f"auvplume.moos: {self._name}: the MOOSDB refused the connection: "
                  f"\"{welcome.text}\"; giving up", file=sys.stderr, flush=True)
            raise _Poisoned()
        if welcome.msg_type != MsgType.WELCOME:
            raise ProtocolError(f"expected WELCOME, got message type {welcome.msg_type!r}")
        connection.pending = [first[1:]] + packets[1:] if len(first) > 1 else packets[1:]
        self._community = welcome.community
        self._db_async = welcome.text.lower() == "asynchronous"
        self._db_host = welcome_hostname(welcome) or ""
        if not self._quiet and welcome.source_aux:
            self._do_time_correction = self._db_host != socket.gethostname()
        if self._do_time_correction:
            _set_skew(welcome.double)
        sock.settimeout(None)

    def _serve(self, connection: _Connection) -> None:
        """Connected: call on-connect, start the reader, write until the connection is lost."""
        sock = connection.sock
        with self._state_lock:
            self._connected = True
        self._msgs_sent = 0
        self._say(f"connected to the MOOSDB at {self.get_description()} (community {self._community})")
        if self._on_connect is not None:
            try:
                if self._on_connect() is False and not self._quiet:
                    self._say("the on-connect callback returned False")
            except Exception:
                _report_callback_error("on-connect")
        # after on-connect, so that wait_until_connected() also means "registrations queued"
        self._connected_event.set()
        connection.reader = threading.Thread(target=self._reading_loop, args=(connection,),
                                             name=f"{self._name} reading thread", daemon=True)
        connection.reader.start()
        try:
            while connection.alive and not self._quit.is_set():
                if not self._outbox:
                    self._wake.wait(IDLE_WAKE)
                self._wake.clear()
                if not connection.alive or self._quit.is_set():
                    break
                self._write(sock)
        except OSError:
            pass
        self._lose(connection)
        self._shutdown(sock, close=False)
        if connection.reader is not threading.current_thread():
            connection.reader.join(5.0)
        sock.close()
        if not self._quit.is_set():
            self._say("lost the connection to the MOOSDB; reconnecting")
            if self._on_disconnect is not None:
                try:
                    self._on_disconnect()
                except Exception:
                    _report_callback_error("on-disconnect")

    def _write(self, sock: socket.socket) -> None:
        with self._out_lock:
            batch, self._outbox = self._outbox, collections.deque()
        real_now = _time.time()
        if real_now - self._last_timing > TIMING_MESSAGE_PERIOD:
            batch.appendleft(timing_message(local_time()))
            self._last_timing = real_now
        if not batch:
            return
        data = pack_encoded([encode_message(m) for m in batch])
        self._writing = True
        try:
            sock.sendall(data)
        finally:
            self._writing = False
        self._bytes_sent += len(data)
        self._msgs_sent += len(batch)
        if self._verbose:
            print(f"auvplume.moos: {self._name}: sent {len(batch)} message(s), {len(data)} bytes: "
                  + ", ".join(f"{m.msg_type}:{m.key}" for m in batch), file=sys.stderr)
        # libMOOS MonitorAndLimitWriteSpeed: the DB-requested delay, or warp x scale ms
        warp = get_moos_timewarp()
        warp_delay_ms = warp * self._warp_scale if warp > 1.0 else 0.0
        delay_ms = int(max(self._outgoing_delay * 1000.0, warp_delay_ms))
        if delay_ms > 0:
            self._quit.wait(delay_ms / 1000.0)

    def _lose(self, connection: _Connection) -> None:
        """Mark a connection dead and forget its state (libMOOS OnCloseConnection/ClearResources)."""
        with self._state_lock:
            if not connection.alive:
                return
            connection.alive = False
            if self._connection is connection:
                self._connected = False
                self._connected_event.clear()
                with self._out_lock:
                    self._outbox.clear()
                with self._in_lock:
                    self._inbox.clear()
                self._registered.clear()
                self._db_host = ""
        self._wake.set()

    @staticmethod
    def _shutdown(sock: socket.socket, close: bool = False) -> None:
        try:
            sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        if close:
            sock.close()

    # -- the reader thread ----------------------------------------------------------------

    def _reading_loop(self, connection: _Connection) -> None:
        sock = connection.sock
        decoder = connection.decoder
        packets = connection.pending
        try:
            while True:
                for packet in packets:
                    self._handle_packet(packet)
                if not connection.alive:
                    break
                data = sock.recv(RECV_CHUNK)
                if not data:
                    break
                self._bytes_read += len(data)
                packets = decoder.feed(data)
        except ProtocolError as e:
            self._say(f"garbage from the MOOSDB ({e}); dropping the connection")
        except OSError:
            pass
        self._lose(connection)

    def _handle_packet(self, messages: list[Message]) -> None:
        rx_time = local_time()
        self._pkts_read += 1
        if self._verbose:
            print(f"auvplume.moos: {self._name}: read {len(messages)} message(s): "
                  + ", ".join(f"{m.msg_type}:{m.key}" for m in messages), file=sys.stderr)
        if messages:
            head = messages[0]
            if head.msg_type == MsgType.TIMING:
                if self._do_time_correction and self._pkts_read > 1:
                    _update_skew(head.time, head.double, rx_time)
                if self._db_async:
                    self._outgoing_delay = max(0.0, head.double_aux)
                messages = messages[1:]
            elif head.msg_type == MsgType.NULL:      # an old, synchronous-style DB
                if self._do_time_correction:
                    db_time = head.double
                    _update_skew(db_time + (db_time - rx_time), db_time, rx_time)
                messages = messages[1:]
        if not messages:
            return
        routed = []
        with self._in_lock:
            waiter = self._server_reply
            if waiter is not None and any(m.id == SERVER_REQUEST_ID for m in messages):
                waiter[1].extend(m for m in messages if m.id == SERVER_REQUEST_ID)
                messages = [m for m in messages if m.id != SERVER_REQUEST_ID]
                self._server_reply = None
                waiter[0].set()
            if self._routes:
                kept = []
                for m in messages:
                    queues = self._routes.get(m.key)
                    if queues:
                        routed.extend((self._active_queues[q], m) for q in queues if q in self._active_queues)
                    else:
                        kept.append(m)
                messages = kept
            inbox = self._inbox
            if len(inbox) > INBOX_PENDING_LIMIT:
                print(f"auvplume.moos: {self._name}: too many unread incoming messages "
                      f"[{len(inbox)}]: purging (the user must fetch mail)", file=sys.stderr)
                inbox.clear()
            inbox.extend(messages)
            self._msgs_read += len(messages) + len(routed)
            mail_present = bool(inbox)
        for active, m in routed:
            active.push(moos_msg(m))
        if mail_present and self._on_mail is not None and not self._quit.is_set():
            try:
                if self._on_mail() is False and self._verbose:
                    self._say("the mail callback returned False")
            except Exception:
                _report_callback_error("on-mail")


def _notify_extras(args: tuple, kwargs: dict) -> tuple[str, float]:
    """The (aux_src, time) of pymoos' notify overloads: (time), (aux_src), (aux_src, time)."""
    aux_src, stamp = kwargs.pop("aux_src", ""), kwargs.pop("time", -1.0)
    if kwargs:
        raise TypeError(f"notify() got unexpected keyword arguments {sorted(kwargs)}")
    if len(args) == 1:
        if isinstance(args[0], str):
            aux_src = args[0]
        else:
            stamp = args[0]
    elif len(args) == 2:
        aux_src, stamp = args
    elif len(args) > 2:
        raise TypeError("notify(name, value, [aux_src,] [time]) takes at most 4 arguments")
    if not isinstance(aux_src, str):
        raise TypeError(f"notify(): aux_src must be a str, not {type(aux_src).__name__}")
    return aux_src, float(stamp)
