"""pLogger's log files: reading and writing ``.alog`` (and ``.xlog``) with their ``.blog``.

Writing follows pLogger byte for byte (moos-ivp-formats.md §1.2-1.4): the five-line banner,
``TIME`` fixed-point with 5 decimals left-justified in 15 columns, ``VARNAME`` in 20, ``SOURCE``
in 15, doubles ``%.5f`` left-justified in 12, strings raw, each field followed by one space;
binary payloads go to the ``.blog`` (entry prefix, raw bytes, newline) and the alog gets the
``<MOOS_BINARY>File=..,Offset=..,Bytes=..</MOOS_BINARY>`` placeholder.

Reading tolerates everything real logs contain: 3 or 5 decimals and other column widths (fields
are split on whitespace, never by column), negative times, duplicate and out-of-order lines,
multi-line strings (continuation lines without a timestamp), ``src:aux`` sources, a missing or
empty ``.blog``. Malformed lines are counted, reported on stderr and skipped. A damaged or
truncated ``.alog.gz`` (a logger killed while compressing) gives its good prefix and a report.
Nothing in a log is trusted for paths or sizes: a binary placeholder names a file in the log's
own directory, and its offset and size must lie inside that file. ``read_alog`` raises only
``OSError`` (the file cannot be read at all). ``read_alog`` holds the whole log; ``ALogStream``
gives the same entries one at a time (a line, and a .blog payload, at a time), for logs too
long to hold: both go through the one line parser.

Types. pLogger records a value's type only with ``MarkDataType = true`` (``D:``/``S:``); then the
reader honours it exactly. Without marks a value that looks like a number is a double, *except*
when the line proves it was a string: pLogger pads doubles to 12 columns, so a numeric value
shorter than 12 characters followed by a single space was written as a string. uPlayback
turns every numeric-looking string into a double; we do not when the file tells us otherwise.
And since a MOOS variable never changes type, a variable that reads as both string and double
is all strings. The one trailing space pLogger appends to strings is removed (uPlayback keeps it).
"""

from __future__ import annotations

import errno
import os
import re
import sys
import time as _time
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator, Union

__all__ = [
    "LogEntry", "ALogHeader", "ALog", "MalformedLine", "read_alog", "ALogStream", "ALogWriter",
    "format_entry", "banner", "log_root_name", "BANNER_RULE",
]

Value = Union[float, str, bytes]

BANNER_RULE = "%" * 59
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|[+-]?(?:nan|inf)", re.IGNORECASE)
_TIME = re.compile(r"-?(?:\d+\.?\d*|\.\d+)")
_BINARY = re.compile(r"^<MOOS_BINARY>(.*)</MOOS_BINARY>$")
_FIELDS = re.compile(r"(\S+)[ \t]+(\S+)[ \t]+(\S+)")     # time, name, source
_DOUBLE_FIELD = 12


@dataclass
class LogEntry:
    """One logged message. ``time`` is relative to LOGSTART, as in the file."""

    time: float
    name: str
    source: str                  # the SOURCE field as logged: "pHelmIvP", "pHelmIvP:loiter", "x@other"
    value: Value
    lineno: int = 0

    @property
    def is_double(self) -> bool:
        return isinstance(self.value, float)

    @property
    def is_string(self) -> bool:
        return isinstance(self.value, str)

    @property
    def is_binary(self) -> bool:
        return isinstance(self.value, bytes)

    @property
    def src(self) -> str:
        """The publishing client (source without ``:aux`` and ``@community``)."""
        return self.source.split(":", 1)[0].split("@", 1)[0]

    @property
    def src_aux(self) -> str:
        """The aux source (after the first ``:``), "" if none."""
        aux = self.source.split(":", 1)[1] if ":" in self.source else ""
        return aux.split("@", 1)[0]

    @property
    def data_type(self) -> str:
        return "binary" if self.is_binary else "double" if self.is_double else "string"


@dataclass
class ALogHeader:
    log_file: str | None = None
    opened_on: str | None = None
    logstart: float | None = None
    datatype_marking: bool = False


@dataclass
class MalformedLine:
    lineno: int
    text: str
    reason: str


