"""Where does the sample waypoint land, and is its uncertainty honest? Today's cell map against the
source estimate, PAH only and fused with the sonar, over seeded scenarios (no MOOS).

**Static fields** (the first round). Each draws a seep position, the current's direction (all
360 degrees), a source strength of 1-20 noise levels, the noise and background levels, and a
survey: two search lines past the seep, then a lawnmower (lane spacing, orientation, sampling
step and offset drawn) centred where the mission would centre it (the sonar's target, else the
search's highest reading). The field is one of:

* ``model``     the estimator's own forward model, random shape (a self-consistency check: it
  judges the estimator by its own formula; the figures print "all but model" beside it);
* ``round``     a round Gaussian peak (no current);
* ``meander``   a plume whose centreline swings across the current;
* ``puffy``     a plume broken into patches (multiplicative random field);
* ``two-seeps`` a second, weaker seep 15-40 m away (the answer is the stronger);
* ``false-target`` a plume, and a sonar target with no PAH 10-30 m from it;
* ``flat``      no PAH at all, sometimes a sonar target (the answer is "no sample").

The plumes of ``meander``, ``puffy``, ``two-seeps`` and ``false-target`` are the benchmark's own
(``GaussianPlume``: the textbook steady Gaussian plume of a continuous point release, its width
growing as the square root of the distance downstream), not the estimator's ``plume_shape``, which
only ``model`` uses.

In 20 % of the scenarios with a seep the sonar saw nothing.

**The closer survey** (``auvplume.probmap.refine``, pProbMapper's ``refine``): where the fused
estimate after the survey stands on no acoustic target that the PAH confirms, or its P(seep) is
undecided (0.1-0.9), the mission flies 7 lanes 40 m long, 5 m apart, with the current, 10 m up it
from the estimate (at a doubtful target, from the PAH's own source; at an undecided target, 10 m
down it from the target; at a target seen 3 times or more where the PAH saw no plume, 10 m down
it from that target), and the waypoint comes from every reading. Both the static
fields (read along the lanes, no time) and the sea's missions (flown in time in the same sea)
fly it.

**The methods' missions.** The fused estimate, the cell map and the baselines are judged on the
mission with the sonar. The PAH-only estimate is pProbMapper without the sonar's detections, so
it is judged on the mission a vehicle whose sonar saw nothing flies in the same field: the same
search, the survey where pProbMapper's fallback centres it, and its own closer survey (its own
estimate asks for one unless it is undecidedly weak: there is no target to confirm it). Where the
sonar saw nothing, the two missions are one.

**The time-varying sea** (``auvplume.sim.sea``, written apart from the estimator: puffs released
in bursts, a current that may turn, a meander common to the puffs, puff growth and decay, a
heaving layer, a fluorometer with a 2-5 s first-order lag). The vehicle flies the mission in
time at 1.5 m/s, read at 1 Hz: two search legs past the seep, then plume_sim.bhv's 40 m
lawnmower (lanes 10 m, north-south) at each acoustic target as pSurveyPlanner centres it, else
where pProbMapper's fallback centres it (``auvplume.probmap.fallback``: with the search's current
estimate, 10 m up the current from the raised search readings; else at the highest reading;
``--fallback peak``: always there, the thesis'), so the plume evolves during the survey. The seep's strength
is 20-200 noise levels of the sea's ``source_qsu`` (the mean excess at the seep of a steady
release: the vehicle sees a few per cent of it; the demo's is 53); the sonar's target is the
bubble column, about 1 m (rms) from the seep, missed in 25 % of the missions. Kinds:
``sea-steady``, ``sea-turning`` (20-60 degrees an hour), ``sea-meander``, ``sea-bursty`` (the
regimes of ``SEA_REGIMES``), ``sea-gradient`` (a seep, and a background rising 1-3 noise levels
per 100 m), ``sea-false-target`` (a target with no PAH 10-30 m away, beside the seep's own but
for the 25 % missed) and ``sea-no-seep`` (a gradient, sometimes a false target: the answer is
"no sample"). Beside the methods, two baselines: the sonar's target alone and the highest
reading.

``--plume particles`` flies the same missions' regimes in a second sea written apart from
``auvplume.sim.sea`` and from the estimator (``particle_sea.py``: a Lagrangian particle plume in a
spatially varying, eddying meander, particles with their own turbulent velocity, an internal-wave
heave): the radius factors and thresholds were set on the puffs, so this is the check that
they hold on physics they were not made with.

Half the missions (``CURRENT_MISSIONS``) are flown by a vehicle with a water-current estimate
(``auvplume.sim.sea.CurrentMeter``: the sea's flow where the vehicle is, with a DVL's noise, bias
and compass error), averaged over the mission and given to the estimator; ``--no-current``
withholds it (the same missions).

Success is a waypoint within 5 m of the (stronger) seep, or no waypoint where there is no seep.
Printed per kind and overall: the error distribution, success, how often the fused 90 % radius
holds the seep, the Brier score of P(seep), and P(seep)'s reliability table, at the estimator's
priors (the user's: a seep in 1 % of surveyed areas, 90 % of those with an acoustic target) and
at the benchmark's own (its share of missions with a seep at each: the Bayes factor judged apart
from the prior); ``--calibration`` adds, per evidence regime, the factor by which the radius would
have to grow to hold 90 %.

    python benchmarks/localisation.py [--scenarios 240] [--sea-scenarios 800] [--seed 0] [--jobs 2]
                                      [--plume puffs|particles]
"""
from __future__ import annotations

import argparse
import contextlib
import copy
import math
import multiprocessing
import os
import time
from dataclasses import dataclass, field, replace

import numpy as np

from auvplume.probmap import SEARCH, SURVEY, FluorescenceMap
from auvplume.probmap.fallback import PEAK, UPSTREAM, FallbackConfig, fallback_centre
from auvplume.probmap.model import logit
from auvplume.probmap.plume import PlumeShape, plume_shape  # the model kind only
from auvplume.probmap.refine import plan_refine
from auvplume.probmap.source import NO_SONAR, SonarPrior, SourceConfig, locate_source, seep_probability
from auvplume.sim.sea import CurrentMeter, LaggedFluorometer, PuffPlume, SeaConfig, sample_along
from auvplume.sim.waypoints import parse_points
from auvplume.survey import group_detections
from particle_sea import ParticlePlume  # beside this file

