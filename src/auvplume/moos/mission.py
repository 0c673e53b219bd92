"""MOOS mission files: the .moos reader (its nsplug-style preprocessor is ``auvplume.moos.nsplug``).

Two layers, as on a real vehicle:

* ``nsplug.preprocess`` (also importable from here) does what MOOS-IvP's ``nsplug`` does to a mission template
  (``#include`` with the ``<tag>`` form, ``#define``, ``#ifdef``/``#ifndef``/``#elseifdef``/
  ``#else``/``#endif`` with ``||`` and ``&&``, ``$(VAR)``, ``%(VAR)`` upper-cased, ``$(VAR=dflt)``
  and ``$(VAR:=dflt)``), including nsplug's quirks so that the MOOS-IvP conformance cases give
  their targets (moos-ivp-formats.md §3.4) and the output is byte for byte nsplug's:
  ``#include`` is looked up on nsplug's search path (the current directory, then ``--path``;
  for :func:`preprocess` the template's own folder), never next to the including file, and
  each file is its text split at newlines. A macro that refers to itself is an error (nsplug
  runs out of memory). ``auvplume nsplug`` (moos/nsplug.py) is nsplug's command line.
* :class:`MissionFile` reads the result with core MOOS' rules (moos-protocol.md §13): ``//``
  comments with the first-quoted-section exception, ``define:`` / ``${NAME}`` expansion,
  case-insensitive names, globals found by scanning the whole file with blanks removed,
  ``ProcessConfig = NAME`` blocks whose next line starts with ``{`` and which end at the first
  line starting with ``}``.

Every line keeps the file and line number it came from, so configuration errors point at the
template a user edits, not at the expanded text.
"""

from __future__ import annotations

import math
import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path

from auvplume.formats import parse_bool

__all__ = ["ConfigError", "DEFINED", "MissionFile", "ProcessConfig", "expand_lines", "preprocess", "SourceLine"]


