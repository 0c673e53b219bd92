"""The string formats of the thesis' MOOS variables (Appendix C), each parsed and formatted here.

* cluster lists: ``PLUME_DETECTOR_CLUSTER_CENTERS_LIST = "x,y,r:x,y,r"`` (local metres, two
  decimals, largest first) and ``PLUME_DETECTOR_CONFIRMED_LIST = "x,y,r,sightings,sigma:..."``;
* waypoint updates: ``SURVEY_UPDATES`` / ``FLUORESCENCE_WAYPOINTS = "polygon = X1,Y1 : X2,Y2"``
  (C.5.5-C.5.7), whose point list is MOOS-IvP's ``x,y : x,y`` (moos-ivp-formats.md §4; the
  lawnmower, bowtie and radial patterns a behaviour also takes are ``auvplume.sim.waypoints``').

A parser names what it could not read; a cluster list loses only its bad entries. No MOOS here:
plain strings and numbers.

>>> text = format_cluster_list([(10, 20.5, 1.25), (-3, 4, 0.5)])
>>> text, parse_cluster_list(text)
('10.00,20.50,1.25:-3.00,4.00,0.50', ([Detection(x=10.0, y=20.5, radius=1.25), Detection(x=-3.0, y=4.0, radius=0.5)], []))
>>> parse_waypoint_update(format_polygon([(50, 150), (60.5, 160)]))
[(50.0, 150.0), (60.5, 160.0)]
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable

import numpy as np

Point = tuple[float, float]

CLUSTER_FIELDS = ("x", "y", "radius")                                  # ..._CLUSTER_CENTERS_LIST
CONFIRMED_FIELDS = ("x", "y", "radius", "sightings", "uncertainty")    # ..._CONFIRMED_LIST
CLUSTER_DECIMALS = 2
WAYPOINT_KEYS = ("polygon", "points", "point")   # a behaviour update's key before the point list


class PointSpecError(ValueError):
    """A point list or waypoint update that cannot be read."""


@dataclass(frozen=True)
class Detection:
    """One cluster reported by the plume detector, in the local frame (metres east, north)."""

    x: float
    y: float
    radius: float


# --- cluster lists --------------------------------------------------------------------------------

def format_cluster_list(circles: Iterable[tuple[float, float, float]]) -> str:
    """PLUME_DETECTOR_CLUSTER_CENTERS_LIST: ``x,y,r:x,y,r`` with two decimals, in the given
    order; "" when there is none.

    >>> format_cluster_list([(1, 2, 0.333)]), format_cluster_list([])
    ('1.00,2.00,0.33', '')
    """
    d = CLUSTER_DECIMALS
    return ":".join(f"{x:.{d}f},{y:.{d}f},{r:.{d}f}" for x, y, r in circles)


def format_confirmed_list(plumes: Iterable[tuple[float, float, float, int, float]]) -> str:
    """PLUME_DETECTOR_CONFIRMED_LIST: ``x,y,radius,sightings,uncertainty:...`` with two decimals
    (sightings whole); "" when there is none.

    >>> format_confirmed_list([(10.0, 20.5, 1.25, 3, 0.2)])
    '10.00,20.50,1.25,3,0.20'
    >>> parse_cluster_list(_, CONFIRMED_FIELDS)
    ([Detection(x=10.0, y=20.5, radius=1.25)], [])
    """
    d = CLUSTER_DECIMALS
    return ":".join(f"{x:.{d}f},{y:.{d}f},{r:.{d}f},{int(n)},{s:.{d}f}" for x, y, r, n, s in plumes)


def parse_cluster_list(text: str, fields: tuple[str, ...] = CLUSTER_FIELDS
                       ) -> tuple[list[Detection], list[str]]:
    """Parse a PLUME_DETECTOR_CLUSTER_CENTERS_LIST value ``"x,y,r:x,y,r"`` (or, with
    ``fields=CONFIRMED_FIELDS``, a PLUME_DETECTOR_CONFIRMED_LIST ``"x,y,r,sightings,sigma:..."``,
    whose first three fields are the same).

    Returns the detections and one message per malformed entry (which is skipped, so one bad
    entry does not lose the others). An empty string means no cluster; empty pieces between
    colons are ignored.

    >>> parse_cluster_list("10,20,1.5:-3,4,0.5")
    ([Detection(x=10.0, y=20.0, radius=1.5), Detection(x=-3.0, y=4.0, radius=0.5)], [])
    >>> parse_cluster_list("1,2")[1]
    ["entry 1 '1,2': expected x,y,radius"]
    >>> parse_cluster_list("1,2,nan:1,2,x")[1]
    ["entry 1 '1,2,nan': values must be finite, radius >= 0", "entry 2 '1,2,x': not a number"]
    """
    detections: list[Detection] = []
    errors: list[str] = []
    for number, entry in enumerate(text.split(":"), start=1):
        entry = entry.strip()
        if not entry:
            continue
        values = [value.strip() for value in entry.split(",")]
        if len(values) != len(fields):
            errors.append(f"entry {number} '{entry}': expected {','.join(fields)}")
            continue
        try:
            numbers = [float(value) for value in values]
        except ValueError:
            errors.append(f"entry {number} '{entry}': not a number")
            continue
        x, y, radius = numbers[:3]
        if not all(math.isfinite(v) for v in numbers) or radius < 0:
            errors.append(f"entry {number} '{entry}': values must be finite, radius >= 0")
            continue
        detections.append(Detection(x, y, radius))
    return detections, errors


# --- waypoint updates -----------------------------------------------------------------------------

def format_coordinate(value: float, decimals: int = 2) -> str:
    """A coordinate for a waypoint string: rounded, trailing zeros dropped, never "-0".

    >>> format_coordinate(50.0), format_coordinate(-12.345), format_coordinate(-0.001)
    ('50', '-12.35', '0')
    """
    text = f"{value:.{decimals}f}"
    if "." in text:
        text = text.rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def format_polygon(points, decimals: int = 2) -> str:
    """A waypoint-behaviour update ``"polygon = X1,Y1 : X2,Y2"`` (thesis C.5.5-C.5.7).

    A single waypoint is written twice: the waypoint behaviour does not update its flags
    correctly when its list holds only one point.

    >>> format_polygon([(50, 150), (60.5, 160)])
    'polygon = 50,150 : 60.5,160'
    >>> format_polygon([(3, -4)])
    'polygon = 3,-4 : 3,-4'
    """
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(points) == 0:
        raise ValueError("a waypoint update needs at least one point")
    if len(points) == 1:
        points = np.vstack([points, points])
    pairs = (f"{format_coordinate(x, decimals)},{format_coordinate(y, decimals)}" for x, y in points)
    return "polygon = " + " : ".join(pairs)


def parse_point_list(spec: str) -> list[Point]:
    """The points of MOOS-IvP's ``x,y : x,y`` (also as ``pts={x,y:x,y}``).

    >>> parse_point_list("50,150 : 60,160"), parse_point_list("pts={1,2:3,4}")
    ([(50.0, 150.0), (60.0, 160.0)], [(1.0, 2.0), (3.0, 4.0)])
    >>> parse_point_list("1,2 : 3")
    Traceback (most recent call last):
    ...
    auvplume.formats.PointSpecError: bad point '3' in '1,2 : 3'
    """
    text = spec.strip()
    if text.lower().startswith("pts="):
        text = text[4:].split("}", 1)[0].lstrip("{")
    points = []
    for item in text.split(":"):
        if not item.strip():
            continue
        coords = [c.strip() for c in item.split(",")]
        try:
            points.append((float(coords[0]), float(coords[1])))
        except (ValueError, IndexError):
            raise PointSpecError(f"bad point {item.strip()!r} in {spec!r}") from None
    if not points:
        raise PointSpecError(f"no points in {spec!r}")
    return points


def waypoint_update_points(update: str) -> str:
    """The point spec of a behaviour update: what follows ``polygon =``/``points =``/``point =``
    (the whole text when there is no such key).

    >>> waypoint_update_points("polygon = 1,2 : 3,4"), waypoint_update_points("1,2")
    (' 1,2 : 3,4', '1,2')
    """
    key, eq, rest = update.partition("=")
    return rest if eq and key.strip().lower() in WAYPOINT_KEYS else update


def parse_waypoint_update(update: str) -> list[Point]:
    """The points of a waypoint update such as ``SURVEY_UPDATES = "polygon = 50,150 : 60,160"``.

    >>> parse_waypoint_update("points = 1,2 : 3,4")
    [(1.0, 2.0), (3.0, 4.0)]
    """
    return parse_point_list(waypoint_update_points(update))