KINDS = ("model", "round", "meander", "puffy", "two-seeps", "false-target", "flat")
WEIGHTS = (0.3, 0.1, 0.15, 0.15, 0.1, 0.12, 0.08)
# the time-varying sea of auvplume.sim.sea: the regimes' ranges of its parameters (drawn uniformly;
# a pair of pairs is a magnitude range with either sign)
SEA_KINDS = ("sea-steady", "sea-turning", "sea-meander", "sea-bursty", "sea-gradient", "sea-false-target",
             "sea-no-seep")
SEA_WEIGHTS = (0.16, 0.14, 0.16, 0.16, 0.14, 0.14, 0.10)
SEA_REGIMES = {
    "sea-steady": {"current_speed": (0.05, 0.2), "current_turn_deg_per_h": (-5.0, 5.0),
                   "meander_speed": (0.0, 0.02), "burst_off_s": (0.0, 10.0)},
    "sea-turning": {"current_speed": (0.05, 0.15), "current_turn_deg_per_h": ((20.0, 60.0),),
                    "meander_speed": (0.01, 0.03)},
    "sea-meander": {"current_speed": (0.05, 0.15), "meander_speed": (0.04, 0.1), "meander_time_s": (100.0, 600.0)},
    "sea-bursty": {"current_speed": (0.05, 0.2), "burst_on_s": (5.0, 20.0), "burst_off_s": (30.0, 120.0)},
}
PLUMES = {"puffs": PuffPlume, "particles": ParticlePlume}
SPEED_M_S = 1.5          # the mission's SPEED
SAMPLE_S = 1.0           # uSimUviLux's sample_rate
SPIN_UP_S = 1200.0       # the plume is established before the vehicle arrives
SURVEY_SPEC = "format=lawnmower, x={x}, y={y}, width=40, height=40, lane_width=10, rows=north-south"  # plume_sim.bhv
DETECTOR_ERROR_M = 0.7   # per axis: the sonar's bubble column is about 1 m (rms) from the seep
DETECTION_SCATTER_M = 1.2  # per axis: one detection about the column (the live detector's in the 15 demo missions)
SUCCESS_M = 5.0
CURRENT_MISSIONS = 0.5   # the share of the time-varying missions flown by a vehicle with a current estimate
METHODS = ("cell map (baseline)", "PAH-only source", "fused PAH + sonar")
BASELINES = ("sonar target alone", "highest reading")


@dataclass
class Scenario:
    kind: str
    seep: tuple[float, float] | None  # the answer; None: no sample is right
    xy: np.ndarray
    values: np.ndarray
    phases: list[str]
    detections: np.ndarray  # (n, 3) x, y, radius
    sonar_missed: bool
    strength_sigmas: float
    notes: dict = field(default_factory=dict)
    times: np.ndarray | None = None  # when each reading was taken (the time-varying kinds)
    lag_s: float = 0.0               # the fluorometer's response time
    current: tuple[float, float] | None = None  # the vehicle's mean current estimate (m/s east, north)
    mission: SeaMission | StaticMission | None = None  # the field, to fly the closer survey in
    # the same field's mission without the sonar (its survey where pProbMapper's fallback puts
    # it); None where the sonar saw nothing, and the mission is this one
    pah_only: Scenario | None = None


NO_DETECTIONS = np.empty((0, 3))


@dataclass
class StaticMission:
    """A static field's readings along any track (``read(xy, rng)``), so that the closer survey
    pProbMapper asks for is read in it: a closure, so its scenario is evaluated in a worker that
    inherited it (``_evaluate_index``), not pickled to one."""
    read: object
    step_m: float
    end_xy: tuple[float, float]
    seed: int  # of the closer survey's noise (apart from the scenarios' stream)


@dataclass
class SeaMission:
    """The sea a time-varying mission flies on in after its survey, so that the closer survey
    pProbMapper asks for (``auvplume.probmap.refine``) is flown in it, in the worker process."""
    plume: PuffPlume
    sensor: LaggedFluorometer
    meter: CurrentMeter | None
    flows: list[np.ndarray]  # the sea's flow where the vehicle was, per leg (the meter's input)
    depth_m: float
    end_s: float  # when and where the survey ended
    end_xy: tuple[float, float]


def _lines(points, step):
    """Positions every ``step`` metres along the polyline."""
    out = []
    for (x0, y0), (x1, y1) in zip(points[:-1], points[1:]):
        length = math.hypot(x1 - x0, y1 - y0)
        for t in np.arange(0.0, length, step):
            out.append((x0 + (x1 - x0) * t / length, y0 + (y1 - y0) * t / length))
    return np.array(out)


def _lawnmower(centre, size, lane, step, north_south):
    cx, cy = centre
    half = size / 2
    points = []
    for i, offset in enumerate(np.arange(-half, half + 1e-9, lane)):
        a, b = (-half, half) if i % 2 == 0 else (half, -half)
        points += [(cx + offset, cy + a), (cx + offset, cy + b)] if north_south else \
                  [(cx + a, cy + offset), (cx + b, cy + offset)]
    return _lines(points, step)


def _bubble_column(rng, at) -> list[tuple[float, float, float]]:
    """The sonar's detections of a seep's bubble column: 3-30 clusters scattered DETECTION_SCATTER_M
    about a place offset from the seep by the detector's error (0.7 m a side, 1 m rms)."""
    bias = rng.normal(0, DETECTOR_ERROR_M, 2)
    count = int(rng.integers(3, 30))
    return [(*(np.asarray(at) + bias + rng.normal(0, DETECTION_SCATTER_M, 2)), rng.uniform(0.5, 2))
            for _ in range(count)]


