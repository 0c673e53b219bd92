"""Vehicle navigation by time, so that each beam is georeferenced with the pose at its own ping.

NAV_X, NAV_Y and NAV_HEADING arrive as separate MOOS messages, each stamped with the time it
was measured; a ping is stamped with the time it was received from the sonar. Taking "the last
nav that arrived" couples the result to mail delivery order, which differs between a live run
and its replay and grows with load. :class:`NavHistory` keeps a short time series of each field
and interpolates it at the ping's time (headings the short way round), holding the nearest
sample beyond the ends of the series.
"""
from __future__ import annotations

import bisect
from collections import deque

from auvplume.detection.geometry import NavState

FIELDS = ("x", "y", "heading")


class NavHistory:
    """Time series of x, y and heading, each trimmed to ``max_age`` seconds behind its newest.

    >>> nav = NavHistory()
    >>> for t, x in ((0.0, 0.0), (1.0, 2.0)):
    ...     nav.update("x", x, t)
    >>> nav.update("heading", 350.0, 0.0); nav.update("heading", 10.0, 1.0)
    >>> nav.at(0.5)
    NavState(x=1.0, y=0.0, heading=0.0)
    """

    def __init__(self, max_age: float = 60.0):
        self.max_age = max_age
        self._times = {name: deque() for name in FIELDS}
        self._values = {name: deque() for name in FIELDS}

    def update(self, field: str, value: float, time: float) -> None:
        times, values = self._times[field], self._values[field]
        if times and time < times[-1]:  # out of order: insert in place (rare)
            index = bisect.bisect_right(times, time)
            times.insert(index, time)
            values.insert(index, value)
        else:
            times.append(time)
            values.append(value)
        while times and times[-1] - times[0] > self.max_age:
            times.popleft()
            values.popleft()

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
