"""A finished dive, read once from its ``.alog``: what the report and the GIS layers show.

The log's mail goes through the operator's page's own ``MissionState`` (``auvplume.view.state``),
so the report, the GIS export and ``auvplume view --alog`` read every variable the same way
(bad values become ``bad`` events, never exceptions). On top of the page's events a dive keeps
the last value of every variable (the apps' status and counters at the end of the dive, which
is what the report summarises them from, not from a start-of-dive appcast) and pairs the sample
waypoint with its 90 % radius (``SAMPLE_WAYPOINT_UNCERTAINTY``, posted just before it).

The mission's settings (LatOrigin/LongOrigin, MOOSTimeWarp, the sonar mount, the survey area
width) come from the mission file pLogger copies beside the log (``<log>._moos``), or one given.
"""
from __future__ import annotations

import datetime as _dt
import importlib
import inspect
import math
import pkgutil
import re
from dataclasses import dataclass, field
from pathlib import Path

from auvplume.geodesy import LocalGrid
from auvplume.moos.alog import LogEntry, read_alog
from auvplume.moos.mission import MissionFile
from auvplume.view.state import FLAGS, MissionState, Timeline

UNCERTAINTY_VARIABLE = "SAMPLE_WAYPOINT_UNCERTAINTY"
ORIGIN_VARIABLES = ("LAT_ORIGIN", "LONG_ORIGIN")


@dataclass
class Dive:
    path: Path
    mission: MissionFile | None
    timeline: Timeline
    last: dict[str, LogEntry]                 # the last value of every non-binary variable
    sample_radius: float | None               # the 90 % radius posted with the last sample waypoint
    grid: LocalGrid | None
    survey_width: float
    logstart: float | None
    malformed_lines: int = 0
    events: dict[str, list[dict]] = field(default_factory=dict)   # the page's events by kind

    # -- the page's events, by kind ---------------------------------------------------------

    def of(self, kind: str) -> list[dict]:
        return self.events.get(kind, [])

    def latest(self, kind: str) -> dict | None:
        found = self.of(kind)
        return found[-1] if found else None

    @property
    def span(self) -> tuple[float, float]:
        return self.timeline.span

    @property
    def time_warp(self) -> float:
        return self.mission.time_warp if self.mission is not None and self.mission.time_warp else 1.0

    @property
    def track(self) -> list[dict]:
        return self.of("nav")

    @property
    def detections(self) -> list[dict]:
        """The cluster lists that held a cluster (each with its time and the pose it came with)."""
        return [e for e in self.of("clusters") if e["list"]]

    @property
    def confirmed(self) -> list[list[float]]:
        latest = self.latest("confirmed")
        return latest["list"] if latest else []

    @property
    def sample(self) -> tuple[float, float] | None:
        latest = self.latest("sample")
        return tuple(latest["points"][0]) if latest and latest["points"] else None

    def wall_clock(self, t: float) -> _dt.datetime | None:
        """UTC of mission time ``t`` (LOGSTART is MOOS time: the wall clock times the warp)."""
        if self.logstart is None:
            return None
        return _dt.datetime.fromtimestamp((self.logstart + t) / self.time_warp, _dt.timezone.utc)

    def latlon(self, x: float, y: float) -> tuple[float, float] | None:
        return None if self.grid is None else self.grid.to_latlon(x, y)

    def value(self, name: str, default=None):
        entry = self.last.get(name)
        return default if entry is None else entry.value

    def modes(self) -> list[tuple[float, str]]:
        """(time, MODE) at each change of MODE."""
        changes: list[tuple[float, str]] = []
        for e in self.of("var"):
            if e["name"] == "MODE" and (not changes or changes[-1][1] != e["value"]):
                changes.append((e["t"], e["value"]))
        return changes

    def flags(self) -> dict[str, list[tuple[float, str]]]:
        """Each Appendix C.4 flag the log has: (time, value) at each change, in FLAGS order."""
        found: dict[str, list[tuple[float, str]]] = {}
        for e in self.of("var"):
            if e["name"] in FLAGS:
                changes = found.setdefault(e["name"], [])
                if not changes or changes[-1][1] != e["value"]:
                    changes.append((e["t"], e["value"]))
        return {name: found[name] for name in FLAGS if name in found}

    def first_time(self, name: str, value: str) -> float | None:
        return next((e["t"] for e in self.of("var") if e["name"] == name and e["value"] == value), None)

    def appcasts(self) -> dict[str, dict]:
        """The last appcast of each app."""
        return {e["proc"]: e for e in self.of("appcast")}