def _random_field(rng, scale_m):
    """A smooth random field of unit variance (random Fourier modes), as a function of x, y."""
    k = rng.normal(0, 1 / scale_m, (24, 2))
    phase = rng.uniform(0, 2 * math.pi, 24)

    def value(x, y):
        return np.sqrt(2 / 24) * np.cos(np.multiply.outer(x, k[:, 0]) + np.multiply.outer(y, k[:, 1]) + phase).sum(-1)

    return value


@dataclass(frozen=True)
class GaussianPlume:
    """The benchmark's own steady plume (written apart from ``auvplume.probmap.plume``, which is
    the estimator's likelihood): the Gaussian plume of a continuous point release in a steady
    current (Csanady 1973). Downstream (``x > 0``, ``y`` across the current) the excess is
    ``(s0 / s(x)) exp(-x / L) exp(-y^2 / (2 s(x)^2))`` with ``s(x)^2 = s0^2 + 2 (K/u) x`` (Fickian
    spreading: the width grows as the square root of the distance, the cross-current integral
    kept apart from the decay); upstream, where only diffusion reaches against the current, a
    Gaussian fall-off ``exp(-x^2 / (2 b^2)) exp(-y^2 / (2 s0^2))`` of a few metres."""
    source_m: float        # s0: the cross-current standard deviation at the source
    back_m: float          # b: the standard deviation of the fall-off against the current
    decay_m: float         # L: the e-folding length of the dissolved fraction downstream
    diffusion_m: float     # K/u: the cross-current diffusivity over the current's speed

    def __call__(self, x, y):
        """Unit-peak excess at ``x`` metres downstream of the source and ``y`` across the current."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        downstream = np.maximum(x, 0.0)
        variance = self.source_m**2 + 2.0 * self.diffusion_m * downstream
        below = np.exp(-0.5 * (x / self.back_m) ** 2 - 0.5 * y**2 / self.source_m**2)
        above = self.source_m / np.sqrt(variance) * np.exp(-downstream / self.decay_m - 0.5 * y**2 / variance)
        return np.where(x > 0, above, below)


def _flow_axes(dx, dy, towards_deg):
    """Offsets (east, north) as (downstream, to the right of the current) for a current flowing
    towards the compass bearing ``towards_deg``."""
    flow = np.array([math.sin(math.radians(towards_deg)), math.cos(math.radians(towards_deg))])  # east, north
    right = np.array([flow[1], -flow[0]])
    offsets = np.stack([np.asarray(dx, dtype=float), np.asarray(dy, dtype=float)], axis=-1)
    return offsets @ flow, offsets @ right


def make_scenario(rng: np.random.Generator, fallback: FallbackConfig = FallbackConfig()) -> Scenario:
    kind = str(rng.choice(KINDS, p=WEIGHTS))
    seep = np.array([rng.uniform(20, 120), rng.uniform(10, 60)])
    towards = rng.uniform(0, 360)
    noise = rng.uniform(0.05, 1.0)
    background = rng.uniform(1.0, 10.0)
    strength_sigmas = rng.uniform(1.0, 20.0)
    peak = strength_sigmas * noise
    if kind == "model":  # the estimator's own formula: the self-consistency check
        shape = PlumeShape(rng.uniform(3, 10), rng.uniform(3, 10), rng.uniform(20, 120), rng.uniform(0.05, 0.3))

        def plume(x, y, at=seep, amplitude=peak):
            return amplitude * plume_shape(x - at[0], y - at[1], towards, shape)
    else:  # the benchmark's own (the same four draws): spreading to 10-30 m at 50 m downstream
        gaussian = GaussianPlume(rng.uniform(3, 10), rng.uniform(3, 10), rng.uniform(20, 120), rng.uniform(1, 8))

        def plume(x, y, at=seep, amplitude=peak, swing=None):
            along, across = _flow_axes(x - at[0], y - at[1], towards)
            if swing is not None:  # the centreline displaced across the current
                across = across - swing(along)
            return amplitude * gaussian(along, across)

    if kind == "round":
        width = rng.uniform(5, 15)

        def excess(x, y):
            return peak * np.exp(-((x - seep[0]) ** 2 + (y - seep[1]) ** 2) / (2 * width**2))
    elif kind == "meander":
        amplitude, wavelength = rng.uniform(2, 6), rng.uniform(20, 50)

        def swing(along):
            downstream = np.maximum(along, 0)
            return amplitude * np.sin(2 * math.pi * downstream / wavelength) * np.minimum(downstream / 10, 1)

        def excess(x, y):
            return plume(x, y, swing=swing)
    elif kind == "puffy":
        patches = _random_field(rng, rng.uniform(3, 8))

        def excess(x, y):
            return plume(x, y) * np.exp(0.8 * patches(x, y) - 0.32)
    elif kind == "two-seeps":
        bearing = rng.uniform(0, 2 * math.pi)
        second = seep + rng.uniform(15, 40) * np.array([math.sin(bearing), math.cos(bearing)])
        ratio = rng.uniform(0.3, 0.6)

        def excess(x, y):
            return plume(x, y) + plume(x, y, second, ratio * peak)
    elif kind == "flat":
        def excess(x, y):
            return np.zeros(np.shape(x))
    else:
        excess = plume

    # the sonar: the seep's bubbles (unless missed), a false target
    missed = kind != "flat" and rng.random() < 0.2
    detections = []
    if kind != "flat" and not missed:
        detections += _bubble_column(rng, seep)
    false_target = None
    if kind == "false-target" or (kind == "flat" and rng.random() < 0.5):
        bearing = rng.uniform(0, 2 * math.pi)
        false_target = seep + rng.uniform(10, 30) * np.array([math.sin(bearing), math.cos(bearing)])
        count = int(rng.integers(3, 30))
        detections += [(*(false_target + rng.normal(0, 0.7, 2)), rng.uniform(0.5, 3)) for _ in range(count)]
    detections = np.array(detections).reshape(-1, 3)

    step = rng.uniform(0.75, 3.0)
    search = np.vstack([_lines([(seep[0] - 60, y), (seep[0] + 60, y)], step)
                        for y in seep[1] + rng.uniform(-20, 20, 2)])

    def read(xy, noise_rng=rng):
        return background + excess(xy[:, 0], xy[:, 1]) + noise_rng.normal(0, noise, len(xy))

    search_values = read(search)
    # pProbMapper's fallback (no current, no times: the search's highest reading)
    found = fallback_centre(search, search_values, fallback)
    unseen = np.array([found.x, found.y])
    # pSurveyPlanner: the survey is centred on the acoustic targets, else the fallback's
    centre = detections[:, :2].mean(axis=0) if len(detections) else unseen
    offset, size, lane, north_south = rng.uniform(-5, 5, 2), rng.uniform(30, 50), rng.uniform(4, 12), rng.random() < 0.5
    answer = None if kind == "flat" else (float(seep[0]), float(seep[1]))
    noise_seed = int(np.frombuffer(seep.tobytes(), np.uint32).sum())

    def mission(centre, detections, noise_rng):
        survey = _lawnmower(centre + offset, size, lane, step, north_south)
        values = np.concatenate([search_values, read(survey, noise_rng)])
        return Scenario(kind, answer, np.vstack([search, survey]), values,
                        [SEARCH] * len(search) + [SURVEY] * len(survey), detections, missed, strength_sigmas,
                        {"false_target": false_target},
                        mission=StaticMission(read, step, tuple(survey[-1]), noise_seed))

    scenario = mission(centre, detections, rng)
    if len(detections):  # the same field, no sonar: the survey where the fallback puts it
        scenario.pah_only = mission(unseen, NO_DETECTIONS, np.random.default_rng([noise_seed, 1]))
    return scenario


def _fly(points, start_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(times, positions) of the samples taken every SAMPLE_S along the polyline, flown at
    SPEED_M_S from ``start_s``."""
    points = np.asarray(points, dtype=float)
    legs = np.hypot(*np.diff(points, axis=0).T)
    at = np.concatenate([[0.0], np.cumsum(legs)])
    distance = np.arange(0.0, at[-1], SPEED_M_S * SAMPLE_S)
    xy = np.column_stack([np.interp(distance, at, points[:, 0]), np.interp(distance, at, points[:, 1])])
    return start_s + distance / SPEED_M_S, xy


