"""Detection fidelity against ground truth: how often the detector finds a plume, how far off.

The simulator's scene (``auvplume.ping360.scene``) knows where every plume is; this script puts
the detector (``auvplume.detection``, no MOOS) in front of it, in process, over seeded random
scenarios, and measures what the thesis could not (ch. 4.3, 5):

- **plume scenes**: one plume at 3-50 m from the sonar, radius 0.5-5 m, bubble density 0.3-0.9,
  range setting 10/20/30/50 m, gain 0-2, background, speckle and noise lines varied, any heading,
  speed 0-2 m/s, a third of them turning (2-8 deg/s) during the sweeps, sector 50-400 grads,
  NUM_STEPS 1-4. A plume counts as found in a sweep when a cluster centre lies within
  max(1 m, plume radius) of its true centre; the centre error is that cluster's distance from the
  truth in the local frame; clusters farther than radius + 1 m from the plume are false;
- **clutter scenes** (no plume): fish schools swimming between sweeps, a seabed or a wall within
  the range, surface returns (a shallow vehicle), a long ring-down, frequent noise lines. Every
  cluster there is false.

Every ping of a scenario is fed to each detector configuration (both clustering methods at the
thesis' Table 4.1 settings, block clustering at two other tunings and, as ``alg1``, at the
thesis' settings without the extended-return rejection), each beam with the vehicle's pose at its own
ping time (the pose pPlumeDetector interpolates), and every configuration's clusters go through
the cross-sweep confirmation (``auvplume.detection.tracking``) at several N-of-M settings.
Ping timing is the device's (``auvplume.ping360.sim.Timing``: motor step, listening time, 30 ms).
Then the real recordings under ``../shared/data/ping360`` with the settings the detector README
recommends for them.

    python benchmarks/detection.py [--scenarios N] [--clutter N] [--seed S] [--quick] [--jobs N]

The scenarios are drawn in order and then run on ``--jobs`` processes (default: one per CPU);
every scene has its own seed, so the figures do not depend on the number of processes.

It exits 1 when a done-when figure of issues 13 and 21 is missed (the table says which).
"""
from __future__ import annotations

import argparse
import math
import multiprocessing
import os
import resource
import sys
import time
from collections import defaultdict
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path

import numpy as np

from auvplume.detection import (Detector, DetectorConfig, NavState, PlumeTracker, SonarMount,
                                TrackerConfig)
from auvplume.ping360.scene import FishSchool, Mount, Plume, Pose, Scene, Wall
from auvplume.ping360.settings import SectorScan, in_sector, samples_and_period, sector_angles
from auvplume.ping360.sim import Timing
from auvplume.survey import Detection, plan_survey

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("AUVPLUME_SHARED", REPO.parent / "shared")) / "data" / "ping360"
GRADS = 400
SAMPLES = 1200
RANGE_SETTINGS = (10.0, 20.0, 30.0, 50.0)
RANGE_BANDS = ((3, 10), (10, 20), (20, 30), (30, 50))
SPEED_BANDS = ((0.0, 0.5), (0.5, 1.0), (1.0, 1.5), (1.5, 2.01))
RADIUS_BANDS = ((0.5, 1.0), (1.0, 2.5), (2.5, 5.01))
CLUTTER_KINDS = ("fish", "wall", "seabed", "surface", "ringdown", "noise lines")
THESIS = dict(segmentation_threshold_percent=30.0, block_width_m=1.0, min_fill_percent=30.0)
TUNINGS = {  # name -> segmentation / clustering settings (the rest is Table 4.1)
    "thesis": THESIS,
    "spill": dict(THESIS, block_width_m=2.0, min_fill_percent=50.0),
    "fine": dict(THESIS, block_width_m=0.5),
}
METHODS = ("block", "dbscan")
# DBSCAN costs 10-100x the block kernel per sweep (benchmarks/clustering.py), so it runs at the
# thesis settings only, to keep the whole benchmark within 3 minutes on two cores.
# "alg1" is the thesis' Algorithm 1 alone, without the extended-return rejection that follows
# clustering by default (auvplume.detection.clutter): what that stage removes, and costs
CONFIG_NAMES = ("block thesis", "dbscan thesis", "block thesis alg1", "block spill", "block fine")
DEFAULT_TRACKING = TrackerConfig()
FIXED_GATE = dict(gate_radius_fraction=0.0, gate_range_fraction=0.0)
# every sighting counts, beside a boundary or not, echoing evenly or not
NO_CLUTTER_RULES = dict(boundary_ratio=math.inf, spotty_spread=math.inf)
CONFIRMATIONS = {  # name -> cross-sweep confirmation
    "every cluster (1 of 1)": TrackerConfig(1, 1, **FIXED_GATE, **NO_CLUTTER_RULES),
    "3 of 4, fixed 1 m gate (round 1)": TrackerConfig(3, 4, 1.0, **FIXED_GATE, **NO_CLUTTER_RULES),
    "2 of 2, no clutter rules (round 2)": replace(DEFAULT_TRACKING, window=2, **NO_CLUTTER_RULES),
    "2 of 3, no clutter rules": replace(DEFAULT_TRACKING, **NO_CLUTTER_RULES),
    "2 of 3, boundary rule only": replace(DEFAULT_TRACKING, spotty_spread=math.inf),
    "2 of 3, echo-spread rule only": replace(DEFAULT_TRACKING, boundary_ratio=math.inf),
    "default": DEFAULT_TRACKING,
    "default, 2 of 2": replace(DEFAULT_TRACKING, window=2),
    "default, 3 of 4": replace(DEFAULT_TRACKING, confirm_hits=3, window=4),
    "default, boundary ratio 0.4": replace(DEFAULT_TRACKING, boundary_ratio=0.4),
    "default, echo spread 0.32": replace(DEFAULT_TRACKING, spotty_spread=0.32),
    "default, echo spread 0.36": replace(DEFAULT_TRACKING, spotty_spread=0.36),
    "default, steady 0.4 m": replace(DEFAULT_TRACKING, steady_m=0.4),
    "default, never steady": replace(DEFAULT_TRACKING, steady_m=0.0),
    "default, fixed 1 m gate": replace(DEFAULT_TRACKING, **FIXED_GATE),
}
FISH_METRES_PER_SWEEP = (0.2, 2.0)
CONFIRM_WITHIN = 4      # issue 21: confirmed within 4 sweeps of the first sight
SURVEY_WIDTH_M = 40.0   # the simulated mission's survey area
TIMING = Timing()
PLUME_SWEEPS, CLUTTER_SWEEPS = 6, 12


