"""End-of-sweep detection for a scanning sonar head (thesis §3.4, without its exact-angle rule)."""
from __future__ import annotations

from auvplume.ping360.units import GRADS_PER_TURN as FULL_TURN


def _validate_angle(angle, name="angle") -> int:
    if isinstance(angle, bool) or int(angle) != angle or not 0 <= angle < FULL_TURN:
        raise ValueError(f"{name} must be a whole number of gradians in 0..399, got {angle!r}")
    return int(angle)


class SweepTracker:
    """Says which beam completes a sweep of a sector scanned back and forth (or round and round).

    The sector is the clockwise arc from ``start_grads`` to ``stop_grads`` (as iPing360Device
    defines it), so ``350 -> 50`` is the 100-grad sector through 0. A sweep ends on the beam where
    the head reaches a sector limit, comes within less than ``num_steps`` of it (the next step
    would pass it), or has passed it; or, wherever it is, when the head reverses. Without limits
    (``None``) sweeps end on reversals or after a whole turn.

    Repeated angles (re-requests after a timeout) are ignored; a jump of more than two steps plus
    two gradians means the sweep in progress is broken (the sector changed, pings were lost) and
    tracking starts again from that beam (``restarted`` is then True).

    Parameters
    ----------
    start_grads, stop_grads : int or None
        Sector limits, device gradians 0..399; both or neither. Equal limits mean a whole turn.
    num_steps : int
        Gradians the head moves between pings (Ping360 ``num_steps``, 1..10 in practice).

    Attributes
    ----------
    last_sweep_full : bool
        Whether the sweep just completed began at a limit or a turn (not mid-sector, at start-up
        or after a jump).
    turned : bool
        The sweep just completed ended because the head reversed: the current beam is both its
        last beam and the first of the next sweep.
    restarted : bool
        The current beam starts tracking afresh; the beams before it belong to no sweep.

    Examples
    --------
    >>> tracker = SweepTracker(150, 250, num_steps=25)
    >>> [a for a in [200, 225, 250, 225, 200, 175, 150, 175] if tracker.update(a)]
    [250, 150]
    >>> tracker.last_sweep_full
    True
    """

    def __init__(self, start_grads=None, stop_grads=None, num_steps: int = 1):
        if (start_grads is None) != (stop_grads is None):
            raise ValueError("give both sector limits or neither")
        if isinstance(num_steps, bool) or int(num_steps) != num_steps or num_steps < 1:
            raise ValueError(f"num_steps must be a whole number >= 1, got {num_steps!r}")
        self.num_steps = int(num_steps)
        self.start = None if start_grads is None else _validate_angle(start_grads, "start_grads")
        self.stop = None if stop_grads is None else _validate_angle(stop_grads, "stop_grads")
        self.length = None if self.start is None else (self.stop - self.start) % FULL_TURN or FULL_TURN
        self.jump_limit = 2 * self.num_steps + 2
        self._previous: int | None = None
        self._direction = 0
        self._started_at_boundary = False
        self._completed_direction = 0  # the direction of the beam that completed the last sweep
        self._travel = 0
        self.last_sweep_full = False
        self.turned = False
        self.restarted = False

    @property
    def has_limits(self) -> bool:
        return self.length is not None and self.length < FULL_TURN

    def _position(self, angle: int) -> int:
        return (angle - self.start) % FULL_TURN

    def _at_boundary(self, angle: int) -> bool:
        """Within a step of a limit, or outside the sector: a sweep starting here is whole."""
        if not self.has_limits:
            return False
        u = self._position(angle)
        return u > self.length or u < self.num_steps or u > self.length - self.num_steps

    def _reached_limit(self, angle: int, direction: int) -> bool:
        u = self._position(angle)
        if u <= self.length:
            return u + self.num_steps > self.length if direction > 0 else u - self.num_steps < 0
        nearer_stop = (u - self.length) <= (FULL_TURN - u)
        return nearer_stop if direction > 0 else not nearer_stop

    def _complete(self, direction: int) -> bool:
        self.last_sweep_full = self._started_at_boundary
        self._started_at_boundary = True
        self._completed_direction = direction
        self._travel = 0
        return True

    def update(self, angle: int) -> bool:
        """Record the beam at device ``angle``; True when it completes a sweep."""
        angle = _validate_angle(angle)
        self.turned = False
        self.restarted = False
        if self._previous is None:
            self._previous = angle
            self._started_at_boundary = self._at_boundary(angle)
            return False
        step = (angle - self._previous + FULL_TURN // 2) % FULL_TURN - FULL_TURN // 2
        if step == 0:
            return False
        self._previous = angle
        if abs(step) > self.jump_limit:
            self._direction = 0
            self._completed_direction = 0
            self._travel = 0
            self._started_at_boundary = self._at_boundary(angle)
            self.restarted = True
            return False
        direction = 1 if step > 0 else -1
        reversed_ = self._direction != 0 and direction != self._direction
        self._direction = direction
        if self._completed_direction:
            if direction == self._completed_direction and (
                not self.has_limits or self._reached_limit(angle, direction)
            ):
                if not self.has_limits:  # round and round: this beam begins the next turn
                    self._completed_direction = 0
                    self._travel = 0
                return False  # still past the limit it just reached
            self._completed_direction = 0
            self._travel = 0
            reversed_ = False  # the expected turn at a limit
        else:
            self._travel += abs(step)
        if reversed_:
            self.turned = True
            self._complete(0)
            self._completed_direction = 0
            return True
        if self.has_limits:
            if self._reached_limit(angle, direction):
                return self._complete(direction)
        elif self._travel + self.num_steps >= FULL_TURN:
            self._started_at_boundary = True  # a whole turn wherever it began
            return self._complete(direction)
        return False