@dataclass
class ALog:
    path: Path
    header: ALogHeader
    entries: list[LogEntry]
    malformed: list[MalformedLine] = field(default_factory=list)
    damage: str | None = None        # why the file ends early (a damaged or truncated .gz)

    @property
    def logstart(self) -> float | None:
        return self.header.logstart

    def sorted_entries(self) -> list[LogEntry]:
        """Entries by time; equal times keep file order (uPlayback's sort is unstable)."""
        return sorted(self.entries, key=lambda e: e.time)


def _is_number(text: str) -> bool:
    return _NUMBER.fullmatch(text) is not None


class _BlogReader:
    """The .blog files a log's placeholders point at (opened once each)."""

    def __init__(self, directory: Path, override: Path | None):
        self.directory = directory
        self.override = override
        self.files: dict[str, object] = {}

    def read(self, spec: str) -> bytes:
        fields = dict(part.split("=", 1) for part in spec.split(",") if "=" in part)
        try:
            name, offset, size = fields["File"], int(fields["Offset"]), int(fields["Bytes"])
        except (KeyError, ValueError) as exc:
            raise ValueError(f"bad <MOOS_BINARY> placeholder {spec[:200]!r}") from exc
        if name not in self.files:
            self.files[name] = self._open(name)
        handle, length = self.files[name]
        if offset < 0 or size < 0 or offset + size > length:
            raise ValueError(f"binary log {name} ({length} bytes) has no {size} bytes at offset {offset}")
        handle.seek(offset)
        data = handle.read(size)
        if len(data) != size:
            raise ValueError(f"binary log {name} holds {len(data)} of {size} bytes at offset {offset}")
        return data

    def _open(self, name: str):
        """The .blog a placeholder names: a file of the log's own directory, never a path."""
        if self.override is not None:
            path = self.override
        else:
            base = self.directory.resolve()
            path = (base / name).resolve()
            if not name or os.path.isabs(name) or path.parent != base:
                raise ValueError(f"binary log {name[:200]!r} is not a file in the log's directory {base}")
        try:
            handle = open(path, "rb")
        except OSError as exc:
            raise ValueError(f"binary log {path} cannot be opened: {exc.strerror}") from exc
        return handle, os.fstat(handle.fileno()).st_size

    def close(self) -> None:
        for handle, _ in self.files.values():
            handle.close()


def _parse_value(raw: str, marked: bool) -> tuple[Value, str | None]:
    """(value, binary placeholder spec or None) from the text after the source field."""
    m = _BINARY.match(raw.rstrip(" "))
    if m:
        return b"", m.group(1)
    if marked and raw[:2] in ("D:", "S:"):
        body = raw[2:]
        if raw[0] == "D":
            text = body.strip()
            if not _is_number(text):
                raise ValueError(f"D: value {text!r} is not a number")
            return float(text), None
        return (body[:-1] if body.endswith(" ") else body), None
    text = raw.strip()
    if text and _is_number(text):
        # pLogger pads a double to 12 columns: a short number ending in one space was a string.
        written_as_string = raw.endswith(" ") and not raw.endswith("  ") and len(text) < _DOUBLE_FIELD
        if not written_as_string:
            return float(text), None
    return (raw[:-1] if raw.endswith(" ") else raw), None


_CHUNK = 4096        # compressed bytes per inflate call: small, since a failing call loses its output


def _gunzip(stream) -> Iterator[bytes]:
    """What decompresses from a gzip file, a block at a time; returns (as the generator's value)
    why it stopped early, or None: a damaged .gz gives its good prefix."""
    inflater = zlib.decompressobj(wbits=31)
    open_member = False
    unused = b""
    while True:
        chunk = unused or stream.read(_CHUNK)
        unused = b""
        if not chunk:
            return "compressed data truncated" if open_member else None
        try:
            yield inflater.decompress(chunk)
        except zlib.error as err:
            return f"compressed data damaged ({err})"
        open_member = True
        if inflater.eof:                    # gzip allows several members one after the other
            unused = inflater.unused_data
            while not unused.strip(b"\0"):  # trailing zero padding, as gzip tolerates
                more = stream.read(_CHUNK)
                if not more:
                    return None
                unused = unused[:1] + more  # (one zero kept: zeros before a member are damage)
            open_member = False
            inflater = zlib.decompressobj(wbits=31)


class UnreadableLog(OSError):
    """A log of which nothing can be read (a .gz whose header is damaged): ``strerror`` says
    why, ``filename`` names it."""


_SKIPPED = object()     # an entry of a variable not asked for (its continuation lines go with it)


def _text(raw: bytes) -> str:
    return raw.decode("utf-8", errors="surrogateescape")