# -- scenarios -----------------------------------------------------------------------------------

@dataclass
class Scenario:
    kind: str                     # "plume" or a clutter kind
    scene: Scene
    pose: Pose                    # at time 0
    speed: float                  # m/s along the heading
    turn_rate: float              # deg/s, clockwise positive
    range_m: float
    gain: int
    sector: tuple[int, int]
    num_steps: int
    sweeps: int
    noise_range_m: float = 2.0
    plume: Plume | None = None

    def pose_at(self, t: float) -> Pose:
        """The vehicle on a straight line or an arc of constant turn rate."""
        h0 = math.radians(self.pose.heading)
        w = math.radians(self.turn_rate)
        if abs(w) < 1e-9:
            dx, dy = self.speed * t * math.sin(h0), self.speed * t * math.cos(h0)
        else:
            r = self.speed / w
            dx = r * (math.cos(h0) - math.cos(h0 + w * t))
            dy = r * (math.sin(h0 + w * t) - math.sin(h0))
        heading = (self.pose.heading + self.turn_rate * t) % 360.0
        return Pose(self.pose.x + dx, self.pose.y + dy, heading, self.pose.depth)


def _sector(rng, bow=200) -> tuple[int, int]:
    width = int(rng.choice([50, 100, 100, 160, 240, 400]))
    if width >= GRADS:
        return 0, 399
    start = int(rng.integers(bow - width + 10, bow - 10 + 1)) % GRADS  # the bow inside, mostly
    return start, (start + width) % GRADS


def _scene_noise(rng) -> dict:
    return dict(background=float(rng.uniform(0.02, 0.06)), speckle=float(rng.uniform(0.6, 1.0)),
                noise_line_probability=float(rng.uniform(0.0, 0.05)))


def plume_scenario(rng) -> Scenario:
    depth = float(rng.uniform(10, 30))
    altitude = float(rng.uniform(4, 20))
    radius = float(np.exp(rng.uniform(np.log(0.5), np.log(5.0))))
    distance = float(rng.uniform(3, 50))
    range_m = min(r for r in RANGE_SETTINGS if r >= distance + radius + 1) if (
        distance + radius + 1 <= RANGE_SETTINGS[-1]) else RANGE_SETTINGS[-1]
    if rng.random() < 0.3:  # sometimes a longer range than needed
        range_m = float(rng.choice([r for r in RANGE_SETTINGS if r >= range_m]))
    start, stop = _sector(rng)
    num_steps = int(rng.choice([1, 1, 2, 3, 4]))
    width = (stop - start) % GRADS or GRADS
    margin = math.degrees(math.asin(min(1.0, radius / distance))) / 0.9 + 3
    if width >= GRADS - 1:
        device = float(rng.uniform(0, GRADS))
    else:
        device = start + float(rng.uniform(min(margin, width / 2), max(width - margin, width / 2)))
    heading = float(rng.uniform(0, 360))
    turning = rng.random() < 0.33
    scenario = Scenario("plume", None, Pose(0.0, 0.0, heading, depth), speed=float(rng.uniform(0, 2)),
                        turn_rate=float(rng.uniform(2, 8) * rng.choice([-1, 1])) if turning else 0.0,
                        range_m=range_m, gain=int(rng.choice([0, 1, 1, 2])), sector=(start, stop),
                        num_steps=num_steps, sweeps=PLUME_SWEEPS)
    # placed from where the vehicle is in the middle of the run, so that it moves and turns
    # about the plume rather than away from it
    pose = scenario.pose_at(PLUME_SWEEPS / 2 * sweep_secs(range_m, start, stop, num_steps))
    mount = Mount()
    bearing = math.radians(mount.bearing_deg(pose.heading, device))
    sx, sy = mount.sonar_position(pose.x, pose.y, pose.heading)
    plume = Plume(sx + distance * math.sin(bearing), sy + distance * math.cos(bearing),
                  radius=radius, density=float(rng.uniform(0.3, 0.9)),
                  top_depth=float(rng.uniform(0, max(depth - 3, 0.5))))
    scenario.scene = Scene(plumes=[plume], water_depth=depth + altitude,
                           seed=int(rng.integers(1 << 31)), **_scene_noise(rng))
    scenario.plume = plume
    return scenario


