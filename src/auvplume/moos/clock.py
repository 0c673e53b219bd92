"""The process-global MOOS clock, as libMOOS keeps it: ``time()`` is ``gettimeofday() × warp +
skew`` (``MOOSLocalTime``, ``MOOSTime``, ``SetMOOSTimeWarp``, ``UpdateMOOSSkew``).

>>> set_moos_timewarp(0.0), set_moos_timewarp(401.0)   # refused, as libMOOS refuses them
(False, False)

A test hook steps the wall clock this process's MOOS clock reads, as an NTP step of the
machine's clock would look to it, without touching the machine's clock: with
``AUVPLUME_CLOCK_OFFSET_FILE`` set (at start), ``gettimeofday()`` is the system's plus the
number of seconds that file holds (missing, empty or not a number: 0), read again at most every
``OFFSET_RECHECK`` s. Every process started with the variable (a launch and its children) steps
when the file is rewritten (``benchmarks/faults.py``'s clock cases).
"""
from __future__ import annotations

import math
import os
import time as _time

MAX_TIME_WARP = 400.0               # libMOOS MAX_TIME_WARP

OFFSET_FILE_VARIABLE = "AUVPLUME_CLOCK_OFFSET_FILE"
OFFSET_RECHECK = 0.1                # monotonic s between reads of the offset file

_warp = 1.0
_skew = 0.0
_offset_file = os.environ.get(OFFSET_FILE_VARIABLE) or None
_offset = 0.0
_offset_read = -math.inf


def _gettimeofday() -> float:
    """The system's wall clock, plus the test hook's offset when it is set."""
    if _offset_file is None:
        return _time.time()
    global _offset, _offset_read
    if _time.monotonic() - _offset_read >= OFFSET_RECHECK:
        _offset_read = _time.monotonic()
        try:
            with open(_offset_file) as f:
                value = float(f.read().strip() or 0.0)
            _offset = value if math.isfinite(value) else 0.0
        except (OSError, ValueError):
            _offset = 0.0
    return _time.time() + _offset


def local_time(apply_timewartping: bool = True) -> float:
    """Unix time in seconds, multiplied by the time warp (``MOOSLocalTime``); no skew."""
    now = _gettimeofday()
    return now * _warp if apply_timewartping else now


def time(apply_timewartping: bool = True) -> float:
    """MOOS time: ``local_time()`` plus the clock skew learnt from the MOOSDB (``MOOSTime``)."""
    now = _gettimeofday()
    return (now * _warp if apply_timewartping else now) + _skew


_moos_time = time   # for code where a parameter called ``time`` hides the function


def set_moos_timewarp(warp: float) -> bool:
    """Set the process-global warp; like libMOOS, values outside 0 < warp <= 400 are refused."""
    global _warp
    warp = float(warp)
    if 0.0 < warp <= MAX_TIME_WARP:
        _warp = warp
        return True
    return False


def get_moos_timewarp() -> float:
    return _warp


def get_moos_skew() -> float:
    """The current clock skew (MOOS time minus local time). Extension: libMOOS' GetMOOSSkew."""
    return _skew


def _set_skew(skew: float) -> None:
    global _skew
    _skew = skew


def _update_skew(request_time: float, db_time: float, reply_time: float) -> None:
    """libMOOS UpdateMOOSSkew: mean of (DB - receive) and (DB - send), smoothed 0.9/0.1."""
    measured = 0.5 * ((db_time - reply_time) + (db_time - request_time))
    old = _skew
    _set_skew(measured if old == 0.0 else 0.9 * old + 0.1 * measured)
