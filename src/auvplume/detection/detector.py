"""The plume detector (thesis ch. 3): pings and navigation in, georeferenced clusters out.

Per ping (cheap, :meth:`Detector.add_ping`): range-gating (Eq. 3.1-3.2) and segmentation,
stored by device angle with the navigation at that moment. Per sweep (heavy,
:meth:`Detector.process`, thread-safe): grid conversion, clustering, the rejection of extended
returns (seabed, surface, walls, ring-down: :mod:`auvplume.detection.clutter`, not in the thesis;
``reject_extended=False`` leaves it out) and georeferencing of a snapshot, so a MOOS app can
process one sweep on a worker thread while pings keep arriving.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from auvplume.detection.clustering import METHODS, ClusterResult, cluster
from auvplume.detection.clutter import extended_returns
from auvplume.detection.geometry import (
    FULL_TURN,
    NavState,
    PolarGrid,
    SonarMount,
    body_to_local,
    image_to_instrument,
    instrument_bearing_grads,
)
from auvplume.detection.sweep import SweepTracker
from auvplume.ping360 import units
from auvplume.ping360.settings import SonarSettings
from auvplume.tunable import bounds_of, check_tunables, same_as, tunable


@dataclass
class DetectorConfig:
    """The detector's parameters (thesis Table 3.1), with the thesis' values as defaults.

    Attributes
    ----------
    segmentation_threshold_percent : float
        A sample is a positive detection when strictly greater than this share of 255.
    block_width_m : float
        Clustering block width in metres.
    min_fill_percent : float
        A block is high-density when more than this share of its pixels is positive.
    noise_range_m : float
        Samples nearer than this are zeroed (the transmit ring-down).
    image_width_px : int
        Width of the square Cartesian grid.
    instrument_offset_x_m, instrument_offset_y_m : float
        Sonar position from the navigation reference: metres forward and to starboard.
    range_m : float
        Sonar range, used when a ping's own range is unknown (no sample period).
    speed_of_sound : float
        m/s, for a ping's range from its sample period (Eq. 3.2).
    clustering_method : {"block", "dbscan"}
    mount : SonarMount
    reject_extended : bool
        Drop clusters that are extended returns (seabed, surface, walls, ring-down), the stage
        after clustering in :mod:`auvplume.detection.clutter`; False gives the thesis' clusters.
    """

    segmentation_threshold_percent: float = tunable(
        30.0, "Segmentation threshold, percent of full scale (0-255); samples above it are positive "
        "detections", lo=0, hi=100)
    block_width_m: float = tunable(1.0, "Clustering block width, metres", lo=0.01)
    min_fill_percent: float = tunable(30.0, "Minimum fill threshold of a high-density block, percent",
                                      lo=0, hi=100)
    noise_range_m: float = tunable(2.0, "Range-gate: samples nearer than this (m) are zeroed", lo=0)
    image_width_px: int = tunable(400, "Width (= height) of the Cartesian grid, pixels", lo=16, hi=4096)
    instrument_offset_x_m: float = same_as(SonarMount, "offset_forward_m")
    instrument_offset_y_m: float = same_as(SonarMount, "offset_starboard_m")
    range_m: float = tunable(15.0, "Sonar range, m, for pings without a sample period",
                             **bounds_of(SonarSettings, "range_m"))
    speed_of_sound: float = tunable(1500.0, "Speed of sound, m/s, for a ping's range (Eq. 3.2)",
                                    **bounds_of(SonarSettings, "speed_of_sound"))
    clustering_method: str = tunable("block", "block (the thesis' block clustering) or dbscan",
                                     choices=METHODS)
    mount: SonarMount = SonarMount()
    reject_extended: bool = tunable(
        True, "Drop clusters that are extended returns (seabed, surface, wall, ring-down: a line or "
        "arc across the beams, not a blob); false gives the thesis' Algorithm 1 clusters")

    def __post_init__(self):
        check_tunables(self)
        if not isinstance(self.mount, SonarMount):
            raise ValueError(f"DetectorConfig.mount must be a SonarMount, got {self.mount!r}")


@dataclass(frozen=True)
class Cluster:
    """One detection, georeferenced.

    Attributes
    ----------
    x_m, y_m : float
        Centre in local metres east and north (Eq. 3.6-3.13).
    radius_m : float
        Eq. 3.14.
    lat, lon : float or None
        Centre in degrees (WGS84), when the detector knows the mission origin.
    row, col, radius_px : float
        Centre and radius in grid pixels.
    sonar_range_m : float
        Distance of the centre from the sonar.
    device_angle : int
        The scanned beam nearest the centre, whose navigation placed it.
    sonar_x_m, sonar_y_m : float
        Where the sonar was at that beam, local metres: the cross-sweep confirmation tells a
        return that moves with the vehicle (a surface or seabed ring) from one that stays.
    beside_ratio : float
        How dense the beams just beside it are near its range, as a share of its own density
        (:func:`~auvplume.detection.clutter.extended_returns`; NaN when not measured): about 0
        beside a plume, higher beside a piece of a wall that speckle broke off.
    echo_spread : float
        The spread of the echo over its pixels, standard deviation over mean of the range-gated
        intensities (NaN when not measured): a bubble column fills the beam and echoes evenly
        (0.28 in the benchmark's plumes, median), a fish school is a few strong point targets
        among weak ones (0.35).
    """

    x_m: float
    y_m: float
    radius_m: float
    lat: float | None
    lon: float | None
    row: float
    col: float
    radius_px: float
    sonar_range_m: float = math.nan
    device_angle: int = -1
    sonar_x_m: float = math.nan
    sonar_y_m: float = math.nan
    beside_ratio: float = math.nan
    echo_spread: float = math.nan


@dataclass(frozen=True, eq=False)
class Sweep:
    """A finished sweep: a consistent snapshot that :meth:`Detector.process` works from.

    Attributes
    ----------
    segmented : ndarray of uint8, shape (400, n_samples)
        Segmented beams (0/1), row = device angle; zero where no beam was received.
    intensities : ndarray of uint8, shape (400, n_samples)
        The range-gated intensities of the same beams.
    present : ndarray of bool, shape (400,)
        Device angles received in this sweep.
    nav : ndarray of float64, shape (400, 3)
        x, y, heading recorded with each beam (NaN where absent); see :meth:`nav_at`.
    times : ndarray of float64, shape (400,)
        The time given with each beam (NaN where absent or not given), so the nav can be
        filled in later at each beam's own time.
    angles : tuple of int
        Device angles in the order received.
    range_m : float
        Sonar range of the beams.
    scan_index : int
        1 for the detector's first sweep, 2 for the next...
    complete : bool
        True when the sweep ran limit to limit (or a whole turn); False for the first sweep
        when it began mid-sector, after a jump of the head or a settings change, and for
        :meth:`Detector.flush`.
    num_steps : int
        Gradians between beams; gaps narrower than a step are filled from the nearest beam.
    """

    segmented: np.ndarray
    intensities: np.ndarray
    present: np.ndarray
    nav: np.ndarray
    times: np.ndarray
    angles: tuple
    range_m: float
    scan_index: int
    complete: bool
    num_steps: int = 1

    def nav_at(self, angle: int) -> NavState:
        x, y, heading = self.nav[angle]
        return NavState(float(x), float(y), float(heading))


@dataclass
class SweepResult:
    """What the detector found in one sweep.

    Attributes
    ----------
    scan_index : int
    clusters : list of Cluster
        Sorted by radius, largest first.
    rejected : list of (Cluster, str)
        Clusters dropped as extended returns, with the reason
        (:func:`~auvplume.detection.clutter.extended_returns`; "... (core kept)" when the
        plume-like core of one is in ``clusters`` instead); empty when that stage is off.
    cluster_result : ClusterResult
        The clustering images, on the grid.
    grid : ndarray of uint8
        The segmented Cartesian grid that was clustered (0/1, bow up, starboard right).
    intensity_grid : ndarray of uint8
        The range-gated intensities on the same grid, for pictures (computed when first read).
    block_width_px : int
    clustering_secs, total_secs : float
        Time spent clustering, and in all of :meth:`Detector.process`.
    range_m : float
    complete : bool
        As :attr:`Sweep.complete`.
    """

    scan_index: int
    clusters: list
    cluster_result: ClusterResult
    grid: np.ndarray
    block_width_px: int
    clustering_secs: float
    total_secs: float
    range_m: float = math.nan
    complete: bool = True
    rejected: list = field(default_factory=list)
    _intensity_grid: object = field(default=None, repr=False, compare=False)

    @property
    def intensity_grid(self) -> np.ndarray:
        if callable(self._intensity_grid):
            self._intensity_grid = self._intensity_grid()
        return self._intensity_grid


def ping_range_m(sample_period: int, num_samples: int, speed_of_sound: float) -> float:
    """Total range of a ping from its sample period in 25 ns ticks (Eq. 3.2).

    Examples
    --------
    >>> round(ping_range_m(222, 1200, 1500.0), 3)
    4.995
    """
    return units.range_m(sample_period, num_samples, speed_of_sound)


def beam_of(ping) -> tuple[int, np.ndarray]:
    """A ping's device angle and its samples as uint8; ValueError says what is wrong with it.

    ``ping`` needs ``angle`` (device gradians 0..399) and ``data`` (samples 0..255), as
    :class:`auvplume.ping360.messages.Ping` has.
    """
    data = ping.data
    if isinstance(data, (bytes, bytearray, memoryview)):
        data = np.frombuffer(data, np.uint8)
    data = np.asarray(data)
    if data.ndim != 1:
        raise ValueError(f"ping data must be one beam of samples, got shape {data.shape}")
    if data.dtype != np.uint8:
        if data.size and (data.dtype.kind not in "iu" or data.min() < 0 or data.max() > 255):
            raise ValueError("ping data must be 8-bit intensities 0..255")
        data = data.astype(np.uint8)
    angle = ping.angle
    if isinstance(angle, bool) or not isinstance(angle, (int, np.integer)) or not 0 <= angle < FULL_TURN:
        raise ValueError(f"ping angle must be a whole number of gradians 0..399, got {angle!r}")
    return int(angle), data


def range_gate(intensities: np.ndarray, noise_range_m: float, range_m: float) -> np.ndarray:
    """A copy with the samples within ``noise_range_m`` of the sonar zeroed (Eq. 3.1).

    Examples
    --------
    >>> range_gate(np.full(10, 200, np.uint8), noise_range_m=1.2, range_m=5.0)
    array([  0,   0, 200, 200, 200, 200, 200, 200, 200, 200], dtype=uint8)
    """
    gated = np.array(intensities, dtype=np.uint8, copy=True)
    n_noise = int(noise_range_m / range_m * len(gated))
    gated[: max(0, n_noise)] = 0
    return gated


def segment(intensities: np.ndarray, threshold_percent: float) -> np.ndarray:
    """1 where an intensity is strictly greater than ``threshold_percent`` of 255, else 0.

    Examples
    --------
    >>> segment(np.array([76, 77, 255, 0], np.uint8), 30.0)   # 30 % of 255 = 76.5
    array([0, 1, 1, 0], dtype=uint8)
    """
    return (np.asarray(intensities) > threshold_percent / 100.0 * 255.0).view(np.uint8)


class _Buffer:
    """The sweep being accumulated."""

    def __init__(self, num_samples: int, range_m: float):
        self.num_samples = num_samples
        self.range_m = range_m
        self.segmented = np.zeros((FULL_TURN, num_samples), np.uint8)
        self.intensities = np.zeros((FULL_TURN, num_samples), np.uint8)
        self.present = np.zeros(FULL_TURN, bool)
        self.nav = np.full((FULL_TURN, 3), np.nan)
        self.times = np.full(FULL_TURN, np.nan)
        self.angles: list[int] = []
        self.whole = True  # no settings change or jump cut it short

    def store(self, angle, gated, segmented, nav: NavState, time: float):
        self.intensities[angle] = gated
        self.segmented[angle] = segmented
        self.present[angle] = True
        self.nav[angle] = (nav.x, nav.y, nav.heading)
        self.times[angle] = time
        self.angles.append(angle)

    def to_sweep(self, scan_index: int, complete: bool, num_steps: int) -> Sweep:
        return Sweep(self.segmented, self.intensities, self.present, self.nav, self.times,
                     tuple(self.angles), self.range_m, scan_index, complete, num_steps)


class Detector:
    """Feed pings and navigation; get clusters per sweep (thesis Fig. 3.3).

    Parameters
    ----------
    config : DetectorConfig, optional
    origin : (lat, lon), optional
        Mission origin (MOOS ``LatOrigin``, ``LongOrigin``); without it clusters have no lat/lon.

    Notes
    -----
    :meth:`add_ping` and :meth:`set_sector` change the detector and belong to one thread;
    :meth:`process` only reads its :class:`Sweep` and the configuration, so sweeps can be
    processed on another thread (or several) while pings keep arriving.

    Examples
    --------
    A 5 m sweep from 150 to 250 gradians with a strong echo 2.5 m out at device angle 195:

    >>> from types import SimpleNamespace as Ping
    >>> config = DetectorConfig(block_width_m=0.25, noise_range_m=0.5, instrument_offset_x_m=0.0)
    >>> detector = Detector(config)
    >>> detector.set_sector(150, 250)
    >>> def ping(angle):
    ...     data = np.zeros(1200, np.uint8)
    ...     if 190 <= angle <= 200:
    ...         data[560:640] = 200
    ...     return Ping(angle=angle, data=data, sample_period=222)
    >>> results = [detector.feed(ping(a), NavState(0.0, 0.0, 0.0)) for a in range(150, 251)]
    >>> result = results[-1]
    >>> len(result.clusters), round(result.clusters[0].sonar_range_m, 1)
    (1, 2.5)
    """

    def __init__(self, config: DetectorConfig | None = None, origin: tuple[float, float] | None = None):
        self.config = config if config is not None else DetectorConfig()
        self.origin = origin
        self._local_grid = None
        if origin is not None:
            from auvplume.geodesy import LocalGrid

            self._local_grid = LocalGrid(float(origin[0]), float(origin[1]))
        self.tracker = SweepTracker()
        self.num_steps = 1
        self._buffer: _Buffer | None = None
        self.scan_count = 0
        self.ignored_pings = 0  # pings without data (head moves with transmit = 0)

    # -- accumulation (one thread) -------------------------------------------------------------

    def set_sector(self, start_grads=None, stop_grads=None, num_steps: int = 1) -> None:
        """Sector limits (device gradians, clockwise from start to stop) and the step.

        ``None`` limits end sweeps on reversals and whole turns only. The sweep in progress is
        dropped.
        """
        self.tracker = SweepTracker(start_grads, stop_grads, num_steps)
        self.num_steps = self.tracker.num_steps
        self._buffer = None

    def add_ping(self, ping, nav: NavState, time: float = math.nan) -> Sweep | None:
        """Gate, segment and store one ping; the finished :class:`Sweep` when it ends one.

        ``ping`` needs ``angle`` (device gradians), ``data`` (uint8 samples) and
        ``sample_period`` (25 ns ticks; 0 or None: use ``config.range_m``), as
        :class:`auvplume.ping360.messages.Ping` has; ``time`` is kept with the beam
        (:attr:`Sweep.times`). A ping without data is ignored; a bad one raises ValueError and
        leaves the detector as it was.
        """
        angle, data = beam_of(ping)
        if len(data) == 0:
            self.ignored_pings += 1
            return None
        config = self.config
        sample_period = getattr(ping, "sample_period", None)
        if sample_period:
            range_m = ping_range_m(sample_period, len(data), config.speed_of_sound)
        else:
            range_m = config.range_m
        if not (math.isfinite(range_m) and range_m > 0):
            raise ValueError(f"ping range must be positive, got {range_m!r} m")
        gated = range_gate(data, config.noise_range_m, range_m)
        segmented = segment(gated, config.segmentation_threshold_percent)

        done = self.tracker.update(angle)
        buffer = self._buffer
        if buffer is None or self.tracker.restarted:
            buffer = self._buffer = _Buffer(len(data), range_m)
        elif buffer.num_samples != len(data) or buffer.range_m != range_m:
            # Settings changed: the beams so far cannot share a grid with this one.
            buffer = self._buffer = _Buffer(len(data), range_m)
            buffer.whole = False
        buffer.store(angle, gated, segmented, nav, time)
        if not done:
            return None
        self.scan_count += 1
        sweep = buffer.to_sweep(self.scan_count, self.tracker.last_sweep_full and buffer.whole,
                                self.num_steps)
        self._buffer = _Buffer(len(data), range_m)
        if self.tracker.turned:  # the turning beam also begins the next sweep
            self._buffer.store(angle, gated, segmented, nav, time)
        return sweep

    def flush(self) -> Sweep | None:
        """The sweep in progress, marked incomplete (e.g. at the end of a log), or None."""
        buffer, self._buffer = self._buffer, None
        if buffer is None or not buffer.angles:
            return None
        self.scan_count += 1
        return buffer.to_sweep(self.scan_count, False, self.num_steps)

    def feed(self, ping, nav: NavState) -> SweepResult | None:
        """:meth:`add_ping` then, when a sweep ends, :meth:`process` (for offline use)."""
        sweep = self.add_ping(ping, nav)
        return None if sweep is None else self.process(sweep)

    # -- processing (thread-safe) --------------------------------------------------------------

    @staticmethod
    def _beam_sources(present: np.ndarray, num_steps: int) -> np.ndarray:
        """For each device angle, the received beam that stands for it (-1: none).

        With ``num_steps`` > 1 the head skips angles; each is filled from the nearest beam within
        half a step, so the grid has no radial gaps.
        """
        angles = np.arange(FULL_TURN)
        source = np.where(present, angles, -1)
        best = np.where(present, 0, FULL_TURN)
        for offset in range(1, num_steps // 2 + 1):
            for sign in (-1, 1):
                candidate = (angles + sign * offset) % FULL_TURN
                better = present[candidate] & (offset < best)
                source = np.where(better, candidate, source)
                best = np.where(better, offset, best)
        return source

    def process(self, sweep: Sweep) -> SweepResult:
        """Grid, cluster, reject extended returns and georeference a sweep (thesis steps 3-5)."""
        started = time.perf_counter()
        config = self.config
        width = config.image_width_px
        source = self._beam_sources(sweep.present, sweep.num_steps)
        rows = source[config.mount.device_angle_of_grid_row()]
        rows = rows[np.r_[FULL_TURN - 1, 0:FULL_TURN, 0]]  # wrapped by one row each side
        missing = rows < 0
        rows = np.where(missing, 0, rows)
        polar = sweep.segmented[rows]
        polar[missing] = 0
        gridder = PolarGrid.get(sweep.segmented.shape[1], width)
        grid = gridder.convert_wrapped(polar)

        polar_intensity = None

        def intensity_grid(box=None):
            nonlocal polar_intensity
            if polar_intensity is None:
                polar_intensity = sweep.intensities[rows]
                polar_intensity[missing] = 0
            return gridder.convert_wrapped(polar_intensity, box)

        clustering_started = time.perf_counter()
        result = cluster(grid, sweep.range_m, config.block_width_m, config.min_fill_percent,
                         config.clustering_method)
        clustering_secs = time.perf_counter() - clustering_started

        reasons, cores, beside = [None] * result.num_clusters, {}, [math.nan] * result.num_clusters
        if config.reject_extended:
            reasons, cores, beside = extended_returns(sweep.segmented, sweep.present, source, result,
                                                      sweep.range_m, config.noise_range_m,
                                                      sweep.num_steps, config.mount)
        found = [self._georeference(sweep, source, row, col, radius, ratio)
                 for (row, col), radius, ratio in zip(result.centers, result.radii, beside)]
        kept = [i for i, why in enumerate(reasons) if why is None]
        for i in kept:   # the echo's spread over its pixels, all within its radius of its centre
            (row, col), radius = result.centers[i], result.radii[i]
            box = (slice(max(0, int(row - radius)), int(row + radius) + 2),
                   slice(max(0, int(col - radius)), int(col + radius) + 2))
            values = intensity_grid(box)[result.clusters[box] == i + 1]
            mean = float(values.mean()) if values.size else 0.0
            if mean > 0:
                found[i] = dataclasses.replace(found[i], echo_spread=float(values.std()) / mean)
        clusters = [found[i] for i in kept]
        clusters += [self._georeference(sweep, source, *core) for core in cores.values()]
        clusters.sort(key=lambda c: c.radius_px, reverse=True)
        rejected = [(c, why + (" (core kept)" if i in cores else "")) for i, (c, why)
                    in enumerate(zip(found, reasons)) if why is not None]
        return SweepResult(
            scan_index=sweep.scan_index,
            clusters=clusters,
            cluster_result=result,
            grid=grid,
            block_width_px=result.block_width_px,
            clustering_secs=clustering_secs,
            total_secs=time.perf_counter() - started,
            range_m=sweep.range_m,
            complete=sweep.complete,
            rejected=rejected,
            _intensity_grid=intensity_grid,
        )

    def _georeference(self, sweep: Sweep, source: np.ndarray, row, col, radius_px,
                      beside_ratio: float = math.nan) -> Cluster:
        config = self.config
        width = config.image_width_px
        forward, starboard = image_to_instrument(row, col, width, sweep.range_m)
        bearing = instrument_bearing_grads(forward, starboard)
        angle = int(round(config.mount.device_angle(bearing))) % FULL_TURN
        beam = int(source[angle])
        if beam < 0:  # not scanned in this sweep: the nearest beam that was
            scanned = np.flatnonzero(sweep.present)
            distance = np.abs((scanned - angle + FULL_TURN // 2) % FULL_TURN - FULL_TURN // 2)
            beam = int(scanned[np.argmin(distance)])
        nav = sweep.nav_at(beam)
        east, north = body_to_local(forward + config.instrument_offset_x_m,
                                    starboard + config.instrument_offset_y_m, nav)
        sonar_east, sonar_north = body_to_local(config.instrument_offset_x_m, config.instrument_offset_y_m, nav)
        lat = lon = None
        if self._local_grid is not None:
            lat, lon = (float(v) for v in self._local_grid.to_latlon(east, north))
        k = 2.0 * sweep.range_m / width
        return Cluster(
            x_m=float(east), y_m=float(north), radius_m=float(radius_px * k), lat=lat, lon=lon,
            row=float(row), col=float(col), radius_px=float(radius_px),
            sonar_range_m=float(math.hypot(forward, starboard)), device_angle=beam,
            sonar_x_m=float(sonar_east), sonar_y_m=float(sonar_north),
            beside_ratio=float(beside_ratio),
        )
