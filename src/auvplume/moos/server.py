"""An asyncio MOOSDB, wire-compatible with MOOS V10 (``auvplume db``).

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

import argparse
import asyncio
import contextlib
import os
import signal
import socket
import sys
import time as _time
import traceback
from collections import deque
from datetime import datetime
from functools import partial

from auvplume.moos import codec, console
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
        """DB MOOS time: unix time times the warp (the DB's skew is 0)."""
        return _time.time() * self.warp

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


class Connection(asyncio.Protocol):
    """One client socket: protocol string, name packet, then packets for the DB."""

    def __init__(self, db: MOOSDB):
        self.db = db
        self.transport: asyncio.Transport | None = None
        self.name = ""
        self.synchronous = False
        self.consolidation = 0.0
        self.live = False
        self.closed = False
        self.peer = "?"
        self._prefix = b""
        self._stage = "protocol"
        self.decoder = codec.PacketDecoder(HANDSHAKE_MAX_PACKET)
        now = _time.monotonic()
        self.last_rx = now
        self.opened = now
        self.partial_since: float | None = None    # when the packet being received began
        self.write_paused_since: float | None = None

    def connection_made(self, transport) -> None:
        self.transport = transport
        sock = transport.get_extra_info("socket")
        if sock is not None:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        peer = transport.get_extra_info("peername")
        self.peer = f"{peer[0]}:{peer[1]}" if peer else "?"
        transport.set_write_buffer_limits(high=WRITE_HIGH_WATER)
        if len(self.db.pending) >= MAX_PENDING_CONNECTIONS:
            if not self.db.refusing:
                warn(f"refusing connections: {len(self.db.pending)} are still in their handshake "
                     f"(at most {MAX_PENDING_CONNECTIONS})")
            self.db.refusing = True
            self.closed = True
            transport.abort()
            return
        self.db.refusing = False
        self.db.pending.add(self)

    def data_received(self, data: bytes) -> None:
        if self.closed:
            return
        now = self.last_rx = _time.monotonic()
        try:
            if self._stage == "protocol":
                data = self._read_protocol(data)
                if not data:
                    return
            if self._stage == "name":
                packets = self.decoder.feed(data, max_packets=1)   # the limit changes after it
                if not packets:
                    self._note_partial(now, False)
                    return
                self._handshake(packets[0])
                if self.closed:
                    return
                self.decoder.max_packet_size = self.db.max_packet
                data = b""
            packets = self.decoder.feed(data)
            self._note_partial(now, bool(packets))
            for messages in packets:
                self.db.on_packet(self, messages)
                if self.closed:
                    return
        except codec.PacketTooLarge as err:
            self.drop(f"dropping {self.describe()}: {err} (limit {self.decoder.max_packet_size} bytes"
                      f"{'' if self.live else ' before the handshake'})", abort=True)
        except codec.ProtocolError as err:
            self.drop(f"malformed data from {self.describe()}: {err}")
        except Exception:  # a bug must cost one connection, not the DB
            self.drop(f"error handling data from {self.describe()}:\n{traceback.format_exc()}")

    def _note_partial(self, now: float, completed: bool) -> None:
        """Start the clock of a packet that has begun but not ended."""
        if not self.decoder.buffered:
            self.partial_since = None
        elif completed or self.partial_since is None:
            self.partial_since = now

    def _read_protocol(self, data: bytes) -> bytes:
        self._prefix += data
        if len(self._prefix) < codec.PROTOCOL_STRING_SIZE:
            return b""
        block, rest = self._prefix[:codec.PROTOCOL_STRING_SIZE], self._prefix[codec.PROTOCOL_STRING_SIZE:]
        self._prefix = b""
        if not codec.protocol_matches(block):
            text = block.split(b"\0", 1)[0].decode("latin-1")
            self.drop(f'Incompatible wire protocol from {self.peer}: expected "{codec.PROTOCOL_TEXT.decode()}",'
                      f' got "{text}"')
            return b""
        self._stage = "name"
        return rest

    def _handshake(self, messages: list[Message]) -> None:
        db = self.db
        if not messages:
            self.poison("Failed to read receive client's name")
            return
        hello = messages[0]
        name = hello.text
        if not name:
            self.poison("Failed to read receive client's name")
            return
        if name in db.clients:
            self.poison(codec.duplicate_name_reason(name))
            return
        now = db.time()
        self.name = name
        self.synchronous = hello.key.lower() != codec.ASYNC_HANDSHAKE_KEY
        self.consolidation = db.consolidation_for(name)
        self._stage = "live"
        self.live = True
        db.pending.discard(self)
        self.send(codec.encode_packet([codec.welcome_message(now - hello.time, db.community,
                                                             db.hostname, now)]))
        if not db.quiet:
            kind = "Synchronous" if self.synchronous else "Asynchronous"
            log(f"CONNECT {name} ({kind}) from {self.peer}")
        db.on_connect(self)

    def describe(self) -> str:
        return f'"{self.name}"' if self.name else self.peer

    def poison(self, reason: str) -> None:
        warn(f"poisoning {self.peer}: {reason}")
        self.send(codec.encode_packet([codec.poison_message(reason, self.db.time())]))
        self.drop(None)

    def send(self, packet: bytes) -> None:
        if self.closed:
            return
        self.transport.write(packet)
        # mail waits in the bounded MailBox while the socket is full; only replies can get here
        limit = MAX_QUEUE_BYTES + self.db.max_packet
        if self.transport.get_write_buffer_size() > limit:
            self.drop(f"dropping {self.describe()}: over {limit} bytes waiting to be read", abort=True)

    def drop(self, reason: str | None, abort: bool = False) -> None:
        """Hang up (``abort``: without flushing what the client has not read)."""
        if reason:
            warn(reason)
        if not self.closed:
            self.closed = True
            if abort:
                self.transport.abort()
            else:
                self.transport.close()
            self._forget()

    def _forget(self) -> None:
        self.db.pending.discard(self)
        if self.live:
            self.live = False
            self.db.on_disconnect(self)

    @property
    def write_paused(self) -> bool:
        return self.write_paused_since is not None

    def pause_writing(self) -> None:
        self.write_paused_since = _time.monotonic()

    def resume_writing(self) -> None:
        self.write_paused_since = None
        if self.live and not self.synchronous:
            held = self.db.held.get(self.name)
            if held:
                self.send(codec.pack_encoded(held.take()))

    def connection_lost(self, exc) -> None:
        self.closed = True
        self._forget()

    def check_timeouts(self, now: float) -> None:
        if self.live:
            if self.partial_since is not None and now - self.partial_since > self.db.client_timeout:
                self.drop(f'Disconnecting "{self.name}": a packet begun {now - self.partial_since:.1f} s '
                          f"ago has not arrived whole ({self.decoder.buffered} bytes so far)", abort=True)
            elif now - self.last_rx > self.db.client_timeout:
                self.drop(f'Disconnecting "{self.name}" after {self.db.client_timeout:g} seconds of silence')
            elif self.write_paused_since is not None and now - self.write_paused_since > SEND_STALL_TIMEOUT:
                self.drop(f'Disconnecting "{self.name}": it has read nothing for {SEND_STALL_TIMEOUT:g} s',
                          abort=True)
        elif now - self.opened > HANDSHAKE_TIMEOUT:
            self.drop(None)


class Server:
    """Runs a MOOSDB on a TCP port until stopped (or its lifetime or parent runs out)."""

    def __init__(self, db: MOOSDB, host: str = "127.0.0.1", port: int = DEFAULT_PORT):
        self.db = db
        self.host = host
        self.port = port
        self._server: asyncio.base_events.Server | None = None
        self._stop: asyncio.Event | None = None

    async def start(self) -> int:
        loop = asyncio.get_running_loop()
        self._stop = asyncio.Event()
        self._server = await loop.create_server(lambda: Connection(self.db), self.host, self.port,
                                                reuse_address=True)
        self.port = self._server.sockets[0].getsockname()[1]
        self._watcher = loop.create_task(self._watch())
        return self.port

    def connections(self):
        return list(self.db.clients.values()) + list(self.db.pending)

    async def _watch(self) -> None:
        while not self._stop.is_set():
            await asyncio.sleep(0.25)
            now = _time.monotonic()
            for client in self.connections():
                client.check_timeouts(now)

    def stop(self) -> None:
        if self._stop is not None:
            self._stop.set()

    def _terminated(self) -> None:
        log("MOOSDB stopping: SIGTERM")
        self.stop()

    async def close(self) -> None:
        """Stop listening and hang up on every client."""
        self.stop()
        self._watcher.cancel()
        self._server.close()
        for client in self.connections():
            client.drop(None)
        await self._server.wait_closed()

    async def serve(self, lifetime: float | None = None, parent_pid: int | None = None) -> None:
        await self.start()
        log(f"MOOSDB {self.db.name} listening on {self.host}:{self.port} (warp {self.db.warp:g})")
        started = _time.monotonic()
        loop = asyncio.get_running_loop()
        with contextlib.suppress(ValueError, RuntimeError, NotImplementedError):   # not the main thread
            loop.add_signal_handler(signal.SIGTERM, self._terminated)
        try:
            while not self._stop.is_set():
                try:
                    await asyncio.wait_for(self._stop.wait(), 0.5)
                except asyncio.TimeoutError:
                    pass
                if lifetime is not None and _time.monotonic() - started > lifetime:
                    log(f"MOOSDB stopping: lifetime of {lifetime:g} s is over")
                    break
                if parent_pid is not None and os.getppid() != parent_pid:
                    log("MOOSDB stopping: its parent process has gone")
                    break
        finally:
            await self.close()


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="auvplume db", description=(
        "Run a MOOSDB that speaks MOOS V10 on the wire. Options given on the command line beat "
        "the mission file's ServerPort, Community, MOOSTimeWarp, ClientTimeout and MaxPacketSize."),
        epilog=(f"No client can stall or exhaust the DB: a name packet is at most {HANDSHAKE_MAX_PACKET} bytes "
                f"and at most {MAX_PENDING_CONNECTIONS} sockets may be in their handshake; mail waiting for a "
                f"client that does not read is capped at {MAX_QUEUE_BYTES} bytes or {MAX_QUEUE_MESSAGES} "
                f"messages (the oldest is dropped, reported on stderr and in DB_MAIL_DROPPED), and a client "
                f"that reads nothing for {SEND_STALL_TIMEOUT:g} s is disconnected; wildcard patterns are at "
                f"most {codec.MAX_PATTERN_LENGTH} characters, {MAX_FILTERS_PER_CLIENT} per client."))
    p.add_argument("mission", nargs="?", help="mission file (.moos) to read the globals from")
    p.add_argument("alias", nargs="?", help="MOOS name passed by a launcher (ignored)")
    p.add_argument("--port", "--moos_port", type=int, help=f"TCP port (default {DEFAULT_PORT}; 0 = any free port)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to bind (default 127.0.0.1; 0.0.0.0 for every interface, like MOOS)")
    p.add_argument("--community", "--moos_community", help="community name (default #1)")
    p.add_argument("--warp", "--moos_time_warp", type=float, help="MOOS time warp, 0 < W <= 400")
    p.add_argument("--timeout", "--moos_timeout", type=float,
                   help="drop a client after this many seconds of silence, or when a packet it began "
                        "has not arrived whole by then (default 5)")
    p.add_argument("--max-packet", type=int,
                   help=f"largest packet a client may send, bytes (default {DEFAULT_MAX_PACKET}, "
                        f"mission global MaxPacketSize); a client over it is dropped")
    p.add_argument("--response", default="",
                   help="consolidation periods, [client_glob:]milliseconds,... as for MOOSDB")
    p.add_argument("--lifetime", type=float, help="stop by itself after this many seconds")
    p.add_argument("--exit-with-parent", action="store_true",
                   help="stop by itself when the process that started it dies")
    p.add_argument("--quiet", action="store_true", help="do not print connects and disconnects")
    return p