def _draw(rng, low_high):
    """A uniform draw; ``((lo, hi),)``: a magnitude in lo..hi with either sign."""
    if isinstance(low_high[0], tuple):
        return float(rng.choice([-1.0, 1.0]) * rng.uniform(*low_high[0]))
    return float(rng.uniform(*low_high))


def make_sea_scenario(rng: np.random.Generator, fallback: FallbackConfig = FallbackConfig(),
                      plume_model=PuffPlume) -> Scenario:
    """A mission in the time-varying sea: search legs past the seep, then the 40 m lawnmower at
    each acoustic target (pSurveyPlanner), else at the search's highest reading (pProbMapper),
    flown in time at 1.5 m/s, read at 1 Hz through a lagging fluorometer while the plume evolves.
    ``plume_model``: the sea's plume made from the drawn SeaConfig and a seed (``PLUMES``)."""
    kind = str(rng.choice(SEA_KINDS, p=SEA_WEIGHTS))
    seep = np.array([rng.uniform(20, 120), rng.uniform(10, 60)])
    noise = rng.uniform(0.05, 0.5)
    strength_sigmas = math.exp(rng.uniform(math.log(20.0), math.log(200.0)))  # source_qsu / noise; the demo: 53
    regime = SEA_REGIMES.get(kind) or SEA_REGIMES[str(rng.choice(list(SEA_REGIMES)))]
    settings = {name: _draw(rng, bounds) for name, bounds in regime.items()}
    has_seep = kind != "sea-no-seep"
    gradient = rng.uniform(1.0, 3.0) * noise if kind in ("sea-gradient", "sea-no-seep") else 0.0
    config = SeaConfig(seep_x=float(seep[0]), seep_y=float(seep[1]), current_towards_deg=rng.uniform(0, 360),
                       source_qsu=strength_sigmas * noise if has_seep else 0.0,
                       background_qsu=rng.uniform(1.0, 10.0), gradient_qsu_per_100m=gradient,
                       gradient_towards_deg=rng.uniform(0, 360), **settings)
    lag = rng.uniform(2.0, 5.0)
    plume_seed, sensor_seed = (int(v) for v in rng.integers(0, 2**31, 2))

    missed = has_seep and rng.random() < 0.25
    detections = []
    if has_seep and not missed:
        detections += _bubble_column(rng, seep)
    false_target = None
    if kind == "sea-false-target" or (kind == "sea-no-seep" and rng.random() < 0.5):
        bearing = rng.uniform(0, 2 * math.pi)
        false_target = seep + rng.uniform(10, 30) * np.array([math.sin(bearing), math.cos(bearing)])
        detections += [(*(false_target + rng.normal(0, 0.7, 2)), rng.uniform(0.5, 3))
                       for _ in range(int(rng.integers(3, 30)))]
    detections = np.array(detections).reshape(-1, 3)

    plume = plume_model(config, seed=plume_seed)
    sensor = LaggedFluorometer(response_s=lag, noise_qsu=noise, seed=sensor_seed)
    plume.advance(SPIN_UP_S)
    lines = seep[1] + rng.uniform(-20, 20, 2)
    west, east = seep[0] - 60, seep[0] + 60
    search_points = [(west, lines[0]), (east, lines[0]), (east, lines[1]), (west, lines[1])]
    if rng.random() < 0.5:
        search_points = [(2 * seep[0] - x, y) for x, y in search_points]
    times, xy = _fly(search_points, SPIN_UP_S)
    flows = [plume.flow(times)]  # before sampling: the sea forgets the flow before its time
    # the vehicle's current estimate in some missions (drawn apart, so the fields are those of the
    # runs without it); the fallback survey has the search's part of it
    meter_rng = np.random.default_rng([plume_seed, 1])
    meter = CurrentMeter(seed=meter_rng.integers(0, 2**31)) if meter_rng.random() < CURRENT_MISSIONS else None
    search_current = None if meter is None else tuple(copy.deepcopy(meter).measure(flows[0]).mean(axis=0))
    values, flags = sample_along(plume, sensor, times, xy[:, 0], xy[:, 1], config.layer_depth_m)
    search = (times, xy, values, flags)
    good = flags == 0
    # pProbMapper's fallback survey, from the search's good readings and current estimates
    found = fallback_centre(xy[good], values[good], fallback, times=times[good], lag_s=lag, current=search_current)
    unseen = [] if found is None else [(found.x, found.y)]
    if len(detections):  # pSurveyPlanner: a lawnmower at each group of detections
        labels = group_detections(detections[:, :2], 5.0)
        centres = [detections[labels == label, :2].mean(axis=0) for label in range(int(labels.max()) + 1)]
    else:
        centres = unseen
    answer = (float(seep[0]), float(seep[1])) if has_seep else None
    notes = {"false_target": false_target, "gradient": gradient, "towards": config.current_towards_deg}
    sea = SeaMission(plume, sensor, meter, flows, config.layer_depth_m, float(times[-1]), tuple(xy[-1]))
    apart = copy.deepcopy(sea) if len(detections) else None  # the sea as the search left it

    def mission(sea, centres, detections):
        return _sea_survey(Scenario(kind, answer, xy, values, [], detections, missed, strength_sigmas, notes, times,
                                    lag, None, sea), search, centres)

    scenario = mission(sea, centres, detections)
    if apart is not None:  # the same sea, no sonar: the survey where the fallback puts it
        scenario.pah_only = mission(apart, unseen, NO_DETECTIONS)
    return scenario