def clutter_scenario(rng, kind: str) -> Scenario:
    depth = float(rng.uniform(10, 30))
    altitude = float(rng.uniform(8, 30))
    range_m = float(rng.choice(RANGE_SETTINGS))
    heading = float(rng.uniform(0, 360))
    pose = Pose(0.0, 0.0, heading, depth)
    values = dict(water_depth=depth + altitude, **_scene_noise(rng))
    speed = float(rng.uniform(0, 2))
    h = math.radians(heading)
    ahead = lambda d, off=0.0: (3 * math.sin(h) + d * math.sin(h + off), 3 * math.cos(h) + d * math.cos(h + off))
    if kind == "fish":
        schools = []
        for _ in range(int(rng.integers(1, 3))):
            x, y = ahead(float(rng.uniform(5, range_m - 2)), float(rng.uniform(-0.7, 0.7)))
            swim = float(rng.uniform(0, 2 * math.pi))
            v = float(rng.uniform(*FISH_METRES_PER_SWEEP))  # per sweep: made m/s below
            radius = float(rng.uniform(1, 4))
            schools.append(FishSchool(x, y, depth=depth + float(rng.uniform(-2, 2)),
                                      radius=radius, thickness=float(rng.uniform(0.5, 3)),
                                      count=int(radius ** 2 * rng.uniform(1, 6)),  # 0.3-2 fish/m2
                                      strength=float(rng.uniform(0.4, 0.9)),
                                      vx=v * math.sin(swim), vy=v * math.cos(swim),
                                      seed=int(rng.integers(1 << 31))))
        values["schools"] = schools
    elif kind == "wall":
        d = float(rng.uniform(5, range_m - 1))
        centre = ahead(d, float(rng.uniform(-0.5, 0.5)))
        along = h + math.pi / 2 + float(rng.uniform(-0.8, 0.8))
        half = float(rng.uniform(5, 30))  # a quay, a ship's hull, a rock face
        values["walls"] = [Wall(centre[0] - half * math.sin(along), centre[1] - half * math.cos(along),
                                centre[0] + half * math.sin(along), centre[1] + half * math.cos(along),
                                strength=float(rng.uniform(0.3, 0.8)))]
        speed = float(rng.uniform(0, 0.5))  # it must not run into it during the scenario
    elif kind == "seabed":
        values.update(water_depth=depth + float(rng.uniform(1.5, 6)),
                      seabed_strength=float(rng.uniform(0.1, 0.3)))
    elif kind == "surface":
        depth = float(rng.uniform(1.5, 6))
        pose = replace(pose, depth=depth)
        values.update(water_depth=depth + altitude, surface_strength=float(rng.uniform(0.1, 0.3)))
    elif kind == "ringdown":
        range_m = float(rng.choice([30.0, 50.0]))
        values.update(ringdown_fraction=float(rng.uniform(0.02, 0.05)))
    elif kind == "noise lines":
        values.update(noise_line_probability=float(rng.uniform(0.1, 0.3)),
                      noise_line_level=float(rng.uniform(0.1, 0.22)))  # seen at 10 %, not 30 %
    start, stop = _sector(rng)
    turning = kind != "wall" and rng.random() < 0.33
    scene_seed = int(rng.integers(1 << 31))   # drawn in the order of the earlier runs
    turn_rate = float(rng.uniform(2, 8) * rng.choice([-1, 1])) if turning else 0.0
    gain, num_steps = int(rng.choice([0, 1, 1, 2])), int(rng.choice([1, 1, 2, 3, 4]))
    if kind == "fish":  # swimming so many metres between two sweeps
        per_sweep = sweep_secs(range_m, start, stop, num_steps)
        values["schools"] = [replace(school, vx=school.vx / per_sweep, vy=school.vy / per_sweep)
                             for school in values["schools"]]
    return Scenario(kind, Scene(seed=scene_seed, **values), pose, speed=speed,
                    turn_rate=turn_rate, range_m=range_m, gain=gain, sector=(start, stop),
                    num_steps=num_steps, sweeps=CLUTTER_SWEEPS)


def sweep_secs(range_m: float, start: int, stop: int, num_steps: int) -> float:
    """How long the device takes to scan the sector once (``auvplume.ping360.sim.Timing``)."""
    n, period = samples_and_period(range_m, SAMPLES)
    return len(sector_angles(start, stop, num_steps)) * (TIMING.motor_s(0, num_steps) + TIMING.ping_s(period, n))


# -- running the detectors -----------------------------------------------------------------------

@dataclass
class Ping:
    angle: int
    data: np.ndarray
    sample_period: int


@dataclass
class SweepOutcome:
    clusters: list
    secs: float
    nav: np.ndarray       # (400, 3) per-beam nav of the sweep
    present: np.ndarray
    times: np.ndarray     # (400,) ping time per beam
    complete: bool


def configs() -> dict[str, DetectorConfig]:
    out = {}
    for name in CONFIG_NAMES:
        method, tuning, *alg1 = name.split()
        out[name] = DetectorConfig(clustering_method=method, reject_extended=not alg1,
                                   **TUNINGS[tuning])
    return out


def run_scenario(scenario: Scenario, detector_configs: dict) -> dict[str, list[SweepOutcome]]:
    """Ping the scene as the device would, feed every detector; the completed sweeps of each."""
    n, period = samples_and_period(scenario.range_m, SAMPLES, scenario.scene.speed_of_sound)
    detectors = {}
    for name, config in detector_configs.items():
        detector = Detector(replace(config, noise_range_m=scenario.noise_range_m))
        detector.set_sector(*scenario.sector, scenario.num_steps)
        detectors[name] = detector
    outcomes = {name: [] for name in detectors}
    times = np.full(GRADS, np.nan)
    scan = SectorScan(*scenario.sector, scenario.num_steps)
    t, head = 0.0, scenario.sector[0]
    sweeps = 0
    while sweeps < scenario.sweeps:
        angle = next(scan)
        t += TIMING.motor_s(head, angle) + TIMING.ping_s(period, n)
        head = angle
        pose = scenario.pose_at(t)
        ping = Ping(angle, scenario.scene.beam(pose, angle, n, period, gain=scenario.gain, time=t),
                    period)
        nav = NavState(pose.x, pose.y, pose.heading)
        times[angle] = t
        ended = False
        for name, detector in detectors.items():
            sweep = detector.add_ping(ping, nav)
            if sweep is None:
                continue
            ended = True
            started = time.perf_counter()
            result = detector.process(sweep)
            secs = time.perf_counter() - started
            outcomes[name].append(SweepOutcome(result.clusters, secs, sweep.nav.copy(),
                                               sweep.present.copy(), times.copy(), sweep.complete))
        if ended:
            sweeps += 1
    return outcomes


def plume_in_view(scenario: Scenario, outcome: SweepOutcome):
    """(range from the sonar, time) when a beam of this sweep pointed at the plume centre, or None
    when the sweep never looked at it (out of the sector or out of range)."""
    plume, mount = scenario.plume, scenario.scene.mount
    best = None
    for angle in np.flatnonzero(outcome.present):
        x, y, heading = outcome.nav[angle]
        sx, sy = mount.sonar_position(x, y, heading)
        distance = math.hypot(plume.x - sx, plume.y - sy)
        bearing = math.degrees(math.atan2(plume.x - sx, plume.y - sy))
        device = mount.device_angle_toward(heading, bearing)
        off = abs((device - angle + GRADS / 2) % GRADS - GRADS / 2)
        if best is None or off < best[0]:
            best = (off, distance, device)
    if best is None:
        return None
    off, distance, device = best
    margin = math.degrees(math.asin(min(1.0, plume.radius / max(distance, 1e-6)))) / 0.9
    start, stop = scenario.sector
    full = (stop - start) % GRADS in (0, GRADS - 1)
    inside = full or all(in_sector(int(round(device + s)) % GRADS, start, stop)
                         for s in (-margin, margin))
    if (off > scenario.num_steps + 1 or not inside
            or distance < scenario.noise_range_m + plume.radius
            or distance > scenario.range_m - plume.radius):
        return None
    return distance


