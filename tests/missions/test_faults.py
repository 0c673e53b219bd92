"""benchmarks/faults.py's fast cases as real flights of the simulated mission: a fault sends
the mission down its defined path and the vehicle comes home inside the OpRegion, with no line
logged before the fault lost."""
from __future__ import annotations

import subprocess
import sys

import pytest

# whole flights of benchmarks/faults.py, minutes each: with the long cases (-m long, .ci/run)
pytestmark = [pytest.mark.slow, pytest.mark.long, pytest.mark.timeout(900)]


@pytest.mark.parametrize("case, outcome", [
    ("fluorometer-silent", "RETURN (fluorometer_silent)"),    # the watchdog: home without a sample
    ("kill-pProbMapper", "RETURN (planner_lost)"),            # uProcessWatch, then the grace: home
    ("kill-pPlumeDetector", "complete"),                      # losing the detector costs the detector
    ("kill-pHelmIvP", "abort (helm_silent)"),                 # the front seat's watchdog: surface
    ("kill-uSimAUV", "handback (nav_lost)"),                  # no position: control back to the vehicle
])
def test_a_fault_ends_safely(repo_dir, tmp_path, case, outcome):
    result = subprocess.run([sys.executable, str(repo_dir / "benchmarks" / "faults.py"), "--cases", case,
                             "--out", str(tmp_path), "--quiet"], capture_output=True, text=True, timeout=850)
    assert result.returncode == 0, result.stdout + result.stderr
    (row,) = [line for line in result.stdout.splitlines() if line.startswith(case + " ")]
    assert row.split()[1:3] == outcome.split()[:2] or outcome in row, row
    assert " 0/" in row and "1 of 1 cases ended safely" in result.stdout
