"""Replays in the stock uPlayback's order: scans and cluster centres against the live run.

uPlayback posts one batch per 10 ms of wall time, the batch's entries newest first, each stamped
when posted (issue 16). This feeds a mission log's pings and nav to pPlumeDetector's pipeline in
that order at several warps, in this one process: as the pipeline takes them (its ArrivalOrder
puts player batches back in order and spreads each over its tick) and, as the baseline, applied
in arrival order with the stamps as delivered (what the detector did before). It prints the
scans, the sweeps with clusters and the centre errors against the live run's
PLUME_DETECTOR_CLUSTER_CENTERS_LIST.

    python benchmarks/uplayback_order.py [--alog mission.alog] [--warps 1 10 50]

Without ``--alog`` it flies the short simulated mission first (``auvplume demo``, about a minute).
"""
from __future__ import annotations

import argparse
import math
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from auvplume.detection.pipeline import ArrivalOrder, SweepPipeline, live_offset, run_log
from auvplume.moos.alog import LogEntry, read_alog
from auvplume.moos.player import uplayback_order

SHORT_MISSION = ["--warp", "20", "--search-points", "0,0 : 100,0", "--define", "SURVEY_WIDTH=20",
                 "--define", "LOITER_TIMEOUT=60", "--seep", "70,8", "--quiet", "--timeout", "240"]


class AsDelivered(ArrivalOrder):
    """The baseline: every entry applied as it arrives, with the stamp it arrived with."""

    def add(self, stamp, kind, item):
        return [(stamp, kind, item)]


def parse(listed: str) -> list[tuple[float, float]]:
    return [tuple(map(float, c.split(",")[:2])) for c in listed.split(":")] if listed else []


def compare(entries, live: list[str], offset: int, make_order) -> tuple[int, int, list[float]]:
    """Scans, sweeps with clusters, and the centre errors from the live detector's second sweep
    on (its first may be partial; ``offset``: see ``live_offset``)."""
    pipeline = SweepPipeline()
    pipeline.order = make_order()
    results = [f.process() for f in run_log(pipeline, entries)]
    errors = []
    for result, listed in zip(results[offset + 1:], live[1:]):
        theirs = parse(listed)
        if len(theirs) == len(result.clusters):
            errors += [math.hypot(c.x_m - x, c.y_m - y) for c, (x, y) in zip(result.clusters, theirs)]
    return len(results), sum(bool(r.clusters) for r in results), errors


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--alog", type=Path, help="a mission log with pPlumeDetector's live outputs")
    p.add_argument("--warps", type=float, nargs="+", default=[1, 2, 10, 20, 50])
    args = p.parse_args()
    alog = args.alog
    if alog is None:
        out = Path(tempfile.mkdtemp(prefix="uplayback_order_"))
        print(f"flying the short simulated mission into {out} ...", file=sys.stderr)
        subprocess.run([sys.executable, "-m", "auvplume", "demo", "--out", str(out), *SHORT_MISSION], check=True)
        (alog,) = (out / "logs").rglob("*.alog")
    log = read_alog(alog, report=False).sorted_entries()
    live = [e.value for e in log if e.name == "PLUME_DETECTOR_CLUSTER_CENTERS_LIST"]
    inputs = [e for e in log if e.name.startswith(("NAV_", "SONAR_"))]
    in_time_order = list(run_log(SweepPipeline(), inputs))
    posted = [e.time for e in log if e.name == "PLUME_DETECTOR_NUM_SCANS"][:len(live)]
    offset = live_offset(posted, [finished.time for finished in in_time_order])
    print(f"{alog}: live run {len(live)} scans, {sum(map(bool, live))} with clusters; the log in time "
          f"order {len(in_time_order)} scans, {offset} before the live detector's first")
    print(f"{'warp':>5} {'order':<13} {'scans':>6} {'with clusters':>14} {'median err m':>13} {'max err m':>10}")
    for warp in args.warps:
        delivered = [LogEntry(delay, e.name, e.source, e.value) for delay, e in uplayback_order(inputs, warp)]
        for label, order in (("as delivered", lambda: AsDelivered()),
                             ("pipeline", lambda: ArrivalOrder(angle=lambda ping: ping.angle))):
            scans, found, errors = compare(delivered, live, offset, order)
            same = scans == len(in_time_order)
            median = f"{statistics.median(errors):.3f}" if errors and same else "-"
            worst = f"{max(errors):.3f}" if errors and same else "-"
            print(f"{warp:>5g} {label:<13} {scans:>6} {found:>14} {median:>13} {worst:>10}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