def mission_beside(alog: Path) -> Path | None:
    """The mission file pLogger copied into the log's folder (``*._moos``), if there is one."""
    copies = sorted(alog.parent.glob("*._moos"))
    same = [p for p in copies if p.stem == alog.name.split(".")[0]]
    return (same or copies or [None])[0]


def load_dive(alog, mission=None, *, report=True) -> Dive:
    """Read a mission log (and its mission file) into a Dive. Raises OSError, ConfigError."""
    from auvplume.view.cli import sonar_setup, survey_width

    alog = Path(alog)
    mission_path = Path(mission) if mission is not None else mission_beside(alog)
    mission_file = MissionFile.load(mission_path) if mission_path is not None else None
    log = read_alog(alog, report=report)
    state = MissionState(sonar_setup(mission_file), map_dirs=(alog.parent, alog.parent.parent))
    last: dict[str, LogEntry] = {}
    pings: list[dict] = []
    events: dict[str, list[dict]] = {}
    uncertainty = sample_radius = None
    for entry in log.sorted_entries():
        if not entry.is_binary:
            last[entry.name] = entry
        if entry.name == UNCERTAINTY_VARIABLE and entry.is_double and math.isfinite(entry.value):
            uncertainty = entry.value
        for event in state.feed(entry.name, entry.value, entry.time, entry.source):
            if event["k"] == "ping":
                pings.append(event)
                continue
            events.setdefault(event["k"], []).append(event)
            if event["k"] == "sample":
                sample_radius = uncertainty
    grid = LocalGrid.from_mission(mission_file) if mission_file is not None else None
    if grid is None:
        origin = [last[name].value for name in ORIGIN_VARIABLES if name in last and last[name].is_double]
        grid = LocalGrid(*origin) if len(origin) == 2 else None
    return Dive(alog, mission_file, Timeline(state, pings), last, sample_radius, grid,
                float(survey_width(mission_file)), log.logstart, len(log.malformed), events)


# -- the apps' status variables --------------------------------------------------------------

@dataclass(frozen=True)
class AppStatus:
    """What one app posted last of each of its scalar publications (from its PUBLISHES table)."""

    name: str
    values: list[LogEntry]            # in the order of the app's PUBLISHES
    last_heard: float                 # the time of the app's last entry in the log
    uptime: float | None              # from its last <ALIAS>_STATUS, when the log has it


# Published per cluster, or long lists that the report shows elsewhere (map, sweeps).
_NOT_A_STATUS = re.compile(r".*(_CLUSTER_<N>_|CENTERS_LIST|CONFIRMED_LIST|VIEW_CIRCLE|SURVEY_UPDATES|"
                           r"FLUORESCENCE_WAYPOINTS|PROB_MAP_FILE).*")


def app_classes() -> dict[str, type]:
    """Every app under ``auvplume.apps`` by its MOOS name."""
    import auvplume.apps as apps

    found = {}
    for module_info in pkgutil.iter_modules(apps.__path__):
        try:
            module = importlib.import_module(f"auvplume.apps.{module_info.name}.app")
        except ImportError:
            continue
        for obj in vars(module).values():
            if inspect.isclass(obj) and getattr(obj, "NAME", None) == module_info.name and \
                    getattr(obj, "PUBLISHES", None):
                found[obj.NAME] = obj
    return found


def _pattern(name: str) -> re.Pattern:
    """A PUBLISHES name as a regular expression: [PREFIX_] any prefix, <N> a number."""
    text = re.escape(name).replace(re.escape("[PREFIX_]"), r"(?:[A-Z0-9]+_)?")
    return re.compile(text.replace(re.escape("<N>"), r"\d+"))


def app_statuses(dive: Dive) -> list[AppStatus]:
    """Each app that posted in the log: its status variables' last values, its last uptime."""
    posted: dict[str, list[LogEntry]] = {}
    for entry in dive.last.values():
        posted.setdefault(entry.src, []).append(entry)
    out = []
    for name, app in sorted(app_classes().items()):
        mine = posted.get(name)
        if not mine:
            continue
        values: dict[str, LogEntry] = {}
        for var in app.PUBLISHES:
            if _NOT_A_STATUS.fullmatch(var.name) or var.type == "binary":
                continue
            pattern = _pattern(var.name)
            for entry in sorted((e for e in mine if pattern.fullmatch(e.name)), key=lambda e: e.name):
                values.setdefault(entry.name, entry)
        status = dive.last.get(f"{name.upper()}_STATUS")
        uptime = None
        if status is not None and isinstance(status.value, str):
            match = re.search(r"Uptime=([0-9.eE+-]+)", status.value)
            uptime = float(match.group(1)) if match else None
        out.append(AppStatus(name, list(values.values()), max(e.time for e in mine), uptime))
    return out