def _sea_survey(scenario: Scenario, search, centres) -> Scenario:
    """``scenario`` (its search flown) with the 40 m lawnmower at each of ``centres`` flown in
    its sea, and the vehicle's current estimate averaged over the mission."""
    sea = scenario.mission
    parts, phases = [search], [SEARCH] * len(search[0])
    for centre in centres:
        pattern = parse_points(SURVEY_SPEC.format(x=f"{centre[0]:.2f}", y=f"{centre[1]:.2f}"))
        transit = math.dist(parts[-1][1][-1], pattern[0]) / SPEED_M_S
        t, p = _fly(pattern, parts[-1][0][-1] + transit)
        sea.flows.append(sea.plume.flow(t))
        v, f = sample_along(sea.plume, sea.sensor, t, p[:, 0], p[:, 1], sea.depth_m)
        parts.append((t, p, v, f))
        phases += [SURVEY] * len(t)
    times, xy, values, flags = (np.concatenate(a) for a in zip(*parts))
    good = flags == 0  # pProbMapper's quality gate (every bit rejects)
    # the current estimate averaged over the mission (the search's estimates the first of them)
    current = None if sea.meter is None else \
        tuple(float(v) for v in sea.meter.measure(np.concatenate(sea.flows)).mean(axis=0))
    return replace(scenario, xy=xy[good], values=values[good], phases=[ph for ph, g in zip(phases, good) if g],
                   times=times[good], current=current,
                   mission=replace(sea, end_s=float(times[-1]), end_xy=tuple(xy[-1])))


def fly_closer_survey(scenario: Scenario, config: SourceConfig, fused: bool = True):
    """The mission as pProbMapper ends it (with the sonar's detections, or, not ``fused``,
    without them): its estimate at SURVEY_COMPLETE and, where that asks for one (``plan_refine``:
    no acoustic target the PAH confirms holds it, its P(seep) is undecided, or the PAH saw no
    plume at an acoustic target), the closer
    survey flown in the same field, read through the same sensors. Returns the scenario with
    every reading of the mission, and the estimate when no closer survey was flown (None
    otherwise)."""
    sonar = scenario_sonar(scenario, fused, config)
    _, estimate = source_estimate(scenario, sonar, config)
    mission = scenario.mission
    plan = None if mission is None else plan_refine(estimate, current=scenario.current, start=mission.end_xy,
                                                    sonar=sonar)
    if plan is None:
        return scenario, estimate
    times, current = scenario.times, scenario.current
    if isinstance(mission, StaticMission):  # no time: the lanes read as the survey was
        xy = _lines(plan.points, mission.step_m)
        values = mission.read(xy, np.random.default_rng(mission.seed))
        seconds = len(xy) * mission.step_m / SPEED_M_S
    else:
        start = mission.end_s + math.dist(mission.end_xy, plan.points[0]) / SPEED_M_S
        t, p = _fly(plan.points, start)
        mission.flows.append(mission.plume.flow(t))
        values, flags = sample_along(mission.plume, mission.sensor, t, p[:, 0], p[:, 1], mission.depth_m)
        good = flags == 0
        xy, values, times = p[good], values[good], np.concatenate([times, t[good]])
        if current is not None and mission.meter is not None:
            current = tuple(float(v) for v in mission.meter.measure(np.concatenate(mission.flows)).mean(axis=0))
        seconds = float(t[-1] - mission.end_s)
    return replace(scenario, xy=np.vstack([scenario.xy, xy]), values=np.concatenate([scenario.values, values]),
                   phases=scenario.phases + [SURVEY] * len(xy), times=times, current=current, mission=None,
                   notes={**scenario.notes, "closer_survey_s": seconds}), None


def baseline(scenario: Scenario) -> tuple[float, float] | None:
    fmap = FluorescenceMap()
    for (x, y), value, phase in zip(scenario.xy, scenario.values, scenario.phases):
        fmap.add_pah(x, y, value, phase)
    best = fmap.compute().most_probable(fmap.config.min_probability)
    return None if best is None else best[:2]


def sonar_target_alone(scenario: Scenario) -> tuple[float, float] | None:
    """The acoustic target with the most detections, as it is (no PAH)."""
    if not len(scenario.detections):
        return None
    targets = SonarPrior.from_detections(scenario.detections, SourceConfig()).targets
    best = max(targets, key=lambda t: t.detections)
    return best.x, best.y


def highest_reading(scenario: Scenario) -> tuple[float, float]:
    i = int(np.argmax(scenario.values))
    return float(scenario.xy[i, 0]), float(scenario.xy[i, 1])


