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


def undo_lag(times, xy, lag_s: float) -> np.ndarray:
    """Positions (n, 2) where readings taken at ``times`` at ``xy`` were measured, by a sensor of
    mean delay ``lag_s``: the track (the readings' own positions in time order) interpolated at
    ``times - lag_s`` (the first position before the first reading). Readings without a time,
    or with a gap of the track (a phase change, a dropout) since the lagged time, keep their
    positions.

    >>> undo_lag([0.0, 1.0, 2.0, 3.0], [[0, 0], [1.5, 0], [3, 0], [4.5, 0]], 2.0)[:, 0].tolist()
    [0.0, 0.0, 0.0, 1.5]
    """
    times = np.asarray(times, dtype=float)
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    out = xy.copy()
    timed = np.flatnonzero(np.isfinite(times))
    if lag_s <= 0 or len(timed) < 2:
        return out
    order = timed[np.argsort(times[timed], kind="stable")]
    t, track = times[order], xy[order]
    steps = np.diff(t)
    interval = float(np.median(steps[steps > 0])) if np.any(steps > 0) else 0.0
    if interval <= 0:
        return out
    lagged = t - lag_s
    moved = np.column_stack([np.interp(lagged, t, track[:, 0]), np.interp(lagged, t, track[:, 1])])
    # a gap between the lagged time and the reading's (a phase change, a dropout): the track
    # across it is not known, the reading keeps its place
    gaps = np.concatenate([[0], np.cumsum(steps > MAX_GAP_FACTOR * interval)])
    before = np.clip(np.searchsorted(t, lagged, side="right") - 1, 0, len(t) - 1)
    use = gaps[np.arange(len(t))] == gaps[before]
    out[order[use]] = moved[use]
    return out
