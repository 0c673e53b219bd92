"""``auvplume detect``: run the plume detector over a recorded Ping360 log or a mission log.

``auvplume detect LOG.bin`` reads a Ping Viewer ``.bin`` log or a plain stream of ping frames;
the vehicle is taken as still (``--nav``), as on a bench or in a pool. ``auvplume detect --alog
mission.alog`` takes the pings (``SONAR_PING_DATA``, binaries from the ``.blog``), the sonar
settings and the vehicle's ``NAV_X``/``NAV_Y``/``NAV_HEADING`` from a pLogger log, exactly as
pPlumeDetector takes them from its mail. Both run :class:`~auvplume.detection.pipeline.SweepPipeline`
(pPlumeDetector's own) and write pPlumeDetector's products (:mod:`auvplume.detection.products`):
per-sweep pictures, ``cluster_centers.csv``, the track picture and ``confirmed_plumes.csv``
(the plumes seen in N of the last M sweeps, :mod:`auvplume.detection.tracking`).

Example::

    auvplume detect SampleTylerData.bin --sector 150 250 --block-width 0.25 --noise-range 0.5 \\
        --offset-x 0 --out tyler
    auvplume detect --alog plume_sim.alog --origin 71.37635 -70.07686 --out mission
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tqdm import tqdm

from auvplume.detection.detector import DetectorConfig
from auvplume.detection.geometry import SonarMount
from auvplume.detection.pipeline import SONAR_PREFIX, SweepPipeline, run_log
from auvplume.detection.products import ProductWriter, Track, cluster_records
from auvplume.detection.sweep import SweepTracker
from auvplume.detection.tracking import TrackerConfig
from auvplume.moos.interface import add_options



# auvplume detect's option -> (DetectorConfig field, metavar): defaults, bounds and help
DETECTOR_OPTIONS = {
    "--threshold": ("segmentation_threshold_percent", "PCT"), "--block-width": ("block_width_m", "M"),
    "--min-fill": ("min_fill_percent", "PCT"), "--noise-range": ("noise_range_m", "M"),
    "--image-width": ("image_width_px", "PX"), "--offset-x": ("instrument_offset_x_m", "M"),
    "--offset-y": ("instrument_offset_y_m", "M"), "--range": ("range_m", "M"),
    "--speed-of-sound": ("speed_of_sound", "M_S"), "--method": ("clustering_method", "")}


class InputError(Exception):
    """The log cannot be read."""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="auvplume detect",
        description="Run the plume detector (thesis ch. 3) over a recorded Ping360 log and save "
                    "per-sweep pictures and a CSV of the clusters.",
    )
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("log", type=Path, nargs="?", help="Ping Viewer .bin log, or a file of raw ping frames")
    source.add_argument("--alog", type=Path, metavar="LOG.alog",
                        help="a pLogger mission log: pings, sonar settings and nav as pPlumeDetector gets them")
    p.add_argument("-o", "--out", type=Path, default=None,
                   help="output directory (default: ./<log name>_detect)")
    p.add_argument("--sonar-prefix", default=SONAR_PREFIX, metavar="PREFIX",
                   help="with --alog: prefix of the sonar variables, as pPlumeDetector's sonar_prefix "
                        "(default: %(default)s; '' for none)")
    p.add_argument("--sector", nargs=2, type=int, metavar=("START", "STOP"), default=None,
                   help="sector limits, device gradians clockwise from START to STOP (default: "
                        "from 2301 pings, else sweeps end where the head turns; with --alog: the "
                        "log's [PREFIX_]START/STOP_ANGLE_GRADS)")
    p.add_argument("--num-steps", type=int, default=1, metavar="N",
                   help="gradians between pings (default: %(default)s)")
    g = p.add_argument_group("detector parameters (thesis Table 3.1)")
    add_options(g, DetectorConfig, DETECTOR_OPTIONS)
    g.add_argument("--keep-extended", action="store_true",
                   help="keep clusters that are extended returns (seabed, surface, walls, "
                        "ring-down), as the thesis' Algorithm 1 does")
    add_options(g, SonarMount, {"--bow-angle": ("bow_angle_grads", "GRADS")})
    g.add_argument("--counterclockwise", action="store_true",
                   help="device angles increase counter-clockwise seen from above")
    tracking = TrackerConfig()
    c = p.add_argument_group("cross-sweep confirmation")
    c.add_argument("--confirm", nargs=2, type=int, metavar=("N", "M"),
                   default=(tracking.confirm_hits, tracking.window),
                   help="a plume is confirmed once seen in N of the last M sweeps (default: %(default)s)")
    c.add_argument("--gate", type=float, metavar="M", default=tracking.gate_m,
                   help="a cluster joins a plume seen before within this distance, m, plus "
                        f"{tracking.gate_radius_fraction:g} x its radius and {tracking.gate_range_fraction:g} x "
                        "its range (default: %(default)s)")
    v = p.add_argument_group("vehicle")
    v.add_argument("--nav", nargs=3, type=float, metavar=("X", "Y", "HEADING"),
                   default=(0.0, 0.0, 0.0), help="for a .bin log: fixed vehicle position (local m) and "
                                                 "heading (deg) (default: %(default)s)")
    v.add_argument("--origin", nargs=2, type=float, metavar=("LAT", "LON"), default=None,
                   help="mission origin, for cluster latitudes and longitudes")
    o = p.add_argument_group("output")
    o.add_argument("--no-images", action="store_true",
                   help="no per-sweep pictures: the CSV and the track picture only")
    o.add_argument("--complete-only", action="store_true",
                   help="skip partial sweeps (the first, if it began mid-sector, and the last)")
    o.add_argument("-q", "--quiet", action="store_true", help="no progress bar or summary")
    return p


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
        reject_extended=not args.keep_extended,
        mount=SonarMount(args.bow_angle_grads, clockwise=not args.counterclockwise),
    )


def _bin_sweeps(args, pipeline: SweepPipeline, progress_write):
    """A Ping Viewer log through the pipeline: (finished sweep, its time in log seconds) pairs."""
    from auvplume.ping360.log import LogFormatError, read_log
    from auvplume.ping360.messages import AUTO_DEVICE_DATA, DEVICE_DATA, EmptyPing, MalformedPing, decode_ping

    try:
        reader = read_log(args.log)
        records = list(reader)
    except (OSError, LogFormatError) as exc:
        raise InputError(f"cannot read {args.log}: {exc}") from None
    pipeline.hold_still(*args.nav)
    pipeline.set_sonar("TRANSMIT_ENABLE", 1)
    seconds = []  # a ping's log time, by its stamp: pings are stamped 0, 1, 2... in log order
    counts = {"bad": 0}

    def with_time(finished):
        return [(f, seconds[int(f.time)]) for f in finished]

    for record in tqdm(records, unit="frame", desc=args.log.name, disable=args.quiet, file=sys.stderr):
        if record.message_id not in (DEVICE_DATA, AUTO_DEVICE_DATA):
            continue
        try:
            ping = decode_ping(record.frame)
            pipeline.add_ping(ping, len(seconds))
        except EmptyPing:
            continue
        except (MalformedPing, ValueError) as exc:
            counts["bad"] += 1
            progress_write(f"skipped a ping at {record.timestamp}: {exc}")
            continue
        seconds.append(record.seconds)
        yield from with_time(pipeline.poll())
    yield from with_time(pipeline.flush(partial=True))
    if counts["bad"] or reader.bad_frames:
        progress_write(f"skipped {counts['bad']} bad pings and {reader.bad_frames} bad frames")


def _alog_sweeps(args, pipeline: SweepPipeline, progress_write, track: Track):
    """A mission log through the pipeline, as pPlumeDetector's mail: (finished sweep, time) pairs."""
    from auvplume.moos.alog import read_alog
    from auvplume.moos.mail import sonar_prefix

    try:
        log = read_alog(args.alog)
    except OSError as exc:
        raise InputError(f"cannot read {args.alog}: {exc.strerror or exc}") from None
    entries = log.sorted_entries()
    prefix = sonar_prefix(args.sonar_prefix)
    if not any(e.name == prefix + "PING_DATA" for e in entries):
        progress_write(f"{args.alog} holds no {prefix}PING_DATA")
    nav = {}
    for entry in entries:  # the track, as pPlumeDetector draws it
        if entry.name in ("NAV_X", "NAV_Y") and entry.is_double:
            nav[entry.name] = entry.value
            if len(nav) == 2:
                track.add(nav["NAV_X"], nav["NAV_Y"])

    def bad(entry, exc):
        progress_write(f"skipped {entry.name} at {entry.time:.3f}: {exc}")

    progress = tqdm(entries, unit="entry", desc=args.alog.name, disable=args.quiet, file=sys.stderr)
    for finished in run_log(pipeline, progress, prefix, on_bad_entry=bad):
        yield finished, finished.time


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)

    def fail(text: str) -> int:
        print(f"auvplume detect: {text}", file=sys.stderr)
        return 2

    try:
        confirmation = TrackerConfig(confirm_hits=args.confirm[0], window=args.confirm[1], gate_m=args.gate)
        pipeline = SweepPipeline(_config_from(args), origin=tuple(args.origin) if args.origin else None,
                                 confirmation=confirmation)
        SweepTracker(*(args.sector or (None, None)), num_steps=args.num_steps)  # says what is wrong
        if args.sector:
            pipeline.set_sector(*args.sector, steps=args.num_steps)
        else:
            pipeline.set_sector(steps=args.num_steps)
    except ValueError as exc:
        return fail(str(exc))
    source = args.log if args.log is not None else args.alog
    out = args.out if args.out is not None else Path(f"{source.stem}_detect")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return fail(f"cannot create {out}: {exc}")
    writer = ProductWriter(out, save_images=not args.no_images)
    records, track, sweeps = [], Track(), 0
    write = lambda text: tqdm.write(text, file=sys.stderr)
    sweeps_of = (_bin_sweeps(args, pipeline, write) if args.log is not None
                 else _alog_sweeps(args, pipeline, write, track))
    try:
        for finished, log_time in sweeps_of:
            if args.complete_only and not finished.sweep.complete:
                continue
            result = finished.process()
            pipeline.confirm(result)
            sweeps += 1
            records += cluster_records(finished, result, time=log_time)
            writer.save_sweep(finished, result)
    except (InputError, ValueError) as exc:
        return fail(str(exc))
    csv_path = writer.write_csv(records)
    confirmed = pipeline.tracker.confirmed
    writer.write_confirmed_csv(confirmed)
    if args.log is not None:
        track.add(*args.nav[:2])
    writer.write_track_picture(track.points(), records)
    if not args.quiet:
        print(f"{sweeps} sweeps, {len(records)} clusters -> {csv_path}"
              + ("" if args.no_images else f" and per-sweep pictures in {out}"))
        print(f"{len(confirmed)} plumes confirmed in {args.confirm[0]} of {args.confirm[1]} sweeps -> "
              f"{writer.confirmed_path}")
        for plume in confirmed:
            print(f"  ({plume.x:.2f}, {plume.y:.2f}) radius {plume.radius:.2f} m, {plume.sightings} "
                  f"sightings, ± {plume.uncertainty_m:.2f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