def band_of(value, bands):
    for lo, hi in bands:
        if lo <= value < hi:
            return (lo, hi)
    return None


# -- scoring -------------------------------------------------------------------------------------

@dataclass
class Score:
    sweeps: int = 0
    found: int = 0
    errors: list = field(default_factory=list)
    false: int = 0
    secs: list = field(default_factory=list)

    def add(self, other: "Score") -> None:
        self.sweeps += other.sweeps
        self.found += other.found
        self.errors += other.errors
        self.false += other.false
        self.secs += other.secs

    def cells(self) -> list[str]:
        if not self.sweeps:
            return ["-"] * 5
        rate = f"{100 * self.found / self.sweeps:.0f}%"
        med = f"{np.median(self.errors):.2f}" if self.errors else "-"
        p90 = f"{np.percentile(self.errors, 90):.2f}" if self.errors else "-"
        return [rate, med, p90, f"{self.false / self.sweeps:.2f}", f"{1e3 * np.median(self.secs):.1f}"]


def score_plume_sweep(scenario: Scenario, outcome: SweepOutcome) -> Score:
    plume = scenario.plume
    d = [math.hypot(c.x_m - plume.x, c.y_m - plume.y) for c in outcome.clusters]
    near = [e for e in d if e <= max(1.0, plume.radius)]
    false = sum(e > plume.radius + 1.0 for e in d)
    return Score(1, int(bool(near)), [min(near)] if near else [], false, [outcome.secs])


@dataclass
class Confirmation:
    """What one tracker made of one scenario's sweeps."""
    false: int                  # confirmed plumes away from the truth
    hit: bool                   # the plume confirmed
    latency: int | None         # sweeps from the first sweep that found it to its confirmation
    error: float | None         # refined centre error of the confirmed plume, m
    found_sweeps: int           # sweeps with a cluster on the plume
    waypoints_all: int          # survey waypoints from every cluster (the thesis' pSurveyPlanner) ...
    false_waypoints_all: int    # ... of them farther than half a survey area from the plume
    false_waypoints_confirmed: int  # the same, planning from the confirmed plumes
    plume_waypoint_confirmed: bool  # a waypoint within half a survey area of the plume (confirmed)


def on_plume(plume, x, y) -> bool:
    return plume is not None and math.hypot(x - plume.x, y - plume.y) <= max(1.0, plume.radius)


def confirmations(scenario: Scenario, sweeps: list[SweepOutcome], config: TrackerConfig) -> Confirmation:
    """One tracker over the scenario's sweeps, judged against the truth (the scene's plume), and
    the survey waypoints pSurveyPlanner would plan from every cluster or from the confirmed."""
    tracker = PlumeTracker(config)
    plume, first, found = scenario.plume, None, 0
    for number, outcome in enumerate(sweeps, start=1):
        tracker.update(outcome.clusters)
        if any(on_plume(plume, c.x_m, c.y_m) for c in outcome.clusters):
            found += 1
            first = first or number
    false, hit = 0, None
    for p in tracker.confirmed:
        if on_plume(plume, p.x, p.y):
            if hit is None or p.sightings > hit.sightings:
                hit = p
        elif plume is None or math.hypot(p.x - plume.x, p.y - plume.y) > plume.radius + 1.0:
            false += 1

    def far(points):
        return sum(plume is None or math.hypot(x - plume.x, y - plume.y) > SURVEY_WIDTH_M / 2 for x, y in points)

    every = [Detection(c.x_m, c.y_m, c.radius_m) for o in sweeps for c in o.clusters]
    planned_all = plan_survey(every, SURVEY_WIDTH_M, (0.0, 0.0)) if every else np.zeros((0, 2))
    planned = plan_survey([Detection(p.x, p.y, p.radius) for p in tracker.confirmed], SURVEY_WIDTH_M,
                          (0.0, 0.0)) if tracker.confirmed else np.zeros((0, 2))
    waypoints = dict(waypoints_all=len(planned_all), false_waypoints_all=far(planned_all),
                     false_waypoints_confirmed=far(planned),
                     plume_waypoint_confirmed=len(planned) > far(planned))
    if hit is None:
        return Confirmation(false, False, None, None, found, **waypoints)
    return Confirmation(false, True, hit.confirmed_scan - first, math.hypot(hit.x - plume.x, hit.y - plume.y),
                        found, **waypoints)


def evaluate(scenario: Scenario, detector_configs: dict):
    """One scenario: every configuration's sweeps, and their confirmations at every N of M."""
    outcomes = run_scenario(scenario, detector_configs)
    confirmed = {name: {label: confirmations(scenario, sweeps, config)
                        for label, config in CONFIRMATIONS.items()} for name, sweeps in outcomes.items()}
    return outcomes, confirmed


def run_all(scenarios: list, detector_configs: dict, jobs: int) -> list:
    """:func:`evaluate` for every scenario, in order, on ``jobs`` processes (1: in this one)."""
    if jobs <= 1:
        return [evaluate(s, detector_configs) for s in scenarios]
    sys.stdout.flush()
    with multiprocessing.get_context("fork").Pool(jobs) as pool:
        return pool.map(partial(evaluate, detector_configs=detector_configs), scenarios, chunksize=1)


# -- nav jumps ------------------------------------------------------------------------------------

JUMP_M = (20.0, 400.0)
JUMP_STOPS, JUMP_SWEEPS_PER_STOP = 4, 3
NAV_RATE_HZ = 10.0


