"""``auvplume export --geojson/--kml``: the scripted dive's layers load back with shapely, in the
counts the log holds, at the places its local metres give by the geodesic from the origin."""
from __future__ import annotations

import json
import math
import subprocess
import xml.etree.ElementTree as ET

import pytest
from pyproj import Geod
from shapely.geometry import shape

from auvplume.testing import run_cli
from auvplume.geodesy import LocalGrid
from auvplume.report import scripted
from auvplume.report.scripted import write_dive_log

GEOD = Geod(ellps="WGS84")
LAT0, LON0 = scripted.ORIGIN


def export(*args) -> subprocess.CompletedProcess:
    """``auvplume export ARGS`` in this process: (returncode, stdout, stderr)."""
    return run_cli("export", *args)


def geodesic_offset(lon: float, lat: float) -> tuple[float, float]:
    """(east, north) metres of a point from the origin: distance and azimuth on the ellipsoid."""
    azimuth, _, distance = GEOD.inv(LON0, LAT0, lon, lat)
    return distance * math.sin(math.radians(azimuth)), distance * math.cos(math.radians(azimuth))


@pytest.fixture(scope="module")
def layers(tmp_path_factory):
    folder = tmp_path_factory.mktemp("gis")
    alog = write_dive_log(folder)
    done = export(alog, "--geojson", folder / "dive.geojson", "--kml", folder / "dive.kml")
    assert done.returncode == 0, done.stderr
    collection = json.loads((folder / "dive.geojson").read_text())
    by_layer: dict[str, list] = {}
    for feature in collection["features"]:
        by_layer.setdefault(feature["properties"]["layer"], []).append(feature)
    return collection, by_layer, folder / "dive.kml", done.stdout


@pytest.mark.slow
def test_every_layer_loads_back_with_the_log_s_counts(layers):
    collection, by_layer, _, stdout = layers
    counts = {layer: len(features) for layer, features in by_layer.items()}
    assert counts == {"track": 1, "detection": 1, "confirmed_plume": 1, "survey_area": 1,
                      "pah": scripted.PAH_READINGS, "sample": 1, "sample_90": 1}
    assert "40 pah" in stdout
    for feature in collection["features"]:
        geometry = shape(feature["geometry"])
        assert geometry.is_valid and not geometry.is_empty
    assert shape(by_layer["track"][0]["geometry"]).geom_type == "LineString"
    assert shape(by_layer["sample_90"][0]["geometry"]).geom_type == "Polygon"
    assert "crs" not in collection                                   # RFC 7946: WGS84 only


def test_the_sample_point_round_trips_within_a_centimetre(layers):
    _, by_layer, _, _ = layers
    (sample,) = by_layer["sample"]
    point = shape(sample["geometry"])
    x, y = LocalGrid(LAT0, LON0).to_local(point.y, point.x)          # the apps' origin conversion back
    assert math.dist((x, y), scripted.SAMPLE) < 0.01
    east, north = geodesic_offset(point.x, point.y)                  # and an independent one
    assert math.dist((east, north), scripted.SAMPLE) < 0.01
    properties = sample["properties"]
    assert properties["radius_90_m"] == scripted.SAMPLE_RADIUS and properties["source"] == "pProbMapper"
    assert properties["time_s"] == scripted.SAMPLE_AT
    assert properties["time_utc"] == "2026-01-01T12:01:39.000+00:00"


def test_polygons_are_the_survey_square_and_the_90_percent_circle(layers):
    _, by_layer, _, _ = layers
    (circle,) = by_layer["sample_90"]
    sample = shape(by_layer["sample"][0]["geometry"])
    ring = shape(circle["geometry"]).exterior.coords
    for lon, lat in ring:
        _, _, distance = GEOD.inv(sample.x, sample.y, lon, lat)
        assert distance == pytest.approx(scripted.SAMPLE_RADIUS, abs=0.005)
    (area,) = by_layer["survey_area"]
    half = scripted.SURVEY_WIDTH / 2
    corners = sorted(tuple(round(v, 2) for v in geodesic_offset(lon, lat))
                     for lon, lat in shape(area["geometry"]).exterior.coords[:-1])
    sx, sy = scripted.SURVEY
    assert corners == sorted((round(sx + dx, 2), round(sy + dy, 2)) for dx in (-half, half) for dy in (-half, half))
    assert area["properties"]["width_m"] == scripted.SURVEY_WIDTH


def test_the_track_and_detections_carry_their_times_and_values(layers):
    _, by_layer, _, _ = layers
    (track,) = by_layer["track"]
    line = shape(track["geometry"])
    times = track["properties"]["vertex_times_s"]
    assert len(times) == len(line.coords) and times == sorted(times)
    east, north = geodesic_offset(*line.coords[0])
    assert (east, north) == pytest.approx((-20.0 + times[0], 10.0), abs=0.01)
    (detection,) = by_layer["detection"]
    assert detection["properties"]["time_s"] == scripted.LIST_AT
    assert detection["properties"]["radius_m"] == scripted.DETECTION[2]
    assert geodesic_offset(*shape(detection["geometry"]).coords[0]) == pytest.approx(scripted.DETECTION[:2], abs=0.01)
    values = sorted(f["properties"]["pah"] for f in by_layer["pah"])
    assert values[0] == 1.0 and values[-1] == pytest.approx(2.8)


def test_kml_holds_the_same_placemarks(layers):
    collection, _, kml, _ = layers
    root = ET.parse(kml).getroot()
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    assert len(root.findall(".//k:Placemark", ns)) == len(collection["features"])
    folders = [f.find("k:name", ns).text for f in root.findall(".//k:Folder", ns)]
    assert folders == ["track", "detection", "confirmed_plume", "survey_area", "pah", "sample", "sample_90"]


@pytest.mark.slow
def test_a_log_without_an_origin_is_refused_until_one_is_given(tmp_path):
    alog = write_dive_log(tmp_path)
    (alog.parent / "dive._moos").unlink()
    refused = export(alog, "--geojson", tmp_path / "x.geojson")
    assert refused.returncode == 1 and "no LatOrigin/LongOrigin" in refused.stderr
    assert not (tmp_path / "x.geojson").exists()
    given = export(alog, "--geojson", tmp_path / "x.geojson", "--origin", f"{LAT0},{LON0}")
    assert given.returncode == 0, given.stderr
    sample = next(f for f in json.loads((tmp_path / "x.geojson").read_text())["features"]
                  if f["properties"]["layer"] == "sample")
    assert math.dist(geodesic_offset(*sample["geometry"]["coordinates"]), scripted.SAMPLE) < 0.01
    assert export(alog, "--geojson", tmp_path / "y.geojson", "--origin", "95,0").returncode == 2
