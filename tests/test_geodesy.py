"""Local metres <-> lat/long: correct axis order, round trips, and distances that agree with pyproj.Geod."""
import pytest
from pyproj import Geod

from auvplume.geodesy import LocalGrid

GRID = LocalGrid(71.376, -70.077)


def test_origin_and_axes():
    assert GRID.to_latlon(0.0, 0.0) == pytest.approx((71.376, -70.077))
    lat_n, lon_n = GRID.to_latlon(0.0, 1000.0)  # north moves latitude only
    assert lat_n > 71.376 and lon_n == pytest.approx(-70.077, abs=1e-9)
    lat_e, lon_e = GRID.to_latlon(1000.0, 0.0)  # east moves longitude
    assert lon_e > -70.077 and lat_e == pytest.approx(71.376, abs=1e-4)


@pytest.mark.parametrize("x, y", [(250.0, -120.0), (-3000.0, 4000.0), (0.5, 0.25)])
def test_round_trip_and_distance(x, y):
    lat, lon = GRID.to_latlon(x, y)
    assert GRID.to_local(lat, lon) == pytest.approx((x, y), abs=1e-6)
    _, _, distance = Geod(ellps="WGS84").inv(-70.077, 71.376, lon, lat)
    assert distance == pytest.approx((x * x + y * y) ** 0.5, rel=1e-3)


def test_fix_pairer_pairs_halves_within_the_window_and_rounds():
    from auvplume.geodesy import FixPairer

    grid = LocalGrid(71.37635, -70.07686)
    lat, lon = grid.to_latlon(12.3456, -7.8912)
    pairer = FixPairer(grid, pair_window=0.5, decimals=2)
    assert pairer.add("lat", lat, 100.0) is None
    assert pairer.add("lon", lon, 101.0) is None          # 1 s apart: not one fix
    assert pairer.add("lat", lat, 101.2) == (12.35, -7.89, 101.2)
    assert pairer.add("lon", lon, 102.0) is None          # the pair was used up
    with pytest.raises(ValueError, match="FixPairer.decimals"):
        FixPairer(grid, decimals=12)
