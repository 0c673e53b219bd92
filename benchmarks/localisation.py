"""Where does the sample waypoint land? Today's cell map against the source estimate, PAH only and
fused with the sonar, over seeded scenarios (no MOOS).

Each scenario draws a seep position, the current's direction (all 360 degrees), a source
strength of 1-20 noise levels, the noise and background levels, and a survey: two search lines
past the seep, then a lawnmower (lane spacing, orientation, sampling step and offset drawn)
centred where the mission would centre it (the sonar's target, else the search's highest
reading). The field is one of:

* ``model``     the estimator's own forward model, random shape;
* ``round``     a round Gaussian peak (no current);
* ``meander``   a plume whose centreline swings across the current;
* ``puffy``     a plume broken into patches (multiplicative random field);
* ``two-seeps`` a second, weaker seep 15-40 m away (the answer is the stronger);
* ``false-target`` a plume, and a sonar target with no PAH 10-30 m from it;
* ``flat``      no PAH at all, sometimes a sonar target (the answer is "no sample").

In 20 % of the scenarios with a seep the sonar saw nothing. Success is a waypoint within 5 m
of the (stronger) seep, or no waypoint where there is no PAH source.

    python benchmarks/localisation.py [--scenarios 240] [--seed 0] [--jobs 2]
"""
from __future__ import annotations

import argparse
import contextlib
import math
import multiprocessing
import os
import time
from dataclasses import dataclass, field

import numpy as np

from auvplume.probmap import SEARCH, SURVEY, FluorescenceMap
from auvplume.probmap.plume import PlumeShape, current_frame, plume_shape
from auvplume.probmap.source import NO_SONAR, SonarPrior, SourceConfig, locate_source

KINDS = ("model", "round", "meander", "puffy", "two-seeps", "false-target", "flat")
WEIGHTS = (0.3, 0.1, 0.15, 0.15, 0.1, 0.12, 0.08)
SUCCESS_M = 5.0
METHODS = ("cell map (baseline)", "PAH-only source", "fused PAH + sonar")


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


def _random_field(rng, scale_m):
    """A smooth random field of unit variance (random Fourier modes), as a function of x, y."""
    k = rng.normal(0, 1 / scale_m, (24, 2))
    phase = rng.uniform(0, 2 * math.pi, 24)

    def value(x, y):
        return np.sqrt(2 / 24) * np.cos(np.multiply.outer(x, k[:, 0]) + np.multiply.outer(y, k[:, 1]) + phase).sum(-1)

    return value


def make_scenario(rng: np.random.Generator) -> Scenario:
    kind = str(rng.choice(KINDS, p=WEIGHTS))
    seep = np.array([rng.uniform(20, 120), rng.uniform(10, 60)])
    towards = rng.uniform(0, 360)
    noise = rng.uniform(0.05, 1.0)
    background = rng.uniform(1.0, 10.0)
    strength_sigmas = rng.uniform(1.0, 20.0)
    peak = strength_sigmas * noise
    shape = PlumeShape(rng.uniform(3, 10), rng.uniform(3, 10), rng.uniform(20, 120), rng.uniform(0.05, 0.3))

    def plume(x, y, at=seep, amplitude=peak):
        return amplitude * plume_shape(x - at[0], y - at[1], towards, shape)

    if kind == "round":
        width = rng.uniform(5, 15)

        def excess(x, y):
            return peak * np.exp(-((x - seep[0]) ** 2 + (y - seep[1]) ** 2) / (2 * width**2))
    elif kind == "meander":
        amplitude, wavelength = rng.uniform(2, 6), rng.uniform(20, 50)

        def excess(x, y):
            along, _ = current_frame(x - seep[0], y - seep[1], towards)
            swing = amplitude * np.sin(2 * math.pi * np.maximum(along, 0) / wavelength) * np.minimum(np.maximum(along, 0) / 10, 1)
            rad = math.radians(towards)
            return plume(x - swing * math.cos(rad), y + swing * math.sin(rad))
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
        bias = rng.normal(0, 0.3, 2)
        count = int(rng.integers(3, 30))
        detections += [(*(seep + bias + rng.normal(0, 0.7, 2)), rng.uniform(0.5, 2)) for _ in range(count)]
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

    def read(xy):
        return background + excess(xy[:, 0], xy[:, 1]) + rng.normal(0, noise, len(xy))

    search_values = read(search)
    if len(detections):  # pSurveyPlanner: the survey is centred on the acoustic targets
        centre = detections[:, :2].mean(axis=0)
    else:  # pProbMapper's fallback: the search's highest reading
        centre = search[int(np.argmax(search_values))]
    centre = centre + rng.uniform(-5, 5, 2)
    survey = _lawnmower(centre, rng.uniform(30, 50), rng.uniform(4, 12), step, rng.random() < 0.5)
    xy = np.vstack([search, survey])
    values = np.concatenate([search_values, read(survey)])
    phases = [SEARCH] * len(search) + [SURVEY] * len(survey)
    answer = None if kind == "flat" else (float(seep[0]), float(seep[1]))
    return Scenario(kind, answer, xy, values, phases, detections, missed, strength_sigmas,
                    {"false_target": false_target})


def baseline(scenario: Scenario) -> tuple[float, float] | None:
    fmap = FluorescenceMap()
    for (x, y), value, phase in zip(scenario.xy, scenario.values, scenario.phases):
        fmap.add_pah(x, y, value, phase)
    best = fmap.compute().most_probable(fmap.config.min_probability)
    return None if best is None else best[:2]


