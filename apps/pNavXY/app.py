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

from auvplume.apps.conventions import ORIGIN_VARS, on_origin
from auvplume.geodesy import FixPairer, LocalGrid
from auvplume.moos.app import MOOSApp, Var, on_number, run_app
from auvplume.moos.interface import params_from
from auvplume.moos.mission import ConfigError

PAIRING = {"pair_window": "pair_window", "decimals": "decimals"}   # key -> FixPairer field


class NavXY(MOOSApp):
    NAME = "pNavXY"
    SUMMARY = "Publishes NAV_X/NAV_Y in the mission's local frame from NAV_LAT/NAV_LONG"

    PARAMETERS = params_from(FixPairer, PAIRING)

    SUBSCRIBES = [
        Var("NAV_LAT", "double", "Vehicle latitude, degrees (-90..90)"),
        Var("NAV_LONG", "double", "Vehicle longitude, degrees (-180..180)"),
        *ORIGIN_VARS,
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
        self.pairer = FixPairer(grid, **{name: self.param(key) for key, name in PAIRING.items()})
        self.fixes = 0
        self.last = None

    def mail_table(self):
        return {
            "NAV_LAT": on_number(lambda value, time: self._on_fix("lat", value, time), -90, 90, stamped=True),
            "NAV_LONG": on_number(lambda value, time: self._on_fix("lon", value, time), -180, 180, stamped=True),
            **on_origin(self._set_origin),
        }

    def _set_origin(self, lat: float | None = None, lon: float | None = None) -> None:
        self.origin = [self.origin[0] if lat is None else lat, self.origin[1] if lon is None else lon]
        self.pairer.grid = LocalGrid(*self.origin)

    def _on_fix(self, which: str, value: float, time: float) -> None:
        fix = self.pairer.add(which, value, time)
        if fix is None:
            return
        x, y, stamp = fix
        self.notify("NAV_X", x, stamp)
        self.notify("NAV_Y", y, stamp)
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
