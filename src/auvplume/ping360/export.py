"""Ping360 data out of a Ping Viewer ``.bin`` log or a mission ``.alog``: CSV, NumPy ``.npz`` or netCDF.

One row per ping: its time, the ping's own fields (angle, gain, transmit settings, sample
count), its range, and its echo samples; from an ``.alog`` also the vehicle's nav interpolated
at the ping's time (what Ping Viewer's users ask for alongside the pings). ``SCHEMA`` is the one
description of the columns: the CSV header, the ``.npz`` arrays, the netCDF variables and
``auvplume ping360 export --schema`` all come from it.

Memory stays bounded: a ``.bin`` log is read twice (first to count the pings and the widest
beam, so every format knows its shape before it writes), and rows are written in blocks of
``BLOCK_PINGS``. An ``.alog`` is read by ``auvplume.moos.alog.read_alog``, which holds the log
(its pings come from the ``.blog``); the writing is the same.

The netCDF file follows the ICES SONAR-netCDF4 (1.0) layout where it fits: a ``Sonar/Beam_group1``
group with an unlimited ``ping_time`` dimension, ``backscatter_r``, ``sample_interval``,
``transmit_duration_nominal``, ``transmit_frequency_start/_stop``, and the nav in ``Platform``.
Where it does not: the Ping360 has one beam per ping, so there is no ``beam`` dimension; the
samples are the device's raw 0..255 echo strengths in a fixed ``range_sample`` dimension
(padded with 0, ``sample_count`` says how many are real) rather than a calibrated variable-length
float; ``ping_time`` is float64 seconds (since 1970 from an ``.alog`` with LOGSTART, divided by the
MOOSTimeWarp of the log's mission copy, else since the log's start) rather than uint64 nanoseconds; and the head angle is kept as the device's
gradians and degrees, not as a beam rotation.
"""
from __future__ import annotations

import argparse
import csv
import math
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Union

import numpy as np

from . import log as pvlog
from .messages import PING_IDS, EmptyPing, MalformedPing, Ping, decode_ping
from .units import TICK_SECONDS

PROG = "auvplume ping360 export"
BLOCK_PINGS = 2048          # rows written at a time (bounds memory with any log length)
DEFAULT_SPEED_OF_SOUND = 1500.0
NO_VALUE = -1               # a 2301-only field of a 2300 ping
PING_SUFFIX = "PING_DATA"
SPEED_SUFFIX = "SPEED_OF_SOUND"


@dataclass(frozen=True)
class Column:
    name: str
    dtype: str
    units: str
    description: str


SCHEMA: tuple[Column, ...] = (
    Column("time_s", "f8", "s", "the ping's time: from an .alog seconds since LOGSTART (as the log "
           "writes it), from a .bin the record's Ping Viewer clock (hh:mm:ss.zzz since the log began)"),
    Column("message_id", "i4", "1", "2300 device_data or 2301 auto_device_data"),
    Column("mode", "i4", "1", "the ping's mode field (1 for the Ping360)"),
    Column("gain_setting", "i4", "1", "0 low, 1 normal, 2 high"),
    Column("angle_grads", "i4", "grad", "device (head) angle, gradians 0..399"),
    Column("angle_deg", "f8", "degree", "device angle in degrees (0.9 per gradian)"),
    Column("transmit_duration_us", "i4", "us", "transmit duration"),
    Column("sample_period_ticks", "i4", "25 ns", "sample period in 25 ns ticks"),
    Column("transmit_frequency_khz", "i4", "kHz", "transmit frequency"),
    Column("number_of_samples", "i4", "1", "samples in this ping (the first this many sample columns)"),
    Column("speed_of_sound", "f8", "m/s", "speed of sound the range is computed with"),
    Column("range_m", "f8", "m", "range of the last sample: c * sample_period * 25 ns * N / 2"),
    Column("start_angle", "i4", "grad", "2301 only: auto-transmit sector start (-1 for 2300)"),
    Column("stop_angle", "i4", "grad", "2301 only: auto-transmit sector stop (-1 for 2300)"),
    Column("num_steps", "i4", "grad", "2301 only: gradians between pings (-1 for 2300)"),
    Column("delay", "i4", "ms", "2301 only: delay between pings (-1 for 2300)"),
)
NAV_SCHEMA: tuple[Column, ...] = (
    Column("nav_x", "f8", "m", "vehicle easting in the local frame (NAV_X), linear between fixes; "
           "NaN outside the nav"),
    Column("nav_y", "f8", "m", "vehicle northing in the local frame (NAV_Y)"),
    Column("nav_heading", "f8", "degree", "vehicle heading, degrees true (NAV_HEADING), interpolated "
           "the short way round"),
    Column("nav_depth", "f8", "m", "vehicle depth (NAV_DEPTH)"),
    Column("nav_lat", "f8", "degree_north", "vehicle latitude (NAV_LAT)"),
    Column("nav_long", "f8", "degree_east", "vehicle longitude (NAV_LONG)"),
)
NAV_VARIABLES = {"nav_x": "NAV_X", "nav_y": "NAV_Y", "nav_heading": "NAV_HEADING",
                 "nav_depth": "NAV_DEPTH", "nav_lat": "NAV_LAT", "nav_long": "NAV_LONG"}
