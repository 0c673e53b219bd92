"""Ping360 data out of a Ping Viewer ``.bin`` log or a mission ``.alog``: CSV, NumPy ``.npz`` or netCDF.

One row per ping: its time, the ping's own fields (angle, gain, transmit settings, sample
count), its range, and its echo samples; from an ``.alog`` also the vehicle's nav interpolated
at the ping's time (what Ping Viewer's users ask for alongside the pings). ``SCHEMA`` is the one
description of the columns: the CSV header, the ``.npz`` arrays, the netCDF variables and
``auvplume ping360 export --schema`` all come from it.

Memory stays bounded: a log is read twice (first to count the pings and the widest beam, so
every format knows its shape before it writes), and rows are written in blocks of
``BLOCK_PINGS``. An ``.alog`` is streamed (``auvplume.moos.alog.ALogStream``: a line, and a
``.blog`` payload, at a time): its rows come in the log's order, which pLogger writes in time
order, and the nav at a ping needs the fix after it, so a ping waits in a look-ahead window
(``NavAtPings``) until every nav variable has a fix at or after its time, at most
``BLOCK_PINGS`` pings; the nav equals interpolating over the whole log's fixes unless a nav
variable falls silent for longer than that (then NaN there). benchmarks/ping360_export.py: a
mission log of 5,050 or of 20,200 pings (94 MB with its ``.blog``) exports at about 1,000-1,500
pings/s in the same peak memory, 7.2 MiB for CSV, where ``read_alog`` holds 93 and 371 MiB.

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
import bisect
import csv
import math
import sys
import tempfile
import zipfile
from collections import deque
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


class NavAtPings:
    """The nav linearly interpolated at each ping in one pass over a log in time order, holding
    only a window: each column keeps its fixes from the last one at or before the oldest waiting
    ping on (at most ``lookahead`` of them), and a ping waits until every column has a fix at or
    after its time, or until ``lookahead`` pings wait behind it (a column silent for that long
    gives NaN there, as outside the nav). The heading goes the short way round.

    ``fix()``, ``ping()`` and ``close()`` give the pings that are ready: (ping, nav by column)."""

    def __init__(self, columns, lookahead: int = BLOCK_PINGS):
        self.lookahead = lookahead
        self.fixes: dict[str, tuple[list[float], list[float]]] = {c: ([], []) for c in columns}
        self.waiting: deque[tuple[float, object]] = deque()
        self.last_ping = -math.inf

    def fix(self, column: str, time_s: float, value: float) -> Iterator[tuple[object, dict[str, float]]]:
        times, values = self.fixes[column]
        at = bisect.bisect_right(times, time_s)   # a fix logged out of order goes in its place
        times.insert(at, time_s)
        values.insert(at, value)
        if len(times) > self.lookahead:
            del times[0], values[0]
        return self._ready()

    def ping(self, time_s: float, ping) -> Iterator[tuple[object, dict[str, float]]]:
        self.waiting.append((time_s, ping))
        return self._ready()

    def close(self) -> Iterator[tuple[object, dict[str, float]]]:
        """The pings still waiting: the log has no more nav."""
        return self._ready(final=True)

    def _ready(self, final: bool = False):
        while self.waiting:
            time_s, ping = self.waiting[0]
            if not final and len(self.waiting) <= self.lookahead and \
                    any(not times or times[-1] < time_s for times, _ in self.fixes.values()):
                return
            self.waiting.popleft()
            self.last_ping = max(self.last_ping, time_s)
            yield ping, {column: self._at(column, time_s) for column in self.fixes}
            oldest = self.waiting[0][0] if self.waiting else self.last_ping
            for times, values in self.fixes.values():
                before = bisect.bisect_right(times, oldest) - 1
                if before > 0:
                    del times[:before], values[:before]

    def _at(self, column: str, time_s: float) -> float:
        times, values = self.fixes[column]
        j = bisect.bisect_right(times, time_s) - 1
        if j < 0 or (j + 1 == len(times) and times[j] != time_s):
            return math.nan
        if times[j] == time_s:
            value = values[j]
        else:
            step = values[j + 1] - values[j]
            if column == "nav_heading" and abs(step) > 180.0:
                step = (step + 180.0) % 360.0 - 180.0
            value = step / (times[j + 1] - times[j]) * (time_s - times[j]) + values[j]
        return value % 360.0 if column == "nav_heading" else value


class AlogSource:
    """The ``[PREFIX_]PING_DATA`` entries of a mission log, with the nav interpolated at each.

    The log is streamed twice (``ALogStream``): once on opening to count the pings, find the
    widest beam and the nav variables it has (and report what is malformed), then by ``rows()``
    with the nav interpolated in a bounded window (``NavAtPings``)."""

    has_nav = True

    def __init__(self, path: Path, prefix: str | None, speed_of_sound: float):
        from auvplume.moos.mission import ConfigError, MissionFile
        from auvplume.report.dive import mission_beside

        self.path = Path(path)
        self.prefix = prefix
        self.speed_of_sound = speed_of_sound
        self.time_warp = 1.0
        mission = mission_beside(self.path)
        if mission is not None:
            try:
                self.time_warp = MissionFile.load(mission).time_warp or 1.0
            except (OSError, ConfigError) as exc:
                _report(mission, f"cannot read the mission's MOOSTimeWarp (taken as 1): {exc}")
        self.count = self.max_samples = self.skipped = 0
        self.nav_columns: set[str] = set()
        stream = self._stream(report=True)
        for item in self._items(stream, report=True):
            if item[0] == "ping":
                self.count += 1
                self.max_samples = max(self.max_samples, item[3].number_of_samples)
            else:
                self.nav_columns.add(item[1])
        self.epoch = stream.header.logstart   # time_s + epoch is MOOS time: the wall clock times the time warp

    def _stream(self, report: bool):
        from auvplume.moos.alog import ALogStream

        nav = set(NAV_VARIABLES.values())
        return ALogStream(self.path, report=report, names=lambda name: name in nav or name.endswith(
            (PING_SUFFIX, SPEED_SUFFIX)))

    def _items(self, stream, report: bool) -> Iterator[tuple]:
        """("nav", column, time, value) and ("ping", time, speed of sound, Ping) in log order."""
        by_name = {variable: column for column, variable in NAV_VARIABLES.items()}
        speeds: dict[str, float] = {}
        for entry in stream:
            name, value = entry.name, entry.value
            if name in by_name and isinstance(value, float) and math.isfinite(value):
                yield "nav", by_name[name], entry.time, value
            elif name.endswith(SPEED_SUFFIX) and isinstance(value, float) and 1000 < value < 2000:
                speeds[name[:-len(SPEED_SUFFIX)]] = value
            elif name.endswith(PING_SUFFIX) and isinstance(value, bytes):
                ping_prefix = name[:-len(PING_SUFFIX)]
                if self.prefix is not None and ping_prefix.rstrip("_") != self.prefix.rstrip("_"):
                    continue
                try:
                    ping = decode_ping(value)
                except MalformedPing as exc:
                    if report:
                        self.skipped += 1
                        _report(self.path, f"line {entry.lineno}: skipped {name}: {exc}")
                    continue
                yield "ping", entry.time, speeds.get(ping_prefix, self.speed_of_sound), ping

    def rows(self) -> Iterator[tuple[float, float, Ping, dict[str, float]]]:
        """(time_s, speed of sound, ping, nav columns) in log order; NaN for a nav variable the
        log does not have."""
        nav = NavAtPings(sorted(self.nav_columns))
        absent = {column: math.nan for column in NAV_VARIABLES if column not in self.nav_columns}

        def rows_of(ready):
            for (time_s, speed, ping), values in ready:
                yield time_s, speed, ping, {**absent, **values}

        for item in self._items(self._stream(report=False), report=False):
            if item[0] == "nav":
                yield from rows_of(nav.fix(*item[1:]))
            else:
                yield from rows_of(nav.ping(item[1], item[1:]))
        yield from rows_of(nav.close())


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
