"""Vehicle navigation by time, so that each beam is georeferenced with the pose at its own ping.

NAV_X, NAV_Y and NAV_HEADING arrive as separate MOOS messages, each stamped with the time it
was measured; a ping is stamped with the time it was received from the sonar. Taking "the last
nav that arrived" couples the result to mail delivery order, which differs between a live run
and its replay and grows with load. :class:`NavHistory` keeps a short time series of each field
and interpolates it at the ping's time (headings the short way round), holding the nearest
sample beyond the ends of the series.

A position that steps further between two samples than the vehicle can move (``max_speed``
m/s, plus ``jump_m`` of nav noise) is a *jump*: a nav reset, e.g. a GPS fix after dead
reckoning drifted. Nothing is interpolated across it: until the sample after the jump the pose
is the one before (the nav said so), and :meth:`NavHistory.jumps_between` names the jumps a
sweep's beams straddle.
"""
from __future__ import annotations

import bisect
from collections import deque

from auvplume.detection.geometry import NavState

FIELDS = ("x", "y", "heading")
POSITION_FIELDS = ("x", "y")
MAX_SPEED_MPS = 10.0   # faster than any AUV: a step beyond it is a nav jump
# A step within this is never a jump: nav noise, a fix's small correction, or a simulator's step
# (uSimAUV stepped 2.1 m in 17 ms in one demo log; a player that delivers a 10 ms tick at one
# stamp made that a 'jump' and dropped the sweep). The jumps that matter are tens of metres.
JUMP_M = 5.0


class NavHistory:
    """Time series of x, y and heading, each trimmed to ``max_age`` seconds behind its newest.

    >>> nav = NavHistory()
    >>> for t, x in ((0.0, 0.0), (1.0, 2.0)):
    ...     nav.update("x", x, t)
    >>> nav.update("heading", 350.0, 0.0); nav.update("heading", 10.0, 1.0)
    >>> nav.at(0.5)
    NavState(x=1.0, y=0.0, heading=0.0)
    """

    def __init__(self, max_age: float = 60.0, max_speed: float = MAX_SPEED_MPS, jump_m: float = JUMP_M):
        self.max_age = max_age
        self.max_speed = max_speed
        self.jump_m = jump_m
        self._times = {name: deque() for name in FIELDS}
        self._values = {name: deque() for name in FIELDS}
        self.jumps: deque[tuple[float, float, float]] = deque()  # (time before, time after, metres)

    def _is_jump(self, field: str, v0: float, v1: float, dt: float) -> bool:
        return field in POSITION_FIELDS and abs(v1 - v0) > self.jump_m + self.max_speed * abs(dt)

    def update(self, field: str, value: float, time: float) -> None:
        times, values = self._times[field], self._values[field]
        if times and time < times[-1]:  # out of order: insert in place (rare)
            index = bisect.bisect_right(times, time)
            times.insert(index, time)
            values.insert(index, value)
        else:
            times.append(time)
            values.append(value)
        index = bisect.bisect_left(times, time)   # where the new sample sits
        for a, b in ((index - 1, index), (index, index + 1)):
            if 0 <= a and b < len(times) and self._is_jump(field, values[a], values[b], times[b] - times[a]):
                self.jumps.append((times[a], times[b], abs(values[b] - values[a])))
        while times and times[-1] - times[0] > self.max_age:
            times.popleft()
            values.popleft()
        while self.jumps and times and self.jumps[0][1] < times[0] - self.max_age:
            self.jumps.popleft()

    def jumps_between(self, start: float, end: float) -> list[tuple[float, float, float]]:
        """The jumps (time before, time after, metres in one axis) whose interval overlaps
        [start, end]: a sweep with beams in that span has beams on both sides, or some at an
        unknown side."""
        return [jump for jump in self.jumps if jump[0] < end and jump[1] > start]

    def _field_at(self, field: str, time: float) -> float:
        times, values = self._times[field], self._values[field]
        if not times:
            return 0.0
        index = bisect.bisect_right(times, time)
        if index == 0:
            return values[0]
        if index == len(times):
            return values[-1]
        t0, t1 = times[index - 1], times[index]
        v0, v1 = values[index - 1], values[index]
        if t1 == t0:
            return v1
        if self._is_jump(field, v0, v1, t1 - t0):
            return v0   # the pose before the jump holds until the nav says otherwise
        fraction = (time - t0) / (t1 - t0)
        if field == "heading":
            return (v0 + fraction * ((v1 - v0 + 180.0) % 360.0 - 180.0)) % 360.0
        return v0 + fraction * (v1 - v0)

    def at(self, time: float) -> NavState:
        """The pose at ``time`` (0 for a field never received)."""
        return NavState(*(self._field_at(name, time) for name in FIELDS))

    def newest_time(self) -> float:
        """The time up to which every field that has been received is known (-inf: none yet)."""
        ends = [times[-1] for times in self._times.values() if times]
        return min(ends) if ends else float("-inf")

    def latest(self) -> NavState:
        return NavState(*(self._values[name][-1] if self._values[name] else 0.0 for name in FIELDS))
