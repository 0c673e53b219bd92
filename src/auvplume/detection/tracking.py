"""Cross-sweep confirmation: a plume is what the sonar sees in the same place sweep after sweep.

One sweep cannot tell a bubble plume from a fish school passing by or a burst of speckle; the
thesis leaves "tracking decisions ... based on this integrated sensor data map" to future work
(ch. 5). :class:`PlumeTracker` takes each sweep's clusters in the local frame (metres east,
north), associates them with the tracks of earlier sweeps and *confirms* a track once it has been
seen in ``confirm_hits`` (N) of the last ``window`` (M) sweeps, holding its place in the water.
A confirmed track's position is the mean of all its sightings,
with the standard error of that mean as its uncertainty, so it sharpens as the vehicle keeps
looking.

Association: each cluster joins the nearest track whose refined centre is within its gate. A
sweep's centre of one plume scatters with what the sweep sees of it: the part of a wide plume
lit from this side (the near side of a plume as the vehicle comes, the far side as it goes: metres
for a plume a few metres wide), the beam's width at its range (2 degrees: 3.5 % of the range),
the vehicle's motion during the sweep; so the gate is ``gate_m`` plus ``gate_radius_fraction``
of the radius (the cluster's, or the largest the track was seen with, whichever is larger: a
sweep may see only a sliver of a wide plume) plus ``gate_range_fraction`` of its range from the
sonar. Several clusters of one sweep that join the same track (a plume split in two)
make one sighting, at their mean (with the largest radius). The clusters left over start new
tracks, merging with each other the same way. A track that has not been confirmed is dropped
once it can no longer reach N sightings within the window; a confirmed track is kept (a seep
does not move), up to ``max_tracks``.

What moves through the water: a school swimming further than its gate between two sweeps
never gathers the sightings (one slower than that, seen in N of M sweeps, is confirmed: nothing
in a few sweeps' centres tells it from a seep whose centre wanders as the vehicle passes, the
benchmark's residue). What moves with the vehicle: a track whose sightings, fitted with a
straight line against the sweeps, drift more in the local frame than relative to the sonar (when
the clusters say where the sonar was) is not confirmed (yet: it is judged at each sighting). A
boundary seen at a fixed range, such as a fragment of the surface ring, travels with the vehicle;
a seep stays while the vehicle passes.

What holds still but is not a plume: a wall. The extended-return stage
(:mod:`auvplume.detection.clutter`) drops the wall's pieces that continue into the beams beside
them, but speckle breaks a faint wall into pieces of a beam or two, and two of them a sweep apart
fall within a gate now and then. Such a piece still has the wall beside it, fainter: its beside
ratio (``Cluster.beside_ratio``) is 0.3 or more for 84 % of the wall pieces the benchmark keeps
and 5 % of the true plumes' clusters. A sighting of those counts toward confirmation only when it
holds its track's place (within ``steady_m`` of another sighting): the wall's pieces land metres
apart along it.

A fish school that swims slower than its gate is static enough over two sweeps, but it echoes
differently: a bubble column fills the beam and echoes evenly, a school is a few strong point
targets among weak ones. Its echo spread (``Cluster.echo_spread``, standard deviation over mean
of the intensities over its pixels) is 0.34 or more for 63 % of the benchmark's school clusters
and 4 % of its plumes' (medians 0.35 and 0.28; seeds 13 and 21), and 0.36-0.39 for the simulated
mission's school; such a sighting counts only when it holds its place, as a piece of a wall does.


>>> tracker = PlumeTracker(TrackerConfig(confirm_hits=2, window=3))
>>> tracker.update([(10.0, 20.0, 1.5)])
[]
>>> [(round(p.x, 2), round(p.y, 2), p.sightings) for p in tracker.update([(10.4, 20.2, 1.3)])]
[(10.2, 20.1, 2)]
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterable

import numpy as np

from auvplume.formats import format_confirmed_list
from auvplume.tunable import check_tunables, tunable


@dataclass(frozen=True)
class TrackerConfig:
    """How sightings become confirmed plumes.

    The defaults are ``benchmarks/detection.py``'s and the simulated mission's (see the
    pPlumeDetector README, "Tuning"): 2 of 3 sweeps (at 5 s a sweep the simulated mission's
    vehicle passes the seep in two or three; a whole turn at 30-50 m takes 30-40 s, and a plume
    may be missed in one of them), a gate of 1 m + 0.75 x radius + 3.5 % of the range, sightings
    beside a boundary (beside ratio 0.3 or more) or echoing as unevenly as a fish school (echo
    spread 0.34 or more) counted only when two lie within 0.2 m.

    Attributes
    ----------
    confirm_hits, window : int
        Confirmed once seen in ``confirm_hits`` of the last ``window`` sweeps (N of M).
    gate_m : float
        A cluster joins the nearest track whose centre is within this many metres, plus:
    gate_radius_fraction : float
        this share of the radius (the cluster's or the track's widest sighting's, whichever is
        larger: a wide plume's centre scatters with the part seen),
    gate_range_fraction : float
        and this share of its range from the sonar (the beam's width there).
    boundary_ratio : float
        A sighting whose clusters all have a boundary lined up beside them
        (``Cluster.beside_ratio`` at least this: a piece of a wall that speckle broke off) does
        not count toward confirmation, unless it holds its place:
    spotty_spread : float
        Nor does one whose clusters all echo as unevenly as a fish school
        (``Cluster.echo_spread`` at least this), unless it holds its place:
    steady_m : float
        within this distance of another sighting of its track in the window, which then counts
        too (a wall's pieces land at a different place along it each sweep, a school swims; a
        plume beside the seabed ring, or split in two by DBSCAN, stays where it is: the
        benchmark's median centre error is 0.1 m).
    min_sigma_m : float
        Floor of the scatter of one sighting, for the uncertainty of tracks seen a few times.
    max_tracks : int
        Tracks kept at most; the least recently seen go first.
    """

    confirm_hits: int = tunable(2, "Cross-sweep confirmation: a plume is confirmed once seen in "
                                "confirm_hits of the last confirm_window sweeps", lo=1, hi=100)
    window: int = tunable(3, "Sweeps the confirmation looks back over", lo=1, hi=100)
    gate_m: float = tunable(
        1.0, "A cluster joins a plume seen before when within this distance of its refined centre, m, "
        "plus {gate_radius_fraction:g} x the radius it was seen with (the cluster's or the plume's widest "
        "sighting's) and {gate_range_fraction:g} x its range from the sonar (a wide or distant plume's "
        "centre scatters more)", lo=0.01)
    gate_radius_fraction: float = 0.75
    gate_range_fraction: float = 0.035
    boundary_ratio: float = 0.3
    steady_m: float = 0.2
    spotty_spread: float = 0.34
    min_sigma_m: float = 0.3
    max_tracks: int = 200

    def __post_init__(self):
        check_tunables(self)
        self._require(("confirm_hits", "window", "max_tracks"), int, lambda v: v >= 1, "a whole number >= 1")
        if self.confirm_hits > self.window:
            raise ValueError(f"TrackerConfig.confirm_hits ({self.confirm_hits}) cannot exceed "
                             f"window ({self.window})")
        number = (int, float)
        self._require(("gate_m", "min_sigma_m"), number, lambda v: math.isfinite(v) and v > 0, "a positive number")
        self._require(("boundary_ratio", "spotty_spread"), number, lambda v: v > 0, "a number > 0 (inf: no rule)")
        self._require(("gate_radius_fraction", "gate_range_fraction", "steady_m"), number,
                      lambda v: math.isfinite(v) and v >= 0, "a number >= 0")

    def _require(self, names, types, ok, what: str) -> None:
        """Each named field a number of ``types`` (never a bool) for which ``ok`` holds."""
        for name in names:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, types) or not ok(value):
                raise ValueError(f"TrackerConfig.{name} must be {what}, got {value!r}")

    def gate(self, radius: float, range_m: float) -> float:
        """The association gate of a cluster of this radius at this range from the sonar, m."""
        return self.gate_m + self.gate_radius_fraction * radius + self.gate_range_fraction * range_m


@dataclass
class PlumeTrack:
    """Sightings of one thing across sweeps, and what they say about where it is.

    Attributes
    ----------
    track_id : int
        1, 2, ... in order of first sighting.
    scans : list of int
        The sweep (tracker update) numbers it was seen in.
    points : list of (x, y, radius)
        One sighting per scan, local metres.
    confirmed : bool
    confirmed_scan : int or None
        The sweep in which it was confirmed.
    """

    track_id: int
    scans: list = field(default_factory=list)
    points: list = field(default_factory=list)
    sonar: list = field(default_factory=list)   # (x, y) of the sonar at each sighting (0, 0: unknown)
    counts: list = field(default_factory=list)  # whether each sighting counts toward confirmation
    confirmed: bool = False
    confirmed_scan: int | None = None
    # running sums of x, y, radius, x^2, y^2 and the largest radius: a seep watched for an hour
    # has thousands of sightings, and every sweep asks for its centre
    _sums: list = field(default_factory=lambda: [0.0] * 5, repr=False)
    _widest: float = field(default=0.0, repr=False)

    def add(self, scan: int, point: tuple, sonar: tuple, counts: bool = True) -> None:
        """One more sighting: (x, y, radius), where the sonar was, and whether it counts toward
        confirmation."""
        self.scans.append(scan)
        self.points.append(point)
        self.sonar.append(sonar)
        self.counts.append(counts)
        x, y, radius = point[:3]
        for i, value in enumerate((x, y, radius, x * x, y * y)):
            self._sums[i] += value
        self._widest = max(self._widest, radius)

    @property
    def sightings(self) -> int:
        return len(self.scans)

    @property
    def x(self) -> float:
        return self._sums[0] / len(self.points)

    @property
    def y(self) -> float:
        return self._sums[1] / len(self.points)

    @property
    def radius(self) -> float:
        return self._sums[2] / len(self.points)

    @property
    def widest(self) -> float:
        """The largest radius it was seen with: how far apart the parts of it a sweep sees can be."""
        return self._widest

    def drift(self) -> float:
        """How far a straight line fitted to the sightings against the sweeps moved from the
        first sighting to the last, metres (0 for one sighting)."""
        return _drift(self.scans, np.asarray(self.points, float)[:, :2])

    def drift_from_sonar(self) -> float:
        """The same for the sightings' offsets from the sonar: about 0 for what moves with it."""
        return _drift(self.scans, np.asarray(self.points, float)[:, :2] - np.asarray(self.sonar, float))

    def uncertainty(self, min_sigma_m: float) -> float:
        """1-sigma radial uncertainty of the mean centre, metres: sqrt((sx^2 + sy^2) / n), each
        sighting's scatter at least ``min_sigma_m`` per axis."""
        n = len(self.points)
        floor = min_sigma_m ** 2
        if n < 2:
            return math.sqrt(2 * floor / n)
        sx, sy, _, sxx, syy = self._sums
        variances = ((sxx - sx * sx / n) / (n - 1), (syy - sy * sy / n) / (n - 1))
        return math.sqrt(sum(max(v, floor) for v in variances) / n)


@dataclass(frozen=True)
class ConfirmedPlume:
    """A confirmed plume: refined centre, mean radius, sightings and uncertainty (metres)."""

    track_id: int
    x: float
    y: float
    radius: float
    sightings: int
    uncertainty_m: float
    first_scan: int
    last_scan: int
    confirmed_scan: int


class PlumeTracker:
    """Associates each sweep's clusters with earlier ones and confirms plumes (N of M sweeps)."""

    def __init__(self, config: TrackerConfig | None = None):
        self.config = config if config is not None else TrackerConfig()
        self.tracks: list[PlumeTrack] = []
        self.scan = 0
        self._next_id = 1

    def update(self, clusters: Iterable) -> list[ConfirmedPlume]:
        """Add one sweep's clusters, ``(x, y, radius)`` or ``(x, y, radius, range)`` tuples or
        objects with ``x_m``, ``y_m``, ``radius_m``, ``sonar_range_m`` (a
        :class:`~auvplume.detection.Cluster`); call it for every sweep, also for those with none.
        Returns every confirmed plume so far (:attr:`confirmed`)."""
        config = self.config
        self.scan += 1
        centres = [(t.x, t.y) for t in self.tracks]
        widest = [t.widest for t in self.tracks]
        members: dict[int, list] = {}
        fresh: list[list] = []  # clusters starting new tracks, grouped
        for point in (_point(c) for c in clusters):
            radius, range_m = point[2], point[3]
            index = _nearest(centres, point, [config.gate(max(radius, w), range_m) for w in widest])
            if index is not None:
                members.setdefault(index, []).append(point)
                continue
            group = _nearest([_mean(g)[:2] for g in fresh], point, [config.gate(radius, range_m)] * len(fresh))
            if group is None:
                fresh.append([point])
            else:
                fresh[group].append(point)
        for index, found in members.items():
            sighting, track = _mean(found), self.tracks[index]
            track.add(self.scan, sighting, _sonar(found), self._counts(found, sighting, track))
        for group in fresh:
            track = PlumeTrack(self._next_id)
            sighting = _mean(group)
            track.add(self.scan, sighting, _sonar(group), self._counts(group, sighting, None))
            self._next_id += 1
            self.tracks.append(track)
        for track in self.tracks:
            if (not track.confirmed and track.scans[-1] == self.scan and self._enough(track)
                    and self._stays(track)):
                track.confirmed, track.confirmed_scan = True, self.scan
        self.tracks = [t for t in self.tracks if t.confirmed or self._can_confirm(t)]
        if len(self.tracks) > config.max_tracks:
            self.tracks.sort(key=lambda t: t.scans[-1], reverse=True)
            del self.tracks[config.max_tracks:]
            self.tracks.sort(key=lambda t: t.track_id)
        return self.confirmed

    def _counts(self, points, sighting, track: PlumeTrack | None) -> bool:
        """Whether a sighting counts toward confirmation: one of its clusters has no boundary
        lined up beside it and an even echo, or it holds its track's place (see
        :class:`TrackerConfig`): within ``steady_m`` of an earlier sighting in the window,
        which then counts too."""
        config = self.config
        plain = any(not (p[6] >= config.boundary_ratio or p[7] >= config.spotty_spread)
                    for p in points)  # NaN: not measured
        steady = False
        for k in range(len(track.scans) - 1, -1, -1) if track is not None else ():
            if track.scans[k] <= self.scan - config.window:
                break
            if math.dist(sighting[:2], track.points[k][:2]) <= config.steady_m:
                track.counts[k] = steady = True
        return plain or steady

    def _enough(self, track: PlumeTrack) -> bool:
        """``confirm_hits`` sightings that count in the last ``window`` sweeps."""
        oldest = self.scan - self.config.window + 1
        return sum(s >= oldest and counts for s, counts in zip(track.scans, track.counts)
                   ) >= self.config.confirm_hits

    @staticmethod
    def _stays(track: PlumeTrack) -> bool:
        """Its sightings drift no more in the local frame than relative to the sonar."""
        return track.drift() <= track.drift_from_sonar()

    def _can_confirm(self, track: PlumeTrack) -> bool:
        """Can the next sweeps still bring it to N sightings in a window with its own?"""
        n, m = self.config.confirm_hits, self.config.window
        return any(sum(s > self.scan + k - m for s in track.scans) + k >= n
                   and track.scans[-1] > self.scan + k - m for k in range(1, m))

    @property
    def confirmed(self) -> list[ConfirmedPlume]:
        """Every confirmed plume, in order of confirmation."""
        tracks = sorted((t for t in self.tracks if t.confirmed),
                        key=lambda t: (t.confirmed_scan, t.track_id))
        return [ConfirmedPlume(t.track_id, t.x, t.y, t.radius, t.sightings,
                               t.uncertainty(self.config.min_sigma_m), t.scans[0], t.scans[-1],
                               t.confirmed_scan) for t in tracks]


def confirmed_list(plumes: Iterable[ConfirmedPlume]) -> str:
    """PLUME_DETECTOR_CONFIRMED_LIST of these plumes (``auvplume.formats.format_confirmed_list``).

    >>> confirmed_list([ConfirmedPlume(1, 10.0, 20.5, 1.25, 3, 0.2, 1, 3, 2)])
    '10.00,20.50,1.25,3,0.20'
    """
    return format_confirmed_list((p.x, p.y, p.radius, p.sightings, p.uncertainty_m) for p in plumes)


def _point(cluster) -> tuple[float, ...]:
    """(x, y, radius, range from the sonar, sonar x, sonar y, beside ratio, echo spread); a
    range or sonar position not known (NaN or not given) counts 0, a ratio or spread stays NaN."""
    if hasattr(cluster, "x_m"):
        values = (cluster.x_m, cluster.y_m, cluster.radius_m, getattr(cluster, "sonar_range_m", 0.0),
                  getattr(cluster, "sonar_x_m", 0.0), getattr(cluster, "sonar_y_m", 0.0),
                  getattr(cluster, "beside_ratio", math.nan), getattr(cluster, "echo_spread", math.nan))
    else:
        values = (*cluster, 0.0, 0.0, 0.0)[:6] + (math.nan, math.nan)
    values = [float(v) for v in values]
    return (tuple(values[:3]) + tuple(v if math.isfinite(v) else 0.0 for v in values[3:6])
            + tuple(values[6:]))


def _sonar(points) -> tuple[float, float]:
    """Where the sonar was for one sighting: the mean over its clusters."""
    x, y = np.asarray(points, float)[:, 4:6].mean(axis=0)
    return float(x), float(y)


def _drift(scans, xy: np.ndarray) -> float:
    """Movement of the least-squares line through positions ``xy`` against ``scans`` over their span."""
    if len(scans) < 2:
        return 0.0
    scans = np.asarray(scans, float)
    offsets = scans - scans.mean()
    velocity = offsets @ (xy - xy.mean(axis=0)) / (offsets @ offsets)
    return float(math.hypot(*velocity) * (scans[-1] - scans[0]))


def _mean(points) -> tuple[float, float, float]:
    """One sighting from the clusters that joined a track: their mean centre, largest radius."""
    points = np.asarray(points, float)
    x, y = points[:, :2].mean(axis=0)
    return float(x), float(y), float(points[:, 2].max())


def _nearest(centres, point, gates) -> int | None:
    """Index of the centre nearest ``point`` within its gate, or None."""
    best, best_distance = None, math.inf
    for index, ((x, y), gate) in enumerate(zip(centres, gates)):
        distance = math.hypot(point[0] - x, point[1] - y)
        if distance <= gate and distance < best_distance:
            best, best_distance = index, distance
    return best