@dataclass
class JumpScenario:
    """A vehicle whose nav jumps (a reset, a teleport in the simulator) between and within
    sweeps: ``offsets[k]`` is added to its pose from ``jump_times[k - 1]`` on; one plume in view
    at every stop, whole (well inside the sector and the range, the vehicle slow enough not to
    reach it), so that what is measured is where the jump puts it, not a partial view."""
    base: Scenario
    jump_times: list
    offsets: list
    plumes: list

    def pose_at(self, t: float) -> Pose:
        pose = self.base.pose_at(t)
        k = sum(t >= j for j in self.jump_times)
        dx, dy = self.offsets[k]
        return Pose(pose.x + dx, pose.y + dy, pose.heading, pose.depth)


def jump_scenario(rng) -> JumpScenario:
    range_m = 20.0
    start, stop = _sector(rng)
    while (stop - start) % GRADS and (stop - start) % GRADS < 100:  # the plume well inside, whole
        start, stop = _sector(rng)
    num_steps = int(rng.choice([1, 1, 2]))
    base = Scenario("jumps", None, Pose(0.0, 0.0, float(rng.uniform(0, 360)), 15.0),
                    speed=float(rng.uniform(0, 0.6)), turn_rate=0.0, range_m=range_m, gain=1,
                    sector=(start, stop), num_steps=num_steps, sweeps=JUMP_STOPS * JUMP_SWEEPS_PER_STOP)
    sweep_s = sweep_secs(range_m, start, stop, num_steps)
    # a jump every few sweeps, at any point of a sweep (between two sweeps or within one)
    jump_times = [(k + 1) * JUMP_SWEEPS_PER_STOP * sweep_s + float(rng.uniform(-0.5, 0.5)) * sweep_s
                  for k in range(JUMP_STOPS - 1)]
    offsets = [(0.0, 0.0)]
    for _ in jump_times:
        distance, direction = float(rng.uniform(*JUMP_M)), float(rng.uniform(0, 2 * math.pi))
        offsets.append((offsets[-1][0] + distance * math.sin(direction),
                        offsets[-1][1] + distance * math.cos(direction)))
    scenario = JumpScenario(base, jump_times, offsets, [])
    width = (stop - start) % GRADS or GRADS
    mount = Mount()
    edges = [0.0] + jump_times + [JUMP_STOPS * JUMP_SWEEPS_PER_STOP * sweep_s]
    for t0, t1 in zip(edges, edges[1:]):   # a plume in view from the middle of every stop
        pose = scenario.pose_at((t0 + t1) / 2)
        device = start + float(rng.uniform(0.4, 0.6)) * width
        bearing = math.radians(mount.bearing_deg(pose.heading, device))
        sx, sy = mount.sonar_position(pose.x, pose.y, pose.heading)
        distance = float(rng.uniform(7, 12))
        scenario.plumes.append(Plume(sx + distance * math.sin(bearing), sy + distance * math.cos(bearing),
                                     radius=float(rng.uniform(0.7, 2.0)), density=float(rng.uniform(0.6, 0.9)),
                                     top_depth=5.0))
    base.scene = Scene(plumes=scenario.plumes, water_depth=40.0, seed=int(rng.integers(1 << 31)),
                       **_scene_noise(rng))
    return scenario


def run_jumps(scenario: JumpScenario, jump_aware: bool = True) -> dict:
    """Ping the scene and publish the nav at 10 Hz, each stamped with its own time, through the
    sweep pipeline pPlumeDetector runs; every published cluster's distance to the nearest plume.
    ``jump_aware=False``: the pipeline's nav interpolated across jumps as if they were motion."""
    from auvplume.detection.navigation import NavHistory
    from auvplume.detection.pipeline import SweepPipeline

    base = scenario.base
    pipeline = SweepPipeline(DetectorConfig(range_m=base.range_m), confirmation=DEFAULT_TRACKING)
    if not jump_aware:
        pipeline.nav = NavHistory(max_speed=math.inf)
    pipeline.set_sector(*base.sector, base.num_steps)
    pipeline.set_sonar("RANGE", base.range_m)
    pipeline.set_sonar("TRANSMIT_ENABLE", 1)
    n, period = samples_and_period(base.range_m, SAMPLES)
    scan = SectorScan(*base.sector, base.num_steps)
    t, head, next_nav = 0.0, base.sector[0], 0.0
    distances, finished_sweeps = [], 0
    end = JUMP_STOPS * JUMP_SWEEPS_PER_STOP * sweep_secs(base.range_m, *base.sector, base.num_steps)
    while t < end:
        angle = next(scan)
        t += TIMING.motor_s(head, angle) + TIMING.ping_s(period, n)
        head = angle
        while next_nav <= t:
            pose = scenario.pose_at(next_nav)
            for field, value in (("x", pose.x), ("y", pose.y), ("heading", pose.heading)):
                pipeline.add_nav(field, value, next_nav)
            next_nav += 1.0 / NAV_RATE_HZ
        pose = scenario.pose_at(t)
        pipeline.add_ping(Ping(angle, base.scene.beam(pose, angle, n, period, gain=base.gain, time=t), period), t)
        for finished in pipeline.poll():
            finished_sweeps += 1
            for c in finished.process().clusters:
                distances.append(min(math.hypot(c.x_m - p.x, c.y_m - p.y) for p in scenario.plumes))
    return dict(distances=distances, sweeps=finished_sweeps, cut=pipeline.cut_sweeps,
                dropped=pipeline.dropped_sweeps)


