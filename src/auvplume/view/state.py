"""What the operator's page shows, as JSON-safe events made from MOOS mail; no MOOS, no web.

``MissionState.feed(name, value, time, source)`` turns one message into the events the page
draws (a beam of the sonar fan, a nav fix, the clusters of a sweep, waypoints, a flag...). The
same code serves a live MOOSDB and a finished ``.alog``. Every value is checked here: one that
cannot be read becomes a ``bad`` event (shown on the page as it came) and never an exception,
a NaN in the JSON or a file read from an untrusted path.
"""
from __future__ import annotations

import base64
import bisect
import csv
import math
import re
from pathlib import Path

import numpy as np

from auvplume.moos.appcast import AppCast
from auvplume.ping360.messages import MalformedPing, decode_ping
from auvplume.ping360.units import GRADS_PER_TURN, SonarMount
from auvplume.formats import (CLUSTER_FIELDS, CONFIRMED_FIELDS, PointSpecError, parse_cluster_list,
                              parse_node_report, parse_waypoint_update)

# Thesis Appendix C.4 (and the closer survey's REFINE_*), in the order the mission raises them.
FLAGS = (
    "AUV_OVERRIDE_ALLOW", "AUV_BSD_STATE", "MOOS_MANUAL_OVERRIDE", "DEPLOY",
    "SEARCH_REQ", "SEARCH_ACTIVE", "SEARCH_BOWTIE_REQ", "SEARCH_WAYPOINT_COMPLETE",
    "SEARCH_BOWTIE_COMPLETE", "SEARCH_COMPLETE", "GEN_FLUOR_SURVEY_WAYPOINTS_CMD",
    "SURVEY_REQ", "SURVEY_ACTIVE", "SURVEY_LAWNMOWER_REQ", "SURVEY_WAYPOINT_COMPLETE",
    "SURVEY_LAWNMOWER_COMPLETE", "SURVEY_COMPLETE", "REFINE_REQ", "REFINE_ACTIVE", "REFINE_COMPLETE",
    "SAMPLE_REQ", "SAMPLE_BOWTIE_REQ",
    "SAMPLE_WAYPOINT_COMPLETE", "SAMPLE_BOWTIE_COMPLETE", "WATER_SAMPLER_TRIGGER",
    "SAMPLE_COMPLETE", "RETURN_REQ", "MISSION",
)
# The apps' own state/status variables (StateVars, iPing360Device's [PREFIX_]STATE...).
APP_SUFFIXES = ("_STATE_STRING", "_STATUS_STRING", "_STATE", "_LAST_ERROR", "_LOG_STATUS")
PING_SUFFIX = "PING_DATA"
CIRCLE_LISTS = {"PLUME_DETECTOR_CLUSTER_CENTERS_LIST": ("clusters", CLUSTER_FIELDS),
                "PLUME_DETECTOR_CONFIRMED_LIST": ("confirmed", CONFIRMED_FIELDS)}
NODE_REPORTS = ("NODE_REPORT", "NODE_REPORT_LOCAL")   # every vehicle of a fleet, on the shoreside
PROB_MAP_VARIABLE = "PROB_MAP_FILE"
PROB_MAP_NAME = re.compile(r"prob_map_[0-9_]+\.csv")
PROB_MAP_MAX_BYTES = 20_000_000
BEAM_BINS = 200          # samples per beam sent to the page (maximum of each bin: bubbles stay bright)
GRADIANS = GRADS_PER_TURN
MAX_TEXT = 2000          # longer strings are cut (and say so)
TRACK_STEP_M = 0.5       # a nav fix joins the track after this much movement...
TRACK_PERIOD_S = 0.5     # ...or this much MOOS time
# Apps post appcasts only when asked (every 2 MOOS s live): over a log, an appcast this much
# older than the time shown is called out with its age (the page and the report).
STALE_APPCAST_S = 10.0


def mount_json(mount: SonarMount) -> dict:
    """The mount as the page's hello message gives it."""
    return {"bow_angle": mount.bow, "clockwise": mount.clockwise,
            "offset_x": mount.offset_forward_m, "offset_y": mount.offset_starboard_m}


def shown(value) -> str:
    """A value as the page prints it: text cut at MAX_TEXT, binary as its size."""
    if isinstance(value, (bytes, bytearray, memoryview)):
        return f"<binary, {len(value)} bytes>"
    text = value if isinstance(value, str) else repr(value)
    return text if len(text) <= MAX_TEXT else text[:MAX_TEXT] + f"... ({len(text)} characters)"


def _finite(value, what: str) -> float:
    if isinstance(value, (bytes, bytearray, memoryview)):
        raise ValueError(f"{what} should be a number, got binary data")
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f"{what} is not finite")
    return number