class ALogStream:
    """An .alog (or .xlog, or .alog.gz) read line by line, for logs too long to hold in memory.

    Iterating yields its entries in file order, each binary payload read from the .blog as its
    line comes; iterating again reads the file again. ``header``, ``malformed`` and ``damage``
    fill in as it goes; at the end the damage and malformed lines are reported on stderr (unless
    ``report`` is false), as ``read_alog`` reports them. ``names`` (a set of variable names, or a
    test of a name) keeps only those variables: the other lines are not parsed, nor reported.
    Since entries are given as they come, a variable that reads as both string and double is all
    strings only from its first string on (``read_alog`` gives the earlier values their text too).
    Raises OSError (``UnreadableLog`` for a .gz of which nothing decompresses) when iterated.
    """

    def __init__(self, path, *, names=None, blog=None, report=True):
        self.path = Path(path)
        self.blog = Path(blog) if blog is not None else None
        self.wanted = names if names is None or callable(names) else frozenset(names).__contains__
        self.report = report
        self.header = ALogHeader()
        self.malformed: list[MalformedLine] = []
        self.damage: str | None = None

    def __iter__(self) -> Iterator[LogEntry]:
        for entry, _ in self._entries():
            yield entry

    def report_problems(self) -> None:
        if self.damage:
            print(f"{self.path}: {self.damage}", file=sys.stderr)
        if self.malformed:
            print(f"{self.path}: {len(self.malformed)} malformed line(s) skipped", file=sys.stderr)
            for bad in self.malformed[:10]:
                print(f"  line {bad.lineno}: {bad.reason}: {bad.text[:120]!r}", file=sys.stderr)

    def _lines(self) -> Iterator[tuple[int, str]]:
        """(line number, text without its newline) of each line; a .gz cut or damaged on the way
        ends at its last whole line and sets ``damage``."""
        with open(self.path, "rb") as handle:
            if self.path.suffix != ".gz":   # CompressAlogs = true writes <root>.alog.gz (the .blog stays plain)
                for lineno, raw in enumerate(handle, start=1):
                    yield lineno, _text(raw[:-1] if raw.endswith(b"\n") else raw)
                return
            blocks = _gunzip(handle)
            lineno = read = kept = 0
            rest: list[bytes] = []          # the line not yet ended
            while True:
                try:
                    block = next(blocks)
                except StopIteration as stop:
                    damage = stop.value
                    break
                read += len(block)
                if b"\n" not in block:
                    rest.append(block)
                    continue
                lines = (b"".join(rest) + block).split(b"\n")
                rest = [lines.pop()]
                for raw in lines:
                    lineno += 1
                    kept += len(raw) + 1
                    yield lineno, _text(raw)
            if damage is None:
                if b"".join(rest):
                    yield lineno + 1, _text(b"".join(rest))
                return
            if not read:
                raise UnreadableLog(errno.EINVAL, f"not a readable gzip file: {damage}", str(self.path))
            self.damage = f"{damage}; read the first {kept} bytes"   # the cut line is not a value

    def _entries(self) -> Iterator[tuple[LogEntry, str | None]]:
        """(entry, its text if it is a double only by its looks) in file order."""
        self.header, self.malformed, self.damage = ALogHeader(), [], None
        header, malformed = self.header, self.malformed
        blogs = _BlogReader(self.path.parent, self.blog)
        strings: set[str] = set()       # the variables seen holding a string
        # A multi-line string is kept open until a line that starts a new entry.
        pending = None                  # [entry, parts], or _SKIPPED
        try:
            for lineno, line in self._lines():
                stripped = line.strip()
                first = stripped.split(None, 1)[0] if stripped else ""
                if not line.startswith("%") and not _TIME.fullmatch(first):
                    if pending is _SKIPPED:
                        pass
                    elif pending is not None:
                        pending[1].append(line)
                    elif stripped:
                        malformed.append(MalformedLine(lineno, line, "no timestamp"))
                    continue
                if pending is not None and pending is not _SKIPPED:
                    yield _joined(*pending), None
                pending = None
                if line.startswith("%"):
                    _read_header_line(line, header)
                    continue
                parsed = _parse_entry(line, lineno, header.datatype_marking, blogs, malformed, self.wanted)
                if parsed is None:
                    continue
                if parsed is _SKIPPED:
                    pending = _SKIPPED
                    continue
                entry, raw = parsed
                if isinstance(entry.value, str):
                    strings.add(entry.name)
                    pending = [entry, [raw]]
                elif isinstance(entry.value, float) and not header.datatype_marking:
                    if entry.name in strings:
                        entry.value = raw[:-1] if raw.endswith(" ") else raw
                        yield entry, None
                    else:
                        yield entry, raw
                else:
                    yield entry, None
            if pending is not None and pending is not _SKIPPED:
                yield _joined(*pending), None
        finally:
            blogs.close()
        if self.report:
            self.report_problems()


