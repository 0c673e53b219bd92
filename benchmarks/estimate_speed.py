"""How long pProbMapper's source estimate takes at SURVEY_COMPLETE, against round 7's way of
making it, in one process (no MOOS).

The missions are ``localisation.py``'s time-varying sea with a true acoustic target (as in the
demo), each estimated with the sonar as pProbMapper does. Each configuration's median over
``--repeats`` runs, and its ratio to the baseline:

* ``baseline``: scipy's default tolerance for the fits (1e-8), the map made with the estimate,
  the likelihood in numpy (``numpy_likelihood.py``) (round 7);
* ``+ tolerance``: the fits stop at ``FIT_TOLERANCE``;
* ``+ map after``: the map's second-seep layer is left until the map is asked for (pProbMapper
  publishes the waypoint first); the time until the waypoint is what is timed;
* ``+ compiled``: the likelihood's kernel (``auvplume.probmap._likelihood``, round 15): what
  pProbMapper runs.

    python benchmarks/estimate_speed.py [--missions 4] [--repeats 5] [--seed 0]
"""
from __future__ import annotations

import argparse
import contextlib
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import localisation  # noqa: E402  (the benchmark beside this one: its missions)
import numpy_likelihood  # noqa: E402  (the baseline's likelihood)

from auvplume.probmap import FluorescenceMap  # noqa: E402
from auvplume.probmap import fit  # noqa: E402
from auvplume.probmap.source import SonarPrior, SourceConfig, locate_source  # noqa: E402


def missions(count: int, seed: int) -> list[localisation.Scenario]:
    """The first ``count`` sea missions of the seed whose sonar saw the seep."""
    rng, found = np.random.default_rng([seed, 20]), []
    while len(found) < count:
        scenario = localisation.make_sea_scenario(rng)
        if scenario.seep is not None and not scenario.sonar_missed:
            found.append(scenario)
    return found


def estimate_seconds(scenario: localisation.Scenario, with_map: bool) -> float:
    """Wall seconds of the fused estimate (and of its map, ``with_map``)."""
    config = SourceConfig(sensor_lag_s=scenario.lag_s)
    fmap = FluorescenceMap()
    for (x, y), value, phase, t in zip(scenario.xy, scenario.values, scenario.phases, scenario.times):
        fmap.add_pah(x, y, value, phase, t)
    xy, values = fmap.pah_readings()
    sonar = SonarPrior.from_detections(scenario.detections, config)
    started = time.perf_counter()
    estimate = locate_source(xy, values, config, sonar, noise=fmap.background().noise, times=fmap.pah_times(),
                             current=scenario.current)
    if with_map:
        estimate.map
    seconds = time.perf_counter() - started
    estimate.map  # made either way, so every run leaves the memory alike
    return seconds


def set_tolerance(value: float) -> None:
    fit.FIT_TOLERANCE = value  # read by fit.solve at each fit


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--missions", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    chosen = missions(args.missions, args.seed)
    tolerance = fit.FIT_TOLERANCE
    # name, fit tolerance, map made before the waypoint, the compiled likelihood
    steps = [("baseline", 1e-8, True, False), ("+ tolerance", tolerance, True, False),
             ("+ map after", tolerance, False, False), ("+ compiled", tolerance, False, True)]
    estimate_seconds(chosen[0], True)  # imports and caches warmed
    print(f"{len(chosen)} sea missions with a true target, {args.repeats} runs each; readings per mission: "
          f"{', '.join(str(len(s.values)) for s in chosen)}")
    print(f"{'configuration':16s} {'median s':>9s} {'ratio':>6s}   per mission")
    base = None
    for name, value, with_map, compiled in steps:
        set_tolerance(value)
        with contextlib.nullcontext() if compiled else numpy_likelihood.use():
            per_mission = [statistics.median(estimate_seconds(s, with_map) for _ in range(args.repeats))
                           for s in chosen]
        total = sum(per_mission)
        base = base or total
        print(f"{name:16s} {total / len(chosen):9.3f} {total / base:6.2f}   "
              f"{' '.join(f'{v:.3f}' for v in per_mission)}")
    set_tolerance(tolerance)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