SAMPLES = Column("samples", "u1", "1", "echo strength of each sample, 0..255, padded with 0 past "
                 "number_of_samples (CSV: columns s0..s<N-1>)")
FORMATS = ("csv", "npz", "netcdf")


class ExportError(ValueError):
    """The input cannot be exported (says why)."""


def _report(path: Path, message: str) -> None:
    print(f"{PROG}: {path}: {message}", file=sys.stderr)


class BinSource:
    """A Ping Viewer log or a plain stream of frames (no nav). Reading it once on opening counts
    its pings and finds the widest beam; ``rows()`` reads it again."""

    has_nav = False
    epoch = None                      # the log's clock has no date
    time_warp = 1.0

    def __init__(self, path: Path, speed_of_sound: float):
        self.path = Path(path)
        self.speed_of_sound = speed_of_sound
        self.count = self.max_samples = self.skipped = 0
        for _, ping in self._pings():
            self.count += 1
            self.max_samples = max(self.max_samples, ping.number_of_samples)

    def _pings(self) -> Iterator[tuple[float, Ping]]:
        self.skipped = 0
        for record in pvlog.read_log(self.path):
            if record.message_id not in PING_IDS:
                continue
            try:
                ping = decode_ping(record.frame)
            except EmptyPing:
                continue                   # the reply to a transmit=0 command: no echo
            except MalformedPing as exc:
                self.skipped += 1
                _report(self.path, f"skipped a ping: {exc}")
                continue
            seconds = record.seconds
            yield (math.nan if seconds is None else seconds), ping

    def rows(self) -> Iterator[tuple[float, float, Ping, dict[str, float]]]:
        """(time_s, speed of sound, ping, nav columns) in log order."""
        for seconds, ping in self._pings():
            yield seconds, self.speed_of_sound, ping, {}


