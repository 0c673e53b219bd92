"""Pairing fluorometer readings with their quality flags.

The UviLux interface publishes each reading and its bit-packed quality flag as two separate
MOOS variables (thesis C.5.1), so either may arrive first. A reading waits ``tolerance_s``
(MOOS time) for its flag; the flag that applies is the latest one stamped no later than the
reading's time plus the tolerance. A reading with any bit of ``mask`` set in that flag is
rejected. Before any flag has arrived, readings are accepted: not every sensor reports flags.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from typing import Any

ALL_BITS = 0xFFFFFFFF


@dataclass(order=True)
class _Pending:
    time: float
    value: float = field(compare=False)
    context: Any = field(compare=False)


class QualityGate:
    def __init__(self, tolerance_s: float = 0.5, mask: int = ALL_BITS):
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
            at = bisect.bisect_right(self._flag_times, reading.time + self.tolerance_s)
            # a reading older than every remembered flag takes the oldest one
            flag = self._flags[max(at - 1, 0)] if self._flags else 0
            if flag & self.mask:
                self.rejected += 1
            else:
                self.accepted += 1
                accepted.append((reading.time, reading.value, reading.context))
        self._forget_old_flags()
        return accepted

    def _forget_old_flags(self) -> None:
        """Keep the flags a pending or future reading may still need: the latest one at or
        before the oldest pending reading, and everything after it."""
        horizon = self._pending[0].time if self._pending else math.inf
        keep_from = max(bisect.bisect_right(self._flag_times, horizon) - 1, 0)
        del self._flag_times[:keep_from]
        del self._flags[:keep_from]
