"""``auvplume export LOG.alog --geojson out.geojson [--kml out.kml]``: a dive's GIS layers in WGS84.

Layers (the ``layer`` property of each feature): ``track`` (a LineString, with the mission time
of each vertex), ``detection`` (a Point per cluster of each sweep), ``confirmed_plume``,
``survey_area`` (the square each survey waypoint's lawnmower covers, pSurveyPlanner's
survey_area_width), ``pah`` (a Point per PAH reading), ``sample`` (the sample waypoint, the
source estimate) and ``sample_90`` (the circle holding 90 % of the source's posterior). Every
feature carries its local-frame metres and its times: ``time_s`` is mission seconds since
LOGSTART, ``time_utc`` the wall clock when the log says when it began.

The dive comes from ``auvplume.report.dive`` (the page's reading of the log); local metres go to
latitude/longitude through the mission origin's ``LocalGrid`` (pyproj), the one conversion the
apps use. GeoJSON follows RFC 7946 (longitude, latitude; WGS84; no ``crs`` member); coordinates
keep 9 decimals (0.1 mm).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from html import escape
from pathlib import Path

from auvplume.moos.mission import ConfigError
from auvplume.report.dive import Dive, load_dive

PROG = "auvplume export"
DEGREE_DECIMALS = 9
METRE_DECIMALS = 3
CIRCLE_VERTICES = 72
LAYERS = ("track", "detection", "confirmed_plume", "survey_area", "pah", "sample", "sample_90")


class ExportError(ValueError):
    """The dive cannot be placed on the earth (no origin)."""


def _m(value: float) -> float:
    return round(float(value), METRE_DECIMALS)


def _times(dive: Dive, t: float) -> dict:
    moment = dive.wall_clock(t)
    return {"time_s": round(t, 3), **({"time_utc": moment.isoformat(timespec="milliseconds")} if moment else {})}


def circle(x: float, y: float, radius: float, vertices: int = CIRCLE_VERTICES) -> list[tuple[float, float]]:
    """A closed ring of local points around (x, y), counter-clockwise (RFC 7946's exterior)."""
    ring = [(x + radius * math.cos(2 * math.pi * k / vertices), y + radius * math.sin(2 * math.pi * k / vertices))
            for k in range(vertices)]
    return ring + ring[:1]


def square(x: float, y: float, side: float) -> list[tuple[float, float]]:
    h = side / 2
    return [(x - h, y - h), (x + h, y - h), (x + h, y + h), (x - h, y + h), (x - h, y - h)]


def features(dive: Dive) -> list[dict]:
    """The dive's GeoJSON features, layer by layer, in local metres (``_local`` geometry)."""
    found: list[dict] = []

    def add(layer: str, kind: str, local, properties: dict) -> None:
        found.append({"layer": layer, "type": kind, "local": local, "properties": {"layer": layer, **properties}})

    track = dive.track
    if len(track) > 1:
        length = sum(math.dist((a["x"], a["y"]), (b["x"], b["y"])) for a, b in zip(track, track[1:]))
        add("track", "LineString", [(e["x"], e["y"]) for e in track],
            {**_times(dive, track[0]["t"]), "end_time_s": round(track[-1]["t"], 3), "fixes": len(track),
             "length_m": round(length, 1), "vertex_times_s": [round(e["t"], 3) for e in track],
             "vertex_headings_deg": [e["h"] for e in track]})
    for sweep, event in enumerate(dive.detections, start=1):
        for rank, (x, y, r) in enumerate(event["list"], start=1):
            add("detection", "Point", (x, y), {**_times(dive, event["t"]), "sweep": sweep, "rank": rank,
                                               "x_m": _m(x), "y_m": _m(y), "radius_m": _m(r),
                                               "source": event["src"]})
    confirmed = dive.latest("confirmed")
    for number, (x, y, r) in enumerate(dive.confirmed, start=1):
        add("confirmed_plume", "Point", (x, y), {**_times(dive, confirmed["t"]), "plume": number,
                                                 "x_m": _m(x), "y_m": _m(y), "radius_m": _m(r),
                                                 "source": confirmed["src"]})
    survey = dive.latest("survey")
    for number, (x, y) in enumerate(survey["points"] if survey else [], start=1):
        add("survey_area", "Polygon", [square(x, y, dive.survey_width)],
            {**_times(dive, survey["t"]), "waypoint": number, "x_m": _m(x), "y_m": _m(y),
             "width_m": dive.survey_width, "source": survey["src"]})
    for event in dive.of("pah"):
        add("pah", "Point", (event["x"], event["y"]), {**_times(dive, event["t"]), "pah": event["v"],
                                                        "x_m": _m(event["x"]), "y_m": _m(event["y"])})
    if dive.sample:
        x, y = dive.sample
        sample = dive.latest("sample")
        properties = {**_times(dive, sample["t"]), "x_m": _m(x), "y_m": _m(y), "source": sample["src"],
                      "radius_90_m": dive.sample_radius}
        add("sample", "Point", (x, y), properties)
        if dive.sample_radius is not None:
            add("sample_90", "Polygon", [circle(x, y, dive.sample_radius)], properties)
    return found


def _lonlat(dive: Dive, local):
    """Local geometry (a point, a line or polygon rings) to [lon, lat] lists."""
    if isinstance(local, tuple):
        lat, lon = dive.grid.to_latlon(*local)
        return [round(lon, DEGREE_DECIMALS), round(lat, DEGREE_DECIMALS)]
    return [_lonlat(dive, part) for part in local]


def geojson(dive: Dive) -> dict:
    if dive.grid is None:
        raise ExportError(f"{dive.path}: no LatOrigin/LongOrigin (in the mission file or LAT_ORIGIN/LONG_ORIGIN): "
                          "give --mission or --origin LAT,LON")
    collection = []
    for feature in features(dive):
        collection.append({"type": "Feature", "properties": feature["properties"],
                           "geometry": {"type": feature["type"], "coordinates": _lonlat(dive, feature["local"])}})
    return {"type": "FeatureCollection", "name": dive.path.stem,
            "origin": {"lat": dive.grid.lat_origin, "lon": dive.grid.long_origin}, "features": collection}


def kml(collection: dict) -> str:
    """The same features as KML 2.2, one Folder per layer."""
    def coordinates(points) -> str:
        return " ".join(f"{lon},{lat}" for lon, lat in points)

    folders: dict[str, list[str]] = {layer: [] for layer in LAYERS}
    for feature in collection["features"]:
        p, g = feature["properties"], feature["geometry"]
        if g["type"] == "Point":
            shape = f"<Point><coordinates>{coordinates([g['coordinates']])}</coordinates></Point>"
        elif g["type"] == "LineString":
            shape = f"<LineString><coordinates>{coordinates(g['coordinates'])}</coordinates></LineString>"
        else:
            shape = (f"<Polygon><outerBoundaryIs><LinearRing><coordinates>{coordinates(g['coordinates'][0])}"
                     f"</coordinates></LinearRing></outerBoundaryIs></Polygon>")
        data = "".join(f'<Data name="{escape(k)}"><value>{escape(str(v))}</value></Data>'
                       for k, v in p.items() if not isinstance(v, list))
        folders[p["layer"]].append(f"<Placemark><name>{escape(p['layer'])}</name>"
                                   f"<ExtendedData>{data}</ExtendedData>{shape}</Placemark>")
    body = "".join(f"<Folder><name>{layer}</name>{''.join(items)}</Folder>" for layer, items in folders.items() if items)
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<kml xmlns="http://www.opengis.net/kml/2.2"><Document>'
            f"<name>{escape(collection['name'])}</name>{body}</Document></kml>\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=PROG, description=(
        "Write a finished dive's GIS layers in WGS84 (from the mission's LatOrigin/LongOrigin): the track, "
        "the sonar's detections, confirmed plumes, survey areas, PAH readings, the sample point and its "
        "90 %% circle."))
    parser.add_argument("alog", type=Path, help="the mission's .alog")
    parser.add_argument("--geojson", type=Path, metavar="OUT", help="write GeoJSON (RFC 7946)")
    parser.add_argument("--kml", type=Path, metavar="OUT", help="write KML 2.2")
    parser.add_argument("--mission", type=Path, help="the mission file (default: the log's copy, <log>._moos)")
    parser.add_argument("--origin", metavar="LAT,LON", help="the local frame's origin, if the mission has none")
    args = parser.parse_args(argv)
    if not args.geojson and not args.kml:
        parser.error("give --geojson OUT and/or --kml OUT")
    try:
        dive = load_dive(args.alog, args.mission)
        if args.origin:
            from auvplume.geodesy import LocalGrid

            try:
                lat, lon = (float(v) for v in args.origin.split(","))
            except ValueError:
                parser.error(f"--origin must be LAT,LON, got {args.origin!r}")
            if not (-90 <= lat <= 90 and -180 <= lon <= 180):
                parser.error(f"--origin {args.origin} is not a latitude and longitude")
            dive.grid = LocalGrid(lat, lon)
        collection = geojson(dive)
        if args.geojson:
            args.geojson.write_text(json.dumps(collection, allow_nan=False, separators=(",", ":")) + "\n")
        if args.kml:
            args.kml.write_text(kml(collection), encoding="utf-8")
    except (OSError, ConfigError, ExportError) as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 1
    counts = {layer: sum(1 for f in collection["features"] if f["properties"]["layer"] == layer) for layer in LAYERS}
    found = ", ".join(f"{n} {layer}" for layer, n in counts.items() if n) or "no feature (no nav, detection or waypoint)"
    print(f"{PROG}: {found} -> {', '.join(str(p) for p in (args.geojson, args.kml) if p)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
