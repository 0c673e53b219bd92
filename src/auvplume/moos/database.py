"""The MOOSDB itself, with no I/O: clients, variables, mail boxes and the rules they follow.

It is an asyncio MOOSDB, wire-compatible with MOOS V10 (``auvplume db``).

Semantics follow core-moos' ``CMOOSDB`` and ``ThreadedCommServer`` (``moos-protocol.md`` §6-11):
registration with per-client intervals, wildcard filters, the current value on register, the
variable type fixed at first write, duplicate-name POISON, TIMING echoes carrying the
consolidation period, NULL-first replies to synchronous clients, pushes to asynchronous clients
after any NOTIFY, the DB_* variables, server requests and time warp.

As in the real DB, every packet that holds a NOTIFY is followed by one push packet to each
asynchronous client with mail waiting. Differences, on purpose: it binds 127.0.0.1 unless
``--host`` says otherwise (the real DB listens on every interface); there is no 100 ms pause
after ``accept``; malformed bytes, an empty client name, a client that reads nothing for 6 s,
a packet over the size limit or one that does not arrive whole within the client timeout cost
that one connection (with a message on stderr) and never the DB;
``--response`` puts exact client names before globs, as core-moos' comments intend; mail is not
held for names that are not connected (source faking).

Limits, so that no client can stall or exhaust the DB (the real MOOSDB has none of them):

* before its handshake a connection may send only a name-sized packet (``HANDSHAKE_MAX_PACKET``),
  and at most ``MAX_PENDING_CONNECTIONS`` may be in their handshake (more are closed at once);
  after it a packet may be at most ``--max-packet`` bytes (mission global ``MaxPacketSize``,
  default ``DEFAULT_MAX_PACKET`` = 16 MB; a 1200-sample ping is 1.3 kB);
* a packet must arrive whole within the client timeout of its first byte (dribbling is not talking);
* mail waiting for a client that does not read is bounded (``MAX_QUEUE_BYTES``,
  ``MAX_QUEUE_MESSAGES``): the oldest is dropped and counted; the DB warns on stderr and
  publishes ``DB_MAIL_DROPPED = name=count,...`` (cumulative, while anything was dropped); a
  client that has read nothing for ``SEND_STALL_TIMEOUT`` is disconnected;
* wildcard patterns are matched in linear time, are at most 256 characters, and a client may
  hold at most ``MAX_FILTERS_PER_CLIENT`` of them.
"""
from __future__ import annotations

import socket
from collections import deque
from datetime import datetime
from functools import partial

from auvplume.moos import clock, codec, console
from auvplume.moos.codec import DataType, Message, MsgType

DEFAULT_PORT = 9000
SUMMARY_PERIOD = 2.0             # DB_* refresh period, DB MOOS seconds
HANDSHAKE_TIMEOUT = 5.0          # seconds for the protocol string and the name packet
SEND_STALL_TIMEOUT = 6.0         # a client that reads nothing for this long is dropped
HANDSHAKE_MAX_PACKET = 64 * 1024  # the name packet: a few hundred bytes in practice
MAX_PENDING_CONNECTIONS = 64     # sockets still in their handshake (each may hold 64 kB for 5 s)
DEFAULT_MAX_PACKET = 16 * 1024 * 1024
MAX_QUEUE_BYTES = 8 * 1024 * 1024   # mail waiting for one client, beyond what its socket holds
MAX_QUEUE_MESSAGES = 50_000
MAX_FILTERS_PER_CLIENT = 256     # wildcard registrations: every new variable is matched to each
WRITE_HIGH_WATER = 256 * 1024    # unread bytes in a socket's buffer before mail waits in the queue
MAX_TIME_WARP = 400.0


log = partial(console.say, stdout=True)
warn = console.say


class Subscription:
    __slots__ = ("period", "last_sent")

    def __init__(self, period: float):
        self.period = period
        self.last_sent = 0.0


