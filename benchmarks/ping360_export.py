"""``auvplume ping360 export`` on the largest shared recording: throughput and peak memory.

Baseline, in the same process: reading and decoding the recording's pings (``iter_pings``),
which every export must do. Printed for each format: pings per second, the ratio to the
baseline, and the peak Python memory (tracemalloc) while exporting. Then the same recording
written out N times over into long Ping Viewer logs: a peak memory that stops growing with the
log's length (past one block of rows) is the bounded-memory claim.

Then the same for a mission ``.alog`` (streamed by ``ALogStream``): the recording's frames spread
in time order over a real pLogger log (the shared MOOS-IvP ``ivpcheck`` log: 100 s, 20,094
entries, nav at 10 Hz) as ``SONAR_PING_DATA``, then that log N times over with its times shifted
by its length each time; beside each export, ``read_alog``'s peak (the whole log held, as the
export did before it streamed).

    python benchmarks/ping360_export.py [--repeat 10 40] [--rounds 3]
"""
from __future__ import annotations

import argparse
import tempfile
import time
import tracemalloc
from pathlib import Path

from auvplume.moos.alog import ALogWriter, read_alog
from auvplume.ping360 import export as px
from auvplume.ping360.log import LogWriter, format_timestamp, iter_pings, read_log
from auvplume.ping360.messages import PING_IDS, MalformedPing, decode_ping

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "ping360"
NAV_LOG = SHARED.parent / "moos-examples" / "alog" / "moosivp-ivpcheck-2011-warped" / "test.alog"


def largest_recording() -> Path:
    candidates = [p for p in SHARED.rglob("*") if p.suffix in (".bin", ".pingmsgs")]
    if not candidates:
        raise SystemExit(f"no Ping360 recording under {SHARED}")
    return max(candidates, key=lambda p: p.stat().st_size)


def seconds(work) -> float:
    started = time.perf_counter()
    work()
    return time.perf_counter() - started


def peak_mib(work) -> float:
    """Peak Python memory of one call (a separate, untimed run: tracemalloc slows allocation)."""
    tracemalloc.start()
    work()
    peak = tracemalloc.get_traced_memory()[1] / 2 ** 20
    tracemalloc.stop()
    return peak


def best(work, rounds: int) -> tuple[float, float]:
    """(best of ``rounds`` timed runs in seconds, peak MiB)."""
    return min(seconds(work) for _ in range(rounds)), peak_mib(work)


def repeated_log(source: Path, out: Path, times: int) -> int:
    """The recording's frames ``times`` over, with increasing timestamps; the frames written."""
    frames = [record.frame for record in read_log(source)]
    with LogWriter(out) as writer:
        for i in range(times * len(frames)):
            writer.write(frames[i % len(frames)], format_timestamp(0.05 * i))
    return times * len(frames)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, nargs="+", default=[10, 40],
                        help="copies of the recording in each long log (default: %(default)s)")
    parser.add_argument("--rounds", type=int, default=3, help="timed runs of each, the best is kept")
    args = parser.parse_args()
    recording = largest_recording()
    count = sum(1 for _ in iter_pings(recording))
    print(f"recording: {recording.name} ({recording.stat().st_size / 1e6:.2f} MB, {count} pings)")
    base_s, base_mb = best(lambda: sum(1 for _ in iter_pings(recording)), args.rounds)
    print(f"{'':<28}{'pings/s':>10}{'x baseline':>12}{'peak MiB':>10}")
    print(f"{'baseline: read + decode':<28}{count / base_s:>10.0f}{1.0:>12.2f}{base_mb:>10.1f}")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for fmt in px.FORMATS:
            out = tmp / f"out{px.SUFFIXES[fmt]}"
            took, peak = best(lambda: px.export(px.open_source(recording), out, fmt), args.rounds)
            print(f"{'export --' + fmt:<28}{count / took:>10.0f}{base_s / took:>12.2f}{peak:>10.1f}")
        for times in args.repeat:
            long_log = tmp / f"long{times}.bin"
            frames = repeated_log(recording, long_log, times)
            long_count = sum(1 for _ in iter_pings(long_log))
            print(f"\nthe recording {times} times over: {long_log.stat().st_size / 1e6:.1f} MB, "
                  f"{long_count} pings ({frames} frames)")
            for fmt in px.FORMATS:
                out = tmp / f"long{times}{px.SUFFIXES[fmt]}"
                took, peak = best(lambda: px.export(px.open_source(long_log), out, fmt), 1)
                print(f"{'export --' + fmt:<28}{long_count / took:>10.0f}{'':>12}{peak:>10.1f}"
                      f"   ({out.stat().st_size / 1e6:.1f} MB written)")
                out.unlink()
            long_log.unlink()
        if NAV_LOG.exists():
            alog_case(recording, tmp, args.repeat, args.rounds, base_s / count)


def mission_log(recording: Path, out: Path, times: int) -> int:
    """The recording's ping frames spread in time order over the real nav log, ``times`` over
    with the times shifted by the log's length each time (a ``.blog`` beside); the pings written."""
    nav_log = read_alog(NAV_LOG, report=False)
    frames = []
    for record in read_log(recording):
        if record.message_id in PING_IDS:
            try:
                decode_ping(record.frame)
            except MalformedPing:
                continue                      # the replies without echo data
            frames.append(record.frame)
    start, span = nav_log.entries[0].time, nav_log.entries[-1].time - nav_log.entries[0].time + 1.0
    with ALogWriter(out, nav_log.logstart) as writer:
        for copy in range(times):
            shift = copy * span
            pings = iter(enumerate(frames))
            due = next(pings, None)
            for entry in nav_log.entries:
                while due is not None and start + span * (due[0] + 0.5) / len(frames) < entry.time:
                    writer.write_relative(shift + start + span * (due[0] + 0.5) / len(frames),
                                          "SONAR_PING_DATA", "iPing360Device", due[1])
                    due = next(pings, None)
                writer.write_relative(entry.time + shift, entry.name, entry.source, entry.value)
    return times * len(frames)


def alog_case(recording: Path, tmp: Path, repeat: list[int], rounds: int, base_s_per_ping: float) -> None:
    for times in [1, *repeat]:
        alog = tmp / f"dive{times}" / "dive.alog"
        alog.parent.mkdir()
        count = mission_log(recording, alog, times)
        size = (alog.stat().st_size + alog.with_suffix(".blog").stat().st_size) / 1e6
        print(f"\nmission .alog, the recording {times} time(s) over: {size:.1f} MB with its .blog, "
              f"{count} pings")
        if times == 1:
            print(f"{'':<28}{'pings/s':>10}{'x .bin base':>12}{'peak MiB':>10}")
        held = peak_mib(lambda: read_alog(alog, report=False))
        print(f"{'read_alog (holds the log)':<28}{'':>10}{'':>12}{held:>10.1f}")
        for fmt in px.FORMATS:
            out = tmp / f"dive{times}{px.SUFFIXES[fmt]}"
            took, peak = best(lambda: px.export(px.open_source(alog), out, fmt), rounds if times == 1 else 1)
            print(f"{'export --' + fmt:<28}{count / took:>10.0f}{base_s_per_ping * count / took:>12.2f}"
                  f"{peak:>10.1f}   ({out.stat().st_size / 1e6:.1f} MB written)")
            out.unlink()
        alog.unlink()
        alog.with_suffix(".blog").unlink()


if __name__ == "__main__":
    main()
