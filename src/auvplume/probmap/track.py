"""The readings where the vehicle took them: the fluorometer's lag undone along the track.

A fluorometer with a first-order response of time constant ``tau`` reports at ``t`` the field
averaged over the track before ``t`` with weights ``exp(-u / tau) / tau``: its mean delay is
``tau``, so a reading belongs ``tau`` seconds back along the track (at 1.5 m/s and 3 s, 4.5 m).
Left in place, every raised reading is shifted the way the vehicle flew, and the plume's upstream
edge with it.
"""
from __future__ import annotations

import numpy as np

MAX_GAP_FACTOR = 3.0  # a lagged time in a gap of more than this many sampling intervals keeps its place
# readings over which the response's derivative is fitted: 9 at 1 Hz raises the noise by 1.2 at a
# 5 s response (5 readings: 1.9); benchmarks/localisation.py, seed 0 and 1, the sea's PAH-only median
# 3.56 -> 3.28 and 4.14 -> 3.40 m (5 readings: 2.85 on seed 0, but the fused p90 8.18 against 7.43)
RESPONSE_WINDOW = 9


def undo_lag(times, xy, lag_s: float) -> np.ndarray:
    """Positions (n, 2) where readings taken at ``times`` at ``xy`` were measured, by a sensor of
    mean delay ``lag_s``: the track (the readings' own positions in time order) interpolated at
    ``times - lag_s`` (the first position before the first reading). Readings without a time,
    or with a gap of the track (a phase change, a dropout) since the lagged time, keep their
    positions.

    >>> undo_lag([0.0, 1.0, 2.0, 3.0], [[0, 0], [1.5, 0], [3, 0], [4.5, 0]], 2.0)[:, 0].tolist()
    [0.0, 0.0, 0.0, 1.5]
    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    out = xy.copy()
    timed = _timed_track(times, 2) if lag_s > 0 else None
    if timed is None:
        return out
    order, t, runs, _ = timed
    track = xy[order]
    lagged = t - lag_s
    moved = np.column_stack([np.interp(lagged, t, track[:, 0]), np.interp(lagged, t, track[:, 1])])
    # a gap between the lagged time and the reading's (a phase change, a dropout): the track
    # across it is not known, the reading keeps its place
    before = np.clip(np.searchsorted(t, lagged, side="right") - 1, 0, len(t) - 1)
    use = runs == runs[before]
    out[order[use]] = moved[use]
    return out


def _timed_track(times, least: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, float] | None:
    """The readings with a time, in time order: their indices, their times, the number of each
    one's run, and the sampling interval (the median positive step); runs are parted by a gap of
    more than MAX_GAP_FACTOR intervals. None with fewer than ``least`` timed readings, or when
    time never moves."""
    times = np.asarray(times, dtype=float)
    timed = np.flatnonzero(np.isfinite(times))
    if len(timed) < least:
        return None
    order = timed[np.argsort(times[timed], kind="stable")]
    t = times[order]
    steps = np.diff(t)
    interval = float(np.median(steps[steps > 0])) if np.any(steps > 0) else 0.0
    if interval <= 0:
        return None
    return order, t, np.concatenate([[0], np.cumsum(steps > MAX_GAP_FACTOR * interval)]), interval


def undo_response(times, values, lag_s: float, window: int = RESPONSE_WINDOW) -> np.ndarray:
    """The levels (n,) a first-order sensor of time constant ``lag_s`` was reading at ``times``
    when it reported ``values``: ``c = y + tau dy/dt`` (the inverse of ``tau dy/dt = c - y``),
    the derivative from a quadratic (Savitzky-Golay) fit over ``window`` readings of each run of
    the track, so the noise grows far less than a difference's would. A reading then belongs
    where it was taken: no shift (``undo_lag``). Readings without a time, and runs of the track
    shorter than the window, keep their values.

    The plume entered at t = 4 s; a 2 s sensor reads half of it at 6 s, restored at 5 s:

    >>> t = np.arange(16.0); step = np.where(t >= 4, 1 - np.exp(-(t - 4) / 2.0), 0.0)
    >>> int(t[np.argmax(step >= 0.5)]), int(t[np.argmax(undo_response(t, step, 2.0) >= 0.5)])
    (6, 5)
    """
    values = np.asarray(values, dtype=float)
    out = values.copy()
    timed = _timed_track(times, window) if lag_s > 0 else None
    if timed is None:
        return out
    order, t, runs, interval = timed
    for run in np.unique(runs):
        in_run = runs == run
        idx = order[in_run]
        if len(idx) >= window:
            out[idx] = values[idx] + lag_s * _slope(t[in_run], values[idx], window, interval)
    return out


def _slope(t: np.ndarray, y: np.ndarray, window: int, dt: float) -> np.ndarray:
    """dy/dt from a quadratic least-squares fit over ``window`` (odd) readings about each one (the
    Savitzky-Golay derivative, scipy.signal.savgol_filter's, without its import time at the
    SURVEY_COMPLETE): in the interior, readings ``dt`` apart (the track's interval), a difference
    filter; the first and last ``window // 2`` readings from the fit over the first and last
    ``window``."""
    half = window // 2
    k = np.arange(-half, half + 1, dtype=float)
    slope = np.empty(len(y))
    slope[half:len(y) - half] = np.correlate(y, k / (k @ k * dt), mode="valid")
    for ends in (slice(0, window), slice(len(y) - window, len(y))):
        u = (t[ends] - t[ends].mean()) / dt
        b, a = np.polyfit(u, y[ends], 2)[:2]
        edge = slice(0, half) if ends.start == 0 else slice(len(y) - half, len(y))
        slope[edge] = (2 * b * ((t[edge] - t[ends].mean()) / dt) + a) / dt
    return slope
