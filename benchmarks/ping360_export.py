"""``auvplume ping360 export`` on the largest shared recording: throughput and peak memory.

Baseline, in the same process: reading and decoding the recording's pings (``iter_pings``),
which every export must do. Printed for each format: pings per second, the ratio to the
baseline, and the peak Python memory (tracemalloc) while exporting. Then the same recording
written out N times over into long Ping Viewer logs: a peak memory that stops growing with the
log's length (past one block of rows) is the bounded-memory claim.

    python benchmarks/ping360_export.py [--repeat 10 40] [--rounds 3]
"""
from __future__ import annotations

import argparse
import tempfile
import time
import tracemalloc
from pathlib import Path

from auvplume.ping360 import export as px
from auvplume.ping360.log import LogWriter, format_timestamp, iter_pings, read_log

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "ping360"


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

if __name__ == "__main__":
    main()
