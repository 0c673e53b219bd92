"""Pairing fluorometer readings with their quality flags.

The UviLux interface publishes each reading and its bit-packed quality flag as two separate
MOOS variables (thesis C.5.1), so either may arrive first. A reading waits ``tolerance_s``
(MOOS time) for its flag. The flag that applies is the one stamped nearest to the reading's
time within the tolerance (a flag with the reading's own time stamp is its own), else the
latest flag before the reading (the sensor's last known state). A reading with any bit of
``mask`` set in that flag is rejected. Before any flag has arrived, readings are accepted: not
every sensor reports flags.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from typing import Any

from auvplume.tunable import tunable

ALL_BITS = 0xFFFFFFFF


@dataclass(frozen=True)
class FlagRule:
    """Which quality flag a reading takes and which of its bits reject it (QualityGate's
    defaults; pProbMapper's quality_flag_tolerance and quality_flag_mask)."""
    tolerance_s: float = tunable(0.5, "A reading takes the quality flag stamped nearest to it within "
                                 "this many seconds (else the last one before it)", lo=0.0, hi=60.0)
    mask: int = tunable(ALL_BITS, "Quality flag bits that reject a reading (decimal or 0x hex; default "
                        "all bits)", lo=0)


@dataclass(order=True)
class _Pending:
    time: float
    value: float = field(compare=False)
    context: Any = field(compare=False)


class QualityGate:
    def __init__(self, tolerance_s: float = FlagRule.tolerance_s, mask: int = FlagRule.mask):
        if tolerance_s < 0:
            raise ValueError("tolerance_s must be >= 0")
        self.tolerance_s = tolerance_s
        self.mask = mask
        self._flag_times: list[float] = []
        self._flags: list[int] = []
        self._pending: list[_Pending] = []
        self.accepted = 0
        self.rejected = 0

    def add_flag(self, time: float, flag: float) -> None:
        """Record a flag; a non-finite or negative value counts as every bit set."""
        value = int(flag) if math.isfinite(flag) and flag >= 0 else ALL_BITS
        at = bisect.bisect_right(self._flag_times, time)
        self._flag_times.insert(at, time)
        self._flags.insert(at, value)

    def add_reading(self, time: float, value: float, context: Any = None) -> None:
        bisect.insort(self._pending, _Pending(time, value, context))

    @property
    def pending(self) -> int:
        return len(self._pending)

    def release(self, now: float | None = None) -> list[tuple[float, float, Any]]:
        """Readings whose wait is over (all of them when now is None), accepted ones only, as
        (time, value, context) in time order; rejected ones are counted in ``rejected``."""
        ready = [p for p in self._pending if now is None or p.time + self.tolerance_s <= now]
        self._pending = self._pending[len(ready):]
        accepted = []
        for reading in ready:
            if self._flag_for(reading.time) & self.mask:
                self.rejected += 1
            else:
                self.accepted += 1
                accepted.append((reading.time, reading.value, reading.context))
        self._forget_old_flags()
        return accepted

    def _flag_for(self, time: float) -> int:
        if not self._flags:
            return 0
        times = self._flag_times
        first = bisect.bisect_left(times, time - self.tolerance_s)
        end = bisect.bisect_right(times, time + self.tolerance_s)
        if first < end:
            nearest = min(range(first, end), key=lambda i: (abs(times[i] - time), times[i]))
        else:
            # the sensor's last state; a reading older than every remembered flag takes the oldest
            nearest = max(bisect.bisect_right(times, time) - 1, 0)
        return self._flags[nearest]

    def _forget_old_flags(self) -> None:
        """Keep the flags a pending or future reading may still need: those within the
        tolerance of the oldest pending reading or later, and the latest one before them."""
        horizon = (self._pending[0].time if self._pending else math.inf) - self.tolerance_s
        keep_from = max(bisect.bisect_right(self._flag_times, horizon) - 1, 0)
        del self._flag_times[:keep_from]
        del self._flags[:keep_from]