def _round(value: float, digits: int = 3) -> float:
    return round(float(value), digits)


def beam_bins(samples: np.ndarray, bins: int = BEAM_BINS) -> np.ndarray:
    """Down-sample a beam to ``bins`` values, each the maximum of its samples."""
    if len(samples) <= bins:
        return samples.astype(np.uint8)
    edges = (np.arange(bins) * len(samples)) // bins
    return np.maximum.reduceat(samples, edges).astype(np.uint8)


# What a saved map's CSV holds per cell, best first: the probability of oil in the cell (the
# first pProbMapper), or the likelihood of the source being there relative to the best cell.
MAP_VALUES = ("probability", "relative_likelihood")


def read_prob_map(path: Path) -> dict:
    """The cells of pProbMapper's saved CSV that have a value: ``{"cell", "value", "cells"}``
    (``value`` names the column, each cell is ``[x, y, value]`` with the value in 0..1)."""
    if not PROB_MAP_NAME.fullmatch(path.name):
        raise ValueError(f"{path.name!r} is not a pProbMapper map (prob_map_<time>.csv)")
    if path.stat().st_size > PROB_MAP_MAX_BYTES:
        raise ValueError(f"{path} is larger than {PROB_MAP_MAX_BYTES} bytes")
    cells = []
    with path.open(newline="") as stream:
        reader = csv.DictReader(stream)
        column = next((c for c in MAP_VALUES if c in (reader.fieldnames or ())), None)
        if column is None:
            raise ValueError(f"{path} has none of the columns {', '.join(MAP_VALUES)}")
        for row in reader:
            try:
                x, y, value = float(row["x_m"]), float(row["y_m"]), float(row[column])
            except (KeyError, TypeError, ValueError):
                continue
            if all(map(math.isfinite, (x, y, value))):
                cells.append([_round(x, 2), _round(y, 2), _round(min(max(value, 0.0), 1.0), 4)])
    if not cells:
        raise ValueError(f"{path} has no cell with a {column}")
    xs = sorted({c[0] for c in cells})
    ys = sorted({c[1] for c in cells})
    steps = [b - a for axis in (xs, ys) for a, b in zip(axis, axis[1:]) if b - a > 1e-6]
    return {"cell": min(steps) if steps else 1.0, "value": column, "cells": cells}