def scenario_sonar(scenario: Scenario, fused: bool, config: SourceConfig) -> SonarPrior:
    """The acoustic targets pProbMapper makes of the scenario's detections (none, not ``fused``)."""
    return SonarPrior.from_detections(scenario.detections, config) if fused else NO_SONAR


def source_estimate(scenario: Scenario, sonar: SonarPrior, config: SourceConfig, use_current: bool = True):
    fmap = FluorescenceMap()
    times = scenario.times if scenario.times is not None else np.full(len(scenario.values), math.nan)
    for (x, y), value, phase, t in zip(scenario.xy, scenario.values, scenario.phases, times):
        fmap.add_pah(x, y, value, phase, t)
    xy, values = fmap.pah_readings()
    estimate = locate_source(xy, values, config, sonar, noise=fmap.background().noise,
                             times=fmap.pah_times() if scenario.times is not None else None,
                             current=scenario.current if use_current else None)
    if estimate is None or not estimate.detected:
        return None, estimate
    return (estimate.x, estimate.y), estimate


@dataclass
class Outcome:
    """One method's answer to one scenario."""
    waypoint: tuple[float, float] | None
    seconds: float = 0.0
    probability: float | None = None  # P(seep) (the source estimates)
    prior: float | None = None        # the prior P(seep) stands on (with an acoustic target or without)
    plume_probability: float | None = None  # P(seep) from the plume alone (a seep's unread plume not counted)
    radius_m: float | None = None     # the 90 % radius of a waypoint
    regime: str = ""                  # the estimate's evidence regime
    closer_survey_s: float = 0.0      # how long the mission's closer survey took (0: none flown)


def evaluate(scenario: Scenario) -> dict[str, Outcome]:
    """Every method's and baseline's outcome (the sensor's response time known, as from its
    data sheet). The fused estimate and the baselines are judged on the mission with the sonar,
    the PAH-only estimate on the same field's mission without it."""
    config = SourceConfig(sensor_lag_s=scenario.lag_s)
    flown, estimates, seconds = {}, {}, {}
    for method, mission in ((METHODS[2], scenario), (METHODS[1], scenario.pah_only)):
        t = time.perf_counter()
        if mission is None:  # no detections: the same mission and estimate as the fused
            flown[method], estimates[method] = flown[METHODS[2]], estimates[METHODS[2]]
        else:
            flown[method], estimates[method] = fly_closer_survey(mission, config, method == METHODS[2])
        seconds[method] = time.perf_counter() - t
    scenario = flown[METHODS[2]]
    out = {}
    for method in METHODS + BASELINES:
        t = time.perf_counter()
        if method == METHODS[0]:
            out[method] = Outcome(baseline(scenario))
        elif method in METHODS:
            estimate = estimates[method]
            if estimate is None:
                _, estimate = source_estimate(flown[method], scenario_sonar(flown[method], method == METHODS[2],
                                                                            config), config)
            out[method] = Outcome((estimate.x, estimate.y) if estimate is not None and estimate.detected else None,
                                  seconds[method], None if estimate is None else estimate.probability,
                                  None if estimate is None else estimate.prior,
                                  None if estimate is None else estimate.plume_probability,
                                  None if estimate is None else estimate.radius_m,
                                  "" if estimate is None else estimate.regime,
                                  flown[method].notes.get("closer_survey_s", 0.0))
        elif method == BASELINES[0]:
            out[method] = Outcome(sonar_target_alone(scenario))
        else:
            out[method] = Outcome(highest_reading(scenario))
        out[method].seconds += time.perf_counter() - t
    return out


@dataclass
class Figures:
    errors: np.ndarray
    missing: int
    success: float
    count: int

    @classmethod
    def of(cls, scenarios, outcomes) -> Figures:
        errors, missing, success = [], 0, 0
        for scenario, outcome in zip(scenarios, outcomes):
            if scenario.seep is None:
                success += outcome.waypoint is None
            elif outcome.waypoint is None:
                missing += 1
            else:
                errors.append(math.dist(outcome.waypoint, scenario.seep))
                success += errors[-1] <= SUCCESS_M
        return cls(np.array(errors), missing, 100.0 * success / max(len(scenarios), 1), len(scenarios))

    def row(self) -> str:
        if len(self.errors):
            spread = (f"{np.median(self.errors):7.2f}m {np.percentile(self.errors, 90):7.2f}m "
                      f"{self.errors.max():7.2f}m")
        else:
            spread = f"{'-':>8s} {'-':>8s} {'-':>8s}"
        return f"{spread} {self.missing:7d} {self.success:7.1f}%"


def coverage(scenarios, outcomes) -> tuple[int, int]:
    """(waypoints whose 90 % radius holds the seep, waypoints with a radius and a seep)."""
    held = [math.dist(o.waypoint, s.seep) <= o.radius_m for s, o in zip(scenarios, outcomes)
            if s.seep is not None and o.waypoint is not None and o.radius_m is not None]
    return sum(held), len(held)


def probabilities(outcomes) -> np.ndarray:
    """P(seep) per outcome, 0 where there was no estimate."""
    return np.array([o.probability or 0.0 for o in outcomes])


def at_own_priors(scenarios, outcomes) -> tuple[np.ndarray, dict[float, float]]:
    """P(seep) per outcome had the estimator known the benchmark's own share of missions with a seep
    among those of each prior it used (with an acoustic target, without), and those shares: the
    estimator's prior is the user's (1 %: a seep is rare in a surveyed area), the benchmark's a seep
    in most missions, so only its Bayes factor, not its prior, can be judged by the benchmark."""
    shares = _share_by_prior((o.prior, s.seep is not None) for s, o in zip(scenarios, outcomes))

    def moved(outcome: Outcome, p: float) -> float:
        """The same Bayes factor at the benchmark's share."""
        if outcome.prior is None:  # no estimate
            return 0.0
        return seep_probability(min(max(shares[outcome.prior], 1e-6), 1 - 1e-6), logit(p) - logit(outcome.prior))

    clipped = np.clip(probabilities(outcomes), 1e-15, 1 - 1e-15)
    return np.array([moved(o, float(p)) for o, p in zip(outcomes, clipped)]), shares


