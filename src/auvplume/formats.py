"""The string formats of the thesis' MOOS variables (Appendix C), each parsed and formatted here.

* cluster lists: ``PLUME_DETECTOR_CLUSTER_CENTERS_LIST = "x,y,r:x,y,r"`` (local metres, two
  decimals, largest first) and ``PLUME_DETECTOR_CONFIRMED_LIST = "x,y,r,sightings,sigma:..."``;
* booleans: the one rule for a mission's parameters, a scene file, a flag in the mail and the
  operator's page (``view/static/view.js`` spells the same table);
* waypoint updates: ``SURVEY_UPDATES`` / ``FLUORESCENCE_WAYPOINTS = "polygon = X1,Y1 : X2,Y2"``
  (C.5.5-C.5.7), whose point list is MOOS-IvP's ``x,y : x,y`` (moos-ivp-formats.md §4; the
  lawnmower, bowtie and radial patterns a behaviour also takes are ``auvplume.sim.waypoints``').
* MOOS-IvP's own strings, for a fleet and for pMarineViewer: ``NODE_REPORT_LOCAL`` as
  pNodeReporter writes it (``NodeRecord::getSpec``) and the ``VIEW_POINT`` / ``VIEW_CIRCLE`` /
  ``VIEW_POLYGON`` specs of ``lib_geometry`` (``get_spec``), numbers written as MOOS-IvP's
  ``doubleToStringX`` writes them.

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

from auvplume.tunable import tunable

Point = tuple[float, float]

CLUSTER_FIELDS = ("x", "y", "radius")                                  # ..._CLUSTER_CENTERS_LIST
CONFIRMED_FIELDS = ("x", "y", "radius", "sightings", "uncertainty")    # ..._CONFIRMED_LIST
CLUSTER_DECIMALS = 2
WAYPOINT_KEYS = ("polygon", "points", "point")   # a behaviour update's key before the point list


@dataclass(frozen=True)
class WaypointFormat:
    """How pSurveyPlanner and pProbMapper write their waypoint strings (``waypoint_decimals``)."""
    decimals: int = tunable(2, "Decimals of the coordinates in the waypoint strings", lo=0, hi=6)


class PointSpecError(ValueError):
    """A point list or waypoint update that cannot be read."""


@dataclass(frozen=True)
class Detection:
    """One cluster reported by the plume detector, in the local frame (metres east, north)."""

    x: float
    y: float
    radius: float


# --- booleans -------------------------------------------------------------------------------------

TRUE_WORDS = ("true", "yes", "on")     # case-insensitive, blanks around ignored
FALSE_WORDS = ("false", "no", "off")


def parse_bool(text) -> bool | None:
    """True or False for one of the words of TRUE_WORDS / FALSE_WORDS (any case) or a finite
    number (true when above 0, as MOOS reads a boolean parameter); None for anything else, which
    a caller refuses naming what it read.

    >>> [parse_bool(t) for t in ("TRUE", " yes", "On", 1, "0", "off", "2", "-1", "", "truth", "nan")]
    [True, True, True, True, False, False, True, False, None, None, None]
    """
    if isinstance(text, bool):
        return text
    word = str(text).strip().lower()
    if word in TRUE_WORDS or word in FALSE_WORDS:
        return word in TRUE_WORDS
    try:
        number = float(word)
    except ValueError:
        return None
    return number > 0 if math.isfinite(number) else None


def parse_flag(value) -> bool | None:
    """An Appendix C flag in the mail (SEARCH_ACTIVE, SURVEY_REQ, ...): the first words of the
    table only, 'true' or 'false' (any case), or the double 1 or 0, because that is what the
    helm's conditions take for true and false; None for anything else.

    >>> [parse_flag(v) for v in ("True", "false", 1.0, 0.0, "yes", "1", 0.5)]
    [True, False, True, False, None, None, None]
    """
    if isinstance(value, str):
        word = value.strip().lower()
        return word == TRUE_WORDS[0] if word in (TRUE_WORDS[0], FALSE_WORDS[0]) else None
    return {1: True, 0: False}.get(value)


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


def format_polygon(points, decimals: int = WaypointFormat.decimals) -> str:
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


# --- MOOS-IvP strings: NODE_REPORT and the VIEW_* specs ----------------------------------------

def double_to_string_x(value: float, digits: int) -> str:
    """MOOS-IvP's ``doubleToStringX``: fixed ``digits`` decimals, trailing zeros and a bare
    decimal point dropped, never ``-0``.

    >>> double_to_string_x(12.5, 2), double_to_string_x(3.0, 2), double_to_string_x(-0.001, 2)
    ('12.5', '3', '0')
    """
    text = f"{value:.{digits}f}"
    if "." in text:
        text = text.rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


@dataclass
class NodeReport:
    """One vehicle's state as pNodeReporter reports it (``NodeRecord``); None leaves a field out."""

    name: str
    x: float | None = None
    y: float | None = None
    speed: float | None = None
    heading: float | None = None
    depth: float | None = None
    lat: float | None = None
    lon: float | None = None
    type: str = ""
    color: str = ""
    group: str = ""
    mode: str = ""
    allstop: str = ""
    altitude: float | None = None
    index: int = 0
    yaw: float | None = None    # radians (pNodeReporter writes heading_to_yaw(heading) once NAV_YAW came)
    time: float | None = None
    length: float | None = None