def nav_jumps(out, count: int, seed: int, jobs: int) -> list[str]:
    """The nav-jump figures of issue 21; the done-when misses."""
    rng = np.random.default_rng(seed + 1)
    scenarios = [jump_scenario(rng) for _ in range(count)]
    runs = [(s, aware) for s in scenarios for aware in (True, False)]
    if jobs <= 1:
        results = [run_jumps(s, aware) for s, aware in runs]
    else:
        sys.stdout.flush()  # a forked worker must not inherit, and write again, what is buffered
        with multiprocessing.get_context("fork").Pool(jobs) as pool:
            results = pool.starmap(run_jumps, runs, chunksize=1)
    out(f"\n== nav jumps: {count} scenarios, {JUMP_STOPS - 1} jumps of {JUMP_M[0]:g}-{JUMP_M[1]:g} m each "
        f"(between and within sweeps), nav at {NAV_RATE_HZ:g} Hz, through SweepPipeline ==")
    misses = []
    for aware in (True, False):
        got = [r for (s, a), r in zip(runs, results) if a is aware]
        d = np.array([x for r in got for x in r["distances"]])
        within = int(np.sum(d <= 0.5))
        label = "jumps handled (default)" if aware else "interpolated across jumps (no jump handling)"
        out(f"  {label}: {len(d)} clusters published, {within} within 0.5 m of a plume "
            f"({100 * within / max(1, len(d)):.1f} %), farthest {d.max() if len(d) else 0:.2f} m, "
            f"median {np.median(d) if len(d) else 0:.2f} m; {sum(r['sweeps'] for r in got)} sweeps "
            f"published; {sum(r['cut'] for r in got)} straddled a jump: "
            f"{sum(r['cut'] - r['dropped'] for r in got)} processed without the few beams on the other side, "
            f"{sum(r['dropped'] for r in got)} dropped")
        if aware and within < len(d):
            misses.append(f"nav jumps: {len(d) - within} of {len(d)} clusters farther than 0.5 m from a plume")
    return misses


# -- the real recordings -------------------------------------------------------------------------

REAL_LOGS = [  # (file, settings the detector README recommends, sector, what to look for)
    ("duke_robosub/SampleTylerData.bin",
     dict(block_width_m=0.25, noise_range_m=0.5, instrument_offset_x_m=0.0), (150, 250),
     dict(range=(2.4, 2.75), angles=(192, 199))),
    ("junayed/2024-03-13_15-50-16_Gain_0.repacked.pingmsgs",
     dict(block_width_m=0.1, noise_range_m=0.3, instrument_offset_x_m=0.0), (150, 250), None),
]


def real_recordings(out) -> list[str]:
    from auvplume.ping360.log import iter_pings

    misses = []
    out("\n== real recordings (../shared/data/ping360), settings from the detector README ==")
    for relative, settings, sector, target in REAL_LOGS:
        path = SHARED / relative
        if not path.exists():
            out(f"{relative}: absent, skipped")
            continue
        pings = list(iter_pings(path))
        for method in METHODS:
            config = DetectorConfig(clustering_method=method, **settings)
            detector = Detector(config)
            detector.set_sector(*sector)
            tracker = PlumeTracker()
            results = []
            for ping in pings:
                result = detector.feed(ping, NavState(0.0, 0.0, 0.0))
                if result is not None:
                    results.append(result)
                    tracker.update(result.clusters)
            last = detector.flush()
            complete = [r for r in results if r.complete]
            counts = [len(r.clusters) for r in complete]
            head = (f"{relative} [{method}, block {config.block_width_m} m, fill "
                    f"{config.min_fill_percent:g} %, noise range {config.noise_range_m} m]: "
                    f"{len(results)} sweeps ({len(complete)} complete"
                    + (", a partial one at the end" if last is not None else "") + ")")
            out(head)
            out(f"  clusters per complete sweep: {counts}")
            if target is None:
                for r in results:
                    out(f"  sweep {r.scan_index} ({'complete' if r.complete else 'partial'}): "
                        + ("; ".join(f"{c.sonar_range_m:.2f} m at {c.device_angle} grads, r {c.radius_m:.2f} m"
                                     for c in r.clusters[:6]) or "none")
                        + (" ..." if len(r.clusters) > 6 else ""))
            else:
                (r_lo, r_hi), (a_lo, a_hi) = target["range"], target["angles"]
                hits = [[c for c in r.clusters if r_lo <= c.sonar_range_m <= r_hi
                         and a_lo <= c.device_angle <= a_hi] for r in complete]
                found = sum(bool(h) for h in hits)
                ranges = [h[0].sonar_range_m for h in hits if h]
                angles = [h[0].device_angle for h in hits if h]
                largest = sum(bool(h) and r.clusters[0] is h[0] for h, r in zip(hits, complete))
                out(f"  pool target ({r_lo}-{r_hi} m, device {a_lo}-{a_hi}): found in {found} of "
                    f"{len(complete)} complete sweeps (the largest cluster in {largest}), at "
                    f"{np.mean(ranges):.2f} ± {np.std(ranges):.2f} m, device angle "
                    f"{np.mean(angles):.1f} ± {np.std(angles):.1f}" if ranges else
                    f"  pool target: found in 0 of {len(complete)} complete sweeps")
                if found < len(complete):
                    misses.append(f"{relative} {method}: pool target in {found}/{len(complete)}")
            rejected = [f"{c.sonar_range_m:.2f} m at {c.device_angle} grads ({why})"
                        for r in results for c, why in r.rejected]
            out(f"  rejected as extended returns: {len(rejected)}"
                + (": " + "; ".join(rejected[:6]) + (" ..." if len(rejected) > 6 else "")
                   if rejected else ""))
            confirmed = tracker.confirmed
            out(f"  confirmed ({tracker.config.confirm_hits} of {tracker.config.window}): "
                + ("; ".join(f"({p.x:.2f}, {p.y:.2f}) r {p.radius:.2f} m, {p.sightings} sightings, "
                             f"± {p.uncertainty_m:.2f} m" for p in confirmed) or "none"))
    return misses


# -- report --------------------------------------------------------------------------------------

def pct(flags) -> str:
    return f"{100 * np.mean(flags):.0f}%" if len(flags) else "-"