def source_estimate(scenario: Scenario, fused: bool, config: SourceConfig):
    fmap = FluorescenceMap()
    for (x, y), value, phase in zip(scenario.xy, scenario.values, scenario.phases):
        fmap.add_pah(x, y, value, phase)
    sonar = SonarPrior.from_detections(scenario.detections, config) if fused else NO_SONAR
    xy, values = fmap.pah_readings()
    estimate = locate_source(xy, values, config, sonar, noise=fmap.background().noise)
    if estimate is None or not estimate.detected:
        return None, estimate
    return (estimate.x, estimate.y), estimate


def evaluate(scenario: Scenario, config: SourceConfig = SourceConfig()):
    """The waypoint, the seconds taken per method, and whether the fused 90 % radius holds the seep
    (None: no fused waypoint for a seep)."""
    waypoints, seconds, covered = [], [], None
    for method in METHODS:
        t = time.perf_counter()
        if method == METHODS[0]:
            waypoint = baseline(scenario)
        else:
            waypoint, estimate = source_estimate(scenario, method == METHODS[2], config)
            if method == METHODS[2] and waypoint is not None and scenario.seep is not None:
                covered = math.dist(waypoint, scenario.seep) <= estimate.radius_m
        seconds.append(time.perf_counter() - t)
        waypoints.append(waypoint)
    return waypoints, seconds, covered


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", type=int, default=240)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                        help="worker processes (the figures are the same for any number)")
    parser.add_argument("--verbose", action="store_true", help="one line per scenario")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    scenarios = [make_scenario(rng) for _ in range(args.scenarios)]
    results = {m: [] for m in METHODS}  # waypoint per scenario
    seconds = dict.fromkeys(METHODS, 0.0)
    covered = []
    started = time.perf_counter()
    with multiprocessing.Pool(args.jobs) if args.jobs > 1 else contextlib.nullcontext() as pool:
        outcomes = pool.imap(evaluate, scenarios) if pool else map(evaluate, scenarios)
        for index, (scenario, (waypoints, times, holds)) in enumerate(zip(scenarios, outcomes)):
            for method, waypoint, t in zip(METHODS, waypoints, times):
                results[method].append(waypoint)
                seconds[method] += t
            if holds is not None:
                covered.append(holds)
            if args.verbose:
                line = " ".join(_describe(scenario, w) for w in waypoints)
                print(f"{index:3d} {scenario.kind:12s} {scenario.strength_sigmas:5.1f}x "
                      f"{'no-sonar' if scenario.sonar_missed else '        '} {line}", flush=True)
    total = time.perf_counter() - started
    print(f"\n{len(scenarios)} scenarios ({', '.join(f'{k} {sum(s.kind == k for s in scenarios)}' for k in KINDS)}; "
          f"sonar missed the seep in {sum(s.sonar_missed for s in scenarios)}), {total:.1f} s wall time, "
          f"{sum(seconds.values()):.1f} s of estimation in {args.jobs} process{'es' if args.jobs > 1 else ''}\n")
    print(f"{'method':24s} {'median':>8s} {'p90':>8s} {'max':>8s} {'no wpt':>7s} {'success':>8s} {'s/scen':>7s}")
    for method in METHODS:
        errors, missing, success = [], 0, 0
        for scenario, waypoint in zip(scenarios, results[method]):
            if scenario.seep is None:
                success += waypoint is None
            elif waypoint is None:
                missing += 1
            else:
                errors.append(math.dist(waypoint, scenario.seep))
                success += errors[-1] <= SUCCESS_M
        errors = np.array(errors)
        print(f"{method:24s} {np.median(errors):7.2f}m {np.percentile(errors, 90):7.2f}m {errors.max():7.2f}m "
              f"{missing:7d} {100 * success / len(scenarios):7.1f}% {seconds[method] / len(scenarios):7.3f}")
    print("\nerrors over the scenarios with a seep where a waypoint was given; 'no wpt': a seep but no "
          "waypoint; success: within 5 m, or no waypoint where there is no PAH source")
    if covered:
        print(f"fused 90 % radius holds the seep in {100 * np.mean(covered):.0f} % of the waypoints")
    by_kind = {}
    for kind in KINDS:
        picks = [i for i, s in enumerate(scenarios) if s.kind == kind]
        rates = []
        for method in METHODS:
            ok = sum(_success(scenarios[i], results[method][i]) for i in picks)
            rates.append(f"{100 * ok / max(len(picks), 1):5.0f}%")
        by_kind[kind] = rates
    print(f"\nsuccess by field   {'  '.join(m.split()[0] for m in METHODS)}")
    for kind, rates in by_kind.items():
        print(f"  {kind:14s} {'  '.join(rates)}")
    return 0


def _success(scenario: Scenario, waypoint) -> bool:
    if scenario.seep is None:
        return waypoint is None
    return waypoint is not None and math.dist(waypoint, scenario.seep) <= SUCCESS_M


def _describe(scenario, waypoint) -> str:
    if waypoint is None:
        return "   none"
    if scenario.seep is None:
        return "  FALSE"
    return f"{math.dist(waypoint, scenario.seep):6.2f}m"


if __name__ == "__main__":
    raise SystemExit(main())
