"""The local frame of a MOOS mission: metres east (x) and north (y) of LatOrigin/LongOrigin.

A transverse Mercator projection centred on the origin (WGS84), through pyproj. pyproj is
called with ``always_xy=True``, so every call takes and returns (longitude, latitude) in that
order; the public methods here take latitude first, as MOOS variables and users do.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

from pyproj import Transformer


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
