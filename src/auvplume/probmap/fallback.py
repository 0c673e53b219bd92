"""Where the fluorescence fallback survey goes when the sonar saw nothing (thesis C.4 step 3d).

The thesis centres the survey on the search's highest PAH reading. In a real plume (puffs,
bursts, a meander) that reading is typically 10-25 m downstream of the seep, so the survey
often misses the seep and the estimate lands downstream. Where readings are raised, the
source is at or upstream of the most upstream of them: with a water-current estimate the survey
is centred ``upstream_m`` up the current from the upstream edge of the raised search readings,
no further than ``reach_m`` (per axis) from the highest reading, which so stays inside the
survey square. Without a current (or one too slow to have a direction), or with no raised
reading, the search alone does not say which way is upstream and the survey stays at the
highest reading.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from auvplume.probmap.model import MapConfig, check_all, estimate_background
from auvplume.probmap.source import MIN_CURRENT_M_S
from auvplume.probmap.track import undo_lag
from auvplume.probmap.upstream import EDGE_RANK, RAISED_SIGMAS
from auvplume.tunable import check_tunables, tunable

UPSTREAM = "upstream"
PEAK = "peak"


@dataclass(frozen=True)
class FallbackConfig:
    centre: str = tunable(UPSTREAM, "Where the fallback survey is centred: 'upstream' of the raised search "
                          "readings by the current estimate (WATER_CURRENT_X/Y; without one, at the highest "
                          "reading), or 'peak': at the search's highest PAH reading (the thesis')",
                          choices=(UPSTREAM, PEAK))
    upstream_m: float = tunable(10.0, "How far up the current from the upstream edge of the raised search "
                                "readings the fallback survey is centred, m", lo=0.0, hi=100.0)
    reach_m: float = tunable(15.0, "The fallback survey's centre is at most this far from the search's "
                             "highest reading, m per axis (the survey square's half side less a margin: "
                             "15 for the missions' 40 m lawnmower)", lo=0.0, hi=500.0)

    def __post_init__(self) -> None:
        check_tunables(self)


@dataclass(frozen=True)
class FallbackCentre:
    x: float
    y: float
    peak_value: float  # the search's highest reading, QSU
    how: str  # in words, for the appcast


def fallback_centre(xy, values, config: FallbackConfig = FallbackConfig(), *, times=None, lag_s: float = 0.0,
                    current: tuple[float, float] | None = None, background: tuple[float, float] | None = None,
                    min_noise: float = MapConfig.min_noise) -> FallbackCentre | None:
    """The fallback survey's centre from the search's PAH readings (positions (n, 2), values (n,);
    None when there is none). ``times`` (s) and ``lag_s`` place each reading where it was taken
    (``track.undo_lag``); ``current`` is the mean water-current estimate (m/s east, north);
    ``background`` (level, noise, QSU) defaults to the readings' own robust estimate."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    values = np.asarray(values, dtype=float)
    check_all([(len(xy) == len(values), "fallback_centre: as many positions as values")])
    if not len(values):
        return None
    top = int(np.argmax(values))
    peak_value = float(values[top])
    if config.centre == PEAK:
        return FallbackCentre(float(xy[top, 0]), float(xy[top, 1]), peak_value, "at the search's highest reading")
    if times is not None:
        xy = undo_lag(times, xy, lag_s)
    peak = xy[top]
    speed = math.hypot(*current) if current is not None else 0.0
    level, noise = background if background is not None else estimate_background(values, min_noise)
    raised = xy[values >= level + RAISED_SIGMAS * noise]
    if speed < MIN_CURRENT_M_S or not len(raised):
        why = "no current estimate" if speed < MIN_CURRENT_M_S else "no raised reading"
        return FallbackCentre(float(peak[0]), float(peak[1]), peak_value, f"at the search's highest reading ({why})")
    downstream = np.asarray(current, dtype=float) / speed
    along = raised @ downstream
    edge = raised[np.argsort(along, kind="stable")[min(EDGE_RANK, len(raised)) - 1]]
    wanted = edge - config.upstream_m * downstream
    centre = np.clip(wanted, peak - config.reach_m, peak + config.reach_m)
    towards = math.degrees(math.atan2(downstream[0], downstream[1])) % 360.0
    return FallbackCentre(float(centre[0]), float(centre[1]), peak_value,
                          f"{config.upstream_m:g} m up the current (towards {towards:.0f} deg) from the upstream "
                          f"edge of {len(raised)} raised search readings, within {config.reach_m:g} m of the highest")
