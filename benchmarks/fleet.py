"""Fleet benchmark: the time from DEPLOY to the first water sample and the sample's error with 2
and 3 vehicles, against the one-vehicle fleet (the baseline, flown first in the same process) on
the same field and seed.

Each row is whole fleets of ``auvplume demo --vehicles N`` (missions/fleet: a shoreside and N
vehicle communities over pShare, ``auvplume.fleet.run_fleet``), flown one after the other. A
sample's error is its distance to the nearest true seep, which the simulators were given; a
field's seeps are sampled when each is the nearest seep of some vehicle's sample waypoint.
Also printed: CPU per vehicle community (cores over the run) and whether every vehicle returned.

    nice -n 10 python benchmarks/fleet.py                       # seeds 1 2, both fields: ~20 min
    nice -n 10 python benchmarks/fleet.py --seeds 1 --fields one
"""
from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
from pathlib import Path

from auvplume.fleet import FleetRun, run_fleet

# name -> (seeps, fleet sizes after the baseline); the first seep is SEEP_X/Y, the rest EXTRA_SEEPS
FIELDS = {"one": ([(70.0, 8.0)], (2, 3)), "two": ([(30.0, 8.0), (110.0, 8.0)], (2,))}


def field_macros(seeps, seed: int) -> dict:
    (x, y), extra = seeps[0], seeps[1:]
    macros = {"SEEP_X": f"{x:g}", "SEEP_Y": f"{y:g}", "SEED": str(seed), "CURRENT": "90"}
    if extra:
        macros["EXTRA_SEEPS"] = " : ".join(f"{a:g},{b:g}" for a, b in extra)
    return macros


def describe(run: FleetRun, seeps) -> dict:
    errors = run.sample_errors(seeps)
    vehicles = [v.name for v in run.vehicles]
    return {"first": run.first_sample_s, "errors": [errors.get(k) for k in range(len(seeps))],
            "returned": all(v.complete for v in run.vehicles),
            "cpu": [run.cpu_s.get(name, math.nan) / run.wall_s for name in vehicles]}


def text(value, fmt: str) -> str:
    return "-" if value is None else format(value, fmt)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    p.add_argument("--fields", nargs="+", choices=sorted(FIELDS), default=["one", "two"])
    p.add_argument("--warp", type=float, default=10.0)
    p.add_argument("--timeout", type=float, default=600.0, help="wall seconds per fleet")
    p.add_argument("--out", type=Path, default=None, help="keep the fleets' files here")
    args = p.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="fleet_bench_"))
    print(f"fleets in {out}, warp {args.warp:g}", flush=True)
    rows, ratios, ok = [], {}, True
    for name in args.fields:
        seeps, sizes = FIELDS[name]
        for seed in args.seeds:
            macros = field_macros(seeps, seed)
            runs = {n: describe(run_fleet(n, out / f"{name}_seed{seed}_n{n}", args.warp, macros, args.timeout,
                                          quiet=True), seeps)
                    for n in (1, *sizes)}
            base = runs[1]
            for n in sizes:
                r = runs[n]
                ratio = r["first"] / base["first"] if r["first"] and base["first"] else None
                if ratio is not None:
                    ratios.setdefault((name, n), []).append(ratio)
                ok &= r["returned"] and base["returned"] and None not in r["errors"]
                rows.append(f"| {' and '.join(f'{x:g},{y:g}' for x, y in seeps)} | {seed} | {n} | "
                            f"{text(base['first'], '.0f')} s | {text(r['first'], '.0f')} s | {text(ratio, '.2f')} | "
                            f"{' / '.join(text(e, '.2f') for e in base['errors'])} m | "
                            f"{' / '.join(text(e, '.2f') for e in r['errors'])} m | "
                            f"{sum(e is not None for e in base['errors'])} / {sum(e is not None for e in r['errors'])}"
                            f" of {len(seeps)} | {', '.join(f'{c:.2f}' for c in r['cpu'])} | "
                            f"{'yes' if r['returned'] and base['returned'] else 'NO'} |")
                print(rows[-1], flush=True)
    print("\n| seeps | seed | N | 1 vehicle | N vehicles | ratio | error, 1 vehicle | error, N | seeps sampled "
          "(1 / N) | CPU per vehicle (cores) | all returned |")
    print("| --- " * 11 + "|")
    print("\n".join(rows))
    for (name, n), values in ratios.items():
        print(f"field {name}, {n} vehicles: ratio median {statistics.median(values):.2f} "
              f"(range {min(values):.2f}-{max(values):.2f} over {len(values)} seed(s))")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