def unread_shares(scenarios, outcomes) -> dict[float, float]:
    """Per prior the estimator used, the share of the missions with a seep whose plume alone made
    it below 0.1 probable (no plume read): what ``unread_probability`` and
    ``target_unread_probability`` stand for."""
    return _share_by_prior((o.prior, (o.plume_probability or 0.0) < 0.1)
                           for s, o in zip(scenarios, outcomes) if s.seep is not None)


def _share_by_prior(rows) -> dict[float, float]:
    """Per prior of the (prior, yes) rows, the share of yes; rows without an estimate (prior None) left out."""
    rows = [(prior, yes) for prior, yes in rows if prior is not None]
    return {prior: float(np.mean([yes for p, yes in rows if p == prior])) for prior in {p for p, _ in rows}}


def brier(scenarios, p: np.ndarray) -> float:
    truth = np.array([s.seep is not None for s in scenarios], dtype=float)
    return float(np.mean((p - truth) ** 2)) if len(p) else math.nan


RELIABILITY_BINS = (0.0, 0.1, 0.3, 0.5, 0.7, 0.9, 0.99, 1.0 + 1e-9)


def reliability(scenarios, p: np.ndarray) -> list[str]:
    """Per bin of P(seep) ``p``: scenarios, mean P, fraction with a seep."""
    truth = np.array([s.seep is not None for s in scenarios])
    lines = []
    for lo, hi in zip(RELIABILITY_BINS[:-1], RELIABILITY_BINS[1:]):
        inside = (p >= lo) & (p < hi)
        if inside.any():
            lines.append(f"  P in [{lo:.2f}, {min(hi, 1.0):.2f}{']' if hi > 1 else ')'} {inside.sum():5d} "
                         f"mean P {p[inside].mean():.3f}  seep in {100 * truth[inside].mean():5.1f} %")
    return lines


def _table(title, scenarios, results, methods, kinds) -> None:
    print(f"\n{title}")
    print(f"{'kind':18s} {'method':24s} {'median':>8s} {'p90':>8s} {'max':>8s} {'no wpt':>7s} {'success':>8s} "
          f"{'90% holds':>10s} {'Brier':>6s}")
    for kind in kinds + ("all",):
        picks = [i for i, s in enumerate(scenarios) if kind == "all" or s.kind == kind]
        if not picks:
            continue
        chosen = [scenarios[i] for i in picks]
        for method in methods:
            outcomes = [results[i][method] for i in picks]
            held, given = coverage(chosen, outcomes)
            holds = f"{100 * held / given:8.0f} %" if given else f"{'-':>10s}"
            score = f"{brier(chosen, probabilities(outcomes)):6.3f}" if method in METHODS[1:] else f"{'-':>6s}"
            label = f"{kind} ({len(picks)})" if method == methods[0] else ""
            print(f"{label:18s} {method:24s} {Figures.of(chosen, outcomes).row()} {holds} {score}")


