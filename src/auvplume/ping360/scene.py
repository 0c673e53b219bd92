"""The acoustic scene the Ping360 simulator looks at: plumes, seabed, surface and sonar artefacts.

Everything is plain numpy and MOOS-free. A :class:`Scene` turns one ping (vehicle pose, device
angle and the ping's sampling settings) into the 8-bit intensities a Ping360 would return:

- bubble plumes: vertical columns (centre, radius, density, top and bottom depth). A plume's echo
  is its density times the fraction of the 25° vertical beam it fills at that range, so a plume
  that ends above or below the vehicle only shows once the beam has spread far enough to reach it;
- the seabed (water depth minus vehicle depth = altitude) and the sea surface, seen as the ring
  where the lower/upper beam edge meets them, weighted by the vertical beam pattern;
- the near-field ring-down: the first few percent of the samples are saturated;
- multiplicative Rayleigh speckle, and the radial lines of electrical noise of thesis Fig. 4.14
  (a whole beam raised to a low level, visible at a 10 % threshold but not at 30 %);
- clutter that is not a plume: fish schools (point scatterers at one depth that swim, so they
  move between sweeps) and walls (vertical planes from the surface to the seabed, such as a quay
  or a cliff).

Moving things are placed at the ping's ``time`` (simulated seconds), which the simulator passes.

Geometry: local frame x east, y north (metres); compass heading in degrees; depth positive down.
Sample i of N lies at slant range i·R/N with R = c·sample_period·25 ns·N/2 (Ping Viewer's
convention, ping360-protocol.md §4). The mount is the detector's ``SonarMount`` (device angle 200 at
the bow, clockwise, the sonar 3 m forward of the navigation reference by default).
"""
from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any, Sequence

import numpy as np

from auvplume.tunable import problems, tunable

from . import units
from .units import SonarMount

GAIN_FACTORS = {0: 0.5, 1: 1.0, 2: 2.0}  # gain_setting low / normal / high
_RAYLEIGH_UNIT_MEAN = math.sqrt(2.0 / math.pi)  # Rayleigh scale whose mean is 1


class SceneError(ValueError):
    """A scene file or value that cannot be used; the message names the key (and file)."""


@dataclass(frozen=True)
class Pose:
    """Vehicle navigation state: local metres (east, north), compass heading (deg), depth (m)."""
    x: float = 0.0
    y: float = 0.0
    heading: float = 0.0
    depth: float = 20.0


Mount = SonarMount   # the scene's ``mount`` section: ``auvplume.ping360.units.SonarMount``


@dataclass(frozen=True)
class Plume:
    """A bubble plume: a vertical column between ``top_depth`` and ``bottom_depth``.

    ``density`` is the mean echo (fraction of full scale at normal gain) where the plume fills
    the beam. ``bottom_depth=None`` means it rises from the seabed; ``top_depth=0`` reaches the
    surface.
    """
    x: float
    y: float
    radius: float = tunable(2.0, "Plume radius, metres", lo=0.1)
    density: float = tunable(0.8, "Mean echo where the plume fills the beam (0 = no plume)", lo=0, hi=1)
    top_depth: float = tunable(0.0, "Depth the bubbles rise to, metres", lo=0)
    bottom_depth: float | None = None

    def __post_init__(self) -> None:
        for name, problem in problems(self)[:1]:
            raise SceneError(f"{name} = {getattr(self, name)!r} {problem}")
        if self.bottom_depth is not None:
            _check(self.bottom_depth > self.top_depth, "bottom_depth", self.bottom_depth,
                   "must be deeper than top_depth")