def settings_from(args) -> dict:
    """Command line over mission file over defaults."""
    port, community, warp, timeout, max_packet = DEFAULT_PORT, "#1", 1.0, 5.0, DEFAULT_MAX_PACKET
    if args.mission:
        from auvplume.moos.mission import MissionFile

        mission = MissionFile.load(args.mission)
        port, community, warp = mission.server_port, mission.community, mission.time_warp

        def number(key, kind, default):
            text = mission.global_value(key)
            if text is None:
                return default
            try:
                return kind(text)
            except ValueError:
                raise ValueError(f"{key} = {text!r} is not a number ({args.mission})") from None

        timeout = number("ClientTimeout", float, timeout)
        max_packet = number("MaxPacketSize", int, max_packet)
    return {
        "port": port if args.port is None else args.port,
        "community": community if args.community is None else args.community,
        "warp": warp if args.warp is None else args.warp,
        "timeout": timeout if args.timeout is None else args.timeout,
        "max_packet": max_packet if args.max_packet is None else args.max_packet,
    }


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        settings = settings_from(args)
        if settings["timeout"] <= 0:
            raise ValueError(f"client timeout {settings['timeout']} must be > 0")
        db = MOOSDB(settings["community"], settings["warp"], settings["timeout"], args.response, args.quiet,
                    settings["max_packet"])
    except (ValueError, OSError) as err:
        print(f"auvplume db: {err}", file=sys.stderr)
        return 2
    server = Server(db, args.host, settings["port"])
    parent = os.getppid() if args.exit_with_parent else None
    try:
        asyncio.run(server.serve(args.lifetime, parent))
    except OSError as err:
        print(f"auvplume db: cannot listen on {args.host}:{settings['port']}: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
