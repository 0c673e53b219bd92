"""A small stand-in for pHelmIvP that runs a mission's own .bhv file in simulation.

It follows pHelmIvP 24.8 (lib_helmivp BehaviorSet, IvPBehavior, BHV_Waypoint, HelmIvP) where a
mission can tell the difference, so the mission tests catch what the real helm would:

* it starts parked (HelmIvP's ``m_has_control``) and drives once ``MOOS_MANUAL_OVERRIDE`` (or
  its legacy spelling ``MOOS_MANUAL_OVERIDE``) reads ``FALSE`` in any case, until it reads
  ``TRUE``; any other value changes nothing (``Helm.has_control``). Parked it evaluates nothing
  and posts no MODE, only ``IVPHELM_ALLSTOP = ManualOverride``; so MODE appears with the first
  DRIVE iteration and stays at its last value (e.g. ``ACTIVE:RETURN``) when the mission hands
  control back;
* ``initialize`` lines are posted at start-up; ``initialize_`` ones only for a variable the DB
  does not hold yet (``initialize_deferred``), so a restarted helm resumes the mission;
* each iteration: modes from the variables as they were at its start, then every behaviour in
  file order: new (non-identical) updates are applied and post the ``configflag``s (also on
  the first iteration), conditions, duration, run/idle/end/wpt flags with pHelmIvP's macros
  (a waypoint's ``$[X]``/``$[Y]``/``$[PX]``/``$[PY]`` are the captured point, ``$[OSX]``... the
  vehicle), endflags before wptflags when the last point is captured, runflags after the
  behaviour's own flags;
* a perpetual behaviour never completes: a waypoint list starts over, a duration restarts;
* BHV_ConstantSpeed, BHV_ConstantHeading, BHV_ConstantDepth and BHV_MaintainHeading complete at
  once without a ``duration`` (their constructors set it to 0 so that a mission must give one;
  ``duration = no-time-limit`` keeps them), the others run without a time limit;
* the decision: the highest-priority course and speed from the behaviours that produce them
  (BHV_Waypoint, BHV_Loiter: both; BHV_MaintainHeading, BHV_ConstantHeading: course;
  BHV_ConstantSpeed: speed; BHV_ConstantDepth: depth); with no objective function at all it is
  ``IVPHELM_ALLSTOP = NothingToDo``, and with some but no course or speed
  ``BHV_ERROR = MissingDecVars:speed,course`` and an all-stop, as the real helm posts them (the
  first such iteration holds the last course, as pHelmIvP posts no DESIRED_* then);
* ``duration_reset = VAR`` (no value) restarts a duration at every fresh post of VAR, of either
  type (``IvPBehavior::checkForDurationReset``), so a BHV_Timer is a watchdog on a sensor;
* BHV_OpRegion (``BHV_OpRegion.cpp``): the vehicle must stay in its convex ``polygon`` (out
  for longer than ``trigger_exit_time``, default 0.5 s; with ``trigger_entry_time`` only after
  it has first been in for that long), above ``max_depth``, at least ``min_altitude`` above the
  seabed (``NAV_ALTITUDE``; absent, that is an error too) and within ``max_time`` of its first
  run. A breach posts its ``breached_<poly|depth|altitude|time>_flag``s once and ``BHV_ERROR =
  bhv_opregion: ...``, and halts the helm for good, as pHelmIvP does: ``IVPHELM_ALLSTOP =
  BehaviorError`` and no decision. While it runs it posts ``OPREG_ABSOLUTE_PERIM_DIST`` (m to the
  edge), ``OPREG_TIME_REMAINING`` (with a ``max_time``) and ``time_remaining_var``.

No IvP optimisation happens: the highest-priority behaviour owns each decision variable.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from auvplume.moos.bhv import Behavior, BehaviorFile
from auvplume.sim.waypoints import PointSpecError, parse_points

COURSE_AND_SPEED = ("BHV_WAYPOINT", "BHV_LOITER")
COURSE_ONLY = ("BHV_MAINTAINHEADING", "BHV_CONSTANTHEADING")
SPEED_ONLY = ("BHV_CONSTANTSPEED",)
DEPTH_ONLY = ("BHV_CONSTANTDEPTH",)
# behaviours whose duration defaults to 0 (BHV_ConstantSpeed.cpp...): given none, they end at once
DURATION_REQUIRED = ("BHV_CONSTANTSPEED", "BHV_CONSTANTHEADING", "BHV_CONSTANTDEPTH", "BHV_MAINTAINHEADING")
DECISION_ORDER = ("speed", "course", "depth")  # as pHelmIvP lists missing decision variables
OPREGION_DESCRIPTOR = "bhv_opregion"            # prefixes its BHV_ERROR messages
OPREGION_EXIT_TIME = 0.5                        # trigger_exit_time default, s
# the nav a helm in its own process waits for (HelmIvP::holdForNavSolution, with a depth domain)
NAV_NEEDED = {"x": "NAV_X", "y": "NAV_Y", "heading": "NAV_HEADING", "speed": "NAV_SPEED", "depth": "NAV_DEPTH"}
# the variables that hand the helm control or take it back (HelmIvP::OnNewMail; OVERIDE: legacy)
OVERRIDE_VARIABLES = ("MOOS_MANUAL_OVERRIDE", "MOOS_MANUAL_OVERIDE")


@dataclass
class Nav:
    x: float = 0.0
    y: float = 0.0
    heading: float = 0.0
    speed: float = 0.0
    depth: float = 0.0


@dataclass
class Course:
    heading: float
    speed: float
    owner: str


def macro_number(value: float) -> str:
    """A number as pHelmIvP's macroExpand writes it: 3 decimals, trailing zeros dropped."""
    text = f"{value:.3f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


