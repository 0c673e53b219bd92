"""benchmarks/localisation.py as a real process: the same figures on one worker process as on two."""
from __future__ import annotations

import subprocess
import sys

import pytest

# two runs of the benchmark (minutes): with the long cases, outside the default run
pytestmark = [pytest.mark.slow, pytest.mark.long]

METHODS = ("cell map (baseline)", "PAH-only source", "fused PAH + sonar")


def _figures(repo_dir, jobs: int) -> list[str]:
    """The printed lines, the times left out (the table's seconds per scenario, the run's duration)."""
    result = subprocess.run([sys.executable, str(repo_dir / "benchmarks" / "localisation.py"), "--scenarios", "8",
                             "--jobs", str(jobs)], capture_output=True, text=True, timeout=300, check=True)
    lines = []
    for line in result.stdout.splitlines():
        if "wall time" in line:
            line = line.split("wall time")[0].rsplit(",", 1)[0]
        elif line.startswith(METHODS):
            line = line.rsplit(maxsplit=1)[0]
        lines.append(line)
    return lines


def test_the_figures_do_not_depend_on_the_number_of_worker_processes(repo_dir):
    serial = _figures(repo_dir, 1)
    assert sum(line.startswith(METHODS) for line in serial) == 3
    assert any("success by field" in line for line in serial)
    assert _figures(repo_dir, 2) == serial