class Variable:
    """One DB variable (``CMOOSDBVar``)."""

    __slots__ = ("name", "data_type", "time", "double", "payload", "writer", "source_aux",
                 "community", "written_time", "written_count", "write_freq", "stats_time",
                 "stats_writes", "subscribers", "writers")

    def __init__(self, name: str, data_type: str = DataType.NOT_SET):
        self.name = name
        self.data_type = data_type
        self.time = -1.0
        self.double = -1.0
        self.payload = b""
        self.writer = ""
        self.source_aux = ""
        self.community = ""
        self.written_time = -1.0
        self.written_count = 0
        self.write_freq = 0.0
        self.stats_time = 0.0
        self.stats_writes = 0
        self.subscribers: dict[str, Subscription] = {}
        self.writers: set[str] = set()

    def reset(self) -> None:
        self.time = self.double = self.written_time = -1.0
        self.payload = b""
        self.writer = ""
        self.writers.clear()
        self.written_count = 0
        self.write_freq = 0.0

    def as_message(self) -> Message:
        """The stored value as mail (``Var2Msg``): id -1, the last writer's time and source."""
        return Message(MsgType.NOTIFY, self.data_type, self.name, -1, self.writer, self.source_aux,
                       self.community, self.time,
                       self.double if self.data_type == DataType.DOUBLE else -1.0, -1.0,
                       self.payload if self.data_type in (DataType.STRING, DataType.BINARY) else b"")


class MailBox:
    """Encoded mail waiting for one client, bounded: past the limits the oldest is dropped."""

    __slots__ = ("owner", "items", "size", "dropped", "dropping")

    def __init__(self, owner: str):
        self.owner = owner
        self.items: deque[bytes] = deque()
        self.size = 0
        self.dropped = 0          # since the client connected
        self.dropping = False     # dropped since the last time the box was emptied

    def __bool__(self) -> bool:
        return bool(self.items)

    def append(self, wire: bytes) -> None:
        self.items.append(wire)
        self.size += len(wire)
        if self.size > MAX_QUEUE_BYTES or len(self.items) > MAX_QUEUE_MESSAGES:
            items = self.items
            while len(items) > 1 and (self.size > MAX_QUEUE_BYTES or len(items) > MAX_QUEUE_MESSAGES):
                self.size -= len(items.popleft())
                self.dropped += 1
            if not self.dropping:
                self.dropping = True
                warn(f'mail for "{self.owner}" is piling up past {MAX_QUEUE_BYTES} bytes or '
                     f"{MAX_QUEUE_MESSAGES} messages: dropping the oldest")

    def take(self) -> list[bytes]:
        if self.dropping:
            self.dropping = False
            warn(f'"{self.owner}" is reading again; {self.dropped} messages dropped for it so far')
        out = list(self.items)
        self.clear()
        return out

    def clear(self) -> None:
        self.items.clear()
        self.size = 0


class Latency:
    """Per-client TIMING latency statistics behind DB_QOS (``ServerAudit``)."""

    __slots__ = ("count", "maximum", "minimum", "average", "recent", "total")

    def __init__(self):
        self.count = 0
        self.maximum, self.minimum, self.average, self.recent, self.total = 0.0, 1e9, 0.0, 0.0, 0.0

    def add(self, ms: float) -> None:
        self.maximum = max(self.maximum, ms)
        self.minimum = min(self.minimum, ms)
        self.total += ms
        self.count += 1
        if self.count >= 5:
            self.total -= self.recent
            self.recent = ms
            self.average = self.total / 5

    def summary(self) -> str:
        return f"{self.recent:g}:{self.maximum:g}:{self.minimum:g}:{self.average:g}"


def parse_response(spec: str) -> list[tuple[str, float]]:
    """``--response=[client_glob:]ms,...`` -> [(glob, seconds)], exact names before globs.

    (core-moos means to put the specific names first but its test is inverted; we do what
    its comments and help text say.)
    """
    exact, globs = [], []
    for item in filter(None, (part.strip() for part in spec.split(","))):
        client, _, ms = item.rpartition(":")
        try:
            seconds = float(ms) / 1000.0
        except ValueError:
            warn(f"error processing response {item} expected form [client_name:]time_ms")
            continue
        client = client or "*"
        (globs if any(c in client for c in "*?") else exact).append((client, seconds))
    return exact + globs