@dataclass(frozen=True)
class FishSchool:
    """A school of ``count`` fish spread over a disc of ``radius`` around (``x``, ``y``) at
    ``time`` 0, ``thickness`` metres thick about ``depth``, swimming at (``vx``, ``vy``) m/s.

    Each fish is a point scatterer whose echo is ``strength`` on the beam axis, weighted by the
    horizontal and vertical beam patterns; where the fish sit inside the school is drawn from
    ``seed``, so a school is the same whatever the scene's seed.
    """
    x: float
    y: float
    depth: float = 20.0
    radius: float = 2.0
    thickness: float = 2.0
    count: int = 60
    strength: float = 0.7
    vx: float = 0.0
    vy: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        _check(self.radius > 0, "radius", self.radius, "must be > 0")
        _check(self.thickness >= 0, "thickness", self.thickness, "must be >= 0")
        _check(self.depth >= 0, "depth", self.depth, "must be >= 0")
        _check(int(self.count) == self.count and self.count >= 1, "count", self.count,
               "must be a whole number >= 1")
        _check(0 <= self.strength <= 1, "strength", self.strength, "must be within 0..1")

    def fish(self, time: float = 0.0) -> np.ndarray:
        """(count, 3) east, north, depth of every fish at ``time``."""
        offsets = _fish_offsets(int(self.count), self.radius, self.thickness, int(self.seed))
        return offsets + (self.x + self.vx * time, self.y + self.vy * time, self.depth)


@functools.lru_cache(maxsize=64)
def _fish_offsets(count: int, radius: float, thickness: float, seed: int) -> np.ndarray:
    """Where each fish sits in its school, drawn once from ``seed`` (a simulated sonar asks for
    every beam)."""
    rng = np.random.default_rng(seed)
    r = radius * np.sqrt(rng.random(count))
    a = rng.random(count) * 2 * math.pi
    offsets = np.column_stack([r * np.sin(a), r * np.cos(a), (rng.random(count) - 0.5) * thickness])
    offsets.flags.writeable = False
    return offsets


@dataclass(frozen=True)
class Wall:
    """A vertical wall from the surface to the seabed along the segment (x0, y0)-(x1, y1).

    A beam that hits it echoes ``strength`` times the cosine of the incidence angle (a rough,
    Lambert-like face), spread in range over the footprint of the beam on the wall.
    """
    x0: float
    y0: float
    x1: float
    y1: float
    strength: float = 0.6

    def __post_init__(self) -> None:
        _check(math.hypot(self.x1 - self.x0, self.y1 - self.y0) > 0, "x1", self.x1,
               "must make a segment of non-zero length")
        _check(0 <= self.strength <= 1, "strength", self.strength, "must be within 0..1")


@dataclass(frozen=True)
class Track:
    """A scripted vehicle track: a constant pose, or waypoints followed at a constant speed.

    With waypoints, heading points along the current leg; ``loop`` returns to the first
    waypoint and starts over, otherwise the vehicle holds at the last one.
    """
    pose: Pose = Pose()
    waypoints: tuple[tuple[float, float], ...] = ()
    speed: float = 1.5
    loop: bool = True

    def __post_init__(self) -> None:
        if self.waypoints:
            _check(self.speed > 0, "speed", self.speed, "must be > 0")

    def pose_at(self, t: float) -> Pose:
        """Pose after ``t`` simulated seconds."""
        points = list(self.waypoints)
        if len(points) < 2:
            if points:
                return replace(self.pose, x=points[0][0], y=points[0][1])
            return self.pose
        if self.loop:
            points.append(points[0])
        legs = [(a, b, math.dist(a, b)) for a, b in zip(points, points[1:])]
        total = sum(length for _, _, length in legs)
        travelled = self.speed * max(t, 0.0)
        if total <= 0:
            return replace(self.pose, x=points[0][0], y=points[0][1])
        if self.loop:
            travelled %= total
        heading = self.pose.heading
        for (ax, ay), (bx, by), length in legs:
            if length == 0:
                continue
            heading = math.degrees(math.atan2(bx - ax, by - ay)) % 360.0
            if travelled <= length:
                f = travelled / length
                return Pose(ax + f * (bx - ax), ay + f * (by - ay), heading, self.pose.depth)
            travelled -= length
        end = points[-1]
        return Pose(end[0], end[1], heading, self.pose.depth)


def _check(ok: bool, name: str, value: Any, rule: str) -> None:
    if not ok:
        raise SceneError(f"{name} = {value!r} {rule}")


_LISTS = ("plumes", "schools", "walls")   # the Scene fields that hold things in the water


