"""``auvplume detect LOG``: run the plume detector over a recorded Ping360 log.

Reads a Ping Viewer ``.bin`` log or a plain stream of ping frames, feeds every ping to a
:class:`~auvplume.detection.Detector` with the parameters given as flags, and writes, per sweep,
the pictures of each step (input, segmented, high-density blocks, cluster regions, clusters with
their circles) and one CSV of all clusters. The vehicle is taken as still (``--nav``), as on a
bench or in a pool; the picture is drawn from above with the bow up and starboard right.

Example::

    auvplume detect SampleTylerData.bin --sector 150 250 --block-width 0.25 --noise-range 0.5 \\
        --offset-x 0 --out tyler
"""
from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from auvplume.detection.clustering import METHODS
from auvplume.detection.detector import Detector, DetectorConfig, SweepResult
from auvplume.detection.geometry import NavState, SonarMount

CSV_FIELDS = ["scan_index", "complete", "log_time", "rank", "x_m", "y_m", "lat", "lon", "radius_m",
              "sonar_range_m", "device_angle", "row", "col", "radius_px", "range_m",
              "block_width_px"]
PICTURES = ("input", "segmented", "blocks", "regions", "clusters")


def build_parser() -> argparse.ArgumentParser:
    defaults = DetectorConfig()
    p = argparse.ArgumentParser(
        prog="auvplume detect",
        description="Run the plume detector (thesis ch. 3) over a recorded Ping360 log and save "
                    "per-sweep pictures and a CSV of the clusters.",
    )
    p.add_argument("log", type=Path, help="Ping Viewer .bin log, or a file of raw ping frames")
    p.add_argument("-o", "--out", type=Path, default=None,
                   help="output directory (default: ./<log name>_detect)")
    p.add_argument("--sector", nargs=2, type=int, metavar=("START", "STOP"), default=None,
                   help="sector limits, device gradians clockwise from START to STOP (default: "
                        "from 2301 pings, else sweeps end where the head turns)")
    p.add_argument("--num-steps", type=int, default=1, metavar="N",
                   help="gradians between pings (default: %(default)s)")
    g = p.add_argument_group("detector parameters (thesis Table 3.1)")
    g.add_argument("--threshold", dest="segmentation_threshold_percent", type=float, metavar="PCT",
                   default=defaults.segmentation_threshold_percent,
                   help="segmentation threshold, %% of 255 (strictly greater is positive) (default: %(default)s)")
    g.add_argument("--block-width", dest="block_width_m", type=float, metavar="M",
                   default=defaults.block_width_m, help="clustering block width, m (default: %(default)s)")
    g.add_argument("--min-fill", dest="min_fill_percent", type=float, metavar="PCT",
                   default=defaults.min_fill_percent, help="minimum fill of a high-density block, %% (default: %(default)s)")
    g.add_argument("--noise-range", dest="noise_range_m", type=float, metavar="M",
                   default=defaults.noise_range_m, help="range-gating distance, m (default: %(default)s)")
    g.add_argument("--image-width", dest="image_width_px", type=int, metavar="PX",
                   default=defaults.image_width_px, help="grid width, pixels (default: %(default)s)")
    g.add_argument("--offset-x", dest="instrument_offset_x_m", type=float, metavar="M",
                   default=defaults.instrument_offset_x_m, help="sonar forward of the nav reference, m (default: %(default)s)")
    g.add_argument("--offset-y", dest="instrument_offset_y_m", type=float, metavar="M",
                   default=defaults.instrument_offset_y_m, help="sonar to starboard of the nav reference, m (default: %(default)s)")
    g.add_argument("--range", dest="range_m", type=float, metavar="M", default=defaults.range_m,
                   help="range, m, for pings without a sample period (default: %(default)s)")
    g.add_argument("--speed-of-sound", dest="speed_of_sound", type=float, metavar="M_S",
                   default=defaults.speed_of_sound, help="m/s (default: %(default)s)")
    g.add_argument("--method", dest="clustering_method", choices=METHODS,
                   default=defaults.clustering_method, help="clustering method (default: %(default)s)")
    g.add_argument("--bow-angle", type=float, metavar="GRADS", default=defaults.mount.bow_angle_grads,
                   help="device angle pointing at the bow, gradians (default: %(default)s)")
    g.add_argument("--counterclockwise", action="store_true",
                   help="device angles increase counter-clockwise seen from above")
    v = p.add_argument_group("vehicle")
    v.add_argument("--nav", nargs=3, type=float, metavar=("X", "Y", "HEADING"),
                   default=(0.0, 0.0, 0.0), help="fixed vehicle position (local m) and heading (deg) (default: %(default)s)")
    v.add_argument("--origin", nargs=2, type=float, metavar=("LAT", "LON"), default=None,
                   help="mission origin, for cluster latitudes and longitudes")
    o = p.add_argument_group("output")
    o.add_argument("--no-images", action="store_true", help="write the CSV only")
    o.add_argument("--complete-only", action="store_true",
                   help="skip partial sweeps (the first, if it began mid-sector, and the last)")
    o.add_argument("-q", "--quiet", action="store_true", help="no progress bar or summary")
    return p