# (field, key, decimals) in NodeRecord::getSpec's order; decimals None = text
_NODE_FIELDS = (("x", "X", 2), ("y", "Y", 2), ("speed", "SPD", 2), ("heading", "HDG", 2), ("depth", "DEP", 2),
                ("lat", "LAT", 8), ("lon", "LON", 8), ("type", "TYPE", None), ("color", "COLOR", None),
                ("group", "GROUP", None), ("mode", "MODE", None), ("allstop", "ALLSTOP", None),
                ("altitude", "ALTITUDE", 2))


def heading_to_yaw(heading: float) -> float:
    """MOOS-IvP's ``headingToRadians``: compass degrees to radians counter-clockwise from east,
    wrapped to [-pi, pi)."""
    yaw = math.radians(90.0 - heading)
    return (yaw + math.pi) % (2 * math.pi) - math.pi


def format_node_report(report: NodeReport) -> str:
    """``NODE_REPORT_LOCAL`` exactly as pNodeReporter writes it.

    >>> format_node_report(NodeReport("alpha", 0, -20, 0, 180, 0, 43.82511993, -70.33039599, "kayak",
    ...     mode="PARK", index=1, yaw=heading_to_yaw(180), time=1750334692.9, length=4))
    'NAME=alpha,X=0,Y=-20,SPD=0,HDG=180,DEP=0,LAT=43.82511993,LON=-70.33039599,TYPE=kayak,MODE=PARK,INDEX=1,YAW=-1.5707963,TIME=1750334692.9,LENGTH=4'
    """
    parts = [f"NAME={report.name}"]
    for attr, key, digits in _NODE_FIELDS:
        value = getattr(report, attr)
        if digits is None:
            if value:
                parts.append(f"{key}={value}")
        elif value is not None:
            parts.append(f"{key}={double_to_string_x(value, digits)}")
    if report.index:
        parts.append(f"INDEX={report.index}")
    if report.yaw is not None:
        parts.append(f"YAW={double_to_string_x(report.yaw, 7)}")
    if report.time is not None:
        parts.append(f"TIME={double_to_string_x(report.time, 2)}")
    if report.length is not None:
        parts.append(f"LENGTH={double_to_string_x(report.length, 2)}")
    return ",".join(parts)


def parse_node_report(text: str) -> NodeReport:
    """A ``NODE_REPORT`` back into its fields (keys in any order and case; unknown keys ignored);
    ``PointSpecError`` without a NAME or with a number that is not one.

    >>> parse_node_report("NAME=bravo,X=1.5,Y=-2,HDG=90,MODE=MODE@ACTIVE:SEARCH").mode
    'MODE@ACTIVE:SEARCH'
    """
    fields = {}
    for item in text.split(","):
        key, eq, value = item.partition("=")
        if eq:
            fields.setdefault(key.strip().upper(), value.strip())
    if not fields.get("NAME"):
        raise PointSpecError(f"node report without a NAME: {text!r}")
    report = NodeReport(fields["NAME"])
    try:
        report.yaw = float(fields["YAW"]) if "YAW" in fields else None
        for attr, key, digits in _NODE_FIELDS:
            if key in fields:
                setattr(report, attr, fields[key] if digits is None else float(fields[key]))
        report.index = int(fields.get("INDEX", 0))
        report.time = float(fields["TIME"]) if "TIME" in fields else None
        report.length = float(fields["LENGTH"]) if "LENGTH" in fields else None
    except ValueError as err:
        raise PointSpecError(f"node report {text!r}: {err}") from None
    return report