def _joined(entry: LogEntry, parts: list[str]) -> LogEntry:
    """A string entry with its continuation lines, less pLogger's one trailing blank."""
    joined = "\n".join(parts)
    entry.value = joined[:-1] if joined.endswith(" ") else joined
    return entry


def read_alog(path, *, blog=None, report=True) -> ALog:
    """Read a whole .alog (or .xlog, or a gzipped .alog.gz). Binary placeholders are resolved against the .blog named in
    them, in the log's directory (or ``blog`` if given). A .gz that yields nothing at all raises
    UnreadableLog; one damaged or cut further on gives what precedes the damage."""
    stream = ALogStream(path, blog=blog, report=False)
    entries: list[LogEntry] = []
    guessed: list[tuple[LogEntry, str]] = []   # doubles inferred from unmarked text
    for entry, raw in stream._entries():
        entries.append(entry)
        if raw is not None:
            guessed.append((entry, raw))
    _make_types_consistent(entries, guessed)
    if report:
        stream.report_problems()
    return ALog(stream.path, stream.header, entries, stream.malformed, stream.damage)


def _make_types_consistent(entries: list[LogEntry], guessed: list[tuple[LogEntry, str]]) -> None:
    """A MOOS variable never changes type (the DB refuses it), so a variable read as both
    string and double holds strings that merely looked numeric: give those back their text."""
    strings = {e.name for e in entries if isinstance(e.value, str)}
    for entry, raw in guessed:
        if entry.name in strings:
            entry.value = raw[:-1] if raw.endswith(" ") else raw


def _read_header_line(line: str, header: ALogHeader) -> None:
    body = line.lstrip("%").strip()
    if body.startswith("LOG FILE:"):
        header.log_file = body[len("LOG FILE:"):].strip()
    elif body.startswith("FILE OPENED ON"):
        header.opened_on = body[len("FILE OPENED ON"):].strip()
    elif body.startswith("LOGSTART"):
        words = body.split()
        if len(words) >= 2 and _is_number(words[1]):
            header.logstart = float(words[1])
    elif body.startswith("DATATYPE MARKING ON"):
        header.datatype_marking = True


def _parse_entry(line, lineno, marked, blogs, malformed, wanted=None):
    """(entry, raw value text) for a line that starts with a timestamp, None if malformed,
    _SKIPPED if ``wanted`` does not want its variable."""
    m = _FIELDS.match(line)
    if not m:
        malformed.append(MalformedLine(lineno, line, "fewer than three fields"))
        return None
    time_text, name, source = m.groups()
    if wanted is not None and not wanted(name):
        return _SKIPPED
    # The blanks after the source are pLogger's padding; the value starts at the next non-blank
    # and keeps pLogger's trailing blank (removed once the entry is complete).
    raw = line[m.end():].lstrip(" \t")
    try:
        value, spec = _parse_value(raw, marked)
        if spec is not None:
            value = blogs.read(spec)
    except ValueError as exc:
        malformed.append(MalformedLine(lineno, line, str(exc)))
        return None
    if marked and raw.startswith("S:"):
        raw = raw[2:]
    return LogEntry(float(time_text), name, source, value, lineno), raw


# --------------------------------------------------------------------------------------------
# Writing


def log_root_name(stem: str = "MOOSLog", timestamp: bool = True, when: float | None = None,
                  utc: bool = False) -> str:
    """pLogger's directory/file stem: ``STEM_D_M_YYYY_____HH_MM_SS`` (day/month unpadded)."""
    if not timestamp:
        return stem
    t = (_time.gmtime if utc else _time.localtime)(_time.time() if when is None else when)
    return (f"{stem}_{t.tm_mday}_{t.tm_mon}_{t.tm_year}_____"
            f"{t.tm_hour:02d}_{t.tm_min:02d}_{t.tm_sec:02d}")


