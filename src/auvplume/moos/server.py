"""The MOOSDB on the network: one asyncio protocol per client socket and the TCP server that
runs a :class:`~auvplume.moos.database.MOOSDB` (``auvplume db``'s command line is
``auvplume.moos.moosdb``). The DB's semantics and limits are described in ``auvplume.moos.database``.
"""
from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import socket
import time as _time
import traceback

from auvplume.moos import codec
from auvplume.moos.codec import Message
from auvplume.moos.database import (  # noqa: F401  (re-exported: the DB's names were all here)
    DEFAULT_MAX_PACKET, DEFAULT_PORT, HANDSHAKE_MAX_PACKET, HANDSHAKE_TIMEOUT, MAX_FILTERS_PER_CLIENT,
    MAX_PENDING_CONNECTIONS, MAX_QUEUE_BYTES, MAX_QUEUE_MESSAGES, MAX_TIME_WARP, MOOSDB, SEND_STALL_TIMEOUT,
    SUMMARY_PERIOD, WRITE_HIGH_WATER, Latency, MailBox, Subscription, Variable, clock_text, log,
    parse_response, warn)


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
        if self._stop is None:      # serve() made it already, with the SIGTERM handler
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
        loop = asyncio.get_running_loop()
        self._stop = asyncio.Event()
        with contextlib.suppress(ValueError, RuntimeError, NotImplementedError):   # not the main thread
            loop.add_signal_handler(signal.SIGTERM, self._terminated)   # before the port opens
        await self.start()
        log(f"MOOSDB {self.db.name} listening on {self.host}:{self.port} (warp {self.db.warp:g})")
        started = _time.monotonic()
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


def main(argv: list[str] | None = None) -> int:
    """``auvplume db`` (:func:`auvplume.moos.moosdb.main`)."""
    from auvplume.moos.moosdb import main as run

    return run(argv)


if __name__ == "__main__":
    raise SystemExit(main())
