"""Cross-sweep confirmation: a plume is what the sonar sees in the same place sweep after sweep.

One sweep cannot tell a bubble plume from a fish school passing by or a burst of speckle; the
thesis leaves "tracking decisions ... based on this integrated sensor data map" to future work
(ch. 5). :class:`PlumeTracker` takes each sweep's clusters in the local frame (metres east,
north), associates them with the tracks of earlier sweeps and *confirms* a track once it has been
seen in ``confirm_hits`` (N) of the last ``window`` (M) sweeps. A confirmed track's position is
the mean of all its sightings, with the standard error of that mean as its uncertainty, so it
sharpens as the vehicle keeps looking.

Association: each cluster joins the nearest track whose refined centre is within ``gate_m``
(the benchmark finds cluster centres of a static plume within 0.4 m of the truth in 90 % of
sweeps, plumes of 5 m radius included, while a fish school swims metres between sweeps); several
clusters of one sweep that join the same track (a plume split in two) make one sighting, at their mean (with
the largest radius). The
clusters left over start new tracks, merging with each other the same way. A track that has not
been confirmed is dropped once it can no longer reach N sightings within the window; a confirmed
track is kept (a seep does not move), up to ``max_tracks``.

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


@dataclass(frozen=True)
class TrackerConfig:
    """How sightings become confirmed plumes.

    The defaults are ``benchmarks/detection.py``'s: at the thesis' settings (block clustering,
    extended returns rejected), 3 of 4 sweeps within 1 m confirm 81-86 % of the plumes seen in 4
    or more sweeps (refined centre error median 0.07-0.09 m, p90 0.25-0.26 m; seeds 13 and 7)
    while clutter-only scenes give 0.000-0.002 confirmed false plumes per sweep; 4 of 5 confirms
    77-81 %, one sweep later, for 0.000; 2 of 3 86-91 % but 0.005-0.007 false per sweep. A 0.5 m
    gate confirms fewer plumes (81-84 % at 3 of 4) and no fewer false ones.

    Attributes
    ----------
    confirm_hits, window : int
        Confirmed once seen in ``confirm_hits`` of the last ``window`` sweeps (N of M).
    gate_m : float
        A cluster joins the nearest track whose centre is within this many metres.
    min_sigma_m : float
        Floor of the scatter of one sighting, for the uncertainty of tracks seen a few times.
    max_tracks : int
        Tracks kept at most; the least recently seen go first.
    """

    confirm_hits: int = 3
    window: int = 4
    gate_m: float = 1.0
    min_sigma_m: float = 0.3
    max_tracks: int = 200

    def __post_init__(self):
        for name in ("confirm_hits", "window", "max_tracks"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"TrackerConfig.{name} must be a whole number >= 1, got {value!r}")
        if self.confirm_hits > self.window:
            raise ValueError(f"TrackerConfig.confirm_hits ({self.confirm_hits}) cannot exceed "
                             f"window ({self.window})")
        for name in ("gate_m", "min_sigma_m"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                    math.isfinite(value) and value > 0):
                raise ValueError(f"TrackerConfig.{name} must be a positive number, got {value!r}")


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
    confirmed: bool = False
    confirmed_scan: int | None = None

    @property
    def sightings(self) -> int:
        return len(self.scans)

    @property
    def x(self) -> float:
        return float(np.mean([p[0] for p in self.points]))

    @property
    def y(self) -> float:
        return float(np.mean([p[1] for p in self.points]))

    @property
    def radius(self) -> float:
        return float(np.mean([p[2] for p in self.points]))

    def uncertainty(self, min_sigma_m: float) -> float:
        """1-sigma radial uncertainty of the mean centre, metres: sqrt((sx^2 + sy^2) / n), each
        sighting's scatter at least ``min_sigma_m`` per axis."""
        xy = np.asarray(self.points, float)[:, :2]
        n = len(xy)
        variance = xy.var(axis=0, ddof=1) if n > 1 else np.zeros(2)
        variance = np.maximum(variance, min_sigma_m ** 2)
        return float(math.sqrt(variance.sum() / n))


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
        """Add one sweep's clusters, ``(x, y, radius)`` tuples or objects with ``x_m``, ``y_m``,
        ``radius_m`` (a :class:`~auvplume.detection.Cluster`); call it for every sweep, also
        for those with none. Returns every confirmed plume so far (:attr:`confirmed`)."""
        config = self.config
        self.scan += 1
        points = [_point(c) for c in clusters]
        centres = [(t.x, t.y) for t in self.tracks]
        members: dict[int, list] = {}
        fresh: list[list] = []  # clusters starting new tracks, grouped
        for point in points:
            index = _nearest(centres, point, config.gate_m)
            if index is not None:
                members.setdefault(index, []).append(point)
                continue
            group = _nearest([_mean(g)[:2] for g in fresh], point, config.gate_m)
            if group is None:
                fresh.append([point])
            else:
                fresh[group].append(point)
        for index, found in members.items():
            track = self.tracks[index]
            track.scans.append(self.scan)
            track.points.append(_mean(found))
        for group in fresh:
            track = PlumeTrack(self._next_id, [self.scan], [_mean(group)])
            self._next_id += 1
            self.tracks.append(track)
        oldest = self.scan - config.window + 1
        for track in self.tracks:
            if not track.confirmed and sum(s >= oldest for s in track.scans) >= config.confirm_hits:
                track.confirmed, track.confirmed_scan = True, self.scan
        self.tracks = [t for t in self.tracks if t.confirmed or self._can_confirm(t)]
        if len(self.tracks) > config.max_tracks:
            self.tracks.sort(key=lambda t: t.scans[-1], reverse=True)
            del self.tracks[config.max_tracks:]
            self.tracks.sort(key=lambda t: t.track_id)
        return self.confirmed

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


def _point(cluster) -> tuple[float, float, float]:
    if hasattr(cluster, "x_m"):
        return float(cluster.x_m), float(cluster.y_m), float(cluster.radius_m)
    x, y, radius = cluster
    return float(x), float(y), float(radius)


def _mean(points) -> tuple[float, float, float]:
    """One sighting from the clusters that joined a track: their mean centre, largest radius."""
    points = np.asarray(points, float)
    x, y = points[:, :2].mean(axis=0)
    return float(x), float(y), float(points[:, 2].max())


def _nearest(centres, point, gate_m: float) -> int | None:
    """Index of the centre nearest ``point`` within ``gate_m``, or None."""
    best, best_distance = None, math.inf
    for index, (x, y) in enumerate(centres):
        distance = math.hypot(point[0] - x, point[1] - y)
        if distance <= gate_m and distance < best_distance:
            best, best_distance = index, distance
    return best