def banner(file_name: str, logstart: float, mark_datatype: bool = False, opened_on: float | None = None) -> str:
    """The five-line pLogger banner (six with DATATYPE MARKING ON)."""
    lines = [
        BANNER_RULE,
        f"%% LOG FILE:       {file_name}",
        f"%% FILE OPENED ON  {_time.ctime(_time.time() if opened_on is None else opened_on)}",
        f"%% LOGSTART        {logstart:>20.16g}",
    ]
    if mark_datatype:
        lines.append("%% DATATYPE MARKING ON")
    lines.append(BANNER_RULE)
    return "\n".join(lines) + "\n"


def _prefix(rel_time: float, name: str, source: str, time_decimals: int = 5) -> str:
    return f"{rel_time:<15.{time_decimals}f} {name:<20} {source:<15} "


def format_entry(rel_time: float, name: str, source: str, value: float | str, *,
                 double_precision: int = 5, mark_datatype: bool = False, time_decimals: int = 5) -> str:
    """One alog line (without the newline) for a double or string value, as pLogger writes it."""
    prefix = _prefix(rel_time, name, source, time_decimals)
    if isinstance(value, str):
        return prefix + ("S:" if mark_datatype else "") + value + " "
    return prefix + ("D:" if mark_datatype else "") + f"{float(value):<12.{double_precision}f} "


class ALogWriter:
    """Writes an .alog and its .blog the way pLogger does.

    ``flush()`` pushes everything written so far to the OS, so a process killed afterwards loses
    nothing; the logger calls it after every batch of mail.
    """

    def __init__(self, alog_path, logstart: float, *, banner_name: str | None = None,
                 double_precision: int = 5, mark_datatype: bool = False, time_decimals: int = 5,
                 with_banner: bool = True, blog_path=None):
        self.path = Path(alog_path)
        self.logstart = float(logstart)
        self.double_precision = double_precision
        self.mark_datatype = mark_datatype
        self.time_decimals = time_decimals
        self.blog_path = Path(blog_path) if blog_path is not None else self.path.with_suffix(".blog")
        self._alog = open(self.path, "w", encoding="utf-8", errors="surrogateescape", newline="\n")
        self._blog = None
        if blog_path is not None or self.path.suffix == ".alog":
            self._blog = open(self.blog_path, "ab")
        if with_banner:
            self._alog.write(banner(banner_name or str(self.path), self.logstart, mark_datatype))
        self.entries_written = 0

    def write(self, time: float, name: str, source: str, value: Value) -> None:
        """Log a message stamped with absolute MOOS ``time``."""
        self.write_relative(time - self.logstart, name, source, value)

    def write_entry(self, entry: LogEntry) -> None:
        self.write_relative(entry.time, entry.name, entry.source, entry.value)

    def write_relative(self, rel_time: float, name: str, source: str, value: Value) -> None:
        if isinstance(value, (bytes, bytearray, memoryview)):
            self._write_binary(rel_time, name, source, bytes(value))
        else:
            if not isinstance(value, str):
                value = float(value)
            self._alog.write(format_entry(rel_time, name, source, value,
                                          double_precision=self.double_precision,
                                          mark_datatype=self.mark_datatype,
                                          time_decimals=self.time_decimals) + "\n")
        self.entries_written += 1

    def _write_binary(self, rel_time: float, name: str, source: str, payload: bytes) -> None:
        if self._blog is None:
            self._blog = open(self.blog_path, "ab")
        prefix = _prefix(rel_time, name, source, self.time_decimals)
        self._blog.write(prefix.encode("utf-8", errors="surrogateescape"))
        offset = self._blog.tell()
        self._blog.write(payload + b"\n")
        # The payload must be on disk before a placeholder can point at it.
        self._blog.flush()
        self._alog.write(f"{prefix}<MOOS_BINARY>File={self.blog_path.name},Offset={offset},"
                         f"Bytes={len(payload)}</MOOS_BINARY>\n")

    def flush(self) -> None:
        if self._blog is not None:
            self._blog.flush()
        self._alog.flush()

    def sync(self) -> None:
        """flush() and fsync: survives a power cut, not just a killed process."""
        self.flush()
        os.fsync(self._alog.fileno())
        if self._blog is not None:
            os.fsync(self._blog.fileno())

    def close(self) -> None:
        self.flush()
        self._alog.close()
        if self._blog is not None:
            self._blog.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

