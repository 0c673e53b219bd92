"""A small stand-in for pHelmIvP that runs a mission's own .bhv file in simulation.

It evaluates the hierarchical modes and the behaviours' conditions, posts their run/idle/end/
waypoint flags with the ``$[X]``-style macros, applies ``updates =`` variables, and steers with
the highest-priority running waypoint or loiter behaviour. Behaviour kinds it runs:
BHV_Waypoint, BHV_Loiter, BHV_Timer, BHV_ConstantDepth; any other kind is kept but inert. No
IvP optimisation happens: one behaviour owns the course at a time, which is what the
Search/Survey/Sample mission needs.

Flag timing follows pHelmIvP's: runflags on entering the running state, idleflags on leaving
it, wptflags on each captured waypoint, endflags on completion. A completed perpetual behaviour
waits for a new update before it runs again.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from auvplume.moos.bhv import Behavior, BehaviorFile
from auvplume.sim.geometry import PointSpecError, parse_points

COURSE_KINDS = ("BHV_WAYPOINT", "BHV_LOITER")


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


@dataclass
class _State:
    behavior: Behavior
    running: bool = False
    completed: bool = False
    started_at: float | None = None   # duration clock
    points: list = field(default_factory=list)
    index: int = 0
    repeats_left: int = 0
    last_update: str | None = None
    last_distance: float | None = None

    @property
    def kind(self) -> str:
        return self.behavior.type.upper()

    def param(self, name: str, default: str | None = None) -> str | None:
        return self.behavior.get(name, default)

    def number(self, name: str, default: float) -> float:
        try:
            return float(self.param(name, str(default)))
        except ValueError:
            return default


class Helm:
    """Run a :class:`BehaviorFile` against a variable table and the vehicle's nav.

    ``post(name, value)`` feeds mail in; ``step(now, nav)`` advances one helm iteration and
    returns the ``(name, value)`` pairs to publish plus the desired course (or None).
    """

    def __init__(self, behaviors: BehaviorFile, ownship: str = "auv"):
        self.file = behaviors
        self.ownship = ownship
        self.vars: dict[str, object] = {}
        self.modes: dict[str, str] = {}
        self.desired_depth: float | None = None
        self.warnings: list[str] = []
        self._outbox: list[tuple[str, object]] = []
        self.states = [_State(b) for b in behaviors.behaviors]
        for state in self.states:
            self._load_points(state, state.param("points") or state.param("polygon")
                              or state.param("point") or "")
            state.repeats_left = int(state.number("repeat", 0))
        for variable, value, _ in behaviors.initialize:
            self._emit(variable, _typed(value))

    # -- mail ------------------------------------------------------------------------------
    def post(self, name: str, value) -> None:
        self.vars[name] = value
        if isinstance(value, str):
            for state in self.states:
                if name in state.behavior.get_all("updates"):
                    self._apply_update(state, value)
                for reset in state.behavior.get_all("duration_reset"):
                    var, _, val = reset.partition("=")
                    if var.strip() == name and _typed(val.strip()) == _typed(value):
                        state.started_at = None

    # -- one iteration ----------------------------------------------------------------------
    def step(self, now: float, nav: Nav) -> tuple[list[tuple[str, object]], Course | None]:
        env = {**self.vars}
        park = str(env.get("MOOS_MANUAL_OVERRIDE", "false")).lower() == "true"
        self.modes = self.file.evaluate_modes(env)
        for variable, value in self.modes.items():
            if self.vars.get(variable) != value:
                self._emit(variable, value)
        env.update(self.modes)
        course_owner: _State | None = None
        depth = None
        for state in self.states:
            active = not park and all(c.evaluate(env) for c in state.behavior.conditions())
            if active and not state.completed:
                if not state.running:
                    state.running = True
                    self._on_start(state, nav)
                    self._flags(state, ("runflag", "activeflag"), nav)
                if state.started_at is None:
                    state.started_at = now
                self._run(state, now, nav)
                if state.running and not state.completed:
                    if state.kind in COURSE_KINDS and state.points:
                        if course_owner is None or state.number("pwt", 100) > course_owner.number("pwt", 100):
                            course_owner = state
                    if state.kind == "BHV_CONSTANTDEPTH":
                        depth = state.number("depth", 0.0)
            elif state.running:
                state.running = False
                self._flags(state, ("idleflag", "inactiveflag"), nav)
            if (state.started_at is not None and not state.completed
                    and (state.running or state.param("duration_idle_decay", "true").lower() != "false")):
                duration = state.param("duration", "no-time-limit")
                if duration.lower() != "no-time-limit" and now - state.started_at >= float(duration):
                    self._complete(state, nav)
        self.desired_depth = depth
        course = None
        if course_owner is not None and course_owner.running:
            target = course_owner.points[course_owner.index]
            heading = math.degrees(math.atan2(target[0] - nav.x, target[1] - nav.y)) % 360.0
            course = Course(heading, course_owner.number("speed", 1.5), course_owner.behavior.name)
        out, self._outbox = self._outbox, []
        return out, course

    # -- behaviour mechanics -----------------------------------------------------------------
    def _on_start(self, state: _State, nav: Nav) -> None:
        if state.kind == "BHV_LOITER" and state.param("center_activate", "false").lower() == "true":
            spec = state.param("polygon", "")
            fields = spec.split("::", 1)[-1]
            moved = ",".join(f"x={nav.x:.2f}" if p.strip().startswith("x=") else
                             f"y={nav.y:.2f}" if p.strip().startswith("y=") else p
                             for p in fields.split(","))
            self._load_points(state, "radial::" + moved)
            state.index = self._nearest(state, nav)

    def _run(self, state: _State, now: float, nav: Nav) -> None:
        if state.kind not in COURSE_KINDS or not state.points:
            return
        radius = state.number("capture_radius", state.number("radius", 3.0))
        slip = state.number("slip_radius", state.number("nm_radius", 2 * radius))
        target = state.points[state.index]
        distance = math.hypot(target[0] - nav.x, target[1] - nav.y)
        closest, state.last_distance = state.last_distance, distance
        # captured inside the capture radius, or passing it inside the slip radius
        if distance > radius and not (distance <= slip and closest is not None and distance > closest):
            return
        state.last_distance = None
        if state.kind == "BHV_LOITER":
            state.index = (state.index + 1) % len(state.points)
            return
        self._flags(state, ("wptflag",), nav)
        state.index += 1
        if state.index >= len(state.points):
            if state.repeats_left > 0:
                state.repeats_left -= 1
                state.index = 0
            else:
                state.index = len(state.points) - 1
                self._complete(state, nav)

    def _complete(self, state: _State, nav: Nav) -> None:
        state.completed = True
        self._flags(state, ("endflag",), nav)
        if state.running:
            state.running = False
            self._flags(state, ("idleflag", "inactiveflag"), nav)
        if state.param("perpetual", "false").lower() != "true":
            return
        # a perpetual behaviour re-arms, and runs again once it gets a new update
        state.started_at = None
        state.repeats_left = int(state.number("repeat", 0))
        state.index = 0
        if state.kind == "BHV_TIMER" or not state.behavior.get_all("updates"):
            state.completed = False

    def _apply_update(self, state: _State, text: str) -> None:
        if text == state.last_update:
            return  # pHelmIvP ignores an identical update
        state.last_update = text
        for piece in text.split("#"):
            name, eq, value = piece.partition("=")
            name = name.strip().lower()
            if not eq:
                continue
            if name == "name" and value.strip() != state.behavior.name:
                return
            if name in ("points", "polygon", "point"):
                self._load_points(state, value.strip())
            else:
                state.behavior.params.insert(0, (name, value.strip()))
        state.completed = False
        state.repeats_left = int(state.number("repeat", 0))

    def _load_points(self, state: _State, spec: str) -> None:
        if not spec:
            return
        try:
            state.points = parse_points(spec)
            state.index = 0
        except PointSpecError as error:
            self.warnings.append(f"{state.behavior.name}: {error}")

    @staticmethod
    def _nearest(state: _State, nav: Nav) -> int:
        return min(range(len(state.points)),
                   key=lambda i: math.hypot(state.points[i][0] - nav.x, state.points[i][1] - nav.y))

    def _flags(self, state: _State, kinds: tuple[str, ...], nav: Nav) -> None:
        for kind, variable, value in state.behavior.flags():
            if kind in kinds:
                self._emit(variable, _typed(self._expand(value, state, nav)))

    def _expand(self, text: str, state: _State, nav: Nav) -> str:
        macros = {"X": f"{nav.x:.2f}", "Y": f"{nav.y:.2f}", "SPEED": f"{nav.speed:.2f}",
                  "HEADING": f"{nav.heading:.1f}", "DEPTH": f"{nav.depth:.1f}",
                  "OWNSHIP": self.ownship, "BHVNAME": state.behavior.name}
        for key, value in macros.items():
            text = text.replace(f"$[{key}]", value)
        return text

    def _emit(self, name: str, value) -> None:
        self.post(name, value)
        self._outbox.append((name, value))


def _typed(text: str):
    """Flag values that look numeric are doubles in MOOS; everything else a string."""
    try:
        return float(text)
    except ValueError:
        return text