def _view_extras(label: str = "", colors: dict[str, str] | None = None, vertex_size: float | None = None,
                 active: bool = True) -> str:
    """The ``XYObject::get_spec`` tail: active, label, the colours, vertex size, in its order."""
    parts = [] if active else ["active=false"]
    if label:
        parts.append(f"label={label}")
    for which in ("label", "edge", "vertex", "fill"):
        if colors and colors.get(which):
            parts.append(f"{which}_color={colors[which]}")
    if vertex_size is not None:
        parts.append(f"vertex_size={double_to_string_x(vertex_size, 1)}")
    return ",".join(parts)


def view_point(x: float, y: float, label: str = "", *, vertex_color: str = "", label_color: str = "",
               vertex_size: float | None = None, active: bool = True) -> str:
    """``VIEW_POINT`` as ``XYPoint::get_spec`` writes it (two decimals).

    >>> view_point(10, 20.257, "sample", vertex_color="green", vertex_size=8)
    'x=10,y=20.26,label=sample,vertex_color=green,vertex_size=8'
    """
    extras = _view_extras(label, {"label": label_color, "vertex": vertex_color}, vertex_size, active)
    return ",".join(filter(None, (f"x={double_to_string_x(x, 2)}", f"y={double_to_string_x(y, 2)}", extras)))


def view_circle(x: float, y: float, radius: float, label: str = "", *, edge_color: str = "",
                fill_color: str = "", active: bool = True) -> str:
    """``VIEW_CIRCLE`` as ``XYCircle::get_spec`` writes it.

    >>> view_circle(1, 2, 3.456, "p90", edge_color="yellow")
    'x=1,y=2,radius=3.46,label=p90,edge_color=yellow'
    """
    head = f"x={double_to_string_x(x, 2)},y={double_to_string_x(y, 2)},radius={double_to_string_x(radius, 2)}"
    extras = _view_extras(label, {"edge": edge_color, "fill": fill_color}, None, active)
    return ",".join(filter(None, (head, extras)))


def view_polygon(points: Iterable[Point], label: str = "", *, edge_color: str = "", vertex_color: str = "",
                 active: bool = True, decimals: int = 1) -> str:
    """``VIEW_POLYGON`` as ``XYPolygon::get_spec`` writes it (``pts={x,y:x,y}``, one decimal).

    >>> view_polygon([(0, 0), (10, 0), (10, 10.25)], "survey_1", edge_color="orange")
    'pts={0,0:10,0:10,10.2},label=survey_1,edge_color=orange'
    """
    pts = ":".join(f"{double_to_string_x(px, decimals)},{double_to_string_x(py, decimals)}" for px, py in points)
    extras = _view_extras(label, {"edge": edge_color, "vertex": vertex_color}, None, active)
    return ",".join(filter(None, (f"pts={{{pts}}}", extras)))


VIEW_COLOURS = ("dodger_blue", "cyan", "yellow", "orange", "red")   # low to high, pMarineViewer's names


def view_colour(value: float, lo: float, hi: float, colours: tuple[str, ...] = VIEW_COLOURS) -> str:
    """The colour of ``value`` on a scale from ``lo`` to ``hi`` (clipped), for a coloured VIEW_POINT.

    >>> view_colour(0, 0, 10), view_colour(5, 0, 10), view_colour(99, 0, 10), view_colour(3, 3, 3)
    ('dodger_blue', 'yellow', 'red', 'dodger_blue')
    """
    if not hi > lo:
        return colours[0]
    share = min(max((value - lo) / (hi - lo), 0.0), 1.0)
    return colours[min(int(share * len(colours)), len(colours) - 1)]


def parse_optional_points(spec: str) -> list[Point]:
    """A point list that may be left empty (a parameter such as ``extra_seeps``): [] for blank text,
    else ``parse_point_list``'s points (PointSpecError for bad ones).

    >>> parse_optional_points(""), parse_optional_points("110,30 : 20,-5")
    ([], [(110.0, 30.0), (20.0, -5.0)])
    """
    return parse_point_list(spec) if spec.strip() else []
