"""Clustering speed: the Cython block kernel vs the Algorithm-1 reference vs scikit-learn DBSCAN.

Everything runs in this one process, on the same images, so the ratios are meaningful on any
machine. Scenes (thesis §4.4.2):

(a) a realistic 400x400 sonar scan: one 90-degree, 5 m sweep of the Duke RoboSub pool log
    (``--log``; a synthetic sweep with the log's statistics when the file is absent), pool
    parameters (30 % threshold, 0.25 m block, 30 % fill);
(b) the thesis' degenerate sweep: the same scan at a 10 % threshold and 1 % fill, block width
    0.25 m to 10 m on the 400-pixel image, until everything is one cluster;
(c) the same scan gridded at 2000x2000.

It also times the detector's whole per-sweep processing at 400 and 2000 pixels: grid conversion,
clustering, the extended-return rejection, centres and georeferencing (``Detector.process``) and
the cross-sweep confirmation (``PlumeTracker.update``, with the plume already seen in every
earlier repetition), beside the same process's Algorithm-1 reference kernel on that grid.

    python benchmarks/clustering.py [--log FILE] [--quick] [--threads N]
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from auvplume.detection import (Detector, DetectorConfig, NavState, PlumeTracker, block_cluster,
                                dbscan_cluster)
from auvplume.detection._reference import reference_block_cluster

REPO = Path(__file__).resolve().parents[1]
DUKE_LOG = REPO.parent / "shared" / "data" / "ping360" / "duke_robosub" / "SampleTylerData.bin"
RANGE_M = 4.995
SECTOR = (150, 250)
DEGENERATE_WIDTHS_M = [0.25, 0.5, 1.0, 2.0, 4.0, 6.0, 8.0, 10.0]
# DBSCAN's neighbour lists cost 8 bytes a pair; above this many pairs it is not run.
MAX_DBSCAN_PAIRS = 150e6


class SyntheticPing:
    def __init__(self, angle, data):
        self.angle, self.data, self.sample_period = angle, data, 222


def synthetic_sweep_pings(seed=0):
    """A 150-250 grad, 5 m sweep like the Duke log: speckle (median 5, p90 48), ring-down,
    a compact target at 2.55 m and device angles 193-198, the pool wall at 4.3-4.9 m."""
    rng = np.random.default_rng(seed)
    n = 1200
    sample_r = np.arange(n) * RANGE_M / n
    pings = []
    for angle in range(SECTOR[0], SECTOR[1] + 1):
        data = rng.lognormal(np.log(5.0), 1.77, n)
        data[sample_r < 0.3] = 230
        if 193 <= angle <= 198:
            data += 170 * np.exp(-((sample_r - 2.55) / 0.08) ** 2)
        wall = 4.3 + 0.6 * ((angle - 150) / 100.0) ** 2
        data += 120 * np.exp(-((sample_r - wall) / 0.03) ** 2)
        pings.append(SyntheticPing(angle, np.clip(data, 0, 255).astype(np.uint8)))
    return pings


def sweep_pings(log: Path | None):
    """The pings of one complete sweep of the log (its third), or a synthetic sweep."""
    if log is not None and log.exists():
        from auvplume.ping360.log import iter_pings

        pings, current = [], []
        detector = Detector(DetectorConfig(range_m=RANGE_M))
        detector.set_sector(*SECTOR)
        for ping in iter_pings(log):
            current.append(ping)
            sweep = detector.add_ping(ping, NavState(0.0, 0.0, 0.0))
            if sweep is not None:
                if sweep.complete:
                    pings.append(current)
                current = []
        if len(pings) >= 2:
            return pings[1], f"Duke pool log, sweep of {len(pings[1])} pings"
    return synthetic_sweep_pings(), "synthetic sweep (Duke log not found)"


def make_sweep(pings, **config):
    detector = Detector(DetectorConfig(**config))
    detector.set_sector(*SECTOR)
    sweep = None
    for ping in pings:
        sweep = detector.add_ping(ping, NavState(0.0, 0.0, 0.0)) or sweep
    return detector, sweep or detector.flush()


def median_time(fn, repeats, budget_s=None):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
        if budget_s is not None and sum(times) > budget_s:
            break
    return statistics.median(times)


def neighbour_pairs(image, range_m, block_m):
    """Point pairs DBSCAN's range queries return: the sum of the positives' block fills."""
    result = block_cluster(image, range_m, block_m, 0.0)
    pad = result.block_width_px // 2
    binary = (image != 0).astype(np.float64)
    fills = cv2.boxFilter(binary, -1, (2 * pad + 1, 2 * pad + 1), normalize=False,
                          borderType=cv2.BORDER_CONSTANT)
    return float(fills[binary > 0].sum())


def interleaved_kernel_medians(image, range_m, widths_m, fill, rounds):
    """Median kernel time per block width, timed in rounds across the widths so that the load
    of a shared machine falls on all of them alike."""
    times = {w: [] for w in widths_m}
    for _ in range(rounds):
        for w in widths_m:
            start = time.perf_counter()
            block_cluster(image, range_m, w, fill)
            times[w].append(time.perf_counter() - start)
    return {w: statistics.median(t) for w, t in times.items()}


def compare(image, range_m, block_m, fill, quick, kernel_reps=50, kernel=None):
    if kernel is None:
        kernel = median_time(lambda: block_cluster(image, range_m, block_m, fill), kernel_reps)
    result = block_cluster(image, range_m, block_m, fill)
    reference = median_time(lambda: reference_block_cluster(image, range_m, block_m, fill),
                            1 if quick else 3, budget_s=20)
    pairs = neighbour_pairs(image, range_m, block_m)
    if pairs <= MAX_DBSCAN_PAIRS:
        dbscan = median_time(lambda: dbscan_cluster(image, range_m, block_m, fill),
                             1 if quick else 3, budget_s=20)
    else:
        dbscan = None
    return dict(kernel=kernel, reference=reference, dbscan=dbscan, pairs=pairs,
                clusters=result.num_clusters, block_px=result.block_width_px,
                positives=int(np.count_nonzero(image)))


def ms(seconds):
    return "skipped" if seconds is None else f"{seconds * 1e3:9.2f}"


def ratio(a, b):
    return "-" if a is None else f"{a / b:8.0f}x"


def print_row(label, row):
    print(f"{label:<26} {row['block_px']:>5} {row['positives']:>8} {row['clusters']:>4} "
          f"{ms(row['kernel'])} {ms(row['reference'])} {ms(row['dbscan'])} "
          f"{ratio(row['reference'], row['kernel'])} {ratio(row['dbscan'], row['kernel'])}")


def header(title):
    print(f"\n{title}")
    print(f"{'':<26} {'block':>5} {'pixels':>8} {'clus':>4} {'kernel ms':>9} {'ref ms':>9} "
          f"{'dbscan ms':>9} {'ref/kern':>9} {'dbs/kern':>9}")


def per_scan(pings, width, reps):
    """Medians of the whole per-sweep processing, of Detector.process alone and of its
    clustering, and the number of clusters."""
    detector, sweep = make_sweep(pings, range_m=RANGE_M, block_width_m=0.25, noise_range_m=0.5,
                                 image_width_px=width, instrument_offset_x_m=0.0)
    detector.process(sweep)  # builds the cached remap tables
    tracker = PlumeTracker()
    wholes, totals, clustering = [], [], []
    for _ in range(reps):
        started = time.perf_counter()
        result = detector.process(sweep)
        tracker.update(result.clusters)
        wholes.append(time.perf_counter() - started)
        totals.append(result.total_secs)
        clustering.append(result.clustering_secs)
    return (statistics.median(wholes), statistics.median(totals), statistics.median(clustering),
            len(result.clusters))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--log", type=Path, default=DUKE_LOG, help="a 5 m, 150-250 Ping360 log")
    p.add_argument("--quick", action="store_true", help="one run of the slow kernels")
    p.add_argument("--threads", type=int, default=None, help="cv2.setNumThreads")
    args = p.parse_args(argv)
    if args.threads is not None:
        cv2.setNumThreads(args.threads)
    pings, source = sweep_pings(args.log)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"scene: {source}; OpenCV threads: {cv2.getNumThreads()}; "
          f"{os.cpu_count()} CPUs, load average {load:.1f}")

    _, pool_sweep = make_sweep(pings, range_m=RANGE_M, noise_range_m=0.5)
    pool = Detector(DetectorConfig(range_m=RANGE_M, noise_range_m=0.5))
    grid_400 = pool.process(pool_sweep).grid
    header("(a) realistic 400x400 scan, 30 % threshold, 0.25 m block, 30 % fill")
    row_400 = compare(grid_400, RANGE_M, 0.25, 30.0, args.quick)
    print_row("400x400", row_400)

    header("(b) degenerate sweep, 400x400, 10 % threshold, 1 % fill")
    degenerate = Detector(DetectorConfig(range_m=RANGE_M, noise_range_m=0.5,
                                         segmentation_threshold_percent=10.0))
    _, low_sweep = make_sweep(pings, range_m=RANGE_M, noise_range_m=0.5,
                              segmentation_threshold_percent=10.0)
    grid_low = degenerate.process(low_sweep).grid
    kernels = interleaved_kernel_medians(grid_low, RANGE_M, DEGENERATE_WIDTHS_M, 1.0, 100)
    rows = {}
    for width_m in DEGENERATE_WIDTHS_M:
        rows[width_m] = compare(grid_low, RANGE_M, width_m, 1.0, args.quick,
                                kernel=kernels[width_m])
        print_row(f"block {width_m:g} m", rows[width_m])
    kernel_times = [row["kernel"] for row in rows.values()]
    spread = max(kernel_times) / min(kernel_times)

    header("(c) 2000x2000 scan, 30 % threshold, 0.25 m block, 30 % fill")
    big = Detector(DetectorConfig(range_m=RANGE_M, noise_range_m=0.5, image_width_px=2000))
    grid_2000 = big.process(make_sweep(pings, range_m=RANGE_M, noise_range_m=0.5,
                                       image_width_px=2000)[1]).grid
    row_2000 = compare(grid_2000, RANGE_M, 0.25, 30.0, True, kernel_reps=10)
    print_row("2000x2000", row_2000)

    print("\nwhole per-sweep processing (grid + clustering + extended-return rejection + centres + "
          "georeferencing + confirmation), medians, beside the Algorithm-1 reference kernel on the same grid")
    scan_400, process_400, clus_400, n400 = per_scan(pings, 400, 200)
    scan_2000, process_2000, clus_2000, n2000 = per_scan(pings, 2000, 20)
    for label, whole, process, clus, n, row in (("400x400", scan_400, process_400, clus_400, n400, row_400),
                                                 ("2000x2000", scan_2000, process_2000, clus_2000, n2000, row_2000)):
        print(f"  {label:10s} {whole * 1e3:7.2f} ms (Detector.process {process * 1e3:.2f} ms, of which "
              f"clustering {clus * 1e3:.2f} ms; confirmation {(whole - process) * 1e3:.3f} ms; {n} clusters); "
              f"Algorithm-1 reference kernel alone {row['reference'] * 1e3:.1f} ms: "
              f"{row['reference'] / whole:.0f}x the whole")

    two = rows[2.0]
    checks = [
        (f"whole per-sweep processing at 400x400 {scan_400 * 1e3:.2f} ms <= 1 ms (issue 21)", scan_400 <= 1e-3),
        (f"whole per-sweep processing at 2000x2000 {scan_2000 * 1e3:.1f} ms <= 15 ms (issue 21)", scan_2000 <= 15e-3),
        ("reference / kernel at the 2 m degenerate point >= 100x",
         two["reference"] / two["kernel"] >= 100),
        ("DBSCAN / kernel at the 2 m degenerate point >= 100x",
         two["dbscan"] is not None and two["dbscan"] / two["kernel"] >= 100),
        (f"kernel max/min across the block-width sweep <= 2 (is {spread:.2f})", spread <= 2),
    ]
    print("\ntargets")
    for text, ok in checks:
        print(f"  [{'ok' if ok else 'MISSED'}] {text}")
    return 0 if all(ok for _, ok in checks) else 1


if __name__ == "__main__":
    sys.exit(main())