@dataclass
class _State:
    behavior: Behavior
    running: bool = False
    completed: bool = False           # non-perpetual behaviours only
    elapsed: float | None = None      # duration clock, None until first run
    reset_pending: bool = False
    config_posted: bool = False
    points: list = field(default_factory=list)
    index: int = 0
    repeats_left: int = 0
    captured: tuple[float, float] | None = None
    closest: float | None = None
    heading: float | None = None      # BHV_MaintainHeading's held heading
    last_update: str | None = None
    pending_updates: list = field(default_factory=list)
    region: "_Region | None" = None   # BHV_OpRegion's bookkeeping

    @property
    def kind(self) -> str:
        return self.behavior.type.upper()

    @property
    def perpetual(self) -> bool:
        return self.param("perpetual", "false").lower() == "true"

    def param(self, name: str, default: str | None = None) -> str | None:
        return self.behavior.get(name, default)

    def number(self, name: str, default: float) -> float:
        try:
            return float(self.param(name, str(default)))
        except ValueError:
            return default


@dataclass
class _Region:
    """BHV_OpRegion's clocks and which breaches it has posted."""
    start: float | None = None
    last: float | None = None
    previously_in: bool = False
    secs_in: float = 0.0
    secs_out: float = 0.0
    entry_made: bool = False
    posted: set = field(default_factory=set)
    failed: bool = False             # a breach: the behaviour is not OK for good


def polygon_contains(points: list[tuple[float, float]], x: float, y: float) -> tuple[bool, float]:
    """Whether (x, y) is in the polygon (edges count as in) and its distance to the edge, m."""
    contour = np.asarray(points, np.float32).reshape(-1, 1, 2)
    signed = cv2.pointPolygonTest(contour, (float(x), float(y)), True)
    return signed >= 0, abs(signed)


def is_convex(points: list[tuple[float, float]]) -> bool:
    return len(points) >= 3 and bool(cv2.isContourConvex(np.asarray(points, np.float32).reshape(-1, 1, 2)))