class AlogSource:
    """The ``[PREFIX_]PING_DATA`` entries of a mission log, with the nav interpolated at each."""

    has_nav = True

    def __init__(self, path: Path, prefix: str | None, speed_of_sound: float):
        from auvplume.moos.alog import read_alog

        from auvplume.moos.mission import ConfigError, MissionFile
        from auvplume.report.dive import mission_beside

        self.path = Path(path)
        log = read_alog(self.path)
        self.epoch = log.logstart     # time_s + epoch is MOOS time: the wall clock times the time warp
        self.time_warp = 1.0
        mission = mission_beside(self.path)
        if mission is not None:
            try:
                self.time_warp = MissionFile.load(mission).time_warp or 1.0
            except (OSError, ConfigError) as exc:
                _report(mission, f"cannot read the mission's MOOSTimeWarp (taken as 1): {exc}")
        self.pings: list[tuple[float, float, Ping]] = []
        nav: dict[str, list[tuple[float, float]]] = {column: [] for column in NAV_VARIABLES}
        by_name = {variable: column for column, variable in NAV_VARIABLES.items()}
        speeds: dict[str, float] = {}
        self.skipped = 0
        for entry in log.sorted_entries():
            name = entry.name
            if name in by_name and isinstance(entry.value, float) and math.isfinite(entry.value):
                nav[by_name[name]].append((entry.time, entry.value))
            elif name.endswith(SPEED_SUFFIX) and isinstance(entry.value, float) and 1000 < entry.value < 2000:
                speeds[name[:-len(SPEED_SUFFIX)]] = entry.value
            elif name.endswith(PING_SUFFIX) and isinstance(entry.value, bytes):
                ping_prefix = name[:-len(PING_SUFFIX)]
                if prefix is not None and ping_prefix.rstrip("_") != prefix.rstrip("_"):
                    continue
                try:
                    ping = decode_ping(entry.value)
                except MalformedPing as exc:
                    self.skipped += 1
                    _report(self.path, f"line {entry.lineno}: skipped {name}: {exc}")
                    continue
                self.pings.append((entry.time, speeds.get(ping_prefix, speed_of_sound), ping))
        self.nav = {column: np.array(series, dtype=float).reshape(-1, 2) for column, series in nav.items()}
        self.count = len(self.pings)
        self.max_samples = max((ping.number_of_samples for _, _, ping in self.pings), default=0)

    def nav_at(self, times: np.ndarray) -> dict[str, np.ndarray]:
        """Each nav variable linearly interpolated at ``times`` (NaN outside its fixes)."""
        out = {}
        for column, series in self.nav.items():
            if len(series) == 0:
                out[column] = np.full(len(times), np.nan)
                continue
            t, v = series[:, 0], series[:, 1]
            if column == "nav_heading":
                v = np.unwrap(v, period=360.0)
            values = np.interp(times, t, v, left=np.nan, right=np.nan)
            out[column] = np.mod(values, 360.0) if column == "nav_heading" else values
        return out

    def rows(self) -> Iterator[tuple[float, float, Ping, dict[str, float]]]:
        for start in range(0, len(self.pings), BLOCK_PINGS):
            block = self.pings[start:start + BLOCK_PINGS]
            nav = self.nav_at(np.array([t for t, _, _ in block]))
            for i, (t, speed, ping) in enumerate(block):
                yield t, speed, ping, {column: float(values[i]) for column, values in nav.items()}


Source = Union[BinSource, AlogSource]


def open_source(path, *, prefix: str | None = None, speed_of_sound: float = DEFAULT_SPEED_OF_SOUND) -> Source:
    """A ``.alog`` (or ``.alog.gz``) is read as a mission log, anything else as a Ping360 log."""
    path = Path(path)
    if path.name.endswith((".alog", ".alog.gz")):
        return AlogSource(path, prefix, speed_of_sound)
    try:
        return BinSource(path, speed_of_sound)
    except pvlog.LogFormatError as exc:
        raise ExportError(str(exc)) from None


def columns(source: Source) -> tuple[Column, ...]:
    return SCHEMA + (NAV_SCHEMA if source.has_nav else ())


def _values(time_s: float, speed: float, ping: Ping, nav: dict[str, float]) -> dict[str, float | int]:
    """One row's scalar values, by column name."""
    def or_none(value):
        return NO_VALUE if value is None else value

    return {"time_s": time_s, "message_id": ping.message_id, "mode": ping.mode,
            "gain_setting": ping.gain_setting, "angle_grads": ping.angle, "angle_deg": ping.angle_degrees,
            "transmit_duration_us": ping.transmit_duration, "sample_period_ticks": ping.sample_period,
            "transmit_frequency_khz": ping.transmit_frequency, "number_of_samples": ping.number_of_samples,
            "speed_of_sound": speed, "range_m": ping.range_m(speed),
            "start_angle": or_none(ping.start_angle), "stop_angle": or_none(ping.stop_angle),
            "num_steps": or_none(ping.num_steps), "delay": or_none(ping.delay), **nav}


def _blocks(source: Source, progress) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """(scalar record array, samples (n, max_samples) uint8) for each block of rows."""
    cols = columns(source)
    dtype = np.dtype([(c.name, c.dtype) for c in cols])
    width = max(source.max_samples, 1)
    rows: list[tuple] = []
    samples = np.zeros((BLOCK_PINGS, width), np.uint8)
    for time_s, speed, ping, nav in source.rows():
        values = _values(time_s, speed, ping, nav)
        samples[len(rows), :ping.number_of_samples] = ping.data
        samples[len(rows), ping.number_of_samples:] = 0
        rows.append(tuple(values[c.name] for c in cols))
        if len(rows) == BLOCK_PINGS:
            yield np.array(rows, dtype), samples
            progress.update(len(rows))
            rows = []
            samples = np.zeros((BLOCK_PINGS, width), np.uint8)
    if rows:
        yield np.array(rows, dtype), samples[:len(rows)]
        progress.update(len(rows))


# ------------------------------------------------------------------------------- writers


