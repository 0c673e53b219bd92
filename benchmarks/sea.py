"""The simulated sea (``auvplume.sim.sea``): how fast it samples a mission, what its field looks like.

(a) **Speed**: ``--scenarios`` seeded scenarios (current 0.05-0.3 m/s in any direction), each
    1.5 h of 1 Hz samples along the mission's own pattern (search legs 0,0 : 140,0 : 140,70 :
    0,70 past the seep at 70,8, then a 40 m lawnmower centred on it, at 1.5 m/s), read through
    ``sample_along``. Baseline in the same process: the steady field of ``sim/fluorometer.py``
    read sample by sample as uSimUviLux did before (``UviLuxSimulator.read``).
(b) **The field** with the defaults and three other regimes: the time-mean excess, its median,
    95th percentile and the fraction of time below a tenth of the mean, at the layer's depth
    from 0 to 80 m downstream, over an hour and two seeds.
(c) **The lag**: crossings of the plume 12 m downstream at 1.5 m/s, the delay of the readings'
    time centroid behind the field's, for response times of 2, 3 and 5 s.

    python benchmarks/sea.py [--scenarios N] [--quick]

It exits 1 when a scenario of (a) costs more than 0.1 CPU s (hundreds of scenarios must take
seconds), or when a lag of (c) is off by more than 0.3 s.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

import numpy as np

from auvplume.sim.fluorometer import PlumeField, UviLuxSimulator
from auvplume.sim.sea import LaggedFluorometer, PuffPlume, SeaConfig, sample_along

SPEED = 1.5
MISSION_S = 5400


def mission_track(seep=(70.0, 8.0)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times, x, y at 1 Hz: the search legs, then 40 m lawnmowers centred on the seep, repeated."""
    legs = [(0, 0), (140, 0), (140, 70), (0, 70), (0, 0)]
    for i in range(9):
        x = seep[0] - 20 + 5 * i
        legs += [(x, seep[1] - 20), (x, seep[1] + 20)][:: 1 if i % 2 == 0 else -1]
    legs = np.array(legs, float)
    along = np.r_[0.0, np.cumsum(np.hypot(*np.diff(legs, axis=0).T))]
    distance = (SPEED * np.arange(MISSION_S)) % along[-1]
    return np.arange(MISSION_S, dtype=float), np.interp(distance, along, legs[:, 0]), np.interp(distance, along, legs[:, 1])


def speed(scenarios: int) -> bool:
    t, x, y = mission_track()
    rng = np.random.default_rng(0)
    settings = [(float(rng.uniform(0, 360)), float(rng.uniform(0.05, 0.3))) for _ in range(scenarios)]
    start = time.process_time()
    raised = 0
    for seed, (towards, current) in enumerate(settings):
        plume = PuffPlume(SeaConfig(current_towards_deg=towards, current_speed=current), seed=seed)
        values, _ = sample_along(plume, LaggedFluorometer(seed=seed), t, x, y, 30.0)
        raised += int((values > 1.5).sum())
    puffs = time.process_time() - start
    baseline_n = max(1, scenarios // 10)
    start = time.process_time()
    for seed, (towards, _) in enumerate(settings[:baseline_n]):
        sensor = UviLuxSimulator(PlumeField(current_towards_deg=towards), seed=seed)
        for xi, yi in zip(x, y):
            sensor.read(xi, yi, 30.0)
    steady = (time.process_time() - start) / baseline_n
    each = puffs / scenarios
    print(f"(a) {scenarios} scenarios x {MISSION_S} samples (1.5 h at 1 Hz): {puffs:.2f} CPU s, "
          f"{each * 1e3:.0f} ms each ({MISSION_S / each / 1e3:.0f} k samples/s); "
          f"{raised / scenarios:.0f} readings above 1.5 QSU per scenario")
    print(f"    baseline, the steady field read sample by sample: {steady * 1e3:.0f} ms per scenario "
          f"(the puff sea takes {each / steady:.2f} x its time)")
    return each <= 0.1


def field_table(quick: bool) -> None:
    base = SeaConfig(seep_x=0.0, seep_y=0.0, current_towards_deg=90.0)
    regimes = {"defaults": {}, "calm (steady release, no meander)": dict(burst_off_s=0.0, meander_speed=0.0),
               "fast current 0.3 m/s": dict(current_speed=0.3), "long pauses (on 10 s, off 90 s)":
               dict(burst_on_s=10.0, burst_off_s=90.0)}
    times = np.arange(0.0, 1800.0 if quick else 3600.0, 4.0)
    print(f"(b) excess at the layer's depth downstream of the seep, {times[-1] + 4:.0f} s x 2 seeds")
    print("    regime                               distance   mean   median    p95   below mean/10")
    for name, change in regimes.items():
        cfg = dataclasses.replace(base, **change)
        for distance in (0.0, 10.0, 20.0, 40.0, 80.0):
            samples = []
            for seed in (1, 2):
                plume = PuffPlume(cfg, seed=seed)
                for t in times:
                    plume.advance(t)
                    samples.append(float(plume.excess(distance, 0.0, cfg.layer_depth_m)))
            s = np.array(samples)
            print(f"    {name if distance == 0 else '':36s} {distance:5.0f} m  {s.mean():6.3f} {np.median(s):7.3f} "
                  f"{np.percentile(s, 95):7.3f}   {(s < 0.1 * s.mean()).mean():5.2f}")


def lag() -> bool:
    cfg = SeaConfig(seep_x=0.0, seep_y=0.0, current_towards_deg=90.0, heave_m=0.0)
    good = True
    for response in (2.0, 3.0, 5.0):
        delays = []
        for seed in range(20):
            plume = PuffPlume(cfg, seed=seed)
            plume.advance(900.0)
            t = 900.0 + np.arange(80.0)
            x, y = np.full(len(t), 12.0), SPEED * (t - t[0]) - 60.0
            exact = LaggedFluorometer(response_s=0.0, noise_qsu=0.0, error_rate=0.0)
            lagged = LaggedFluorometer(response_s=response, noise_qsu=0.0, error_rate=0.0)
            truth, _ = sample_along(PuffPlume(cfg, seed=seed), exact, t, x, y, 30.0)
            values, _ = sample_along(plume, lagged, t, x, y, 30.0)
            truth = truth - cfg.background_qsu
            raised = values - cfg.background_qsu
            if truth.max() > 0.5 and max(truth[0], truth[-1]) < 0.01 * truth.max():
                delays.append((t * raised).sum() / raised.sum() - (t * truth).sum() / truth.sum())
        delays = np.array(delays)
        print(f"(c) response {response:.0f} s: reading centroid {np.median(delays):.2f} s behind the water "
              f"(range {delays.min():.2f}-{delays.max():.2f}, {len(delays)} crossings), "
              f"{SPEED * np.median(delays):.1f} m along the track")
        good &= bool(abs(np.median(delays) - response) <= 0.3)
    return good


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", type=int, default=200)
    parser.add_argument("--quick", action="store_true", help="20 scenarios, half-hour field statistics")
    args = parser.parse_args(argv)
    print(f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}")
    fast = speed(20 if args.quick else args.scenarios)
    field_table(args.quick)
    lag_ok = lag()
    if not fast:
        print("MISSED: a scenario costs more than 0.1 CPU s")
    if not lag_ok:
        print("MISSED: a lag is off by more than 0.3 s")
    return 0 if fast and lag_ok else 1


if __name__ == "__main__":
    sys.exit(main())