class MOOSDB:
    """The database proper: variables, subscriptions, held mail, connected clients."""

    def __init__(self, community: str = "#1", warp: float = 1.0, client_timeout: float = 5.0,
                 response: str = "", quiet: bool = False, max_packet: int = DEFAULT_MAX_PACKET):
        if not 0 < warp <= MAX_TIME_WARP:
            raise ValueError(f"time warp {warp} outside 0 < warp <= {MAX_TIME_WARP}")
        if max_packet < HANDSHAKE_MAX_PACKET:
            raise ValueError(f"maximum packet size {max_packet} is below {HANDSHAKE_MAX_PACKET} bytes")
        self.warp = warp
        self.client_timeout = client_timeout
        self.max_packet = max_packet
        self.consolidation = parse_response(response)
        self.quiet = quiet
        self.hostname = socket.gethostname()
        self.community = "#1"
        self.name = "MOOSDB#1"
        self.vars: dict[str, Variable] = {}
        self._make_builtin_variables()
        self.community = community
        self.name = f"MOOSDB_{community}"
        self.start_time = self.time()
        self.summary_time = self.start_time
        self.clients: dict[str, Connection] = {}        # connection order
        self.held: dict[str, MailBox] = {}              # encoded mail per client name
        self.filters: dict[str, set[tuple[str, str, float]]] = {}
        self.filters_full: set[str] = set()             # clients told they have too many filters
        self.latency: dict[str, Latency] = {}
        self.pending: set[Connection] = set()           # sockets not yet through the handshake
        self.refusing = False                           # pending is full: new sockets are closed

    def time(self) -> float:
        """DB MOOS time: unix time (``auvplume.moos.clock``'s, so its test hook steps it too)
        times the warp (the DB's skew is 0)."""
        return clock.local_time(False) * self.warp

    def _make_builtin_variables(self) -> None:
        now = self.time()
        for name, data_type in (("DB_TIME", "D"), ("DB_UPTIME", "D"), ("DB_CLIENTS", "D"),
                                ("DB_EVENT", "S"), ("DB_VARSUMMARY", "S"), ("DB_QOS", "S"),
                                ("DB_RWSUMMARY", "S")):
            var = Variable(name, data_type)
            var.double = 0.0 if name == "DB_UPTIME" else now
            var.writer, var.community, var.written_time = self.name, self.community, now
            self.vars[name] = var

    # --- connections ---------------------------------------------------------------------

    def consolidation_for(self, name: str) -> float:
        for pattern, seconds in self.consolidation:
            if codec.wildcard_match(pattern, name):
                return seconds
        return 0.0

    def on_connect(self, client: "Connection") -> None:
        self.clients[client.name] = client
        self.held[client.name] = MailBox(client.name)
        self.notify_internal("DB_EVENT", f"connected={client.name}")

    def on_disconnect(self, client: "Connection") -> None:
        name = client.name
        if self.clients.get(name) is not client:
            return
        del self.clients[name]
        for var in self.vars.values():
            var.subscribers.pop(name, None)
        self.filters.pop(name, None)
        self.filters_full.discard(name)
        self.held.pop(name, None)
        self.latency.pop(name, None)
        if not self.quiet:
            log(f"{name} is leaving")
        self.notify_internal("DB_EVENT", f"disconnected={name}")

    # --- the packet handler (``ThreadedCommServer::ProcessClient`` + ``CMOOSDB::OnRxPkt``) ---

    def on_packet(self, client: "Connection", messages: list[Message]) -> None:
        if not messages:
            return
        is_notification = False
        for m in messages:
            if m.msg_type == MsgType.NOTIFY:
                is_notification = True
                break
        echo = None
        if messages[0].msg_type == MsgType.TIMING:
            echo = messages[0]
            messages = messages[1:]
            echo.double = self.time()
            echo.double_aux = client.consolidation
            stats = self.latency.get(client.name)
            if stats is None:
                stats = self.latency[client.name] = Latency()
            stats.add((echo.double - echo.time) * 1000.0)
        replies: deque[Message] = deque()
        for m in messages:
            self.process(m, replies)
        if self.time() - self.summary_time > SUMMARY_PERIOD:
            self.refresh_summaries()
        out: list[bytes] = []
        if client.synchronous:
            out.append(codec.encode_message(codec.null_message(self.time())))
        elif echo is not None:
            out.append(codec.encode_message(echo))
        if messages:
            held = self.held.get(client.name)
            if held and (client.synchronous or not client.write_paused):
                out += held.take()
            out += [codec.encode_message(r) for r in replies]
        if out:
            client.send(codec.pack_encoded(out))
        if is_notification:
            self.push_all()

    def push_all(self) -> None:
        """Send every asynchronous client its held mail, unprompted (unless it is not reading)."""
        for name, client in list(self.clients.items()):     # a send may drop a client
            held = self.held.get(name)
            if held and not client.synchronous and not client.write_paused:
                client.send(codec.pack_encoded(held.take()))

    def mail_dropped(self) -> str:
        return "".join(f"{name}={box.dropped}," for name, box in self.held.items() if box.dropped)

    def process(self, m: Message, replies: deque) -> None:
        kind = m.msg_type
        if kind == MsgType.NOTIFY:
            self.on_notify(m)
        elif kind == MsgType.REGISTER:
            self.register(m.source, m.key, m.double)
        elif kind == MsgType.UNREGISTER:
            var = self.vars.get(m.key)
            if var is not None:
                var.subscribers.pop(m.source, None)
        elif kind in (MsgType.WILDCARD_REGISTER, MsgType.WILDCARD_UNREGISTER):
            try:
                app, pattern, period = codec.parse_wildcard(m.text)
            except codec.ProtocolError as err:
                warn(f"ignored wildcard request from {m.source}: {err}")
                return
            if kind == MsgType.WILDCARD_REGISTER:
                self.wildcard_register(m.source, app, pattern, period)
            else:
                self.wildcard_unregister(m.source, app, pattern)
        elif kind == MsgType.SERVER_REQUEST:
            self.server_request(m, replies)
        # NULL, COMMAND, a TIMING that is not first, anything else: accepted and ignored

    # --- CMOOSDB semantics ---------------------------------------------------------------------

    def on_notify(self, m: Message) -> None:
        now = self.time()
        var = self.vars.get(m.key)
        if var is None:
            var = self.vars[m.key] = Variable(m.key, m.data_type)
        if var.written_count == 0:
            var.data_type = m.data_type
            for owner, filters in self.filters.items():
                for app, pattern, period in filters:
                    if codec.wildcard_match(app, m.source) and codec.wildcard_match(pattern, m.key):
                        var.subscribers[owner] = Subscription(period)
        if var.data_type != m.data_type:
            warn(f'Attempting to update var "{m.key}" which is type {var.data_type} with data type '
                 f"{m.data_type} by client {m.source}")
            return
        var.written_time = now
        var.time = m.time
        var.writer = m.source
        var.source_aux = m.source_aux
        if not m.community:
            m.community = self.community
        var.community = m.community
        if m.data_type == DataType.DOUBLE:
            var.double = m.double
        else:
            var.payload = m.payload
        var.writers.add(m.source)
        var.written_count += 1
        dt = now - var.stats_time
        if dt > 0.5:
            if dt > 10.0:
                var.write_freq = 0.0
            else:
                writes = var.written_count - var.stats_writes
                var.write_freq = 0.5 * var.write_freq + 0.5 / (dt / writes)
            var.stats_writes = var.written_count
            var.stats_time = now
        if not var.subscribers:
            return
        m.msg_type = MsgType.NOTIFY
        wire = None
        held = self.held
        for name, sub in var.subscribers.items():
            if sub.period == 0.0 or now - sub.last_sent >= sub.period:
                box = held.get(name)
                if box is not None:
                    if wire is None:
                        wire = codec.encode_message(m)
                    box.append(wire)
                sub.last_sent = now

    def notify_internal(self, key: str, value) -> None:
        """A write by the DB itself (DB_EVENT, DB_TIME, ...)."""
        if isinstance(value, str):
            m = Message(MsgType.NOTIFY, DataType.STRING, key, source=self.name, community=self.community,
                        time=self.time(), payload=value.encode("utf-8", "surrogateescape"))
        else:
            m = Message(MsgType.NOTIFY, DataType.DOUBLE, key, source=self.name, community=self.community,
                        time=self.time(), double=float(value))
        self.on_notify(m)

    def register(self, source: str, key: str, period: float) -> None:
        var = self.vars.get(key)
        existed = var is not None
        if var is None:
            var = self.vars[key] = Variable(key)
        if not source:
            warn(f'Failed to add subscription to "{key}" for a client with empty name')
            return
        sub = var.subscribers[source] = Subscription(period)
        if existed and var.written_count:
            box = self.held.get(source)
            if box is not None:
                box.append(codec.encode_message(var.as_message()))
            sub.last_sent = self.time()

    def wildcard_register(self, source: str, app: str, pattern: str, period: float) -> None:
        filters = self.filters.setdefault(source, set())
        if len(filters) >= MAX_FILTERS_PER_CLIENT:
            if (app, pattern, period) not in filters and source not in self.filters_full:
                self.filters_full.add(source)            # once per client, not once per request
                warn(f"ignoring wildcard requests from {source}: it has {len(filters)} wildcard "
                     f"registrations already (at most {MAX_FILTERS_PER_CLIENT})")
            return
        filters.add((app, pattern, period))
        for name in list(self.vars):
            var = self.vars[name]
            if codec.wildcard_match(app, var.writer) and codec.wildcard_match(pattern, name):
                self.register(source, name, period)

    def wildcard_unregister(self, source: str, app: str, pattern: str) -> None:
        """Drops matching existing subscriptions; the stored filter stays, as in MOOS."""
        for name, var in self.vars.items():
            if codec.wildcard_match(app, var.writer) and codec.wildcard_match(pattern, name):
                var.subscribers.pop(source, None)

    def server_request(self, m: Message, replies: deque) -> None:
        key = m.key
        now = self.time()
        if key == "ALL":
            for name in sorted(self.vars):
                var = self.vars[name]
                shown = var.written_time - self.start_time
                replies.appendleft(Message(
                    MsgType.NOTIFY, var.data_type, name, m.id, var.writer, var.source_aux, var.community,
                    shown if shown >= 0 else -1.0, var.double, var.write_freq, var.payload))
        elif "PROC_SUMMARY" in key:
            for who in self.clients:
                published = "".join(f",{n}" for n in sorted(self.vars) if who in self.vars[n].writers)
                subscribed = "".join(f",{n}" for n in sorted(self.vars) if who in self.vars[n].subscribers)
                text = f"{who}:SUBSCRIBED={subscribed},PUBLISHED={published}"
                replies.appendleft(Message(MsgType.NOTIFY, DataType.STRING, "PROC_SUMMARY", m.id,
                                           self.name, time=now - self.start_time, payload=text.encode()))
        elif "VAR_SUMMARY" in key:
            text = ",".join(sorted(self.vars))
            replies.appendleft(Message(MsgType.NOTIFY, DataType.STRING, "VAR_SUMMARY", m.id, self.name,
                                       time=now, payload=text.encode("utf-8", "surrogateescape")))
        elif "DB_CLEAR" in key:
            log(f"Clear Down Requested: resetting {len(self.vars)} variables and "
                f"{len(self.held)} notification queues")
            for var in self.vars.values():
                var.reset()
            for box in self.held.values():
                box.clear()
            self.start_time = now

    # --- DB_* variables ------------------------------------------------------------------------

    def refresh_summaries(self) -> None:
        now = self.time()
        self.summary_time = now
        self.notify_internal("DB_TIME", now)
        self.notify_internal("DB_UPTIME", now - self.start_time)
        self.notify_internal("DB_CLIENTS", "".join(f"{name}," for name in self.clients))
        self.notify_internal("DB_VARSUMMARY", self.var_summary())
        self.notify_internal("DB_QOS", "".join(f"{name}={self.latency[name].summary()},"
                                               for name in sorted(self.latency)))
        self.notify_internal("DB_RWSUMMARY", self.rw_summary())
        dropped = self.mail_dropped()
        if dropped or "DB_MAIL_DROPPED" in self.vars:
            self.notify_internal("DB_MAIL_DROPPED", dropped)

    def rw_summary(self) -> str:
        names = sorted(self.vars)
        parts = []
        for who in self.clients:
            subscribed = ":".join(n for n in names if who in self.vars[n].subscribers)
            published = ":".join(n for n in names if who in self.vars[n].writers)
            parts.append(f"{who}={subscribed}&{published}")
        return ",".join(parts)

    def var_summary(self) -> str:
        lines = []
        for name in sorted(self.vars):
            var = self.vars[name]
            if var.data_type == DataType.DOUBLE:
                value = f"{var.double:.1f}"
            elif var.data_type == DataType.STRING:
                text = var.payload.decode("utf-8", "replace")
                value = text[:22] + "..." if len(var.payload) > 25 else text
            elif var.data_type == DataType.BINARY:
                size = len(var.payload)
                value = (f"*binary* {size:<4d} B" if size < 1024 else
                         f"*binary* {size / 1024:.3f} KB" if size < 1024 * 1024 else
                         f"*binary* {size / 1024 / 1024:.3f} MB")
            else:
                value = ""
            lines.append(f"{name:<20} {clock_text(var.written_time):<20} "
                         f"{var.writer or '(write pending)':<20} {var.write_freq:<4.1f}Hz "
                         f"{var.data_type:<2} {value}\n")
        return "".join(lines)


def clock_text(t: float) -> str:
    """hh:mm:ss.mmm of a (possibly warped) MOOS time, local clock like MOOS' TimeToDate."""
    try:
        moment = datetime.fromtimestamp(t)
        return moment.strftime("%H:%M:%S.") + f"{moment.microsecond // 1000:03d}"
    except (OverflowError, OSError, ValueError):
        seconds = t % 86400.0
        return f"{int(seconds // 3600):02d}:{int(seconds % 3600 // 60):02d}:{seconds % 60:06.3f}"