class Helm:
    """Run a :class:`BehaviorFile` against a variable table and the vehicle's nav.

    ``post(name, value)`` feeds mail in; ``step(now, nav)`` advances one helm iteration and
    returns the ``(name, value)`` pairs to publish plus the course to steer (None: all-stop or
    parked). ``desired_depth`` is the depth decision of the last iteration; ``has_control``
    whether it drives (``state``: pHelmIvP's ``IVPHELM_STATE``).
    """

    def __init__(self, behaviors: BehaviorFile, ownship: str = "auv"):
        self.file = behaviors
        self.ownship = ownship
        self.vars: dict[str, object] = {}
        self.modes: dict[str, str] = {}
        self.desired_depth: float | None = None
        self.has_control = False           # HelmIvP starts parked until an override reads FALSE
        self.warnings: list[str] = []
        self.allstop: str | None = None
        self.halted: str | None = None     # the BHV_ERROR that halted the helm (an OpRegion breach)
        self._no_decisions = 0
        self._last_course: Course | None = None
        self._last_time: float | None = None
        self._outbox: list[tuple[str, object]] = []
        self.states = [_State(b) for b in behaviors.behaviors]
        for state in self.states:
            self._load_points(state, state.param("points") or state.param("polygon")
                              or state.param("point") or "")
            state.repeats_left = int(state.number("repeat", 0))
            if state.kind == "BHV_OPREGION":
                state.region = _Region()
                if state.points and not is_convex(state.points):
                    self.warnings.append(f"{state.behavior.name}: the polygon is not convex "
                                         "(pHelmIvP refuses it)")
                    state.points = []
        self._initialized: list[tuple[str, object]] = []  # published with the first step
        self._deferred: list[tuple[str, object]] | None = []
        for variable, value, deferred in behaviors.initialize:  # at start-up, before any mail
            if deferred:
                self._deferred.append((variable, _typed(value)))
            else:
                self.post(variable, _typed(value))
                self._initialized.append((variable, _typed(value)))

    def initialize_deferred(self) -> None:
        """``initialize_`` lines (HelmIvP::handleInitialVarsPhase2): each is posted only if the
        variable has no value yet, so a helm restarted mid-mission resumes from the DB's flags.
        Call it once the DB has answered the helm's registrations; ``step`` calls it otherwise."""
        if self._deferred is None:
            return
        for variable, value in self._deferred:
            if variable not in self.vars:
                self.post(variable, value)
                self._initialized.append((variable, value))
        self._deferred = None

    def nav(self) -> Nav | None:
        """The vehicle's nav from the NAV_* mail, None until each of NAV_NEEDED has come."""
        values = {field: self.vars.get(name) for field, name in NAV_NEEDED.items()}
        if not all(isinstance(v, float) for v in values.values()):
            return None
        return Nav(**values)

    @property
    def state(self) -> str:
        """``IVPHELM_STATE`` as HelmIvP::helmStatusUpdate sets it from ``has_control``."""
        return "DRIVE" if self.has_control else "PARK"

    # -- mail ------------------------------------------------------------------------------
    def post(self, name: str, value) -> None:
        self.vars[name] = value
        if name in OVERRIDE_VARIABLES and isinstance(value, str) and value.upper() in ("TRUE", "FALSE"):
            self.has_control = value.upper() == "FALSE"
        for state in self.states:
            if isinstance(value, str) and name in state.behavior.get_all("updates"):
                state.pending_updates.append(value)
            for reset in state.behavior.get_all("duration_reset"):
                var, _, val = reset.partition("=")
                if var.strip() == name and (not val.strip() or _typed(val.strip()) == _typed(value)):
                    state.reset_pending = True

    # -- one iteration ----------------------------------------------------------------------
    def step(self, now: float, nav: Nav) -> tuple[list[tuple[str, object]], Course | None]:
        self.initialize_deferred()
        dt = 0.0 if self._last_time is None else max(0.0, now - self._last_time)
        self._last_time = now
        if not self.has_control:
            self._post_allstop("ManualOverride")
            self._no_decisions = 0
            return self._flush(), None
        env = dict(self.vars)
        self.modes = self.file.evaluate_modes(env)
        for variable, value in self.modes.items():
            if self.vars.get(variable) != value:
                self._emit(variable, value)
        env.update(self.modes)
        decisions: dict[str, tuple[float, float, str]] = {}  # variable -> (pwt, value, owner)
        functions = 0
        for state in self.states:
            for kind_value in self._iterate(state, env, now, dt, nav):
                functions += 1
                for variable, value in kind_value.items():
                    pwt = state.number("pwt", 100)
                    if variable not in decisions or pwt > decisions[variable][0]:
                        decisions[variable] = (pwt, value, state.behavior.name)
            if state.region is not None and state.region.failed:
                break  # HelmEngine stops at a behaviour that is not OK: the ones after it never run
        self.desired_depth = decisions["depth"][1] if "depth" in decisions else None
        if self.halted is not None:  # HelmEngine: a behaviour not OK halts the helm
            self.desired_depth = None
            self._post_allstop("BehaviorError")
            return self._flush(), None
        course = self._decide(functions, decisions)
        return self._flush(), course

    def _decide(self, functions: int, decisions) -> Course | None:
        if functions == 0:
            reason = "NothingToDo"
        else:
            missing = [v for v in DECISION_ORDER if v not in decisions]
            reason = "MissingDecVars:" + ",".join(missing) if missing else "clear"
            if missing:
                self._emit("BHV_ERROR", reason)
        self._post_allstop(reason)
        if reason == "clear":
            self._no_decisions = 0
            _, heading, owner = decisions["course"]
            self._last_course = Course(heading, decisions["speed"][1], owner)
            return self._last_course
        self._no_decisions += 1
        # pHelmIvP holds off one iteration (no DESIRED_* posted) before it zeroes the decision
        return self._last_course if self._no_decisions == 1 else None

    def _post_allstop(self, reason: str) -> None:
        if reason != self.allstop:
            self.allstop = reason
            self._emit("IVPHELM_ALLSTOP", reason)

    # -- one behaviour, one iteration (BehaviorSet::produceOF) ------------------------------
    def _iterate(self, state: _State, env, now: float, dt: float, nav: Nav):
        """The behaviour's objective functions this iteration, as {variable: value} dicts."""
        if self._apply_updates(state) or not state.config_posted:
            state.config_posted = True
            self._flags(state, ("configflag",), nav)
        if state.completed:
            return []
        if not all(c.evaluate(env) for c in state.behavior.conditions()):
            if state.elapsed is not None and state.param("duration_idle_decay", "true").lower() != "false":
                state.elapsed += dt
            if state.running:
                state.running = False
                self._flags(state, ("idleflag", "inactiveflag"), nav)
            return []
        was_running, state.running = state.running, True
        if state.reset_pending or state.elapsed is None:
            state.elapsed, state.reset_pending = 0.0, False
        elif was_running or state.param("duration_idle_decay", "true").lower() != "false":
            state.elapsed += dt
        if not was_running:
            self._on_start(state, nav)
        functions = []
        duration = state.param("duration", "0" if state.kind in DURATION_REQUIRED else "no-time-limit")
        if duration.lower() != "no-time-limit" and state.elapsed >= _float(duration):
            self._complete(state, nav)
            if state.perpetual:
                state.reset_pending = True
        if not state.completed:
            functions = self._run(state, nav)
        if not was_running:
            self._flags(state, ("runflag",), nav)
        return functions

    def _apply_updates(self, state: _State) -> bool:
        applied = False
        for text in state.pending_updates:
            if text == state.last_update:
                continue  # pHelmIvP ignores an update identical to the last one applied
            pairs = [piece.partition("=") for piece in text.split("#")]
            names = {name.strip().lower(): value.strip() for name, eq, value in pairs if eq}
            if "name" in names and names["name"] != state.behavior.name:
                continue
            state.last_update = text
            applied = True
            for name, value in names.items():
                if name in ("points", "polygon", "point"):
                    self._load_points(state, value)
                elif name != "name":
                    state.behavior.params.insert(0, (name, value))
            state.repeats_left = int(state.number("repeat", 0))
        state.pending_updates.clear()
        return applied

    def _on_start(self, state: _State, nav: Nav) -> None:
        if state.kind == "BHV_MAINTAINHEADING":
            held = state.param("heading", "on_active")
            state.heading = nav.heading if held.lower() == "on_active" else _float(held) % 360.0
        if state.kind == "BHV_LOITER" and state.param("center_activate", "false").lower() == "true":
            spec = state.param("polygon", "")
            fields = spec.split("::", 1)[-1]
            moved = ",".join(f"x={nav.x:.2f}" if p.strip().startswith("x=") else
                             f"y={nav.y:.2f}" if p.strip().startswith("y=") else p
                             for p in fields.split(","))
            self._load_points(state, "radial::" + moved)
            state.index = min(range(len(state.points)), key=lambda i: math.dist(state.points[i], (nav.x, nav.y)))

    def _run(self, state: _State, nav: Nav) -> list[dict[str, float]]:
        kind = state.kind
        if kind in SPEED_ONLY:
            return [{"speed": state.number("speed", 0.0)}]
        if kind == "BHV_MAINTAINHEADING":
            return [{"course": state.heading}]
        if kind == "BHV_CONSTANTHEADING":
            return [{"course": state.number("heading", 0.0) % 360.0}]
        if kind in DEPTH_ONLY:
            return [{"depth": state.number("depth", 0.0)}]
        if kind == "BHV_OPREGION":
            self._op_region(state, nav)
            return []
        if kind not in COURSE_AND_SPEED or not state.points:
            return []
        if self._capture(state, nav):
            return []  # the last point was captured: no objective function this iteration
        target = state.points[state.index]
        heading = math.degrees(math.atan2(target[0] - nav.x, target[1] - nav.y)) % 360.0
        return [{"course": heading, "speed": state.number("speed", 1.5)}]

    def _capture(self, state: _State, nav: Nav) -> bool:
        """WaypointEngine::setNextWaypoint; True when the behaviour completed its points."""
        radius = state.number("capture_radius", state.number("radius", 3.0))
        slip = state.number("slip_radius", state.number("nm_radius", 2 * radius))
        target = state.points[state.index]
        distance = math.dist(target, (nav.x, nav.y))
        if state.closest is None or distance < state.closest:
            state.closest = distance
        if not (distance < radius or (slip > radius and distance > state.closest and state.closest <= slip)):
            return False
        state.closest = None
        if state.kind == "BHV_LOITER":
            state.index = (state.index + 1) % len(state.points)
            return False
        state.captured = target
        state.index += 1
        completed = False
        if state.index >= len(state.points):
            state.index = 0
            if state.repeats_left > 0:
                state.repeats_left -= 1
                self._flags(state, ("cycleflag",), nav)
            else:
                self._flags(state, ("cycleflag",), nav)
                self._complete(state, nav)
                state.repeats_left = int(state.number("repeat", 0))
                completed = True
        self._flags(state, ("wptflag",), nav)
        return completed

    def _op_region(self, state: _State, nav: Nav) -> None:
        """BHV_OpRegion::onRunState: polygon, depth, altitude and time, each breach once."""
        region, now = state.region, self._last_time
        dt = 0.0 if region.last is None else now - region.last
        region.last = now
        if region.start is None:
            region.start = now
        elapsed = now - region.start
        if state.points:
            inside, distance = polygon_contains(state.points, nav.x, nav.y)
            if inside:
                region.secs_out = 0.0
                region.secs_in = region.secs_in + dt if region.previously_in else 0.0
                if region.secs_in >= state.number("trigger_entry_time", 1.0):
                    region.entry_made = True
            else:
                region.secs_in = 0.0
                region.secs_out = region.secs_out + dt if not region.previously_in else 0.0
            region.previously_in = inside
            armed = region.entry_made or not state.number("trigger_entry_time", 0.0) > 0
            if not inside and armed and region.secs_out >= state.number("trigger_exit_time", OPREGION_EXIT_TIME):
                self._breach(state, nav, "poly", f"BHV_OpRegion Polygon containment failure:  x={nav.x:.1f} y={nav.y:.1f}")
            self._emit_changed("OPREG_ABSOLUTE_PERIM_DIST", float(round(distance)))
        max_depth = state.number("max_depth", 0.0)
        if max_depth > 0 and nav.depth > max_depth:
            self._breach(state, nav, "depth", f"OpRegion Depth failure: max:{max_depth:g} detected:{nav.depth:g}")
        min_altitude = state.number("min_altitude", 0.0)
        if min_altitude > 0:
            altitude = self.vars.get("NAV_ALTITUDE")
            if not isinstance(altitude, float):
                self._breach(state, nav, None, "No ownship altitude in info_buffer.")
            elif altitude < min_altitude:
                self._breach(state, nav, "altitude", f"OpRegion Altitude failure: Min-Altitude:{min_altitude:g}  "
                                                     f"Detected Altitude: {altitude:g}")
        max_time = state.number("max_time", 0.0)
        if max_time > 0:
            remaining = float(round(max(0.0, max_time - elapsed)))
            self._emit_changed("OPREG_TIME_REMAINING", remaining)
            if state.param("time_remaining_var"):
                self._emit_changed(state.param("time_remaining_var"), remaining)
            if elapsed > max_time:
                self._breach(state, nav, "time", f"OpRegion timeout failure: MaxTime:{max_time:g}  "
                                                 f"Elapsed Time: {elapsed:g}")

    def _breach(self, state: _State, nav: Nav, kind: str | None, message: str) -> None:
        if kind is not None and kind not in state.region.posted:
            state.region.posted.add(kind)
            self._flags(state, (f"breached_{kind}_flag",), nav)
        error = f"{OPREGION_DESCRIPTOR}: {message}"
        state.region.failed = True
        if self.halted is None:
            self.halted = error
        self._emit("BHV_ERROR", error)

    def _emit_changed(self, name: str, value) -> None:
        if self.vars.get(name) != value:
            self._emit(name, value)

    def _complete(self, state: _State, nav: Nav) -> None:
        self._flags(state, ("endflag",), nav)
        if not state.perpetual:
            state.completed = True
            state.running = False

    def _load_points(self, state: _State, spec: str) -> None:
        if not spec:
            return
        try:
            state.points = parse_points(spec)
            state.index = 0
            state.captured = None
            state.closest = None
        except PointSpecError as error:
            self.warnings.append(f"{state.behavior.name}: {error}")

    def _flags(self, state: _State, kinds: tuple[str, ...], nav: Nav) -> None:
        for kind, variable, value in state.behavior.flags():
            if kind in kinds:
                self._emit(variable, _typed(self._expand(value, state, nav)))

    def _expand(self, text: str, state: _State, nav: Nav) -> str:
        """pHelmIvP's behaviour macros (IvPBehavior and BHV_Waypoint::expandMacros)."""
        if "$[" not in text:
            return text
        macros = {"OWNSHIP": self.ownship, "BHVNAME": state.behavior.name, "BHVTYPE": state.behavior.type,
                  "PWT": macro_number(state.number("pwt", 100)), "OSX": macro_number(nav.x),
                  "OSY": macro_number(nav.y), "OSH": macro_number(nav.heading), "OSV": macro_number(nav.speed)}
        if state.kind == "BHV_WAYPOINT":
            px, py = state.captured or (nav.x, nav.y)
            nx, ny = state.points[state.index] if state.points else (0.0, 0.0)
            macros.update({"X": macro_number(px), "Y": macro_number(py), "PX": macro_number(px),
                           "PY": macro_number(py), "NX": macro_number(nx), "NY": macro_number(ny),
                           "NI": str(state.index), "SPEED": macro_number(state.number("speed", 0.0))})
        for key, value in macros.items():
            text = text.replace(f"$[{key}]", value)
        return text

    def _emit(self, name: str, value) -> None:
        self._outbox.append((name, value))

    def _flush(self) -> list[tuple[str, object]]:
        """This iteration's posts; the helm reads them back (conditions, updates) from the next."""
        out, self._outbox = self._outbox, []
        for name, value in out:
            self.post(name, value)
        initialized, self._initialized = self._initialized, []
        return initialized + out


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.inf


def _typed(text: str):
    """Flag values that look numeric are doubles in MOOS; everything else a string."""
    try:
        return float(text)
    except ValueError:
        return text