@dataclass
class Scene:
    """The water column around the vehicle, seen through a Ping360. Seedable (``seed``)."""
    plumes: Sequence[Plume] = ()
    schools: Sequence[FishSchool] = ()
    walls: Sequence[Wall] = ()
    water_depth: float = tunable(25.0, "Flat seabed depth, metres", lo=1)
    speed_of_sound: float = 1500.0      # true sound speed in the water (m/s)
    background: float = 0.03            # volume reverberation floor (fraction of full scale)
    seabed_strength: float = 0.1        # peak of the seabed ring
    surface_strength: float = 0.1       # peak of the surface ring
    speckle: float = 1.0                # 0: none .. 1: fully Rayleigh, multiplicative
    ringdown_fraction: float = 0.035    # saturated near field, fraction of the range ...
    ringdown_min_m: float = 0.1         # ... but at least this long
    noise_line_probability: float = 0.02  # chance that a ping carries an electrical-noise line
    noise_line_level: float = 0.2       # floor it puts under the beam (±25 % jitter)
    vertical_beam_deg: float = 25.0
    horizontal_beam_deg: float = 2.0
    mount: SonarMount = field(default_factory=SonarMount)
    track: Track = field(default_factory=Track)  # used when no live pose source is given
    seed: int | None = None

    def __post_init__(self) -> None:
        self.plumes = tuple(self.plumes)
        self.schools = tuple(self.schools)
        self.walls = tuple(self.walls)
        for name, problem in problems(self)[:1]:
            raise SceneError(f"{name} = {getattr(self, name)!r} {problem}")
        _check(1000 <= self.speed_of_sound <= 2000, "speed_of_sound", self.speed_of_sound,
               "must be within 1000..2000 m/s")
        for name in ("background", "seabed_strength", "surface_strength", "speckle",
                     "ringdown_fraction", "noise_line_probability", "noise_line_level"):
            value = getattr(self, name)
            _check(0 <= value <= 1, name, value, "must be within 0..1")
        _check(self.ringdown_min_m >= 0, "ringdown_min_m", self.ringdown_min_m, "must be >= 0")
        _check(0 < self.vertical_beam_deg < 180, "vertical_beam_deg", self.vertical_beam_deg,
               "must be within 0..180")
        _check(0 < self.horizontal_beam_deg < 90, "horizontal_beam_deg",
               self.horizontal_beam_deg, "must be within 0..90")
        self.rng = np.random.default_rng(self.seed)
        half = math.radians(self.vertical_beam_deg / 2)
        self._tan_vertical = math.tan(half)
        self._tan_horizontal = math.tan(math.radians(self.horizontal_beam_deg / 2))
        self._half_vertical = half
        grazing = np.linspace(1e-4, math.pi / 2, 2000)
        self._boundary_peak = float(np.max(self._boundary_shape(grazing)))

    # -- the model ------------------------------------------------------------------------

    def _boundary_shape(self, grazing: np.ndarray) -> np.ndarray:
        """Echo of a flat boundary against its grazing angle: vertical beam pattern (-3 dB at
        the beam edge) times Lambert-like sin(grazing) backscatter."""
        return np.exp(-math.log(2) * (grazing / self._half_vertical) ** 2) * np.sin(grazing)

    def _boundary(self, ranges: np.ndarray, distance: float, strength: float) -> np.ndarray:
        if strength <= 0 or distance <= 0:
            return np.zeros_like(ranges)
        sin_grazing = np.divide(distance, ranges, out=np.full_like(ranges, 2.0), where=ranges > 0)
        seen = sin_grazing < 1.0
        shape = np.zeros_like(ranges)
        shape[seen] = self._boundary_shape(np.arcsin(sin_grazing[seen]))
        return strength * shape / self._boundary_peak

    def _fish(self, level: np.ndarray, ranges: np.ndarray, pose: Pose, sonar, beam_dir,
              time: float) -> None:
        """Add every fish's echo: a point target through the beam patterns, ~0.1 m long in range."""
        fish = np.concatenate([school.fish(time) for school in self.schools])
        strength = np.concatenate([np.full(int(s.count), s.strength) for s in self.schools])
        dx, dy, dz = fish[:, 0] - sonar[0], fish[:, 1] - sonar[1], fish[:, 2] - pose.depth
        along = dx * beam_dir[0] + dy * beam_dir[1]
        lateral = dx * beam_dir[1] - dy * beam_dir[0]
        horizontal = np.hypot(along, lateral)
        off_axis = np.arctan2(np.abs(lateral), along)
        elevation = np.arctan2(dz, horizontal)
        weight = strength * np.exp(-math.log(2) * ((off_axis / math.radians(
            self.horizontal_beam_deg / 2)) ** 2 + (elevation / self._half_vertical) ** 2))
        slant = np.hypot(horizontal, dz)
        dr = ranges[1] - ranges[0] if len(ranges) > 1 else 1.0
        seen = (along > 0) & (weight > 1e-3) & (slant < ranges[-1] + dr)
        sigma = 0.1  # m: a fish's length and the pulse, in range
        half = int(math.ceil(3 * sigma / dr))
        r, w = slant[seen, None], weight[seen, None]
        index = np.rint(r / dr).astype(int) + np.arange(-half, half + 1)
        keep = (index >= 0) & (index < len(level))
        np.add.at(level, index[keep], (w * np.exp(-0.5 * ((index * dr - r) / sigma) ** 2))[keep])

    def _walls(self, level: np.ndarray, ranges: np.ndarray, sonar, beam_dir) -> None:
        """Add the echo of each wall the beam hits: from the axis' hit at slant range rho out to
        where the vertical beam edge meets it (rho / cos 12.5 deg), fading nearer than rho over the
        horizontal footprint."""
        ux, uy = beam_dir
        half_h = math.radians(self.horizontal_beam_deg / 2)
        for wall in self.walls:
            wx, wy = wall.x1 - wall.x0, wall.y1 - wall.y0
            length = math.hypot(wx, wy)
            denom = ux * wy - uy * wx
            if abs(denom) < 1e-9 * length:
                continue  # the beam runs along the wall
            px, py = wall.x0 - sonar[0], wall.y0 - sonar[1]
            rho = (px * wy - py * wx) / denom
            t = (px * uy - py * ux) / denom
            if rho <= 0 or not 0 <= t <= 1:
                continue
            cos_incidence = abs(denom) / length
            incidence = math.acos(min(1.0, cos_incidence))
            footprint = max(rho * math.tan(half_h) * math.tan(incidence), 0.05)
            beyond = ranges >= rho
            elevation = np.arccos(np.minimum(1.0, rho / np.maximum(ranges, 1e-9)))
            pattern = np.where(beyond, np.exp(-math.log(2) * (elevation / self._half_vertical) ** 2),
                               np.exp(-((rho - ranges) / footprint) ** 2))
            level += wall.strength * cos_incidence * pattern

    def echo_level(self, pose: Pose, device_angle: float, number_of_samples: int,
                   sample_period: int, speed_of_sound: float | None = None,
                   time: float = 0.0) -> np.ndarray:
        """Mean echo per sample (fraction of full scale at normal gain), before speckle, gain,
        noise lines and ring-down: the deterministic part of :meth:`beam`. ``time`` (simulated
        seconds) places whatever moves: the fish schools."""
        c = self.speed_of_sound if speed_of_sound is None else speed_of_sound
        n = int(number_of_samples)
        range_m = units.range_m(sample_period, n, c)
        ranges = np.arange(n, dtype=np.float64) * (range_m / n)
        level = np.full(n, self.background)
        level += self._boundary(ranges, self.water_depth - pose.depth, self.seabed_strength)
        level += self._boundary(ranges, pose.depth, self.surface_strength)
        if not (self.plumes or self.schools or self.walls):
            return level
        sx, sy = self.mount.sonar_position(pose.x, pose.y, pose.heading)
        beta = math.radians(self.mount.bearing_deg(pose.heading, device_angle))
        ux, uy = math.sin(beta), math.cos(beta)          # along the beam
        if self.schools:
            self._fish(level, ranges, pose, (sx, sy), (ux, uy), time)
        if self.walls:
            self._walls(level, ranges, (sx, sy), (ux, uy))
        half_width = ranges * self._tan_horizontal       # horizontal beam half-width
        beam_half_height = ranges * self._tan_vertical   # vertical beam half-height
        for plume in self.plumes:
            dx, dy = plume.x - sx, plume.y - sy
            along = dx * ux + dy * uy
            lateral = abs(dx * uy - dy * ux)
            edge = 0.1 * plume.radius
            reach = plume.radius + 6 * edge
            if (lateral - range_m * self._tan_horizontal > reach or along < -reach
                    or along > range_m + reach):
                continue
            lateral_eff = np.maximum(lateral - half_width, 0.0)
            distance = np.hypot(ranges - along, lateral_eff)
            horizontal = 1.0 / (1.0 + np.exp(np.minimum((distance - plume.radius) / edge, 50)))
            bottom = self.water_depth if plume.bottom_depth is None else plume.bottom_depth
            overlap = (np.minimum(pose.depth + beam_half_height, bottom)
                       - np.maximum(pose.depth - beam_half_height, plume.top_depth))
            inside = float(plume.top_depth <= pose.depth <= bottom)
            vertical = np.divide(np.maximum(overlap, 0.0), 2 * beam_half_height,
                                 out=np.full(n, inside), where=beam_half_height > 1e-9)
            level += plume.density * horizontal * vertical
        return level

    def ringdown_m(self, range_m: float) -> float:
        """Length of the saturated near field for a ping of this range."""
        return max(self.ringdown_min_m, self.ringdown_fraction * range_m)

    def beam(self, pose: Pose, device_angle: float, number_of_samples: int, sample_period: int,
             speed_of_sound: float | None = None, gain: int = 1, time: float = 0.0) -> np.ndarray:
        """One ping's intensities (uint8, ``number_of_samples`` long), with speckle and artefacts.

        ``speed_of_sound`` is the water's (defaults to the scene's); ``gain`` the gain_setting;
        ``time`` the ping's simulated time in seconds.
        """
        c = self.speed_of_sound if speed_of_sound is None else speed_of_sound
        n = int(number_of_samples)
        if n <= 0:
            return np.zeros(0, dtype=np.uint8)
        level = self.echo_level(pose, device_angle, n, sample_period, c, time)
        rng = self.rng
        if self.speckle > 0:
            fading = rng.rayleigh(_RAYLEIGH_UNIT_MEAN, n)
            level *= (1.0 - self.speckle) + self.speckle * fading
        level *= GAIN_FACTORS.get(int(gain), 1.0)
        if self.noise_line_probability > 0 and rng.random() < self.noise_line_probability:
            # the interference sets a floor under the echo: a radial line seen at a 10 %
            # segmentation threshold but not at 30 %, whatever lies along it (Fig. 4.14)
            np.maximum(level, self.noise_line_level * (1.0 + 0.25 * rng.standard_normal(n)),
                       out=level)
        range_m = units.range_m(sample_period, n, c)
        ringdown = self.ringdown_m(range_m)
        if ringdown > 0:
            ranges = np.arange(n) * (range_m / n)
            tail = np.exp(-np.maximum(ranges - ringdown, 0.0) / (0.5 * ringdown))
            np.maximum(level, tail, out=level)
        return np.clip(level * 255.0 + 0.5, 0, 255).astype(np.uint8)

    # -- files ------------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """The scene as a JSON-able dict in the file format :func:`load_scene` reads."""
        out = {f.name: getattr(self, f.name) for f in fields(self)
               if f.name not in _LISTS + ("mount", "track", "seed")}
        out["mount"] = asdict(self.mount)
        for key in _LISTS:
            out[key] = [asdict(item) for item in getattr(self, key)]
        track = {"pose": [self.track.pose.x, self.track.pose.y, self.track.pose.heading,
                          self.track.pose.depth]}
        if self.track.waypoints:
            track.update(waypoints=[list(p) for p in self.track.waypoints],
                         speed=self.track.speed, loop=self.track.loop)
        out["track"] = track
        return out


def default_scene(seed: int | None = None) -> Scene:
    """Holyrood-like default: 25 m of water, the vehicle at 20 m depth (5 m altitude), a plume
    from the seabed to 5 m depth 17 m ahead of the sonar and a fainter, smaller one to port."""
    return Scene(
        plumes=(Plume(x=0.0, y=20.0, radius=2.0, density=0.8, top_depth=5.0),
                Plume(x=-12.0, y=25.0, radius=1.0, density=0.6, top_depth=12.0)),
        track=Track(pose=Pose(0.0, 0.0, 0.0, 20.0)),
        seed=seed,
    )


def __getattr__(name: str):
    """The file loader's names (``ping360.scene_file``), importable from here as before."""
    if name in ("load_scene", "scene_from_dict", "parse_waypoints"):
        from auvplume.ping360 import scene_file

        return getattr(scene_file, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
