"""MOOS-IvP point specifications: ``x,y : x,y``, lawnmower, bowtie and radial patterns.

These are the strings behaviours take in ``points =`` / ``polygon =`` and in updates such as
``SURVEY_UPDATES = polygon = 50,150 : 60,160`` (the plain point list is read by
``auvplume.formats``). Layouts follow MOOS-IvP's conventions (moos-ivp-formats.md §4); the bowtie
is a symmetric figure-eight of the given widths.
"""
from __future__ import annotations

import math

from auvplume.formats import Point, PointSpecError, parse_point_list, waypoint_update_points


def _fields(spec: str) -> dict[str, str]:
    out = {}
    for part in spec.split(","):
        key, eq, value = part.partition("=")
        if eq:
            out[key.strip().lower()] = value.strip()
    return out


def _number(fields: dict[str, str], key: str, default: float | None = None) -> float:
    if key not in fields:
        if default is None:
            raise PointSpecError(f"point spec needs '{key}='")
        return default
    try:
        return float(fields[key])
    except ValueError:
        raise PointSpecError(f"'{key}={fields[key]}' is not a number") from None


def parse_points(spec: str) -> list[Point]:
    """Points of a seg-list spec.

    >>> parse_points("50,150 : 60,160")
    [(50.0, 150.0), (60.0, 160.0)]
    >>> len(parse_points("format=lawnmower, x=0, y=0, width=20, height=10, lane_width=10, rows=ns"))
    6
    """
    text = spec.strip()
    lower = text.lower()
    if lower.startswith(("format=lawnmower", "lawnmower:")):
        return lawnmower(_fields(text.split(":", 1)[1] if lower.startswith("lawnmower:") else text))
    if lower.startswith("format=bowtie"):
        return bowtie(_fields(text))
    if lower.startswith("radial::"):
        return radial(_fields(text[len("radial::"):]))
    return parse_point_list(spec)


def parse_update_points(update: str) -> list[Point]:
    """Points of a behaviour update such as ``SURVEY_UPDATES = "polygon = 50,150 : 60,160"``.

    >>> parse_update_points("points = 1,2 : 3,4")
    [(1.0, 2.0), (3.0, 4.0)]
    """
    return parse_points(waypoint_update_points(update))


def lawnmower(fields: dict[str, str]) -> list[Point]:
    """Lanes across a width x height box centred on x, y; rows=north-south runs lanes N-S."""
    x, y = _number(fields, "x"), _number(fields, "y")
    width, height = _number(fields, "width"), _number(fields, "height")
    lane = _number(fields, "lane_width", _number(fields, "swath", 0.0) or None)
    if lane <= 0:
        raise PointSpecError("lane_width must be positive")
    rows = fields.get("rows", "east-west").lower()
    north_south = rows in ("north-south", "ns")
    across, along = (width, height) if north_south else (height, width)
    lanes = max(1, int(math.floor(across / lane + 1e-9)) + 1)
    points = []
    for i in range(lanes):
        offset = -across / 2 + min(i * lane, across)
        ends = (-along / 2, along / 2) if i % 2 == 0 else (along / 2, -along / 2)
        for end in ends:
            points.append((x + offset, y + end) if north_south else (x + end, y + offset))
    degs = math.radians(_number(fields, "degs", 0.0))
    if degs:
        c, s = math.cos(degs), math.sin(degs)
        points = [(x + (px - x) * c + (py - y) * s, y - (px - x) * s + (py - y) * c) for px, py in points]
    return points


def bowtie(fields: dict[str, str]) -> list[Point]:
    """A figure-eight about x, y: waist wid1, mid-lobe wid2, outer ends wid3, total height."""
    x, y = _number(fields, "x"), _number(fields, "y")
    h = _number(fields, "height") / 2
    w1, w2, w3 = (_number(fields, k) / 2 for k in ("wid1", "wid2", "wid3"))
    return [(x + w1, y), (x + w2, y + h / 2), (x + w3, y + h), (x - w3, y + h), (x - w2, y + h / 2),
            (x - w1, y), (x - w2, y - h / 2), (x - w3, y - h), (x + w3, y - h), (x + w2, y - h / 2),
            (x + w1, y)]


def radial(fields: dict[str, str]) -> list[Point]:
    """A regular polygon of ``pts`` vertices on a circle (BHV_Loiter's ``radial::``)."""
    x, y = _number(fields, "x"), _number(fields, "y")
    radius, count = _number(fields, "radius"), int(_number(fields, "pts", 8))
    return [(x + radius * math.sin(2 * math.pi * k / count), y + radius * math.cos(2 * math.pi * k / count))
            for k in range(count)]

