"""``auvplume demo --vehicles 2``, the whole fleet mission on the simulated field, end to end:
every vehicle returns, one samples the seep, the other leaves the plume to it. Minutes on two
cores: ``-m long``."""
from __future__ import annotations

import re
import subprocess
import sys

import pytest

pytestmark = [pytest.mark.slow, pytest.mark.long, pytest.mark.timeout(900)]


def test_two_vehicles_share_the_field_and_sample_the_seep(tmp_path):
    done = subprocess.run([sys.executable, "-m", "auvplume", "demo", "--vehicles", "2", "--no-baseline", "--quiet",
                           "--out", str(tmp_path), "--timeout", "700"], capture_output=True, text=True, timeout=850)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    out = done.stdout
    assert re.search(r"alpha: modes .*; returned", out) and re.search(r"bravo: modes .*; returned", out), out
    errors = [float(e) for e in re.findall(r"sample waypoint [-\d.]+,[-\d.]+: ([\d.]+) m from the nearest seep", out)]
    assert errors and min(errors) < 5.0, out
    assert re.search(r"DEPLOY to first sample, 2 vehicle\(s\): \d+ s", out), out
