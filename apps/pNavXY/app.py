"""pNavXY: the vehicle's position in the mission's local frame, NAV_X/NAV_Y, from NAV_LAT/NAV_LONG.

On the vehicle only latitude and longitude arrive (pMoosCrossing from the control computer),
and no MOOS-IvP app turns them into NAV_X/NAV_Y: pNodeReporter's cross-fill only fills the
x/y of its NODE_REPORT. The helm's behaviours and the four auvplume apps work in the local
frame, so this app publishes it: each NAV_LAT/NAV_LONG pair becomes NAV_X (east) and NAV_Y
(north) of LatOrigin/LongOrigin with ``auvplume.geodesy`` (the projection pPlumeDetector uses
to georeference), stamped with the fix's own time. LAT_ORIGIN/LONG_ORIGIN mail moves the
origin, as it does for pPlumeDetector.
"""
from __future__ import annotations

from auvplume.geodesy import LocalGrid
from auvplume.moos.app import MOOSApp, Param, Var, on_number, run_app
from auvplume.moos.mission import ConfigError


class NavXY(MOOSApp):
    NAME = "pNavXY"
    SUMMARY = "Publishes NAV_X/NAV_Y in the mission's local frame from NAV_LAT/NAV_LONG"

    PARAMETERS = [
        Param("pair_window", "double", 0.5,
              "A NAV_LAT and a NAV_LONG at most this many seconds apart are one fix, s", lo=0.0),
        Param("decimals", "int", 3, "Decimals of NAV_X/NAV_Y, m", lo=0, hi=9),
    ]

    SUBSCRIBES = [
        Var("NAV_LAT", "double", "Vehicle latitude, degrees (-90..90)"),
        Var("NAV_LONG", "double", "Vehicle longitude, degrees (-180..180)"),
        Var("LAT_ORIGIN", "double", "Local frame origin latitude (else the LatOrigin global)"),
        Var("LONG_ORIGIN", "double", "Local frame origin longitude (else the LongOrigin global)"),
    ]

    PUBLISHES = [
        Var("NAV_X", "double", "East of the origin, m, at the fix's time"),
        Var("NAV_Y", "double", "North of the origin, m, at the fix's time"),
    ]

    def on_startup(self, config, mission) -> None:
        grid = LocalGrid.from_mission(mission)
        if grid is None:
            raise ConfigError(f"{self.NAME} needs the LatOrigin and LongOrigin globals ({mission.path})")
        self.origin = [grid.lat_origin, grid.long_origin]
        self.grid = grid
        self.pair_window = self.param("pair_window")
        self.decimals = self.param("decimals")
        self.fix: dict[str, tuple[float, float]] = {}   # "lat"/"lon" -> (value, time)
        self.fixes = 0
        self.last = None

    def mail_table(self):
        return {
            "NAV_LAT": on_number(lambda value, time: self._on_fix("lat", value, time), -90, 90, stamped=True),
            "NAV_LONG": on_number(lambda value, time: self._on_fix("lon", value, time), -180, 180, stamped=True),
            "LAT_ORIGIN": on_number(lambda value: self._set_origin(0, value), -90, 90),
            "LONG_ORIGIN": on_number(lambda value: self._set_origin(1, value), -180, 180),
        }

    def _set_origin(self, index: int, value: float) -> None:
        self.origin[index] = value
        self.grid = LocalGrid(*self.origin)

    def _on_fix(self, field: str, value: float, time: float) -> None:
        self.fix[field] = (value, time)
        if len(self.fix) < 2:
            return
        (lat, lat_time), (lon, lon_time) = self.fix["lat"], self.fix["lon"]
        if abs(lat_time - lon_time) > self.pair_window:
            return  # wait for the other half of this fix
        self.fix.clear()
        x, y = self.grid.to_local(lat, lon)
        stamp = max(lat_time, lon_time)
        self.notify("NAV_X", round(float(x), self.decimals), stamp)
        self.notify("NAV_Y", round(float(y), self.decimals), stamp)
        self.fixes += 1
        self.last = (x, y)

    def build_report(self) -> str:
        where = "none yet" if self.last is None else f"x={self.last[0]:.2f} y={self.last[1]:.2f}"
        return (f"Origin: {self.origin[0]:.6f}, {self.origin[1]:.6f}\n"
                f"Fixes published: {self.fixes}; last: {where}")


def main(argv=None) -> int:
    return run_app(NavXY, argv)


if __name__ == "__main__":
    raise SystemExit(main())
