"""Typed mail: one rule per kind of value, and the entries of an app's ``{variable: handler}`` table.

An app's ``mail_table()`` maps each variable it reads to an entry made here::

    def mail_table(self):
        return {"GAIN": on_number(self._set_gain, lo=0),       # handler(value)
                "ACTIVE": on_flag(self._set_active),           # handler(True/False)
                "NAME": on_text(self._set_name),               # handler(str)
                "PING": self._on_ping,                         # a plain callable gets the message
                **on_nav(self._set_nav, ("x", "y"))}           # handler(field, value, time)

(``nav_into(self.nav, ("x", "y"))`` just keeps the latest values in a dict.)

The base dispatches each message to its entry; a value that does not fit (a number that is NaN
or inf, out of range, a flag that is neither 'true' nor 'false', ...) never reaches the handler:
the app's ``on_bad_mail(name, text)`` gets a text naming the variable, and the last good value
stays in force.

>>> number_value("GAIN", " 2 ", lo=0, hi=2, integer=True)
2
>>> number_value("GAIN", "nan")
Traceback (most recent call last):
...
auvplume.moos.mail.MailError: GAIN = nan is not a finite number
>>> sonar_prefix("PING360"), sonar_prefix("")
('PING360_', '')
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from auvplume.formats import parse_flag

NAV_VARIABLES = {"x": "NAV_X", "y": "NAV_Y", "heading": "NAV_HEADING", "depth": "NAV_DEPTH"}


class MailError(ValueError):
    """A message whose value cannot be used; the text names the variable."""


def message_text(msg) -> str:
    """A string message's text; bytes that are not UTF-8 are replaced, not fatal."""
    return msg.binary_data().decode("utf-8", errors="replace")


def message_number(msg) -> float:
    """A double, or a string holding a number; NaN when it holds none (for readers that give
    NaN a meaning, e.g. a quality flag that rejects its reading)."""
    if msg.is_double():
        return msg.double()
    try:
        return float(message_text(msg))
    except ValueError:
        return math.nan


def number_value(name: str, value, lo: float | None = None, hi: float | None = None,
                 integer: bool = False) -> float | int:
    """``value`` (a float, or a string holding a number) as a finite number within [lo, hi]."""
    if isinstance(value, str):
        try:
            value = float(value.strip())
        except ValueError:
            raise MailError(f"{name} = {value[:40]!r} is not a number") from None
    if not math.isfinite(value):
        raise MailError(f"{name} = {value} is not a finite number")
    if integer:
        if value != round(value):
            raise MailError(f"{name} = {value:g} must be a whole number")
        value = int(round(value))
    if lo is not None and value < lo or hi is not None and value > hi:
        limits = f"{'-inf' if lo is None else f'{lo:g}'}..{'inf' if hi is None else f'{hi:g}'}"
        raise MailError(f"{name} = {value:g} is out of range {limits}")
    return value


def number(msg, lo: float | None = None, hi: float | None = None, integer: bool = False) -> float | int:
    """A double message, or a string one holding a number, as a finite number within [lo, hi]."""
    if msg.is_binary():
        raise MailError(f"{msg.key()} must be a number, not binary data")
    return number_value(msg.key(), msg.double() if msg.is_double() else message_text(msg), lo, hi, integer)


def flag(msg) -> bool:
    """A MOOS flag: 'true' or 'false' (any case), or the double 1 or 0
    (``auvplume.formats.parse_flag``)."""
    if msg.is_double():
        value = parse_flag(msg.double())
        if value is None:
            raise MailError(f"{msg.key()} = {msg.double():g} is not a flag (1 or 0, 'true' or 'false')")
        return value
    value = parse_flag(message_text(msg))
    if value is None:
        raise MailError(f"{msg.key()} = {message_text(msg).strip()[:40]!r} is not a flag ('true' or 'false')")
    return value


def text(msg) -> str:
    """A string message's text (a double is refused: the variable is declared a string)."""
    if msg.is_double():
        raise MailError(f"{msg.key()}: expected a string, got the number {msg.double():g}")
    return message_text(msg)


def sonar_prefix(value: str) -> str:
    """The thesis' rule for sonar variable names: a non-empty prefix gets a trailing underscore;
    empty means no prefix."""
    value = value.strip()
    return value if not value or value.endswith("_") else value + "_"


@dataclass(frozen=True)
class Mail:
    """One entry of a mail table: ``read`` turns the message into a value (or raises MailError),
    ``handler`` takes it (and the message's time when ``stamped``)."""
    read: Callable
    handler: Callable
    stamped: bool = False

    def deliver(self, msg) -> None:
        value = self.read(msg)
        if self.stamped:
            self.handler(value, msg.time())
        else:
            self.handler(value)


def on_message(handler: Callable) -> Mail:
    """The handler gets the message itself (binary data, or its own parsing)."""
    return Mail(lambda msg: msg, handler)


def on_number(handler: Callable, lo: float | None = None, hi: float | None = None, *,
              integer: bool = False, stamped: bool = False) -> Mail:
    """The handler gets a finite number within [lo, hi] (an int when ``integer``)."""
    return Mail(lambda msg: number(msg, lo, hi, integer), handler, stamped)


def on_flag(handler: Callable) -> Mail:
    return Mail(flag, handler)


def on_text(handler: Callable) -> Mail:
    return Mail(text, handler)


def on_nav(handler: Callable, fields=("x", "y", "heading")) -> dict[str, Mail]:
    """NAV_X/NAV_Y/NAV_HEADING/NAV_DEPTH entries: ``handler(field, value, time)`` with finite values."""
    return {NAV_VARIABLES[f]: on_number(lambda value, time, f=f: handler(f, value, time), stamped=True)
            for f in fields}


def nav_into(store: dict, fields=("x", "y", "heading")) -> dict[str, Mail]:
    """NAV_* entries that keep the latest finite values in ``store`` (field -> value)."""
    return on_nav(lambda field, value, time: store.__setitem__(field, value), fields)


def as_mail(entry) -> Mail:
    """A table entry as a Mail (a plain callable gets the message)."""
    return entry if isinstance(entry, Mail) else on_message(entry)
