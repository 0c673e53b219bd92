"""MOOS V10 wire protocol: the one implementation shared by the client and the MOOSDB.

Everything is little-endian. A packet is ``int32 total length (incl. header) | int32 count |
uint8 compressed flag (always 0)`` followed by messages. A message is ``int32 length (incl.
itself) | int32 id | char msg type | char data type | str source | str source aux |
str community | str key | f64 time | f64 double | f64 double aux | str value``, where a
``str`` is an int32 byte count and raw bytes (see ``moos-protocol.md`` §2-6).

Text fields are ``str`` decoded as UTF-8 with ``surrogateescape`` so that any bytes
round-trip; the string/binary value is ``bytes``.
"""
from __future__ import annotations

import re
import struct
from dataclasses import dataclass
from functools import lru_cache

PROTOCOL_TEXT = b"ELKS CAN'T DANCE 2/8/10"
PROTOCOL_STRING: bytes = PROTOCOL_TEXT.ljust(32, b"\0")
PROTOCOL_STRING_SIZE = 32

ASYNC_HANDSHAKE_KEY = "asynchronous"
TIMING_KEY = "_async_timing"
SERVER_REQUEST_ID = -2

PACKET_HEADER_SIZE = 9
MESSAGE_FIXED_SIZE = 54
DEFAULT_MAX_PACKET_SIZE = 256 * 1024 * 1024  # larger is treated as garbage, not buffered
MAX_PATTERN_LENGTH = 256     # characters in a wildcard registration's VarPattern or AppPattern


class MsgType:
    NOTIFY = "N"
    REGISTER = "R"
    UNREGISTER = "U"
    WILDCARD_REGISTER = "*"
    WILDCARD_UNREGISTER = "/"
    SERVER_REQUEST = "Q"
    DATA = "i"
    WELCOME = "W"
    POISON = "K"
    TIMING = "T"
    NULL = "."
    COMMAND = "C"


class DataType:
    DOUBLE = "D"
    STRING = "S"
    BINARY = "B"
    NOT_SET = "~"


class ProtocolError(ValueError):
    """The byte stream is not valid MOOS: the connection it came from cannot be trusted."""


class PacketTooLarge(ProtocolError):
    """A packet header claims more bytes than the reader accepts."""


@dataclass
class Message:
    msg_type: str
    data_type: str
    key: str = ""
    id: int = -1
    source: str = ""
    source_aux: str = ""
    community: str = ""
    time: float = -1.0
    double: float = -1.0
    double_aux: float = -1.0
    payload: bytes = b""

    def is_double(self) -> bool:
        return self.data_type == DataType.DOUBLE

    def is_string(self) -> bool:
        """True for string and binary messages, as in MOOS (``IsString``)."""
        return self.data_type in (DataType.STRING, DataType.BINARY)

    def is_binary(self) -> bool:
        return self.data_type == DataType.BINARY

    @property
    def text(self) -> str:
        """The value as text (UTF-8, undecodable bytes kept as surrogates)."""
        return self.payload.decode("utf-8", "surrogateescape")


_HEAD = struct.Struct("<iiBBi")        # length, id, msg type, data type, source length
_INT = struct.Struct("<i")
_TAIL = struct.Struct("<dddi")         # time, double, double aux, value length
_PACKET_HEAD = struct.Struct("<iiB")
_CHARS = tuple(chr(i) for i in range(256))


def _utf8(text: str) -> bytes:
    return text.encode("utf-8", "surrogateescape")


def encode_message(m: Message) -> bytes:
    # Hot path of both ends: no helper calls, five packs, one join.
    text = m.source
    source = text.encode("utf-8", "surrogateescape") if text else b""
    text = m.source_aux
    aux = text.encode("utf-8", "surrogateescape") if text else b""
    text = m.community
    community = text.encode("utf-8", "surrogateescape") if text else b""
    text = m.key
    key = text.encode("utf-8", "surrogateescape") if text else b""
    payload = m.payload
    if type(payload) is not bytes:
        payload = bytes(payload)
    n_source, n_aux, n_community, n_key, n_payload = len(source), len(aux), len(community), len(key), len(payload)
    pack = _INT.pack
    try:
        head = _HEAD.pack(MESSAGE_FIXED_SIZE + n_source + n_aux + n_community + n_key + n_payload,
                          m.id, ord(m.msg_type), ord(m.data_type), n_source)
        tail = _TAIL.pack(m.time, m.double, m.double_aux, n_payload)
    except (TypeError, struct.error) as err:
        raise ValueError(f"cannot encode {m!r}: {err} (msg_type and data_type are single "
                         f"characters, id an int, times and values floats)") from None
    return b"".join((head, source, pack(n_aux), aux, pack(n_community), community, pack(n_key), key,
                     tail, payload))


def pack_encoded(encoded: list[bytes]) -> bytes:
    """A packet around messages that are already encoded (the DB encodes mail once per write)."""
    body = b"".join(encoded)
    return _PACKET_HEAD.pack(PACKET_HEADER_SIZE + len(body), len(encoded), 0) + body


