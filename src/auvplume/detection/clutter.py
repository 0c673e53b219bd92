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

import numpy as np

from auvplume.detection.geometry import FULL_TURN, GRADS_PER_RAD, grid_center

CONTINUATION = 0.7
THIN_RATIO = 6.0
SECTOR_SHARE = 0.9
SECTOR_RATIO = 2.0
BEAM_WIDTH_GRADS = 2.2     # the Ping360's 2 degree horizontal beam
GUARD_GRADS = 3            # beyond the beam's own spread, plus the step, before "beside it"
BESIDE_GRADS = 8           # how far beside it to look
SHIFT_PER_M = 0.3          # how far in range a wall may run across those beams, per metre of range


def extended_returns(segmented: np.ndarray, present: np.ndarray, source: np.ndarray,
                     clusters: np.ndarray, num_clusters: int, range_m: float, noise_range_m: float,
                     num_steps: int, mount) -> list:
    """For each cluster (label 1..num_clusters of the grid image ``clusters``), the reason it is
    an extended return (``"continues"``, ``"thin"``, ``"sector"``), or None for a plume-like one.

    ``segmented`` (400, n) and ``present`` are the sweep's beams, ``source`` the beam standing
    for each device angle (-1: none), as :meth:`Detector.process` grids them.
    """
    reasons = [None] * num_clusters
    if num_clusters == 0:
        return reasons
    n = segmented.shape[1]
    width = clusters.shape[1]
    rows, cols = np.nonzero(clusters)
    labels = clusters[rows, cols] - 1
    c = grid_center(width)
    forward, starboard = (c - rows), (cols - c)
    samples = np.minimum((np.hypot(forward, starboard) * (2.0 * n / width)).astype(np.int64), n - 1)
    bearing = np.round(np.arctan2(starboard, forward) * GRADS_PER_RAD).astype(np.int64) % FULL_TURN
    beams = source[mount.device_angle(bearing) % FULL_TURN]
    keep = beams >= 0
    labels, samples, beams = labels[keep], samples[keep], beams[keep]

    received = np.flatnonzero(present)
    counts = np.zeros((FULL_TURN, n + 1), np.int32)
    counts[received, 1:] = np.cumsum(segmented[received], axis=1)
    s_noise = min(n - 1, int(noise_range_m / range_m * n))
    metres_per_sample = range_m / n

    order = np.lexsort((samples, beams, labels))
    labels, beams, samples = labels[order], beams[order], samples[order]
    starts = np.searchsorted(labels, np.arange(num_clusters + 1))
    for i in range(num_clusters):
        b, s = beams[starts[i]:starts[i + 1]], samples[starts[i]:starts[i + 1]]
        if len(b) == 0:
            continue
        own, first = np.unique(b, return_index=True)
        last = np.r_[first[1:], len(b)] - 1
        thick = float(np.median(s[last] - s[first] + 1))  # samples sorted within each beam
        lo, hi = int(s.min()), int(s.max())
        density = float(np.mean((counts[own, hi + 1] - counts[own, lo]) / (hi - lo + 1)))
        if density <= 0:
            continue
        # angular span of its beams, around the circle, and its length along the arc
        gaps = np.diff(np.r_[own, own[0] + FULL_TURN])
        span = FULL_TURN - int(gaps.max()) + num_steps if len(own) > 1 else num_steps
        mean_range = float(np.mean(s)) * metres_per_sample
        arc = max(0.0, span - num_steps - BEAM_WIDTH_GRADS) / GRADS_PER_RAD * mean_range
        ratio = arc / (thick * metres_per_sample)
        distance = np.abs((received[:, None] - own[None, :] + FULL_TURN // 2) % FULL_TURN
                          - FULL_TURN // 2).min(axis=1)
        guard = num_steps + GUARD_GRADS
        beside = received[(distance > guard) & (distance <= guard + BESIDE_GRADS)]
        window = max(2, int(round(thick)))
        shift = int(SHIFT_PER_M * mean_range / metres_per_sample) + (hi - lo)
        a, z = max(s_noise, lo - shift), min(n - window, hi + shift)
        if len(beside) and z >= a:
            positions = np.arange(a, z + 1)
            windows = counts[beside][:, positions + window] - counts[beside][:, positions]
            if float(np.median(windows.max(axis=1))) / window >= CONTINUATION * density:
                reasons[i] = "continues"
                continue
        if len(own) >= SECTOR_SHARE * len(received) and ratio >= SECTOR_RATIO:
            reasons[i] = "sector"
        elif ratio >= THIN_RATIO:
            reasons[i] = "thin"
    return reasons
