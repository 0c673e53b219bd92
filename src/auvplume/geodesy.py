"""The local frame of a MOOS mission: metres east (x) and north (y) of LatOrigin/LongOrigin.

A transverse Mercator projection centred on the origin (WGS84), through pyproj. pyproj is
called with ``always_xy=True``, so every call takes and returns (longitude, latitude) in that
order; the public methods here take latitude first, as MOOS variables and users do.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

from pyproj import Transformer

from auvplume.tunable import check_tunables, tunable


@dataclass(frozen=True)
class LocalGrid:
    lat_origin: float
    long_origin: float

    @classmethod
    def from_mission(cls, mission) -> "LocalGrid | None":
        """The grid of a MissionFile's LatOrigin/LongOrigin globals, or None when absent."""
        if mission.lat_origin is None or mission.long_origin is None:
            return None
        return cls(mission.lat_origin, mission.long_origin)

    @cached_property
    def _forward(self) -> Transformer:
        crs = (f"+proj=tmerc +lat_0={self.lat_origin} +lon_0={self.long_origin} +k=1 "
               "+x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs")
        return Transformer.from_crs("EPSG:4326", crs, always_xy=True)

    def to_latlon(self, x, y):
        """(lat, lon) in degrees of local (x east, y north) metres; numpy arrays work too.

        >>> LocalGrid(47.5, -52.7).to_latlon(0.0, 0.0)
        (47.5, -52.7)
        """
        lon, lat = self._forward.transform(x, y, direction="INVERSE")
        return lat, lon

    def to_local(self, lat, lon):
        """(x east, y north) metres of a latitude/longitude in degrees."""
        return self._forward.transform(lon, lat)


@dataclass
class FixPairer:
    """Latitudes and longitudes that arrive apart (NAV_LAT, NAV_LONG) made into local fixes
    (pNavXY): a latitude and a longitude stamped at most ``pair_window`` seconds apart are one
    fix, placed on ``grid`` and rounded to ``decimals``, stamped with the later of the two.

    >>> pairer = FixPairer(LocalGrid(47.5, -52.7))
    >>> pairer.add("lat", 47.5, 10.0) is None
    True
    >>> pairer.add("lon", -52.7, 10.2)
    (0.0, 0.0, 10.2)
    """
    grid: LocalGrid
    pair_window: float = tunable(0.5, "A NAV_LAT and a NAV_LONG at most this many seconds apart are "
                                 "one fix, s", lo=0.0)
    decimals: int = tunable(3, "Decimals of NAV_X/NAV_Y, m", lo=0, hi=9)
    _half: dict = field(default_factory=dict, repr=False)   # "lat"/"lon" -> (value, time)

    def __post_init__(self) -> None:
        check_tunables(self)

    def add(self, which: str, value: float, time: float) -> tuple[float, float, float] | None:
        """A latitude (``which="lat"``) or longitude (``"lon"``): (x, y, time) once it makes a
        fix with the other half, else None."""
        self._half[which] = (value, time)
        if len(self._half) < 2:
            return None
        (lat, lat_time), (lon, lon_time) = self._half["lat"], self._half["lon"]
        if abs(lat_time - lon_time) > self.pair_window:
            return None   # wait for the other half of this fix
        self._half.clear()
        x, y = self.grid.to_local(lat, lon)
        return round(float(x), self.decimals), round(float(y), self.decimals), max(lat_time, lon_time)
