"""A closer second survey where the PAH alone puts the seep (no acoustic target to stand on).

The mission's 40 m lawnmower, lanes 10 m apart, crosses a puff plume's narrow start in few
places: from those readings alone the estimate often lands metres downstream of the seep (the
brightest readings lie downstream of it, never upstream). A short second pass, lanes
``lane_m`` apart running with the current, centred ``upstream_m`` up the current from the
first estimate, reads the plume where it starts. Over ``benchmarks/localisation.py``'s
time-varying sea (seeds 0 and 1, the missions whose sonar saw nothing) it takes the PAH-only
waypoints within 4 m of the seep from 43 and 28 % to 75 and 68 %, for 216 s more (the median,
transit included) at 1.5 m/s. A waypoint that stands on an acoustic target the PAH confirms
needs none: the bubble column is the seep. At a target with no raised readings close to it
("target-far": a fish or the seabed beside the plume?) the closer survey goes up the current
from the PAH's own source, so the PAH can show which it is. A first estimate the PAH leaves
undecided (P(seep) from the plume it shows of ``min_probability`` or more, short of a sample's) flies it too: a weak or
intermittent plume crossed in few places, which more readings decide. So does an acoustic target
seen ``target_detections`` times where the PAH saw no plume at all: the seep may have been quiet,
or its narrow plume lay between the lanes, while the vehicle passed (a demo, seed 5, current 90:
a bubble column 0.45 m from the seep, the puffs between the lanes, P(seep) 0.006 and home
without a sample); the closer survey reads the plume the target would make, down the current.
So does one where the PAH saw only a plume it is unsure of, away from the target (the same demo
in another run: P(seep) 0.15, the PAH's own weak source 45 m off, whose closer survey read
nothing, and home without a sample).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from auvplume.probmap.sonar import NO_SONAR, SonarPrior, SonarTarget
from auvplume.probmap.source import SourceEstimate, measured_direction
from auvplume.tunable import check_tunables, tunable


@dataclass(frozen=True)
class RefineConfig:
    enabled: bool = tunable(True, "After SURVEY_COMPLETE, fly a closer survey (REFINE_UPDATES) before the "
                            "sample waypoint when no acoustic target that the PAH confirms holds the estimate, "
                            "or the PAH leaves it undecided")
    upstream_m: float = tunable(10.0, "The closer survey is centred this far up the current from the first "
                                "estimate, m", lo=0.0, hi=100.0)
    length_m: float = tunable(40.0, "Length of the closer survey's lanes, along the current, m", lo=1.0, hi=500.0)
    width_m: float = tunable(30.0, "Width of the closer survey, across the current, m", lo=0.0, hi=500.0)
    lane_m: float = tunable(5.0, "Spacing of the closer survey's lanes, m", lo=0.5, hi=100.0)
    # seeds 0 and 1's sea: of the fused estimates with P(seep) in 0.1-0.9 at SURVEY_COMPLETE, 50 of 54
    # had a seep (a weak or intermittent plume crossed in few places: more readings decide it)
    min_probability: float = tunable(0.1, "A first estimate short of a sample's P(seep) whose plume makes a "
                                     "seep at least this probable (an unread plume not counted) flies the "
                                     "closer survey too (1: only one worth a sample)", lo=0.0, hi=1.0)
    target_detections: int = tunable(3, "An acoustic target of at least this many detections flies the closer "
                                     "survey, down the current from it, where the PAH saw no plume or is "
                                     "undecided about one away from the targets (0: never)", lo=0, hi=10000)
    wait_s: float = tunable(30.0, "A mission that has not started the closer survey (REFINE_ACTIVE) this long "
                            "after REFINE_REQ flies none: the sample waypoint is the first estimate's, s",
                            lo=1.0, hi=3600.0)

    def __post_init__(self) -> None:
        check_tunables(self)


@dataclass(frozen=True)
class RefinePlan:
    x: float  # the survey's centre
    y: float
    towards_deg: float  # the current it runs with, degrees true
    points: np.ndarray  # (n, 2) the lanes' ends in flying order
    how: str  # in words, for the appcast


def plan_refine(estimate: SourceEstimate | None, config: RefineConfig = RefineConfig(), *,
                current: tuple[float, float] | None = None,
                start: tuple[float, float] | None = None, sonar: SonarPrior = NO_SONAR) -> RefinePlan | None:
    """The closer survey after a first estimate, or None when it needs none: no estimate, no seep
    worth a sample nor undecided (P(seep) from its plume alone, ``plume_probability``, below
    ``min_probability``) nor an acoustic target of
    ``sonar`` worth another look (``quiet_target``), or a waypoint worth a sample on an acoustic
    target the PAH confirms. An undecided one there, or a target worth another look (also where
    the PAH is undecided about a source of its own away from the targets), reads the plume the
    target would make: the lanes centred ``upstream_m`` down the current from it.
    ``current`` (m/s east, north) gives the current's direction when it is measured (else the
    fit's); the lanes start at the end nearest ``start`` (the vehicle)."""
    if not config.enabled or estimate is None:
        return None
    # undecided about a plume the PAH shows, not about one it may have missed (a seep's unread plume)
    quiet = not estimate.detected and estimate.plume_probability < config.min_probability
    # the PAH saw no plume, or one it is not sure of away from the target: look where the sonar
    # saw bubbles most often
    look = quiet_target(sonar, config) if not estimate.detected and (quiet or estimate.pah_source is not None) else None
    if quiet and look is None:
        return None
    target = look or estimate.sonar_target
    at_target = target is not None and (look is not None or estimate.pah_source is None)
    if at_target and estimate.detected:
        return None
    first = (target.x, target.y) if look is not None else estimate.pah_source or (estimate.x, estimate.y)
    measured = measured_direction(current)
    towards = estimate.fit.towards_deg % 360.0 if measured is None else measured
    down = np.array([math.sin(math.radians(towards)), math.cos(math.radians(towards))])
    right = np.array([down[1], -down[0]])
    centre = np.array(first) + (1 if at_target else -1) * config.upstream_m * down
    lanes = max(1, int(math.floor(config.width_m / config.lane_m + 1e-9)) + 1)
    offsets = -config.width_m / 2 + np.minimum(np.arange(lanes) * config.lane_m, config.width_m)
    candidates = []  # the four ways to fly the lanes: from either side, starting at either end
    for first_end in (-config.length_m / 2, config.length_m / 2):
        ends = [(first_end, -first_end) if i % 2 == 0 else (-first_end, first_end) for i in range(lanes)]
        for order in (offsets, offsets[::-1]):
            candidates.append(np.array([centre + a * down + c * right for c, pair in zip(order, ends) for a in pair]))
    points = candidates[0] if start is None else min(candidates, key=lambda p: math.dist(p[0], start))
    source = "the measured current" if measured is not None else "the plume's fitted current"
    whose = (f"the acoustic target at {target.x:.1f},{target.y:.1f} the PAH did not see" if look is not None else
             "the PAH's own source" if estimate.pah_source is not None else f"the {estimate.regime} estimate")
    how = (f"{lanes} lanes {config.length_m:g} m long, {config.lane_m:g} m apart, towards {towards:.0f} deg "
           f"({source}), {config.upstream_m:g} m {'down' if at_target else 'up'} the current from {whose}")
    return RefinePlan(float(centre[0]), float(centre[1]), towards, points, how)


def quiet_target(sonar: SonarPrior, config: RefineConfig = RefineConfig()) -> SonarTarget | None:
    """The acoustic target most often detected, if seen ``target_detections`` times or more: worth
    a closer survey where the PAH saw no plume."""
    if not config.target_detections:
        return None
    return max((t for t in sonar.targets if t.detections >= config.target_detections),
               key=lambda t: t.detections, default=None)