class MissionState:
    """MOOS mail in, page events out; keeps what a page that connects later must be sent.

    ``history`` holds every event except sonar beams, in order; ``beams`` the latest beam of
    each bearing (per sonar prefix). ``map_dirs`` are where a saved map is also looked for by
    its file name (the folder of an ``.alog``), since its path was written on another machine.
    """

    def __init__(self, sonar: SonarMount, map_dirs: tuple[Path, ...] = ()):
        self.sonar = sonar
        self.map_dirs = tuple(Path(d) for d in map_dirs)
        self.history: list[dict] = []
        self.beams: dict[tuple[str, int], dict] = {}
        self.nav: dict[str, float] = {}
        self._last_fix: dict | None = None
        self._last_node: dict[str, dict] = {}
        self._sonar_numbers: dict[str, float] = {}
        self._handlers = {
            "NAV_X": self._on_nav, "NAV_Y": self._on_nav, "NAV_HEADING": self._on_nav,
            "UVILUX_PAH_FLUORESCENCE": self._on_pah,
            **{list_name: self._on_circles for list_name in CIRCLE_LISTS},
            "SURVEY_UPDATES": self._on_waypoints, "FLUORESCENCE_WAYPOINTS": self._on_waypoints,
            "APPCAST": self._on_appcast, PROB_MAP_VARIABLE: self._on_prob_map,
            **{name: self._on_node for name in NODE_REPORTS},
        }

    # -- in --------------------------------------------------------------------------------

    def feed(self, name: str, value, time: float, source: str = "") -> list[dict]:
        """The events one message makes (a ``bad`` event when its value cannot be read)."""
        stamp = 0.0
        try:
            stamp = _finite(time, "the time stamp")
            events = self._dispatch(str(name), value, stamp, str(source))
        except Exception as exc:  # anything the mail can do ends here, as a note on the page
            events = [self._bad(name, value, stamp, source, exc)]
        for event in events:
            if event["k"] == "ping":
                self.beams[(event["prefix"], event["bearing"])] = event
            else:
                self.history.append(event)
        return events

    def snapshot(self) -> list[dict]:
        """Everything a newly connected page needs, oldest first."""
        return self.history + sorted(self.beams.values(), key=lambda e: e["t"])

    def _dispatch(self, name: str, value, time: float, source: str) -> list[dict]:
        handler = self._handlers.get(name)
        if handler is not None:
            return handler(name, value, time, source)
        if name.endswith(PING_SUFFIX):
            return self._on_ping(name, value, time, source)
        if isinstance(value, (bytes, bytearray, memoryview)):
            return []
        for sonar_setting in ("NUM_STEPS", "SPEED_OF_SOUND"):
            if name.endswith(sonar_setting) and isinstance(value, float):
                self._sonar_numbers[name] = value
        if name == "MODE" or name in FLAGS or name.endswith(APP_SUFFIXES):
            text = f"{_finite(value, name):g}" if isinstance(value, float) else shown(value)
            return [{"k": "var", "t": time, "name": name, "value": text, "src": source}]
        return []

    # -- handlers ----------------------------------------------------------------------------

    def _bad(self, name, value, time: float, source, error) -> dict:
        reason = error if isinstance(error, str) else f"{error}" or type(error).__name__
        return {"k": "bad", "t": time, "name": shown(name), "value": shown(value), "src": shown(source),
                "error": shown(reason)}

    def _on_nav(self, name: str, value, time: float, source: str) -> list[dict]:
        if "@" in source:
            return []   # a vehicle's nav on a shoreside: its NODE_REPORT draws it
        self.nav[name] = _finite(value, name)
        if name != "NAV_Y" or "NAV_X" not in self.nav:
            return []
        fix = {"k": "nav", "t": time, "x": _round(self.nav["NAV_X"]), "y": _round(self.nav["NAV_Y"]),
               "h": _round(self.nav.get("NAV_HEADING", 0.0), 2)}
        last = self._last_fix
        if last is not None and time - last["t"] < TRACK_PERIOD_S and \
                math.dist((fix["x"], fix["y"]), (last["x"], last["y"])) < TRACK_STEP_M:
            return []
        self._last_fix = fix
        return [fix]

    def _on_node(self, name: str, value, time: float, source: str) -> list[dict]:
        """A vehicle's NODE_REPORT (pNodeReporter's format): its position, heading and mode, the
        track thinned per vehicle as the own nav is."""
        if not isinstance(value, str):
            raise ValueError(f"{name} should be a string 'NAME=..,X=..,Y=..', got {shown(value)}")
        try:
            report = parse_node_report(value)
        except PointSpecError as exc:
            raise ValueError(str(exc)) from None
        if report.x is None or report.y is None:
            return []
        node = {"k": "node", "t": time, "name": shown(report.name), "x": _round(_finite(report.x, "X")),
                "y": _round(_finite(report.y, "Y")), "h": _round(_finite(report.heading or 0.0, "HDG"), 2),
                "mode": shown(report.mode)}
        last = self._last_node.get(node["name"])
        if last is not None and last["mode"] == node["mode"] and time - last["t"] < TRACK_PERIOD_S and \
                math.dist((node["x"], node["y"]), (last["x"], last["y"])) < TRACK_STEP_M:
            return []
        self._last_node[node["name"]] = node
        return [node]

    def _pose(self, source: str = "") -> list[float] | None:
        """Where the reading or sweep was made: our own nav, or for another community's mail
        (``app@vehicle``) that vehicle's last NODE_REPORT."""
        if "@" in source:
            node = self._last_node.get(source.rpartition("@")[2])
            return None if node is None else [node["x"], node["y"], node["h"]]
        if "NAV_X" not in self.nav or "NAV_Y" not in self.nav:
            return None
        return [_round(self.nav["NAV_X"]), _round(self.nav["NAV_Y"]), _round(self.nav.get("NAV_HEADING", 0.0), 2)]

    def _on_pah(self, name: str, value, time: float, source: str) -> list[dict]:
        reading = _finite(value, name)
        pose = self._pose(source)
        if pose is None:
            return []
        return [{"k": "pah", "t": time, "x": pose[0], "y": pose[1], "v": _round(reading, 4)}]

    def _on_circles(self, name: str, value, time: float, source: str) -> list[dict]:
        """A cluster list: the last sweep's clusters (with the nav they came with), or every
        plume confirmed so far."""
        kind, fields = CIRCLE_LISTS[name]
        if not isinstance(value, str):
            raise ValueError(f"{name} should be a string '{','.join(fields)}:...', got {shown(value)}")
        circles, errors = parse_cluster_list(value, fields)
        event = {"k": kind, "t": time, "src": source,
                 "list": [[_round(c.x, 2), _round(c.y, 2), _round(c.radius, 2)] for c in circles]}
        if kind == "clusters":
            event["pose"] = self._pose(source)
        return [event] + ([self._bad(name, value, time, source, "; ".join(errors))] if errors else [])

    def _on_waypoints(self, name: str, value, time: float, source: str) -> list[dict]:
        if not isinstance(value, str):
            raise ValueError(f"{name} should be a string 'polygon = x,y : x,y', got {shown(value)}")
        try:
            points = parse_waypoint_update(value)
        except PointSpecError as exc:
            raise ValueError(str(exc)) from None
        if not all(math.isfinite(c) for p in points for c in p):
            raise ValueError("waypoints must be finite")
        kind = "survey" if name == "SURVEY_UPDATES" else "sample"
        return [{"k": kind, "t": time, "src": source,
                 "points": [[_round(x, 2), _round(y, 2)] for x, y in dict.fromkeys(points)]}]

    def _on_appcast(self, name: str, value, time: float, source: str) -> list[dict]:
        if not isinstance(value, str):
            raise ValueError(f"APPCAST should be a string, got {shown(value)}")
        cast = AppCast.from_string(value)
        if not cast.proc:
            raise ValueError("an APPCAST without proc=")
        return [{"k": "appcast", "t": time, "proc": shown(cast.proc), "node": shown(cast.node),
                 "iter": cast.iteration, "messages": shown(cast.messages),
                 "config_warnings": [shown(w) for w in cast.config_warnings[:20]],
                 "run_warning_total": cast.run_warning_count,
                 "run_warnings": [[shown(w), n] for w, n in sorted(cast.run_warnings.items())[:20]],
                 "events": [shown(e) for e in list(cast.events)[-8:]]}]

    def _on_prob_map(self, name: str, value, time: float, source: str) -> list[dict]:
        if not isinstance(value, str) or not value.strip():
            raise ValueError(f"{name} should be the path of the saved map's CSV, got {shown(value)}")
        saved = Path(value.strip())
        candidates = [saved] + [d / saved.name for d in self.map_dirs]
        errors = []
        for path in dict.fromkeys(candidates):
            try:
                grid = read_prob_map(path)
            except (OSError, ValueError, csv.Error) as exc:
                errors.append(str(exc))
                continue
            return [{"k": "probmap", "t": time, "path": shown(value), **grid}]
        return [{"k": "probmap", "t": time, "path": shown(value), "cell": 0, "cells": [],
                 "error": shown(f"the saved map cannot be read here: {'; '.join(errors)}")}]

    def _on_ping(self, name: str, value, time: float, source: str) -> list[dict]:
        if not isinstance(value, (bytes, bytearray, memoryview)):
            raise ValueError(f"{name} should be a binary Ping360 frame, got {shown(value)}")
        prefix = name[:-len(PING_SUFFIX)]
        try:
            ping = decode_ping(bytes(value))
        except MalformedPing as exc:
            raise ValueError(f"not a Ping360 ping: {exc}") from None
        speed = self._sonar_numbers.get(prefix + "SPEED_OF_SOUND", 1500.0)
        steps = ping.num_steps or self._sonar_numbers.get(prefix + "NUM_STEPS", 1.0)
        range_m = ping.range_m(speed if 1000 < speed < 2000 else 1500.0)
        if not (math.isfinite(range_m) and range_m > 0):
            raise ValueError(f"ping at angle {ping.angle} has no range (sample period {ping.sample_period})")
        bins = beam_bins(ping.data)
        return [{"k": "ping", "t": time, "prefix": prefix.rstrip("_") or "(none)",
                 "angle": ping.angle, "bearing": int(self.sonar.bearing_grads(ping.angle)),
                 "step": int(min(max(steps, 1), 50)), "range": _round(range_m, 2),
                 "bins": base64.b64encode(bins.tobytes()).decode("ascii")}]


