"""App start-up: seconds from exec to the app's first connection to its MOOSDB's port.

Every app under ``apps/`` is started with the ProcessConfig block its own ``--example`` prints,
pointed at a plain listening socket on 127.0.0.1; the time from ``Popen`` to that socket's
``accept()`` is the start-up a payload computer pays (and every test that starts the app).

Baseline, in the same run and interleaved with it: the same app started by an interpreter that
first imports what the app imported at start before those imports became lazy (``BEFORE``: the
estimator's scipy modules, which pProbMapper and uSimUviLux loaded through auvplume.probmap), i.e.
the start-up as it was. Apps with nothing in ``BEFORE`` run the same command twice: their ratio is
the measurement's noise. Both variants start through the same wrapper (``runpy``, as ``python -m``);
the floor is the bare interpreter (``python -c pass``). Medians over ``--repeat`` starts.

    python benchmarks/startup.py                       # every app, 5 starts each
    python benchmarks/startup.py --apps pProbMapper uSimUviLux --repeat 9
"""
from __future__ import annotations

import argparse
import os
import re
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCIPY = ["scipy.optimize", "scipy.spatial", "scipy.special"]
# what each app imported at start before it became lazy (python -X importtime, commit 1e4291a)
BEFORE = {"pProbMapper": SCIPY, "uSimUviLux": SCIPY}
# run an app module as ``python -m`` would, after importing the baseline's modules
RUN_AFTER_IMPORTS = ("import importlib, runpy, sys\n"
                     "for name in filter(None, sys.argv.pop(1).split(',')): importlib.import_module(name)\n"
                     "module = sys.argv[1]; sys.argv = sys.argv[1:]\n"
                     "runpy.run_module(module, run_name='__main__', alter_sys=True)\n")


def app_names() -> list[str]:
    return sorted(p.parent.name for p in (REPO / "apps").glob("*/app.py"))


def mission_for(app: str, port: int, folder: Path) -> Path:
    """A mission with the DB's address and the app's own --example block (valid as printed)."""
    example = subprocess.run([sys.executable, "-m", f"auvplume.apps.{app}.app", "--example"],
                             capture_output=True, text=True, timeout=60, check=True).stdout
    block = example[example.index("ProcessConfig"):]
    path = folder / f"{app}.moos"
    path.write_text(f"ServerHost = 127.0.0.1\nServerPort = {port}\nCommunity = startup\n"
                    f"LatOrigin = 43.825300\nLongOrigin = -70.330400\n\n{block}")
    return path


def time_to_connect(command: list[str], listener: socket.socket, cwd: Path, timeout: float) -> float:
    """Seconds from exec to the first connection the process makes to ``listener``."""
    listener.settimeout(timeout)
    started = time.perf_counter()
    process = subprocess.Popen(command, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                               stdin=subprocess.DEVNULL)
    try:
        connection, _ = listener.accept()
        elapsed = time.perf_counter() - started
        connection.close()
        return elapsed
    except socket.timeout:
        process.kill()
        output = process.communicate(timeout=10)[0].decode(errors="replace")
        raise RuntimeError(f"no connection within {timeout:g} s:\n{output[-1500:]}") from None
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate(timeout=10)


def time_to_exit(command: list[str]) -> float:
    started = time.perf_counter()
    subprocess.run(command, check=True)
    return time.perf_counter() - started


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--apps", nargs="+", default=app_names(), help="default: every app under apps/")
    parser.add_argument("--repeat", type=int, default=5, help="starts of each variant per app (default 5)")
    parser.add_argument("--timeout", type=float, default=30.0, help="seconds to wait for a connection")
    args = parser.parse_args(argv)

    floor = [time_to_exit([sys.executable, "-c", "pass"]) for _ in range(args.repeat)]
    print(f"load average {' '.join(f'{v:.1f}' for v in os.getloadavg())}; {args.repeat} starts each; "
          f"bare interpreter {statistics.median(floor):.3f} s\n")
    print(f"{'app':<16} {'as shipped s':>12} {'before s':>9} {'ratio':>6}  before imports")
    failed = 0
    with tempfile.TemporaryDirectory(prefix="startup-") as tmp, socket.socket() as listener:
        listener.bind(("127.0.0.1", 0))
        listener.listen(8)
        port = listener.getsockname()[1]
        for app in args.apps:
            module = f"auvplume.apps.{app}.app"
            before = ",".join(BEFORE.get(app, []))
            try:
                mission = str(mission_for(app, port, Path(tmp)))
                shipped, baseline = [], []
                for _ in range(args.repeat):   # interleaved: the machine's load falls on both alike
                    for imports, times in (("", shipped), (before, baseline)):
                        times.append(time_to_connect([sys.executable, "-c", RUN_AFTER_IMPORTS, imports,
                                                      module, mission], listener, Path(tmp), args.timeout))
            except (RuntimeError, subprocess.CalledProcessError, ValueError) as err:
                failed += 1
                reason = re.sub(r"\s+", " ", str(err))[:300]
                print(f"{app:<16} failed: {reason}")
                continue
            ours, theirs = statistics.median(shipped), statistics.median(baseline)
            print(f"{app:<16} {ours:12.3f} {theirs:9.3f} {ours / theirs:6.2f}  {before or '(the same)'}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