def calibration(scenarios, results, methods) -> list[str]:
    """Per evidence regime, the factor by which the radius would have to grow to hold 90 % of
    the seeps, over both source estimates' waypoints (the calibration, done on one seed and
    checked on another)."""
    by_regime: dict[str, list[float]] = {}
    for scenario, result in zip(scenarios, results):
        for o in (result[method] for method in methods):
            if scenario.seep is not None and o.waypoint is not None and o.radius_m:
                by_regime.setdefault(o.regime, []).append(math.dist(o.waypoint, scenario.seep) / o.radius_m)
    return [f"  {regime:12s} {len(r):4d} waypoints: 90 % of error/radius {np.percentile(r, 90):.3f}"
            for regime, r in sorted(by_regime.items())]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", type=int, default=240, help="static fields")
    parser.add_argument("--sea-scenarios", type=int, default=800,
                        help="missions in the time-varying sea (about 115 of each kind: at a true 90 %%, a kind's "
                        "coverage then lies within 85-95 %% in 9 runs of 10; with 20 missions, in 3 of 4)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                        help="worker processes (the figures are the same for any number)")
    parser.add_argument("--verbose", action="store_true", help="one line per scenario")
    parser.add_argument("--calibration", action="store_true", help="the radius factors per evidence regime")
    parser.add_argument("--fallback", choices=(UPSTREAM, PEAK), default=UPSTREAM,
                        help="where the survey goes without a sonar target (pProbMapper's fallback_centre; "
                        "peak: the thesis', the same missions otherwise)")
    parser.add_argument("--plume", choices=tuple(PLUMES), default="puffs",
                        help="the time-varying sea's plume: auvplume.sim.sea's puffs, or particle_sea.py's "
                        "particles (a sea written apart from it, to check the figures on other physics)")
    parser.add_argument("--no-current", action="store_true",
                        help="the estimator ignores the vehicles' current estimates (the same missions)")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    fallback = FallbackConfig(centre=args.fallback)
    scenarios = [make_scenario(rng, fallback) for _ in range(args.scenarios)]
    sea_rng = np.random.default_rng([args.seed, 20])
    scenarios += [make_sea_scenario(sea_rng, fallback, PLUMES[args.plume]) for _ in range(args.sea_scenarios)]
    if args.no_current:
        for scenario in scenarios:
            scenario.current = None
    started = time.perf_counter()
    results = []
    global _SCENARIOS
    _SCENARIOS = scenarios  # the workers inherit them (fork): a static field's reader is a closure
    workers = multiprocessing.get_context("fork").Pool(args.jobs) if args.jobs > 1 else contextlib.nullcontext()
    with workers as pool:
        outcomes = (pool.imap if pool else map)(_evaluate_index, range(len(scenarios)))
        for index, (scenario, result) in enumerate(zip(scenarios, outcomes)):
            results.append(result)
            if args.verbose:
                line = " ".join(_describe(scenario, result[m].waypoint) for m in METHODS + BASELINES)
                fused = result[METHODS[2]]
                extra = "" if fused.radius_m is None else f" r {fused.radius_m:5.2f} {fused.regime}"
                print(f"{index:3d} {scenario.kind:16s} {scenario.strength_sigmas:5.1f}x "
                      f"{'no-sonar' if scenario.sonar_missed else '        '} {line} P {fused.probability or 0:.3f}{extra}",
                      flush=True)
    total = time.perf_counter() - started
    seconds = {m: sum(r[m].seconds for r in results) for m in METHODS}
    static = [i for i, s in enumerate(scenarios) if s.kind in KINDS]
    sea = [i for i, s in enumerate(scenarios) if s.kind in SEA_KINDS]
    print(f"\n{len(static)} static fields ({', '.join(f'{k} {sum(s.kind == k for s in scenarios)}' for k in KINDS)}) "
          f"and {len(sea)} missions in the time-varying sea "
          f"({', '.join(f'{k} {sum(s.kind == k for s in scenarios)}' for k in SEA_KINDS)}); sonar missed the seep "
          f"in {sum(s.sonar_missed for s in scenarios)}; {total:.1f} s wall time, "
          f"{sum(seconds.values()):.1f} s of estimation in {args.jobs} process{'es' if args.jobs > 1 else ''}")
    for title, picks, kinds, methods in (("static fields", static, KINDS, METHODS),
                                         ("the time-varying sea", sea, SEA_KINDS, METHODS[1:] + BASELINES)):
        if not picks:
            continue
        chosen, chosen_results = [scenarios[i] for i in picks], [results[i] for i in picks]
        _table(title, chosen, chosen_results, methods, kinds)
        if title == "static fields":  # the model kind is drawn from the estimator's own formula
            others = [i for i, s in enumerate(chosen) if s.kind != "model"]
            for method in METHODS[1:]:
                outcomes = [chosen_results[i][method] for i in others]
                print(f"{'all but model':18s} {method:24s} {Figures.of([chosen[i] for i in others], outcomes).row()}"
                      f"  ({len(others)}: the model kind is a self-consistency check)")
        with_target = [i for i, s in enumerate(chosen) if _true_target(s)]
        for method in (METHODS[2], BASELINES[0]) if BASELINES[0] in methods else ():
            outcomes = [chosen_results[i][method] for i in with_target]
            print(f"{'true target' if method == METHODS[2] else '':18s} {method:24s} "
                  f"{Figures.of([chosen[i] for i in with_target], outcomes).row()}  ({len(with_target)})")
        without_target = [i for i, s in enumerate(chosen) if s.seep is not None and not _true_target(s)]
        if without_target:
            outcomes = [chosen_results[i][METHODS[2]] for i in without_target]
            print(f"{'no true target':18s} {'fused PAH + sonar':24s} "
                  f"{Figures.of([chosen[i] for i in without_target], outcomes).row()}  ({len(without_target)})")
        for label, given in (("current estimate", True), ("no current estimate", False)):
            picks_current = [i for i, s in enumerate(chosen) if (s.current is not None) == given]
            if picks_current and any(s.current is not None for s in chosen):
                for method in METHODS[1:]:
                    outcomes = [chosen_results[i][method] for i in picks_current]
                    subset = [chosen[i] for i in picks_current]
                    held, total = coverage(subset, outcomes)
                    print(f"{label if method == METHODS[1] else '':18s} {method:24s} "
                          f"{Figures.of(subset, outcomes).row()} {100 * held / max(total, 1):8.0f} %  "
                          f"({len(picks_current)})")
        for method in METHODS[1:]:
            outcomes = [r[method] for r in chosen_results]
            print(f"P(seep) reliability, {method}, {title}:")
            print("\n".join(reliability(chosen, probabilities(outcomes))))
            own, shares = at_own_priors(chosen, outcomes)
            priors = sorted(shares)
            print(f"  at the benchmark's own priors (a seep in {', '.join(f'{shares[k]:.3f}' for k in priors)} "
                  f"of the missions at prior {', '.join(f'{k:g}' for k in priors)}): Brier {brier(chosen, own):.3f}")
            print("\n".join(reliability(chosen, own)))
            unread = unread_shares(chosen, outcomes)
            print(f"  no plume read (P from it below 0.1) in {', '.join(f'{unread[k]:.3f}' for k in sorted(unread))} "
                  f"of the missions with a seep at prior {', '.join(f'{k:g}' for k in sorted(unread))}")
        if args.calibration:
            print(f"radius calibration, {title}:")
            print("\n".join(calibration(chosen, chosen_results, METHODS[1:])))
    print(f"\nseconds per estimate: {', '.join(f'{m} {seconds[m] / len(scenarios):.3f}' for m in METHODS)}")
    for title, picks in (("sea missions", sea), ("static fields", static)):
        for method in METHODS[:0:-1]:
            flown = [results[i][method].closer_survey_s for i in picks if results[i][method].closer_survey_s > 0]
            print(f"closer surveys flown, {method} (pProbMapper's refine: at SURVEY_COMPLETE no target the PAH "
                  f"confirms, P(seep) undecided, or a target the PAH did not see): "
                  f"{len(flown)} of {len(picks)} {title}, median {np.median(flown) if flown else 0.0:.0f} s each"
                  f"{', transit included' if title == 'sea missions' else ''}")
    print("errors over the scenarios with a seep where a waypoint was given; 'no wpt': a seep but no waypoint; "
          "success: within 5 m, or no waypoint where there is no seep; '90% holds': the waypoints whose "
          "radius holds the seep; Brier: of P(seep) against whether there is a seep")
    return 0


_SCENARIOS: list[Scenario] = []


def _evaluate_index(index: int) -> dict[str, Outcome]:
    return evaluate(_SCENARIOS[index])


def _true_target(scenario: Scenario) -> bool:
    return scenario.seep is not None and not scenario.sonar_missed


def _describe(scenario, waypoint) -> str:
    if waypoint is None:
        return "   none"
    if scenario.seep is None:
        return "  FALSE"
    return f"{math.dist(waypoint, scenario.seep):6.2f}m"


if __name__ == "__main__":
    raise SystemExit(main())