class Timeline:
    """A finished mission: every event of a log, and the sonar fan at any time of it."""

    def __init__(self, state: MissionState, pings: list[dict]):
        self.state = state
        self.pings = pings
        self._ping_times = [p["t"] for p in pings]

    @classmethod
    def from_entries(cls, entries, state: MissionState) -> "Timeline":
        pings = []
        for entry in entries:
            for event in state.feed(entry.name, entry.value, entry.time, entry.source):
                if event["k"] == "ping":
                    pings.append(event)
        return cls(state, pings)

    @property
    def span(self) -> tuple[float, float]:
        times = [e["t"] for e in self.state.history[:1] + self.state.history[-1:]] + self._ping_times[:1] \
            + self._ping_times[-1:]
        return (min(times), max(times)) if times else (0.0, 0.0)

    def sonar_at(self, time: float, max_pings: int = 2 * GRADIANS) -> list[dict]:
        """The latest beam of each bearing among the pings up to ``time`` (at most ``max_pings``
        back: about one sweep of the widest sector)."""
        end = bisect.bisect_right(self._ping_times, time)
        latest: dict[tuple[str, int], dict] = {}
        for ping in reversed(self.pings[max(0, end - max_pings):end]):
            latest.setdefault((ping["prefix"], ping["bearing"]), ping)
        return sorted(latest.values(), key=lambda e: e["t"])