def encode_packet(messages: list[Message]) -> bytes:
    return pack_encoded([encode_message(m) for m in messages])


def _overrun(field: str, n: int, pos: int) -> ProtocolError:
    return ProtocolError(f"{field} length {n} at offset {pos} runs past the end of its message")


def decode_message(buf, pos: int = 0, end: int | None = None) -> tuple[Message, int]:
    """Decode one message at ``buf[pos:]``; returns it and the offset just after it."""
    if end is None:
        end = len(buf)
    if pos + MESSAGE_FIXED_SIZE > end:
        raise ProtocolError("message shorter than the 54-byte minimum")
    length, msg_id, msg_type, data_type, n = _HEAD.unpack_from(buf, pos)
    stop = pos + length
    if length < MESSAGE_FIXED_SIZE or stop > end:
        raise ProtocolError(f"message length {length} is impossible here ({end - pos} bytes left)")
    unpack = _INT.unpack_from
    # each string: check it and the next length field fit, then slice
    p = pos + 14
    q = p + n
    if n < 0 or q + 4 > stop:
        raise _overrun("source", n, p - 4)
    source = str(buf[p:q], "utf-8", "surrogateescape") if n else ""
    (n,) = unpack(buf, q)
    p = q + 4
    q = p + n
    if n < 0 or q + 4 > stop:
        raise _overrun("source aux", n, p - 4)
    aux = str(buf[p:q], "utf-8", "surrogateescape") if n else ""
    (n,) = unpack(buf, q)
    p = q + 4
    q = p + n
    if n < 0 or q + 4 > stop:
        raise _overrun("community", n, p - 4)
    community = str(buf[p:q], "utf-8", "surrogateescape") if n else ""
    (n,) = unpack(buf, q)
    p = q + 4
    q = p + n
    if n < 0 or q + 28 > stop:
        raise _overrun("key", n, p - 4)
    key = str(buf[p:q], "utf-8", "surrogateescape") if n else ""
    time, double, double_aux, n = _TAIL.unpack_from(buf, q)
    p = q + 28
    q = p + n
    if n < 0 or q != stop:
        raise ProtocolError(f"value length {n} at offset {p - 4} disagrees with the message length {length}")
    return Message(_CHARS[msg_type], _CHARS[data_type], key, msg_id, source, aux, community,
                   time, double, double_aux, bytes(buf[p:q])), stop


def decode_packet(packet) -> list[Message]:
    """Decode one whole packet (header included)."""
    if len(packet) < PACKET_HEADER_SIZE:
        raise ProtocolError(f"packet of {len(packet)} bytes is shorter than its header")
    length, count, _compressed = _PACKET_HEAD.unpack_from(packet, 0)
    if length != len(packet):
        raise ProtocolError(f"packet header says {length} bytes, got {len(packet)}")
    if count < 0:
        raise ProtocolError(f"negative message count {count}")
    messages = []
    pos = PACKET_HEADER_SIZE
    for _ in range(count):
        message, pos = decode_message(packet, pos, length)
        messages.append(message)
    if pos != length:
        raise ProtocolError(f"{length - pos} stray bytes after {count} messages in a packet")
    return messages


class PacketDecoder:
    """Incremental packet reader: feed it whatever TCP delivered, get back whole packets.

    A malformed packet raises ``ProtocolError`` (``PacketTooLarge`` when its header claims more
    than ``max_packet_size``, before any of it is buffered); after that the stream is out of step
    and the connection should be dropped. Only ``ProtocolError`` is raised, for any input.
    """

    def __init__(self, max_packet_size: int = DEFAULT_MAX_PACKET_SIZE):
        self.max_packet_size = max_packet_size
        self._buf = bytearray()

    @property
    def buffered(self) -> int:
        """Bytes received that do not yet make a whole packet."""
        return len(self._buf)

    def feed(self, data: bytes, max_packets: int | None = None) -> list[list[Message]]:
        """The packets completed by ``data`` (at most ``max_packets``; the rest stay buffered)."""
        buf = self._buf
        buf += data
        packets = []
        pos = 0
        size = len(buf)
        view = memoryview(buf)
        try:
            while size - pos >= 4 and (max_packets is None or len(packets) < max_packets):
                (length,) = _INT.unpack_from(buf, pos)
                if length < PACKET_HEADER_SIZE:
                    raise ProtocolError(f"impossible packet length {length}")
                if length > self.max_packet_size:
                    raise PacketTooLarge(f"packet of {length} bytes is over the limit")
                if size - pos < length:
                    break
                packets.append(decode_packet(view[pos:pos + length]))
                pos += length
        finally:
            view.release()
        if pos:
            del buf[:pos]
        return packets


# --- handshake, welcome, poison, timing -------------------------------------------------------