def write_csv(source: Source, out: Path, progress) -> None:
    cols = columns(source)
    with open(out, "w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow([c.name for c in cols] + [f"s{i}" for i in range(source.max_samples)])
        for table, samples in _blocks(source, progress):
            for row, beam in zip(table.tolist(), samples):
                writer.writerow([_csv_value(v) for v in row] + beam.tolist())


def _csv_value(value) -> str:
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    return str(value)


def write_npz(source: Source, out: Path, progress) -> None:
    """An ``.npz`` (``np.load`` reads it): one array per column and ``samples`` (pings, samples),
    streamed into the zip member by member through a temporary file for the columns."""
    cols = columns(source)
    dtype = np.dtype([(c.name, c.dtype) for c in cols])
    width = max(source.max_samples, 1)
    with tempfile.TemporaryDirectory() as tmp, \
            zipfile.ZipFile(out, "w", compression=zipfile.ZIP_DEFLATED, allowZip64=True) as archive:
        table = np.lib.format.open_memmap(Path(tmp) / "table.npy", "w+", dtype, (source.count,))
        with archive.open("samples.npy", "w", force_zip64=True) as member:
            np.lib.format.write_array_header_2_0(member, {"descr": "|u1", "fortran_order": False,
                                                          "shape": (source.count, width)})
            done = 0
            for block, samples in _blocks(source, progress):
                table[done:done + len(block)] = block
                member.write(np.ascontiguousarray(samples).tobytes())
                done += len(block)
        if done != source.count:
            raise ExportError(f"{source.path} changed while it was read ({done} pings, {source.count} counted)")
        table.flush()
        for column in cols:
            with archive.open(f"{column.name}.npy", "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.ascontiguousarray(table[column.name]))
        schema = np.array([f"{c.name}\t{c.units}\t{c.description}" for c in cols + (SAMPLES,)])
        with archive.open("schema.npy", "w") as member:
            np.lib.format.write_array(member, schema)
        del table


def write_netcdf(source: Source, out: Path, progress) -> None:
    try:
        import netCDF4
    except ImportError:
        raise ExportError("--netcdf needs the netCDF4 package: pip install 'auvplume[netcdf]'") from None
    cols = columns(source)
    nav_cols = {c.name for c in NAV_SCHEMA}
    with netCDF4.Dataset(out, "w", format="NETCDF4") as root:
        root.Conventions = "CF-1.7"
        root.sonar_convention_authority = "ICES"
        root.sonar_convention_name = "SONAR-netCDF4"
        root.sonar_convention_version = "1.0 (in its spirit: see auvplume.ping360.export)"
        root.title = f"Ping360 pings of {source.path.name}"
        root.source = str(source.path.name)
        sonar = root.createGroup("Sonar")
        sonar.sonar_manufacturer = "Blue Robotics"
        sonar.sonar_model = "Ping360"
        beam = sonar.createGroup("Beam_group1")
        beam.beam_mode = "single beam, mechanically scanned"
        beam.createDimension("ping_time", None)
        beam.createDimension("range_sample", max(source.max_samples, 1))
        ping_time = beam.createVariable("ping_time", "f8", ("ping_time",))
        ping_time.long_name = "time of the ping"
        ping_time.units = ("seconds since 1970-01-01 00:00:00Z" if source.epoch is not None
                           else "seconds since the start of the log")
        ping_time.axis = "T"
        spec = {  # SONAR-netCDF4 name: (our column, scale to SI, units)
            "sample_interval": ("sample_period_ticks", TICK_SECONDS, "s"),
            "transmit_duration_nominal": ("transmit_duration_us", 1e-6, "s"),
            "transmit_frequency_start": ("transmit_frequency_khz", 1e3, "Hz"),
            "transmit_frequency_stop": ("transmit_frequency_khz", 1e3, "Hz"),
        }
        for name, (_, _, units) in spec.items():
            beam.createVariable(name, "f8", ("ping_time",)).units = units
        platform = None
        if source.has_nav:
            platform = root.createGroup("Platform")
            platform.long_name = "the vehicle's nav interpolated at each ping (time1 = Sonar/Beam_group1/ping_time)"
            platform.createDimension("time1", None)
        variables = {}
        for c in cols:
            if c.name in nav_cols:
                var = platform.createVariable(c.name, c.dtype, ("time1",), fill_value=np.nan)
            else:
                var = beam.createVariable(c.name, c.dtype, ("ping_time",))
            var.units, var.long_name = c.units, c.description
            variables[c.name] = var
        backscatter = beam.createVariable("backscatter_r", "u1", ("ping_time", "range_sample"),
                                          zlib=True, complevel=4,
                                          chunksizes=(min(256, max(source.count, 1)), max(source.max_samples, 1)))
        backscatter.long_name = SAMPLES.description
        backscatter.units = "1"
        done = 0
        for block, samples in _blocks(source, progress):
            rows = slice(done, done + len(block))
            ping_time[rows] = (block["time_s"] + (source.epoch or 0.0)) / source.time_warp
            for name, (column, scale, _) in spec.items():
                beam[name][rows] = block[column] * scale
            for c in cols:
                variables[c.name][rows] = block[c.name]
            backscatter[rows, :] = samples
            done += len(block)


WRITERS = {"csv": write_csv, "npz": write_npz, "netcdf": write_netcdf}
SUFFIXES = {"csv": ".csv", "npz": ".npz", "netcdf": ".nc"}


class _NoProgress:
    def update(self, n: int) -> None:
        pass

    def close(self) -> None:
        pass


def export(source: Source, out: Path, fmt: str, show_progress: bool = False) -> None:
    """Write ``source`` as ``fmt`` (csv, npz or netcdf) to ``out``."""
    if show_progress:
        from tqdm import tqdm

        progress = tqdm(total=source.count, unit="ping", desc=out.name, file=sys.stderr)
    else:
        progress = _NoProgress()
    try:
        WRITERS[fmt](source, out, progress)
    finally:
        progress.close()


def schema_text(with_nav: bool = True) -> str:
    cols = SCHEMA + (NAV_SCHEMA if with_nav else ()) + (SAMPLES,)
    width = max(len(c.name) for c in cols)
    lines = [f"{'column':<{width}}  {'type':<4}  {'units':<12}  description"]
    lines += [f"{c.name:<{width}}  {c.dtype:<4}  {c.units:<12}  {c.description}" for c in cols]
    lines.append("nav_* columns only from an .alog.")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=PROG, description=(
        "Write the pings of a Ping Viewer .bin log (or a stream of frames) or of a mission .alog as "
        "CSV, NumPy .npz or netCDF: one row per ping (time, angle, gain, range, samples...), and from "
        "an .alog the vehicle's nav interpolated at each ping. --schema prints the columns."))
    parser.add_argument("log", nargs="?", type=Path, help="LOG.bin or LOG.alog")
    for fmt in FORMATS:
        parser.add_argument(f"--{fmt}", metavar="OUT", nargs="?", const="", type=str,
                            help=f"write {fmt} (to OUT, default: the log's name with {SUFFIXES[fmt]})")
    parser.add_argument("--prefix", help="from an .alog, only the sonar with this variable prefix (e.g. SONAR)")
    parser.add_argument("--speed-of-sound", type=float, default=DEFAULT_SPEED_OF_SOUND, metavar="C",
                        help="m/s for range_m (default %(default)g; an .alog's [PREFIX_]SPEED_OF_SOUND wins)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    parser.add_argument("--schema", action="store_true", help="print the columns and exit")
    args = parser.parse_args(argv)
    if args.schema:
        print(schema_text())
        return 0
    chosen = [fmt for fmt in FORMATS if getattr(args, fmt) is not None]
    if args.log is None or not chosen:
        parser.error("give a log and at least one of --csv, --npz, --netcdf")
    if not 1000 < args.speed_of_sound < 2000:
        parser.error(f"--speed-of-sound {args.speed_of_sound:g} is not a speed of sound in water (1000..2000 m/s)")
    try:
        source = open_source(args.log, prefix=args.prefix, speed_of_sound=args.speed_of_sound)
        if not source.count:
            raise ExportError(f"{args.log} has no ping to export")
        for fmt in chosen:
            target = Path(getattr(args, fmt) or _default_name(args.log, fmt))
            export(source, target, fmt, show_progress=not args.no_progress)
            print(f"{PROG}: {source.count} pings -> {target}")
    except (OSError, ExportError) as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 1
    return 0


def _default_name(log: Path, fmt: str) -> Path:
    name = log.name.removesuffix(".gz")
    return log.with_name(Path(name).stem + SUFFIXES[fmt])


if __name__ == "__main__":
    sys.exit(main())