def __getattr__(name: str):
    """The nsplug expander's names, importable from here as before (``auvplume.moos.nsplug``)."""
    if name in ("DEFINED", "expand_lines", "preprocess"):
        from auvplume.moos import nsplug

        return getattr(nsplug, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

_REQUIRED = ...

# Keys every MOOS app accepts in its block; never reported as unused.
_STANDARD_KEYS = {
    "apptick", "commstick", "maxapptick", "iteratemode", "sortmailbytime",
    "catchcommandmessages", "app_logging", "term_report_interval", "max_appcast_events",
    "deprecated_ok", "usemooscomms",
}


class ConfigError(ValueError):
    """A bad mission file or parameter; the message names the key, the file and the line."""


@dataclass(frozen=True)
class SourceLine:
    """One line of (preprocessed) text and where it came from."""

    text: str
    file: Path
    lineno: int

    def where(self) -> str:
        return f"{self.file}:{self.lineno}"


# --------------------------------------------------------------------------------------------
# The MOOS reader


def _strip_comment(text: str) -> str | None:
    """MOOS' comment rule; None for a comment or blank line."""
    text = text.strip()
    if not text or text.startswith("//"):
        return None
    first = text.find('"')
    second = text.find('"', first + 1) if first >= 0 else -1
    if first >= 0 and second > first:
        quoted = text[first + 1:second]
        head, tail = text[:first], text[second + 1:]
        if "//" in head:
            head, tail, quoted = head[:head.index("//")], "", None
        elif "//" in tail:
            tail = tail[:tail.index("//")]
        text = head + (quoted if quoted is not None else "") + tail
    elif "//" in text:
        text = text[:text.index("//")]
    text = text.strip()
    return text or None


_SHELL_VAR = re.compile(r"\$\{([^}]*)\}")
_DEFINE_LINE = re.compile(r"define:\s*([^=]+?)\s*=(.*)$")


def _number(value: str) -> float | None:
    try:
        number = float(value)
    except ValueError:
        return None
    return number if math.isfinite(number) else None


VALUE_KINDS = {"double": "a number", "int": "an integer", "bool": "a boolean (true/false)"}


def parse_value(kind: str, text: str):
    """The one rule for a configuration value of a kind ("double", "int", "bool", "string"):
    the value, or None when ``text`` is not one (a number is finite, decimal or 0x hex; a
    boolean is ``auvplume.formats.parse_bool``'s).

    >>> parse_value("int", "0x10"), parse_value("int", "2.5"), parse_value("double", "nan")
    (16, None, None)
    >>> parse_value("bool", "On"), parse_value("bool", "2"), parse_value("bool", "maybe")
    (True, True, None)
    """
    if kind == "string":
        return text
    if kind == "bool":
        return parse_bool(text)
    text = text.strip()
    number = _number(text)
    if number is None and text.lower().startswith("0x"):
        try:
            number = int(text, 16)
        except ValueError:
            return None
    if kind == "int":
        return int(number) if number is not None and number == int(number) else None
    return number


def check_bounds(key: str, text: str, value, lo, hi, where: str) -> None:
    """ConfigError naming the key, the value and where it was when ``value`` is outside lo..hi."""
    if lo is not None and value < lo or hi is not None and value > hi:
        bounds = f"[{'-inf' if lo is None else f'{lo:g}'}, {'inf' if hi is None else f'{hi:g}'}]"
        raise ConfigError(f"parameter {key!r} = {text!r} is outside {bounds} ({where})")


@dataclass
class _Entry:
    key: str
    value: str
    line: SourceLine


class ProcessConfig:
    """One ``ProcessConfig = NAME`` block. Keys are case-insensitive; values keep inner blanks
    (MOOS' ``GetConfigurationAndPreserveSpace``); repeated keys are kept in file order."""

    def __init__(self, name: str, source: Path, entries: list[_Entry] | None = None, line: int | None = None):
        self.name = name
        self.source = Path(source)
        self.line = line
        self._entries = entries or []
        self._used: set[str] = set()

    def __bool__(self) -> bool:
        return bool(self._entries)

    def __repr__(self) -> str:
        return f"ProcessConfig({self.name!r}, {len(self._entries)} entries, {self.source})"

    def _find(self, key: str) -> _Entry | None:
        wanted = key.lower()
        self._used.add(wanted)
        for entry in self._entries:
            if entry.key.lower() == wanted:
                return entry
        return None

    def _where(self, entry: _Entry | None) -> str:
        if entry is not None:
            return entry.line.where()
        return f"{self.source} (ProcessConfig = {self.name})"

    def get(self, key: str, default: str | None = None) -> str | None:
        """The first value of ``key`` (trimmed), or ``default``."""
        entry = self._find(key)
        return default if entry is None else entry.value

    def get_all(self, key: str) -> list[str]:
        """Every value of a repeated key (``Log = ...``, ``Run = ...``) in file order."""
        self._find(key)
        wanted = key.lower()
        return [e.value for e in self._entries if e.key.lower() == wanted]

    def entries(self, key: str) -> list[tuple[str, SourceLine]]:
        """Like get_all, with where each value came from (for error messages)."""
        self._find(key)
        wanted = key.lower()
        return [(e.value, e.line) for e in self._entries if e.key.lower() == wanted]

    def get_typed(self, key: str, kind: str, default=_REQUIRED, lo=None, hi=None):
        """The value of ``key`` by :func:`parse_value`'s rule, checked against lo..hi; ``default``
        when the key is absent (a ConfigError when it is required)."""
        entry = self._find(key)
        if entry is None:
            if default is _REQUIRED:
                raise ConfigError(f"missing parameter {key!r} in ProcessConfig = {self.name} of {self.source}")
            return default
        value = parse_value(kind, entry.value)
        if value is None:
            raise ConfigError(f"parameter {entry.key!r} = {entry.value!r} is not {VALUE_KINDS[kind]} "
                              f"({self._where(entry)})")
        check_bounds(entry.key, entry.value, value, lo, hi, self._where(entry))
        return value

    def get_float(self, key: str, default=_REQUIRED, lo: float | None = None, hi: float | None = None) -> float:
        return self.get_typed(key, "double", default, lo, hi)

    def get_int(self, key: str, default=_REQUIRED, lo: int | None = None, hi: int | None = None) -> int:
        return self.get_typed(key, "int", default, lo, hi)

    def get_bool(self, key: str, default=_REQUIRED) -> bool:
        return self.get_typed(key, "bool", default)

    def get_choice(self, key: str, choices, default=_REQUIRED) -> str:
        """One of ``choices`` (matched case-insensitively, returned as spelled in ``choices``)."""
        choices = list(choices)
        entry = self._find(key)
        if entry is None:
            if default is _REQUIRED:
                raise ConfigError(f"missing parameter {key!r} in ProcessConfig = {self.name} of {self.source}")
            return default
        for choice in choices:
            if entry.value.lower() == str(choice).lower():
                return choice
        raise ConfigError(f"parameter {entry.key!r} = {entry.value!r} is not one of "
                          f"{', '.join(map(str, choices))} ({self._where(entry)})")

    def items(self) -> list[tuple[str, str]]:
        return [(e.key, e.value) for e in self._entries]

    def unused_keys(self) -> list[str]:
        """Keys never read (typos, unknown parameters), for config warnings."""
        out, seen = [], set()
        for entry in self._entries:
            low = entry.key.lower()
            if low in self._used or low in _STANDARD_KEYS or low.startswith("#") or low in seen:
                continue
            seen.add(low)
            out.append(entry.key)
        return out


class MissionFile:
    """A .moos file read with MOOS' rules after nsplug-style preprocessing."""

    def __init__(self, path: Path, lines: list[SourceLine], warnings: list[str] | None = None):
        self.path = Path(path)
        self.warnings: list[str] = list(warnings or [])
        self._shell_vars = self._collect_defines(lines)
        self._lines: list[SourceLine] = []
        for line in lines:
            text = _strip_comment(line.text)
            if text is None:
                continue
            text = self._expand_shell_vars(text, line)
            self._lines.append(SourceLine(text, line.file, line.lineno))
        self._blocks = self._parse_blocks()

    @classmethod
    def load(cls, path, defines: dict[str, str] | None = None, *, include_path=()) -> "MissionFile":
        from auvplume.moos.nsplug import expand_lines

        lines, warnings = expand_lines(path, defines, include_path)
        return cls(Path(path), lines, warnings)

    @classmethod
    def from_text(cls, text: str, path="<string>") -> "MissionFile":
        """A mission given as text (no preprocessing), for tools and tests."""
        path = Path(path)
        lines = [SourceLine(t, path, n) for n, t in enumerate(text.splitlines(), start=1)]
        return cls(path, lines)

    # -- define: / ${NAME} -----------------------------------------------------------------
    @staticmethod
    def _collect_defines(lines: list[SourceLine]) -> dict[str, str]:
        out: dict[str, str] = {}
        for line in lines:
            text = _strip_comment(line.text)
            if text is None:
                continue
            m = _DEFINE_LINE.search(text)
            if m:
                out.setdefault(m.group(1).strip(), m.group(2).strip())
        return out

    def _expand_shell_vars(self, text: str, line: SourceLine) -> str:
        def repl(m: re.Match) -> str:
            name = m.group(1)
            if name in self._shell_vars:
                return self._shell_vars[name]
            if name in os.environ:
                return os.environ[name]
            self.warnings.append(f"{line.where()}: ${{{name}}} is neither a define: nor an environment variable")
            return name
        return _SHELL_VAR.sub(repl, text) if "${" in text else text

    # -- blocks ----------------------------------------------------------------------------
    def _parse_blocks(self) -> dict[str, ProcessConfig]:
        blocks: dict[str, ProcessConfig] = {}
        i, n = 0, len(self._lines)
        while i < n:
            compact = "".join(self._lines[i].text.split())
            if compact.lower().startswith("processconfig=") and len(compact) > len("processconfig="):
                name = compact[len("processconfig="):]
                header = self._lines[i]
                if i + 1 < n and self._lines[i + 1].text.startswith("{"):
                    j = i + 2
                    entries = []
                    while j < n and not self._lines[j].text.startswith("}"):
                        entry = self._entry(self._lines[j])
                        if entry is not None:
                            entries.append(entry)
                        j += 1
                    if j >= n:
                        self.warnings.append(f"{header.where()}: ProcessConfig = {name} has no closing }}")
                    if name.lower() not in blocks:  # the first block of a name wins
                        blocks[name.lower()] = ProcessConfig(name, self.path, entries, header.lineno)
                    i = j + 1
                    continue
                self.warnings.append(f"{header.where()}: ProcessConfig = {name} is not followed by a line starting with {{")
            i += 1
        return blocks

    @staticmethod
    def _entry(line: SourceLine) -> _Entry | None:
        key, sep, value = line.text.partition("=")
        key, value = key.strip(), value.strip()
        if not sep or not key or _DEFINE_LINE.search(line.text):
            return None
        if value == "" and "[" not in line.text and "]" not in line.text:
            return None
        return _Entry(key, value, line)

    def process_config(self, name: str) -> ProcessConfig:
        """The block ``ProcessConfig = name`` (case-insensitive); empty if absent."""
        return self._blocks.get(name.lower()) or ProcessConfig(name, self.path)

    def process_names(self) -> list[str]:
        return [block.name for block in self._blocks.values()]

    # -- globals ---------------------------------------------------------------------------
    def _global_line(self, key: str) -> tuple[str, SourceLine] | None:
        # MOOS' GetValue: the first matching line anywhere in the file, blanks removed.
        wanted = key.lower()
        for line in self._lines:
            compact = "".join(line.text.split())
            name, sep, value = compact.partition("=")
            if sep and name.lower() == wanted:
                return value, line
        return None

    def global_value(self, key: str, default: str | None = None) -> str | None:
        found = self._global_line(key)
        return default if found is None else found[0]

    def _global_number(self, key: str, default, kind=float):
        found = self._global_line(key)
        if found is None:
            return default
        value, line = found
        number = _number(value)
        if number is None or (kind is int and number != int(number)):
            raise ConfigError(f"global {key} = {value!r} is not {'an integer' if kind is int else 'a number'} "
                              f"({line.where()})")
        return kind(number)

    @property
    def server_host(self) -> str:
        return self.global_value("ServerHost", "localhost")

    @property
    def server_port(self) -> int:
        port = self._global_number("ServerPort", 9000, int)
        if not 0 < port < 65536:
            raise ConfigError(f"global ServerPort = {port} is not a TCP port ({self.path})")
        return port

    @property
    def community(self) -> str:
        return self.global_value("Community", "#1")

    @property
    def time_warp(self) -> float:
        warp = self._global_number("MOOSTimeWarp", 1.0)
        if warp <= 0:
            raise ConfigError(f"global MOOSTimeWarp = {warp} must be > 0 ({self.path})")
        return warp

    @property
    def lat_origin(self) -> float | None:
        return self._global_number("LatOrigin", None)

    @property
    def long_origin(self) -> float | None:
        return self._global_number("LongOrigin", None)

    def report_warnings(self, stream=None) -> None:
        for warning in self.warnings:
            print(f"warning: {warning}", file=stream or sys.stderr)
