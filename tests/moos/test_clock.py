"""The MOOS clock's test hook: a process started with AUVPLUME_CLOCK_OFFSET_FILE sees its wall
clock (and so MOOS time and the DB's time) step when the file is rewritten, as an NTP step of
the machine would look to it; the machine's clock is never touched."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from auvplume.moos.clock import OFFSET_FILE_VARIABLE

pytestmark = pytest.mark.slow

# prints, each time it is poked, how far its MOOS clock and its DB's clock are from the system's
PROBE = """
import sys, time
from auvplume.moos import clock
from auvplume.moos.database import MOOSDB
clock.set_moos_timewarp(10)
db = MOOSDB(warp=10)
for line in sys.stdin:
    time.sleep(2 * clock.OFFSET_RECHECK)
    now = time.time()
    print(f"{clock.local_time(False) - now:.3f} {clock.time() / 10 - now:.3f} {db.time() / 10 - now:.3f}", flush=True)
"""


def test_rewriting_the_offset_file_steps_the_clock_of_a_process_started_with_it(tmp_path):
    offset = tmp_path / "offset"
    offset.write_text("0\n")
    env = {**os.environ, OFFSET_FILE_VARIABLE: str(offset)}
    with subprocess.Popen([sys.executable, "-c", PROBE], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                          text=True, env=env) as probe:
        def step(text: str) -> list[float]:
            offset.write_text(text)
            probe.stdin.write("poke\n")
            probe.stdin.flush()
            return [float(v) for v in probe.stdout.readline().split()]

        readings = [step(t) for t in ("0\n", "30\n", "-12.5\n", "not a number\n", "inf\n")]
        probe.stdin.close()
    for reading, expected in zip(readings, (0.0, 30.0, -12.5, 0.0, 0.0)):
        assert reading == pytest.approx([expected] * 3, abs=0.05)


def test_without_the_variable_the_clock_is_the_systems(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != OFFSET_FILE_VARIABLE}
    out = subprocess.run([sys.executable, "-c", "import time; from auvplume.moos import clock; "
                          "print(clock.local_time(False) - time.time())"], capture_output=True, text=True,
                         env=env, check=True, timeout=60).stdout
    assert abs(float(out)) < 0.05
