"""Ping Viewer sensor logs (``.bin``): read them robustly, write them so Ping Viewer opens them.

The file is a Qt QDataStream (big-endian): a header (magic string, version, build info, sensor
family and type) and then records of ``time`` (QString "hh:mm:ss.zzz") and ``data`` (QByteArray
holding one *link read*, not one message). See ping360-protocol.md §5. Records are re-framed with
the resynchronising :class:`~auvplume.ping360.messages.FrameParser`, so partial frames, several
frames per record and frames with bad checksums cost no good frame. Qt writes strings as UTF-16BE;
some Python tools write UTF-8; both are read. A file that does not start with the magic string is
read as a plain stream of Ping-protocol frames (for example a ``.pingmsgs`` capture).
"""
from __future__ import annotations

import logging
import os
import platform
import struct
import time
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import BinaryIO, Iterator

from .messages import (PING_IDS, EmptyPing, FrameParser, MalformedPing, Ping, decode_ping,
                       frame_message_id)

log = logging.getLogger(__name__)

MAGIC = "PingViewer sensor log file"
LOG_VERSION = 1
FAMILY_PING = 1
DEVICE_TYPE_PING360 = 2
UTF16 = "utf-16-be"
UTF8 = "utf-8"
_NULL = 0xFFFFFFFF
_U32 = struct.Struct(">I")
_I32 = struct.Struct(">i")
_CHUNK = 1 << 16


class LogFormatError(ValueError):
    """The file is not a readable Ping Viewer log (message says what and where)."""


@dataclass(frozen=True)
class LogHeader:
    version: int = LOG_VERSION
    hash: str = ""
    date_time: str = ""
    tag: str = ""
    os_name: str = ""
    os_version: str = ""
    family: int = FAMILY_PING
    device_type: int = DEVICE_TYPE_PING360
    encoding: str = UTF16           # how the file's strings are encoded


@dataclass(frozen=True)
class LogRecord:
    """One whole, checksum-valid frame; timestamp of the record in which it completed."""
    timestamp: str                  # "hh:mm:ss.zzz" ("" in a plain frame stream)
    frame: bytes
    message_id: int

    @property
    def seconds(self) -> float | None:
        return parse_timestamp(self.timestamp)

    def ping(self) -> Ping:
        return decode_ping(self.frame)


def parse_timestamp(text: str) -> float | None:
    """'hh:mm:ss.zzz' -> seconds, None when empty or unparsable."""
    try:
        hours, minutes, seconds = text.split(":")
        return int(hours) * 3600 + int(minutes) * 60 + float(seconds)
    except ValueError:
        return None


def format_timestamp(seconds: float) -> str:
    """Seconds -> 'hh:mm:ss.zzz' as Ping Viewer writes its elapsed time (wraps after 24 h)."""
    millis = int(round(seconds * 1000)) % (24 * 3600 * 1000)
    hours, rest = divmod(millis, 3600 * 1000)
    minutes, rest = divmod(rest, 60 * 1000)
    secs, millis = divmod(rest, 1000)
    return f"{hours:02d}:{minutes:02d}:{secs:02d}.{millis:03d}"


def log_file_name(now: datetime | None = None) -> str:
    """The iPing360Device log name, ``ping360_YYMMDD_HHMMSS.bin`` (local time)."""
    now = datetime.now() if now is None else now
    return now.strftime("ping360_%y%m%d_%H%M%S.bin")


# --------------------------------------------------------------------------------------------
# Reading


class _Truncated(Exception):
    pass


def _read_exact(f: BinaryIO, n: int) -> bytes:
    """``n`` bytes, or _Truncated with what is left: a length field is never trusted past the
    end of the file (a record claiming 0xFFFFFFFE bytes must not ask for 4 GB)."""
    left = os.fstat(f.fileno()).st_size - f.tell()
    data = f.read(min(n, max(left, 0)))
    if len(data) != n:
        raise _Truncated(data)
    return data


def _read_u32(f: BinaryIO) -> int:
    return _U32.unpack(_read_exact(f, 4))[0]


def _read_string(f: BinaryIO, encoding: str) -> str:
    count = _read_u32(f)
    if count == _NULL:
        return ""
    return _read_exact(f, count).decode(encoding, errors="replace").replace("\x00", "")


def _sniff(f: BinaryIO) -> str | None:
    """The string encoding of a Ping Viewer log, or None for a plain frame stream."""
    head = f.read(5)
    f.seek(0)
    if len(head) < 5:
        return None
    count = _U32.unpack(head[:4])[0]
    if count == 2 * len(MAGIC) and head[4] == 0:
        return UTF16
    if count == len(MAGIC) and head[4:5] == MAGIC[:1].encode():
        return UTF8
    return None


def _read_header(f: BinaryIO, encoding: str, path: Path) -> LogHeader:
    try:
        magic = _read_string(f, encoding)
        if magic != MAGIC:
            raise LogFormatError(f"{path}: header string is {magic!r}, expected {MAGIC!r}")
        version = _read_u32(f)
        if not 1 <= version <= LOG_VERSION:
            raise LogFormatError(f"{path}: log version {version} is not supported (1..{LOG_VERSION})")
        texts = [_read_string(f, encoding) for _ in range(5)]
        family = _I32.unpack(_read_exact(f, 4))[0]
        device_type = _I32.unpack(_read_exact(f, 4))[0]
    except _Truncated:
        raise LogFormatError(f"{path}: the file ends inside the log header") from None
    return LogHeader(version, *texts, family=family, device_type=device_type, encoding=encoding)