def protocol_matches(data: bytes) -> bool:
    """The DB's check of the 32-byte protocol block: NUL-terminated text, ignoring case."""
    text = bytes(data[:PROTOCOL_STRING_SIZE]).split(b"\0", 1)[0]
    return text.upper() == PROTOCOL_TEXT.upper()


def handshake_message(name: str, time: float, asynchronous: bool = True) -> Message:
    """The client's DATA message naming itself; key ``asynchronous`` marks a V10 async client."""
    return Message(MsgType.DATA, DataType.STRING, key=ASYNC_HANDSHAKE_KEY if asynchronous else "",
                   time=time, payload=_utf8(name))


def handshake_bytes(name: str, time: float, asynchronous: bool = True) -> bytes:
    """Everything a client writes to open a connection, to be sent in one write."""
    return PROTOCOL_STRING + encode_packet([handshake_message(name, time, asynchronous)])


def welcome_message(skew: float, community: str, hostname: str, time: float) -> Message:
    return Message(MsgType.WELCOME, DataType.DOUBLE, source_aux=f"hostname={hostname}",
                   community=community, time=time, double=skew, payload=ASYNC_HANDSHAKE_KEY.encode())


def welcome_hostname(welcome: Message) -> str | None:
    """The DB host named in a WELCOME's source aux (``hostname=...``), if any."""
    for part in welcome.source_aux.split(","):
        name, sep, value = part.partition("=")
        if sep and name.strip().lower() == "hostname":
            return value.strip()
    return None


def poison_message(reason: str, time: float = -1.0) -> Message:
    return Message(MsgType.POISON, DataType.STRING, time=time, payload=_utf8(reason))


def duplicate_name_reason(name: str) -> str:
    return f'A client of this name ("{name}") already exists'


def timing_message(local_time: float) -> Message:
    """The async client's heartbeat: empty source, unskewed local time, double 0."""
    return Message(MsgType.TIMING, DataType.DOUBLE, key=TIMING_KEY, time=local_time, double=0.0)


def null_message(db_time: float = -1.0, source: str = "") -> Message:
    """A sync client's keep-alive (source = its name) or the DB's reply head (double = DB clock)."""
    return Message(MsgType.NULL, DataType.DOUBLE, source=source, double=db_time)


# --- registration helpers ---------------------------------------------------------------------

def format_wildcard(var_pattern: str, app_pattern: str = "*", interval: float = 0.0) -> str:
    """The value string of a WILDCARD_(UN)REGISTER message, as libMOOS writes it."""
    return f"AppPattern={app_pattern},VarPattern={var_pattern},Interval={interval:g}"


def parse_wildcard(spec: str) -> tuple[str, str, float]:
    """``AppPattern=...,VarPattern=...,Interval=...`` -> (app_pattern, var_pattern, interval).

    Names are matched ignoring case, like MOOSValFromString. A missing pattern means ``*``;
    a missing or unreadable interval means 0. A pattern over ``MAX_PATTERN_LENGTH`` characters
    is refused (``ProtocolError``): every new variable is matched against every pattern.
    """
    values = {}
    for part in spec.split(","):
        name, sep, value = part.partition("=")
        if sep:
            values.setdefault(name.strip().lower(), value.strip())
    try:
        interval = float(values.get("interval", "0") or 0)
    except ValueError:
        raise ProtocolError(f"bad Interval in wildcard registration {spec!r}") from None
    app, var = values.get("apppattern", "*") or "*", values.get("varpattern", "*") or "*"
    if max(len(app), len(var)) > MAX_PATTERN_LENGTH:
        raise ProtocolError(f"wildcard pattern longer than {MAX_PATTERN_LENGTH} characters")
    return app, var, interval


@lru_cache(maxsize=1024)
def _glob_segments(pattern: str) -> tuple[re.Pattern, ...]:
    """The pattern cut at each ``*``: fixed-length pieces where ``?`` is any one character."""
    return tuple(re.compile("".join("." if c == "?" else re.escape(c) for c in piece), re.DOTALL)
                 for piece in pattern.split("*"))


def wildcard_match(pattern: str, text: str) -> bool:
    """MOOS glob (``MOOSWildCmp``): case-sensitive, ``*`` any run, ``?`` one character.

    No backtracking: the pieces between stars have fixed lengths, so taking each one at its
    leftmost place after the previous one is always right; the cost is one regex scan per piece
    (a ``.*``-regex is exponential on ``*a*a*a*a*b``).
    """
    if "*" not in pattern:
        if "?" not in pattern:
            return pattern == text
        return _glob_segments(pattern)[0].fullmatch(text) is not None
    first, *middle, last = _glob_segments(pattern)
    head, tail = pattern.index("*"), len(pattern) - 1 - pattern.rindex("*")
    end = len(text) - tail
    if end < head or first.match(text, 0, head) is None or last.fullmatch(text, end) is None:
        return False
    pos = head
    for piece in middle:
        found = piece.search(text, pos, end)
        if found is None:
            return False
        pos = found.end()
    return True
