"""pymoos' message objects: ``moos_msg`` (its accessors over a codec ``Message``), ``moos_msg_list``
and ``make_message``, the extension that builds one from a value (tests, replays).

>>> make_message("DEPTH", 12.5, source="pNav", time=3.0).double(), make_message("X", b"\\0").is_binary()
(12.5, True)
"""
from __future__ import annotations

import sys

from .clock import time as _moos_time
from .codec import DataType, Message, MsgType


def is_little_end_in() -> bool:
    return sys.byteorder == "little"


class pyMOOSException(RuntimeError):
    """Named as in pymoos; raised by nothing here (pymoos aborts instead of raising)."""



class moos_msg:
    """One MOOS message, with pymoos' accessor methods (``msg.name()``, ``msg.double()``...)."""

    __slots__ = ("_m",)

    def __init__(self, message: Message | None = None):
        self._m = message if message is not None else Message(MsgType.NULL, DataType.DOUBLE)

    @property
    def message(self) -> Message:
        """The underlying codec message (extension)."""
        return self._m

    def name(self) -> str:
        return self._m.key

    key = name

    def is_name(self, name: str) -> bool:
        """Case-insensitive name check, as libMOOS' ``IsName``."""
        return self._m.key.upper() == name.upper()

    def source(self) -> str:
        return self._m.source

    def source_aux(self) -> str:
        return self._m.source_aux

    def community(self) -> str:
        return self._m.community

    def time(self) -> float:
        return self._m.time

    def double(self) -> float:
        return self._m.double

    def double_aux(self) -> float:
        return self._m.double_aux

    def is_double(self) -> bool:
        return self._m.data_type == DataType.DOUBLE

    def is_string(self) -> bool:
        """True for string *and* binary messages, as in pymoos."""
        return self._m.data_type in (DataType.STRING, DataType.BINARY)

    def is_binary(self) -> bool:
        return self._m.data_type == DataType.BINARY

    def string(self) -> str:
        """The value as text; like pymoos, raises UnicodeDecodeError for bytes that are not UTF-8."""
        return self._m.payload.decode("utf-8")

    def binary_data(self) -> bytes:
        """The raw bytes of the string field, whatever the type."""
        return self._m.payload

    def binary_data_size(self) -> int:
        """Length of the data, but 0 unless the message is binary (as pymoos)."""
        return len(self._m.payload) if self._m.data_type == DataType.BINARY else 0

    def mark_as_binary(self) -> None:
        self._m.data_type = DataType.BINARY

    def trace(self) -> None:
        print(self._describe())

    def _describe(self) -> str:
        m = self._m
        if m.data_type == DataType.DOUBLE:
            value = repr(m.double)
        elif m.data_type == DataType.BINARY:
            value = f"<{len(m.payload)} bytes>"
        else:
            value = repr(m.text)
        return (f"type={m.msg_type} key={m.key} value={value} time={m.time:.3f} "
                f"source={m.source}{':' + m.source_aux if m.source_aux else ''} community={m.community}")

    def __repr__(self) -> str:
        return f"moos_msg({self._describe()})"


class moos_msg_list(list):
    """What ``fetch()`` returns (pymoos binds a vector with the list methods)."""


def make_message(name: str, value, *, source: str = "", source_aux: str = "", community: str = "",
                 time: float | None = None, msg_type: str = MsgType.NOTIFY) -> moos_msg:
    """A ``moos_msg`` carrying ``value`` (float/int -> double, str -> string, bytes -> binary).

    Extension for tests and tools: pymoos' ``moos_msg`` has no public constructor.
    """
    t = _moos_time() if time is None else float(time)
    if isinstance(value, str):
        m = Message(msg_type, DataType.STRING, name, source=source, source_aux=source_aux,
                    community=community, time=t, payload=value.encode("utf-8", "surrogateescape"))
    elif isinstance(value, (bytes, bytearray, memoryview)):
        m = Message(msg_type, DataType.BINARY, name, source=source, source_aux=source_aux,
                    community=community, time=t, payload=bytes(value))
    else:
        m = Message(msg_type, DataType.DOUBLE, name, source=source, source_aux=source_aux,
                    community=community, time=t, double=float(value))
    return moos_msg(m)
