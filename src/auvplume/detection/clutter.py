"""Extended-return rejection: clusters that are a boundary seen through the sonar, not a plume.

Algorithm 1 clusters whatever is dense enough, so the seabed and the sea surface (the ring where
the vertical beam meets them), a wall or a ship's hull (a line across the beams) and the
transmit ring-down beyond the noise range (a band at the same range in every beam) all come out
as clusters, usually many per sweep because speckle cuts them into pieces. A plume is a column:
its echo is confined in bearing *and* in range. This stage, run after clustering (the thesis'
range-gating, segmentation and block clustering are unchanged), drops a cluster when, looking at
the sweep's segmented beams (polar, before gridding):

- ``"continues"``: the beams just beyond it on either side hold, somewhere near its range, a
  return as dense as the cluster itself (median over those beams of the densest window as
  thick as the cluster, at least ``CONTINUATION`` times the cluster's own density). A boundary
  runs on into the next beams at the same or a smoothly changing range; beside a plume there is
  only background;
- ``"thin"``: its extent along the arc, less the beam's own width and the head's step, is at
  least ``THIN_RATIO`` times its radial thickness in a beam (a line or an arc, not a blob);
- ``"sector"``: it spans at least ``SECTOR_SHARE`` of the sweep's beams while longer along the
  arc than ``SECTOR_RATIO`` times its thickness (ring-down, or a seabed or surface ring that
  fills the sector, leaving no beams beside it to look at).

Fish schools are blobs and stay; cross-sweep confirmation (:mod:`auvplume.detection.tracking`)
is what tells them from a plume, since they swim. ``benchmarks/detection.py`` measures what the
stage removes and what it costs in detections; the thresholds are from its plume and clutter
scenes (true plume clusters: continuation ratio below 0.45 in 95 % of them; seabed, surface and
ring-down fragments above 0.9 in 95 %).
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from auvplume.detection.clustering import ClusterResult
from auvplume.detection.geometry import FULL_TURN, GRADS_PER_RAD, grid_center

CONTINUATION = 0.7
THIN_RATIO = 6.0
SECTOR_SHARE = 0.9
SECTOR_RATIO = 2.0
BEAM_WIDTH_GRADS = 2.2     # the Ping360's 2 degree horizontal beam
GUARD_GRADS = 3            # beyond the beam's own spread, plus the step, before "beside it"
BESIDE_GRADS = 8           # how far beside it to look
SHIFT_PER_M = 0.3          # how far in range a wall may run across those beams, per metre of range
CORE_EXTENT = 3.0          # a core's beams reach this many times deeper than the cluster's median


class _Beams:
    """The sweep's segmented beams as running counts, to measure any range window of any beam."""

    def __init__(self, segmented, present, range_m, noise_range_m, num_steps, near):
        """``near``: the beams that will be measured (counted only there, for speed)."""
        self.n = n = segmented.shape[1]
        self.received = np.flatnonzero(present)
        counted = np.flatnonzero(present & near)
        self.counts = np.empty((FULL_TURN, n + 1), np.int32)  # rows not counted are never read
        # running counts along each beam: the rows of OpenCV's integral image, differenced
        # (a tenth of the time of numpy's cumsum along the rows)
        self.counts[counted] = np.diff(cv2.integral(segmented[counted]), axis=0)
        self.first_sample = min(n - 1, int(noise_range_m / range_m * n))
        self.metres_per_sample = range_m / n
        self.num_steps = num_steps

    def verdict(self, beams: np.ndarray, samples: np.ndarray):
        """Why the pixels (their beams and samples, sorted by beam then sample) are an extended
        return, or None; their beams, the radial extent in each and its median, in samples; and
        the beside ratio: how dense the beams beside them are near their range, as a share of
        their own density (NaN when there are no beams beside to look at)."""
        own, first = np.unique(beams, return_index=True)
        last = np.r_[first[1:], len(beams)] - 1
        extent = samples[last] - samples[first] + 1
        thick = float(np.median(extent))
        lo, hi = int(samples.min()), int(samples.max())
        counts, n = self.counts, self.n
        density = float(np.mean((counts[own, hi + 1] - counts[own, lo]) / (hi - lo + 1)))
        if density <= 0:
            return None, own, extent, thick, math.nan
        steps = self.num_steps
        gaps = np.diff(np.r_[own, own[0] + FULL_TURN])
        span = FULL_TURN - int(gaps.max()) + steps if len(own) > 1 else steps
        mean_range = float(np.mean(samples)) * self.metres_per_sample
        arc = max(0.0, span - steps - BEAM_WIDTH_GRADS) / GRADS_PER_RAD * mean_range
        ratio = arc / (thick * self.metres_per_sample)
        received = self.received
        distance = np.abs((received[:, None] - own[None, :] + FULL_TURN // 2) % FULL_TURN
                          - FULL_TURN // 2).min(axis=1)
        guard = steps + GUARD_GRADS
        beside = received[(distance > guard) & (distance <= guard + BESIDE_GRADS)]
        window = max(2, int(round(thick)))
        shift = int(SHIFT_PER_M * mean_range / self.metres_per_sample) + (hi - lo)
        a, z = max(self.first_sample, lo - shift), min(n - window, hi + shift)
        beside_ratio = math.nan
        if len(beside) and z >= a:
            positions = np.arange(a, z + 1)
            windows = counts[beside][:, positions + window] - counts[beside][:, positions]
            beside_ratio = float(np.median(windows.max(axis=1))) / window / density
            if beside_ratio >= CONTINUATION:
                return "continues", own, extent, thick, beside_ratio
        if len(own) >= SECTOR_SHARE * len(received) and ratio >= SECTOR_RATIO:
            return "sector", own, extent, thick, beside_ratio
        if ratio >= THIN_RATIO:
            return "thin", own, extent, thick, beside_ratio
        return None, own, extent, thick, beside_ratio


def extended_returns(segmented: np.ndarray, present: np.ndarray, source: np.ndarray,
                     clustering: ClusterResult, range_m: float, noise_range_m: float,
                     num_steps: int, mount) -> tuple[list, dict, list]:
    """For each cluster of ``clustering`` (index i: label i + 1), the reason it is
    an extended return (``"continues"``, ``"thin"``, ``"sector"``), or None for a plume-like
    one; for the rejected clusters that hold a plume-like core, the core's centre (row,
    column), radius in pixels and beside ratio, by cluster index; and each cluster's beside
    ratio (see ``_Beams.verdict``; NaN where not measured): below ``CONTINUATION`` for a kept
    one, and the higher, the likelier a piece of a boundary that speckle broke up.

    A plume that touches a boundary (a seep rising through the seabed ring, one just beyond the
    ring-down) is clustered with it. Its beams are then much deeper in range than the boundary's:
    the *core* is the cluster's pixels in the beams at least ``CORE_EXTENT`` times its median
    radial extent, kept when it passes the same tests on its own.

    ``segmented`` (400, n) and ``present`` are the sweep's beams, ``source`` the beam standing
    for each device angle (-1: none), as :meth:`Detector.process` grids them.
    """
    num_clusters = clustering.num_clusters
    reasons, cores, beside = [None] * num_clusters, {}, [math.nan] * num_clusters
    if num_clusters == 0:
        return reasons, cores, beside
    n = segmented.shape[1]
    clusters = clustering.clusters
    width = clusters.shape[1]
    # every cluster pixel lies within its radius of its centre: search only that box
    centres, radii = clustering.centers, clustering.radii
    top, left = (max(0, int(v)) for v in np.floor((centres - radii[:, None]).min(axis=0)))
    bottom, right = (int(v) + 2 for v in np.ceil((centres + radii[:, None]).max(axis=0)))
    rows, cols = np.nonzero(clusters[top:bottom, left:right])
    rows += top
    cols += left
    labels = clusters[rows, cols] - 1
    c = grid_center(width)
    forward, starboard = (c - rows), (cols - c)
    samples = np.minimum((np.hypot(forward, starboard) * (2.0 * n / width)).astype(np.int64), n - 1)
    bearing = np.round(np.arctan2(starboard, forward) * GRADS_PER_RAD).astype(np.int64) % FULL_TURN
    beams = source[mount.device_angle(bearing) % FULL_TURN]
    keep = beams >= 0
    order = np.lexsort((samples[keep], beams[keep], labels[keep]))
    rows, cols, labels, samples, beams = (v[keep][order] for v in (rows, cols, labels, samples, beams))
    near = np.zeros(FULL_TURN, bool)
    near[beams] = True
    reach = num_steps + GUARD_GRADS + BESIDE_GRADS  # the farthest beam a verdict looks at
    near = np.convolve(np.r_[near[-reach:], near, near[:reach]], np.ones(2 * reach + 1),
                       "valid") > 0
    sweep = _Beams(segmented, present, range_m, noise_range_m, num_steps, near)
    starts = np.searchsorted(labels, np.arange(num_clusters + 1))
    for i in range(num_clusters):
        part = slice(starts[i], starts[i + 1])
        if part.start == part.stop:
            continue
        reason, own, extent, thick, beside[i] = sweep.verdict(beams[part], samples[part])
        reasons[i] = reason
        if reason is None:
            continue
        deep = own[extent >= CORE_EXTENT * thick]
        if not 2 <= len(deep) <= len(own) // 2:
            continue
        inside = np.isin(beams[part], deep)
        core_reason, *_, core_beside = sweep.verdict(beams[part][inside], samples[part][inside])
        if core_reason is None:
            r, k = rows[part][inside].astype(float), cols[part][inside].astype(float)
            centre = (r.mean(), k.mean())
            cores[i] = (*centre, float(np.sqrt(((r - centre[0]) ** 2 + (k - centre[1]) ** 2).max())),
                        core_beside)
    return reasons, cores, beside
