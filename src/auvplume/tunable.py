"""A library parameter's default, bounds and description, stated once in its dataclass field.

The library's configuration dataclasses declare their tunable fields with :func:`tunable`; the
apps' ProcessConfig tables, ``auvplume detect``'s options and the simulators' tables are made
from that metadata (``auvplume.moos.interface.params_from`` and ``add_options``), and
:func:`check_tunables` holds the library to the same bounds, so a default or a bound is never
typed twice.

>>> from dataclasses import dataclass
>>> @dataclass
... class Echo:
...     gain: float = tunable(1.0, "factor applied to the input", lo=0, hi=10)
...     def __post_init__(self):
...         check_tunables(self)
>>> spec = tunables(Echo)["gain"]
>>> spec.type, spec.default, spec.lo, spec.hi
('double', 1.0, 0, 10)
>>> Echo(gain=11)
Traceback (most recent call last):
ValueError: Echo.gain = 11 is outside 0..10
"""
from __future__ import annotations

import dataclasses
import functools
import math
import typing
from dataclasses import dataclass

TYPE_NAMES = {float: "double", int: "int", bool: "bool", str: "string"}
NOT_OF_TYPE = {"double": "is not a number", "int": "is not a whole number",
               "bool": "is not True or False", "string": "is not a string"}


@dataclass(frozen=True)
class Tunable:
    """One tunable field: ``type`` is double, int, bool or string; ``lo``/``hi`` are inclusive;
    ``optional`` when None is a value (its meaning is in the description)."""
    name: str
    type: str
    default: object
    doc: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] = ()
    optional: bool = False

    def bounds_text(self) -> str:
        return bounds_text(self.lo, self.hi, self.choices)

    def problem(self, value) -> str:
        """Why ``value`` cannot be this field's ('' when it can)."""
        if value is None:
            return "" if self.optional else "is not given"
        if self.type == "bool":
            return "" if isinstance(value, bool) else NOT_OF_TYPE["bool"]
        if self.type == "string":
            if not isinstance(value, str):
                return NOT_OF_TYPE["string"]
            return "" if not self.choices or value in self.choices else f"is not {self.bounds_text()}"
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return NOT_OF_TYPE["double"]
        if self.type == "int" and not isinstance(value, int):
            return NOT_OF_TYPE["int"]
        if not math.isfinite(value):
            return "is not finite"
        if self.lo is not None and value < self.lo or self.hi is not None and value > self.hi:
            return (f"is outside {self.bounds_text()}" if self.lo is not None and self.hi is not None
                    else f"is below {self.lo:g}" if self.lo is not None else f"is above {self.hi:g}")
        return ""


def bounds_text(lo: float | None, hi: float | None, choices: tuple[str, ...] = ()) -> str:
    """The allowed values in words ('' when any value of the type goes).

    >>> bounds_text(0, 100), bounds_text(0.01, None), bounds_text(None, None, ("a", "b"))
    ('0..100', '>= 0.01', 'one of a, b')
    """
    if choices:
        return "one of " + ", ".join(choices)
    if lo is not None and hi is not None:
        return f"{lo:g}..{hi:g}"
    if lo is not None:
        return f">= {lo:g}"
    if hi is not None:
        return f"<= {hi:g}"
    return ""


def tunable(default, doc: str, *, lo: float | None = None, hi: float | None = None,
            choices: tuple[str, ...] = ()):
    """A dataclass field with its default, inclusive bounds (or the strings it may be) and the
    one-line description the apps' tables and ``--help`` show (``{field}`` in it is replaced by
    that field's default)."""
    return dataclasses.field(default=default, metadata={
        "tunable": {"doc": doc, "lo": lo, "hi": hi, "choices": tuple(choices)}})


def tunables(cls) -> dict[str, Tunable]:
    """The fields of a dataclass (class or instance) declared with :func:`tunable`, in order."""
    return dict(_class_tunables(cls if isinstance(cls, type) else type(cls)))


@functools.cache
def _class_tunables(cls) -> dict[str, Tunable]:     # a dataclass's fields are fixed: read once
    hints = typing.get_type_hints(cls)
    defaults = {f.name: f.default for f in dataclasses.fields(cls) if f.default is not dataclasses.MISSING}
    out = {}
    for f in dataclasses.fields(cls):
        meta = f.metadata.get("tunable")
        if meta is None:
            continue
        kind, optional = _kind(hints[f.name])
        doc = meta["doc"].format_map(defaults)     # "{other_field:g}": another field's default
        out[f.name] = Tunable(f.name, kind, f.default, doc, meta["lo"], meta["hi"], meta["choices"], optional)
    return out


def same_as(cls, name: str):
    """A field declared as another class's tunable is: the same default, description and bounds
    (the detector's sonar offsets are the mount's)."""
    spec = tunables(cls)[name]
    return tunable(spec.default, spec.doc, lo=spec.lo, hi=spec.hi, choices=spec.choices)


def bounds_of(cls, name: str) -> dict:
    """``lo``/``hi`` of another class's tunable, for a field that must accept what it does."""
    spec = tunables(cls)[name]
    return {"lo": spec.lo, "hi": spec.hi}


def problems(obj) -> list[tuple[str, str]]:
    """(field, why) for each value of ``obj`` that its declaration refuses."""
    found = []
    for name, spec in tunables(obj).items():
        problem = spec.problem(getattr(obj, name))
        if problem:
            found.append((name, problem))
    return found


def check_tunables(obj) -> None:
    """ValueError naming the class and field of the first value that its declaration refuses."""
    for name, problem in problems(obj)[:1]:
        raise ValueError(f"{type(obj).__name__}.{name} = {getattr(obj, name)!r} {problem}")


def _kind(hint) -> tuple[str, bool]:
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    optional = len(args) < len(typing.get_args(hint))
    base = args[0] if optional and len(args) == 1 else hint
    if base not in TYPE_NAMES:
        raise TypeError(f"a tunable must be float, int, bool or str (or None), not {hint!r}")
    return TYPE_NAMES[base], optional