class LogReader:
    """Iterate the frames of a Ping Viewer log (or a plain frame stream) as :class:`LogRecord`.

    Counters describe the last complete iteration: ``chunks`` (records, or reads of a plain
    stream), ``frames``, ``bad_frames`` (bad checksums plus a truncated frame or record at the
    end), ``discarded_bytes``, and for :meth:`pings` ``empty_pings`` and ``malformed_pings``.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        with open(self.path, "rb") as f:
            self.encoding = _sniff(f)
            self.header: LogHeader | None = (
                None if self.encoding is None else _read_header(f, self.encoding, self.path))
            self._data_start = f.tell()
        self.chunks = self.frames = self.bad_frames = self.discarded_bytes = 0
        self.truncated_record = False
        self.empty_pings = self.malformed_pings = 0

    def raw_records(self) -> Iterator[tuple[str, bytes]]:
        """The records as stored: (timestamp, chunk of link bytes), no framing applied."""
        with open(self.path, "rb") as f:
            f.seek(self._data_start)
            yield from self._chunks(f)

    def _chunks(self, f: BinaryIO) -> Iterator[tuple[str, bytes]]:
        if self.encoding is None:
            while chunk := f.read(_CHUNK):
                yield "", chunk
            return
        while True:
            first = f.read(1)
            if not first:
                return
            f.seek(-1, os.SEEK_CUR)
            stamp = None
            try:
                stamp = _read_string(f, self.encoding)
                count = _read_u32(f)
                data = b"" if count == _NULL else _read_exact(f, count)
            except _Truncated as cut:
                self.truncated_record = True
                log.warning("%s: the last record is truncated", self.path)
                if stamp is not None:
                    yield stamp, cut.args[0]    # a partial frame: counted when flushed
                return
            yield stamp, data

    def __iter__(self) -> Iterator[LogRecord]:
        parser = FrameParser()
        self.chunks = self.frames = 0
        self.truncated_record = False
        with open(self.path, "rb") as f:
            f.seek(self._data_start)
            for stamp, chunk in self._chunks(f):
                self.chunks += 1
                for frame in parser.feed(chunk):
                    self.frames += 1
                    yield LogRecord(stamp, frame, frame_message_id(frame))
                self.bad_frames = parser.bad_checksums
                self.discarded_bytes = parser.discarded_bytes
        tail = parser.flush()
        self.bad_frames = parser.bad_checksums + (1 if tail else 0)
        self.discarded_bytes = parser.discarded_bytes

    def pings(self) -> Iterator[Ping]:
        """Every 2300/2301 ping with echo data; malformed ones are logged and skipped."""
        self.empty_pings = self.malformed_pings = 0
        for record in self:
            if record.message_id not in PING_IDS:
                continue
            try:
                yield decode_ping(record.frame)
            except EmptyPing:
                self.empty_pings += 1          # reply to a transmit=0 transducer message
            except MalformedPing as exc:
                self.malformed_pings += 1
                log.warning("%s: skipped a ping: %s", self.path, exc)


def read_log(path: str | os.PathLike) -> LogReader:
    """Open a Ping Viewer ``.bin`` log or a plain stream of frames. Raises LogFormatError."""
    return LogReader(path)


def iter_pings(path: str | os.PathLike) -> Iterator[Ping]:
    """Every 2300/2301 ping of a ``.bin`` log or of a plain stream of frames."""
    return read_log(path).pings()


# --------------------------------------------------------------------------------------------
# Writing


def _default_header() -> LogHeader:
    from auvplume import __version__

    return LogHeader(hash="auvplume", date_time=datetime.now().astimezone().isoformat(timespec="seconds"),
                     tag=f"v{__version__}", os_name=platform.system() or "unknown",
                     os_version=platform.release() or "unknown")


class LogWriter:
    """Write a Ping Viewer log: one record per :meth:`write` (normally one whole frame).

    The default timestamp is the elapsed time since the writer opened, as Ping Viewer writes it.
    Each record is flushed, so a log cut short by a crash is still readable up to that point.
    """

    def __init__(self, path: str | os.PathLike, header: LogHeader | None = None) -> None:
        self.header = _default_header() if header is None else header
        if self.header.encoding not in (UTF16, UTF8):
            raise ValueError(f"log string encoding must be {UTF16!r} or {UTF8!r}")
        self.path = Path(path)
        self._file = open(self.path, "xb")
        self._started = time.monotonic()
        self.records = 0
        h = self.header
        self._file.write(self._string(MAGIC) + _U32.pack(h.version)
                         + b"".join(self._string(s) for s in (h.hash, h.date_time, h.tag, h.os_name,
                                                               h.os_version))
                         + _I32.pack(h.family) + _I32.pack(h.device_type))
        self._file.flush()

    def _string(self, text: str) -> bytes:
        data = text.encode(self.header.encoding)
        return _U32.pack(len(data)) + data

    def write(self, frame: bytes, timestamp: str | None = None) -> None:
        if timestamp is None:
            timestamp = format_timestamp(time.monotonic() - self._started)
        if not timestamp:
            raise ValueError("a record needs a timestamp (Ping Viewer stops at an empty one)")
        self._file.write(self._string(timestamp) + _U32.pack(len(frame)) + bytes(frame))
        self._file.flush()
        self.records += 1

    @property
    def closed(self) -> bool:
        return self._file.closed

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> LogWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