def table(out, title, rows, names):
    out(f"\n{title}")
    head = f"{'':22s}" + "".join(f"| {n:^34s}" for n in names)
    out(head)
    out(f"{'':22s}" + "| found  med   p90  false  ms    " * len(names))
    for label, scores in rows:
        if not any(scores[n].sweeps for n in names):
            continue
        sweeps = max(scores[n].sweeps for n in names)
        out(f"{label:15s}{sweeps:6d} " + "".join(
            "| " + " ".join(f"{c:>5s}" for c in scores[n].cells()) + "     " for n in names))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--scenarios", type=int, default=90, help="plume scenarios (default %(default)s)")
    p.add_argument("--clutter", type=int, default=12, help="scenarios per clutter kind (default %(default)s)")
    p.add_argument("--seed", type=int, default=13)
    p.add_argument("--quick", action="store_true", help="a quarter of the scenarios")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                   help="processes to run the scenarios on (default: one per CPU, %(default)s)")
    args = p.parse_args(argv)
    if args.quick:
        args.scenarios, args.clutter = max(1, args.scenarios // 4), max(1, args.clutter // 4)
    out = print
    rng = np.random.default_rng(args.seed)
    detector_configs = configs()
    names = list(detector_configs)
    started = time.perf_counter()

    # every scenario is drawn here, in order, then run on ``--jobs`` processes: the figures do
    # not depend on how many (each scene carries its own seed), only the times do
    plume_scenarios = [plume_scenario(rng) for _ in range(args.scenarios)]
    clutter_scenarios = [(kind, clutter_scenario(rng, kind))
                         for kind in CLUTTER_KINDS for _ in range(args.clutter)]
    results = run_all(plume_scenarios + [s for _, s in clutter_scenarios], detector_configs,
                      args.jobs)

    # group -> config -> Score
    plume_scores = defaultdict(lambda: defaultdict(Score))
    confirm = defaultdict(lambda: defaultdict(list))  # (config, N, M) -> key -> values
    not_in_view = 0
    for scenario, (outcomes, confirmed) in zip(plume_scenarios, results):
        for name, sweeps in outcomes.items():
            counted = 0
            for outcome in sweeps:
                distance = plume_in_view(scenario, outcome)
                if distance is None:
                    not_in_view += name == names[0]
                    continue
                counted += 1
                s = score_plume_sweep(scenario, outcome)
                r = scenario.plume.radius
                groups = ["all", f"range {band_of(distance, RANGE_BANDS) or 'over 50'}",
                          f"speed {band_of(scenario.speed, SPEED_BANDS)}",
                          f"radius {band_of(r, RADIUS_BANDS)}",
                          "turning" if scenario.turn_rate else "straight",
                          f"gain {scenario.gain}"]
                echo = scenario.plume.density * {0: 0.5, 1: 1.0, 2: 2.0}[scenario.gain]
                if r >= 1.0 and distance <= 30 and scenario.speed <= 1.5:
                    groups.append("SEEP <=30m <=1.5")
                    groups.append("SEEP echo>=0.4" if echo >= 0.4 else "SEEP echo<0.4")
                for g in groups:
                    plume_scores[g][name].add(s)
            moving = scenario.speed >= 0.3 or scenario.turn_rate != 0
            for label, c in confirmed[name].items():
                key = confirm[(name, label)]
                key["plume false"].append(c.false)
                key["plume sweeps"].append(len(sweeps))
                key["false waypoints all"].append(c.false_waypoints_all)
                key["false waypoints confirmed"].append(c.false_waypoints_confirmed)
                # a true plume: the detector found it in enough sweeps for the default to confirm
                if c.found_sweeps < DEFAULT_TRACKING.confirm_hits:
                    continue
                key["plume waypoint confirmed"].append(c.plume_waypoint_confirmed)
                key["plume waypoint all"].append(c.waypoints_all > c.false_waypoints_all)
                for group in ("all", "moving" if moving else "still"):
                    key[f"{group} hit"].append(c.hit)
                    key[f"{group} in time"].append(c.hit and c.latency <= CONFIRM_WITHIN)
                    if c.hit:
                        key[f"{group} latency"].append(c.latency)
                        key[f"{group} err"].append(c.error)

    clutter_scores = defaultdict(lambda: defaultdict(Score))
    for (kind, scenario), (outcomes, confirmed) in zip(clutter_scenarios,
                                                       results[len(plume_scenarios):]):
        for name, sweeps in outcomes.items():
            for outcome in sweeps:
                s = Score(1, 0, [], len(outcome.clusters), [outcome.secs])
                mild = scenario.gain <= 1 and scenario.range_m <= 30
                for g in (kind, "all clutter", f"range setting {scenario.range_m:g} m",
                          f"gain {scenario.gain}", "gain<=1 <=30m" if mild else "gain 2 or 50m",
                          "still" if scenario.speed < 0.3 and not scenario.turn_rate else "moving"):
                    clutter_scores[g][name].add(s)
            for label, c in confirmed[name].items():
                key = confirm[(name, label)]
                key[f"clutter {kind}"].append(c.false)
                key[f"clutter sweeps {kind}"].append(len(sweeps))
                key["clutter"].append(c.false)
                key["clutter sweeps"].append(len(sweeps))
                key["false waypoints all"].append(c.false_waypoints_all)
                key["false waypoints confirmed"].append(c.false_waypoints_confirmed)
    total_secs = time.perf_counter() - started

    cpu = time.process_time() + sum(resource.getrusage(resource.RUSAGE_CHILDREN)[:2])
    out(f"detection benchmark: {args.scenarios} plume scenarios x {PLUME_SWEEPS} sweeps, {args.clutter} "
        f"clutter scenarios x {CLUTTER_SWEEPS} sweeps per kind, seed {args.seed}; {total_secs:.0f} s "
        f"wall on {args.jobs} process(es), {cpu:.0f} s of CPU in all; load average "
        f"{os.getloadavg()[0]:.1f}")
    out("settings: " + "; ".join(f"{t}: threshold {v['segmentation_threshold_percent']:g} %, block "
                                  f"{v['block_width_m']:g} m, fill {v['min_fill_percent']:g} %"
                                  for t, v in TUNINGS.items()) + "; noise range 2 m, 400 px")
    out("found = sweeps with a cluster centre within max(1 m, radius) of the plume; med/p90 = centre "
        "error of those (m, local frame); false = clusters > radius + 1 m from it, per sweep; ms = "
        f"median Detector.process per sweep. Sweeps that never looked at the plume: {not_in_view}")
    chunks = [names[i:i + 2] for i in range(0, len(names), 2)]
    for chunk in chunks:
        rows = [(g, plume_scores[g]) for g in
                ["all"] + [f"range {b}" for b in RANGE_BANDS] + ["range over 50"]
                + [f"speed {b}" for b in SPEED_BANDS] + [f"radius {b}" for b in RADIUS_BANDS]
                + ["straight", "turning", "gain 0", "gain 1", "gain 2",
                   "SEEP <=30m <=1.5", "SEEP echo>=0.4", "SEEP echo<0.4"]]
        table(out, "plume scenes", rows, chunk)
    for chunk in chunks:
        rows = [(k, clutter_scores[k]) for k in CLUTTER_KINDS + ("all clutter",)
                + tuple(f"range setting {r:g} m" for r in RANGE_SETTINGS)
                + ("gain 0", "gain 1", "gain 2", "gain<=1 <=30m", "gain 2 or 50m", "still", "moving")]
        table(out, "clutter scenes (no plume): false = clusters per sweep", rows, chunk)

    out(f"\ncross-sweep confirmation (auvplume.detection.tracking) per configuration; plumes are the "
        f"true plumes the detector found in at least N sweeps, moving = >= 0.3 m/s or turning; "
        f"latency = sweeps from the first that found it to its confirmation; fish swim "
        f"{FISH_METRES_PER_SWEEP[0]:g}-{FISH_METRES_PER_SWEEP[1]:g} m between sweeps")
    out(f"{'config':18s}{'confirmation':33s} {'moving conf':>11s} {'<=4 sw':>7s} {'lat med/max':>11s} "
        f"{'still conf':>10s} {'err med/p90':>11s} {'false/sw plume':>14s} {'clutter':>8s}  per clutter kind")
    for name in names:
        for label in CONFIRMATIONS if name == names[0] else ("every cluster (1 of 1)", "default"):
            key = confirm[(name, label)]
            if not key["plume sweeps"]:
                continue
            latency, err = key["moving latency"], key["all err"]
            kinds = " ".join(f"{k[:4]} {sum(key[f'clutter {k}']) / max(1, sum(key[f'clutter sweeps {k}'])):.3f}"
                             for k in CLUTTER_KINDS)
            out(f"{name:18s}{label:33s} {pct(key['moving hit']):>11s} {pct(key['moving in time']):>7s} "
                f"{(f'{np.median(latency):.0f}/{max(latency)}' if latency else '-'):>11s} "
                f"{pct(key['still hit']):>10s} "
                f"{(f'{np.median(err):.2f}/{np.percentile(err, 90):.2f}' if err else '-'):>11s} "
                f"{sum(key['plume false']) / max(1, sum(key['plume sweeps'])):14.3f} "
                f"{sum(key['clutter']) / max(1, sum(key['clutter sweeps'])):8.3f}  {kinds}")

    out(f"\nsurvey planning (pSurveyPlanner, {SURVEY_WIDTH_M:g} m areas), block thesis: waypoints "
        f"farther than {SURVEY_WIDTH_M / 2:g} m from any plume per scenario, and scenarios with a "
        f"waypoint on their plume")
    for label in ("every cluster (1 of 1)", "default"):
        key = confirm[("block thesis", label)]
        scenarios_all = len(key["false waypoints all"])
        out(f"  plan_from = {'all' if label.startswith('every') else 'confirmed'}: "
            f"{sum(key['false waypoints ' + ('all' if label.startswith('every') else 'confirmed')]) / max(1, scenarios_all):.3f} "
            f"false waypoints per scenario ({scenarios_all} scenarios, clutter and plume); true plumes "
            f"(found in >= {DEFAULT_TRACKING.confirm_hits} sweeps) with a waypoint on them: "
            f"{pct(key['plume waypoint all'] if label.startswith('every') else key['plume waypoint confirmed'])}")

    jump_misses = nav_jumps(out, max(2, args.scenarios // 6), args.seed, args.jobs)
    misses = real_recordings(out)

    # issue 13's done-when, thesis settings
    out("\ndone-when (issues 13 and 21; thesis settings, block and dbscan):")
    failed = []
    for name in ("block thesis", "dbscan thesis"):
        seep = plume_scores["SEEP <=30m <=1.5"][name]
        rate = seep.found / max(1, seep.sweeps)
        med = float(np.median(seep.errors)) if seep.errors else math.inf
        p90 = float(np.percentile(seep.errors, 90)) if seep.errors else math.inf
        clutter = clutter_scores["all clutter"][name]
        false = clutter.false / max(1, clutter.sweeps)
        key = confirm[(name, "default")]
        worst_kind, confirmed = max(((k, sum(key[f"clutter {k}"]) / max(1, sum(key[f"clutter sweeps {k}"])))
                                     for k in CLUTTER_KINDS), key=lambda kv: kv[1])
        in_time = float(np.mean(key["moving in time"])) if key["moving in time"] else 0.0
        checks = [(f"seep detection {100 * rate:.1f} % >= 95 %", rate >= 0.95),
                  (f"centre error median {med:.2f} m <= 0.5 m", med <= 0.5),
                  (f"centre error p90 {p90:.2f} m <= 1.5 m", p90 <= 1.5),
                  (f"clutter false clusters {false:.3f}/sweep <= 0.1", false <= 0.1),
                  (f"moving plumes confirmed within {CONFIRM_WITHIN} sweeps {100 * in_time:.1f} % >= 95 %",
                   in_time >= 0.95),
                  (f"confirmed false plumes {confirmed:.4f}/sweep <= 0.01 on every clutter kind "
                   f"(worst: {worst_kind})", confirmed <= 0.01)]
        for text, ok in checks:
            out(f"  [{'ok' if ok else 'MISS'}] {name}: {text}")
            if not ok and "thesis" in name:
                failed.append(f"{name}: {text}")
    out(f"  [{'MISS' if jump_misses else 'ok'}] nav jumps of {JUMP_M[0]:g}-{JUMP_M[1]:g} m: every "
        f"published cluster within 0.5 m of a plume" + (f" ({jump_misses[0]})" if jump_misses else ""))
    for text in misses:
        out(f"  [MISS] {text}")
    return 1 if failed or misses or jump_misses else 0


if __name__ == "__main__":
    sys.exit(main())