def label_colours(count: int) -> np.ndarray:
    """A distinct bright BGR colour per label 1..count (row 0, background, is black)."""
    hues = (np.arange(count + 1) * 0.618034 % 1.0 * 180).astype(np.uint8)
    hsv = np.stack([hues, np.full(count + 1, 220, np.uint8), np.full(count + 1, 255, np.uint8)],
                   axis=1)
    colours = cv2.cvtColor(hsv[None], cv2.COLOR_HSV2BGR)[0]
    colours[0] = 0
    return colours


def pictures(result: SweepResult) -> dict[str, np.ndarray]:
    """The step-by-step pictures of one sweep, BGR uint8, as written to PNG."""
    clustering = result.cluster_result
    palette = label_colours(clustering.num_clusters)
    intensity = cv2.applyColorMap(result.intensity_grid, cv2.COLORMAP_INFERNO)
    clusters = (intensity * 0.5).astype(np.uint8)
    mask = clustering.clusters > 0
    clusters[mask] = palette[clustering.clusters[mask]]
    for rank, found in enumerate(result.clusters, start=1):
        centre = (int(round(found.col)), int(round(found.row)))
        radius = max(2, int(round(found.radius_px)))
        cv2.circle(clusters, centre, radius, (255, 255, 255), 1, cv2.LINE_8)
        cv2.drawMarker(clusters, centre, (255, 255, 255), cv2.MARKER_CROSS, 6, 1)
        cv2.putText(clusters, str(rank), (centre[0] + radius + 2, centre[1] + 4),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    return {
        "input": intensity,
        "segmented": cv2.cvtColor(result.grid * np.uint8(255), cv2.COLOR_GRAY2BGR),
        "blocks": cv2.cvtColor(clustering.high_density_blocks * np.uint8(255), cv2.COLOR_GRAY2BGR),
        "regions": palette[clustering.cluster_regions],
        "clusters": clusters,
    }


def csv_rows(result: SweepResult, log_time: str) -> list[dict]:
    rows = []
    for rank, c in enumerate(result.clusters, start=1):
        rows.append({
            "scan_index": result.scan_index, "complete": int(result.complete), "log_time": log_time,
            "rank": rank, "x_m": f"{c.x_m:.3f}", "y_m": f"{c.y_m:.3f}",
            "lat": "" if c.lat is None else f"{c.lat:.8f}",
            "lon": "" if c.lon is None else f"{c.lon:.8f}",
            "radius_m": f"{c.radius_m:.3f}", "sonar_range_m": f"{c.sonar_range_m:.3f}",
            "device_angle": c.device_angle, "row": f"{c.row:.2f}", "col": f"{c.col:.2f}",
            "radius_px": f"{c.radius_px:.2f}", "range_m": f"{result.range_m:.3f}",
            "block_width_px": result.block_width_px,
        })
    return rows


def _config_from(args) -> DetectorConfig:
    return DetectorConfig(
        segmentation_threshold_percent=args.segmentation_threshold_percent,
        block_width_m=args.block_width_m,
        min_fill_percent=args.min_fill_percent,
        noise_range_m=args.noise_range_m,
        image_width_px=args.image_width_px,
        instrument_offset_x_m=args.instrument_offset_x_m,
        instrument_offset_y_m=args.instrument_offset_y_m,
        range_m=args.range_m,
        speed_of_sound=args.speed_of_sound,
        clustering_method=args.clustering_method,
        mount=SonarMount(args.bow_angle, clockwise=not args.counterclockwise),
    )


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from auvplume.ping360.log import LogFormatError, read_log
    from auvplume.ping360.messages import AUTO_DEVICE_DATA, DEVICE_DATA, MalformedPing, decode_ping

    def fail(text: str) -> int:
        print(f"auvplume detect: {text}", file=sys.stderr)
        return 2

    try:
        config = _config_from(args)
        detector = Detector(config, origin=tuple(args.origin) if args.origin else None)
        if args.sector:
            detector.set_sector(args.sector[0], args.sector[1], args.num_steps)
        else:
            detector.set_sector(None, None, args.num_steps)
    except ValueError as exc:
        return fail(str(exc))
    try:
        reader = read_log(args.log)
        records = list(reader)
    except (OSError, LogFormatError) as exc:
        return fail(f"cannot read {args.log}: {exc}")

    out = args.out if args.out is not None else Path(f"{args.log.stem}_detect")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return fail(f"cannot create {out}: {exc}")
    nav = NavState(*args.nav)
    sector = tuple(args.sector) + (args.num_steps,) if args.sector else None
    sweeps = clusters = bad_pings = 0
    csv_path = out / "clusters.csv"
    with open(csv_path, "w", newline="") as f:
        writer = csv.DictWriter(f, CSV_FIELDS)
        writer.writeheader()

        def emit(sweep, log_time):
            nonlocal sweeps, clusters
            if sweep is None or (args.complete_only and not sweep.complete):
                return
            result = detector.process(sweep)
            sweeps += 1
            clusters += len(result.clusters)
            writer.writerows(csv_rows(result, log_time))
            if not args.no_images:
                for name, image in pictures(result).items():
                    cv2.imwrite(str(out / f"sweep_{result.scan_index:04d}_{name}.png"), image)

        log_time = ""
        progress = tqdm(records, unit="frame", desc=args.log.name, disable=args.quiet,
                        file=sys.stderr)
        for record in progress:
            if record.message_id not in (DEVICE_DATA, AUTO_DEVICE_DATA):
                continue
            log_time = record.timestamp
            try:
                ping = decode_ping(record.frame)
            except MalformedPing as exc:
                if "no echo data" not in str(exc):
                    bad_pings += 1
                    progress.write(f"skipped a ping at {log_time}: {exc}", file=sys.stderr)
                continue
            if not args.sector and ping.message_id == AUTO_DEVICE_DATA and ping.num_steps:
                wanted = (ping.start_angle % 400, ping.stop_angle % 400, ping.num_steps)
                if wanted != sector:
                    sector = wanted
                    detector.set_sector(*wanted)
            try:
                sweep = detector.add_ping(ping, nav)
            except ValueError as exc:
                bad_pings += 1
                progress.write(f"skipped a ping at {log_time}: {exc}", file=sys.stderr)
                continue
            emit(sweep, log_time)
        emit(detector.flush(), log_time)
    if not args.quiet:
        print(f"{sweeps} sweeps, {clusters} clusters -> {csv_path}"
              + ("" if args.no_images else f" and {sweeps * len(PICTURES)} PNGs in {out}"))
        if bad_pings or reader.bad_frames:
            print(f"skipped {bad_pings} bad pings and {reader.bad_frames} bad frames")
    return 0


if __name__ == "__main__":
    sys.exit(main())
